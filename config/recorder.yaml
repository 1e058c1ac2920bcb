# Recording a session: parameters of `recorder` and of `synthetic_source`.
# Used by launch/record.launch.py and by `dafoes record --params config/recorder.yaml`.
# Types follow ROS 2: write 1.0 for a double parameter, not 1.
recorder:
  ros__parameters:
    topics: ['/rig/state', '/force/compensated', '/camera/color/image_raw', '/camera/color/camera_info',
             '/tf_static']
    types: ['dafoes_msgs/msg/RigState', 'geometry_msgs/msg/WrenchStamped',
            'sensor_msgs/msg/Image', 'sensor_msgs/msg/CameraInfo', 'tf2_msgs/msg/TFMessage']
    latched_topics: ['/tf_static']   # subscribed transient-local (the camera pose, published once)
    output_dir: bags
    bag_name: ''              # empty: dafoes_<UTC time>
    storage: mcap             # mcap | sqlite3
    max_bag_size: 0           # payload bytes per file before a new file starts; 0: no split
    max_bag_duration_s: 0.0   # seconds of message time per file; 0: no split
    chunk_interval_s: 1.0     # longest time a message waits in memory before reaching disk
    compression: none         # MCAP chunks: none | lz4 (31 % of the size) | zstd (22 %), CRCs either way
    pace_writeback: true      # MCAP: put each chunk on disk as it is written (no pile of dirty pages)
    # Queues: each topic's subscription depth and writer-queue share is ceil(rate * queue_seconds)
    # messages, at least `depth`; a full writer queue drops (and counts) the newest message.
    queue_seconds: 5.0
    rates_hz: []              # one expected rate per topic; empty: the node's table (200 Hz state and
                              # force, 30 Hz camera image and info, 1 Hz /tf_static; others: depth)
    depth: 100                # smallest queue depth of any topic, messages
    writer_thread: true       # false: the queue is written on the executor (deterministic tests)
    diagnostics_period_s: 1.0 # /diagnostics: per-topic received/written/dropped/lost; 0: none
    session:
      material: ''            # e.g. ecoflex_00_30, dragonskin_20
      structure: ''           # e.g. single_layer, double_layer
      position: ''            # e.g. P1..P5
      clip_id: ''
      operator: ''
      notes: ''

synthetic_source:
  ros__parameters:
    state_rate_hz: 200.0
    camera_rate_hz: 30.0
    camera:
      width: 848
      height: 480
    session:
      seed: 0
      press_period_s: 4.0
      press_depth_m: 0.004
      stiffness_n_per_m: 600.0
