# Parameters of `force_estimator` (live force estimation, haptic feedback). Types follow ROS 2.
force_estimator:
  ros__parameters:
    checkpoint: models/rvit-mixed.pt     # the shipped R-ViT (models/README.md), or one `dafoes train` wrote
    mapping: ''                          # another rig's topic mapping (config/mappings/*.yaml, layout rig): its
                                         # topics replace topics.state/image/camera_info/tf_static; '' = RigState
    device: auto                         # auto (cuda when available) | cpu | cuda
    cpu_threads: 1                       # torch CPU threads; more spin idle cores between states (0: torch's default)
    encoder_threads: 0                   # the frame encoder's threads (torch worker, onnxruntime, OpenVINO); 0: cpu_threads
    encoder: thread                      # thread: frames encoded on a worker thread, newest wins | process: the same
                                         # in a worker process (own GIL; docs/live_estimator.md: measured, thread
                                         # stays the default) | inline (deterministic)
    encoder_nice: 0                      # process only: added to the worker's niceness (0: the node's)
    encoder_cpus: []                     # process only: CPUs the worker may run on ([]: the node's)
    encoder_restarts: 3                  # process only: a worker that died starts again with the next frame, this
                                         # often without a frame encoded in between; then no estimates
    encoder_latency_ms: 0.0              # inline only: modelled encoder time on the host clock
    precision: auto                      # auto (native bf16 on AVX512-BF16/AMX/CUDA, else float32) | measure | float32 | bfloat16 | float16
    channels_last: auto                  # auto (conv encoder in 16 bits) | true | false
    backend: auto                        # torch | onnxruntime | openvino (ONNX export, CPU) | auto (fastest matching torch)
    int8: false                          # the int8 encoder, only where `dafoes evaluate --int8` qualified it
    frame_id: forceps_tip                # the estimate is in forceps-tip axes, like the labels
    image_width: 0                       # expected camera frame size; 0 = any
    image_height: 0
    frame_timeout_s: 0.2                 # last frame older than this: no estimate, window restarts
    max_window_spacing_ms: 50.0          # window's frames further apart on average (superseded): no feedback
                                         # from that estimate (a recurrent model learnt 33 ms); 0 = no limit
    base_frame: elfin_base_link          # camera pose looked up from here (tool-tip zoom)
    calibration_timeout_s: 5.0           # a tool-tip-zoom checkpoint stops without calibration by then
    feedback_enabled: false              # publish the force to render on the Touch X
    feedback_frame_id: touch_x_base      # the touch_x_bridge frame
    feedback_dead_band_from_checkpoint: true  # dead band = feedback.scale x the checkpoint's out-of-contact
                                         # noise (`dafoes evaluate --store-dead-band`); else feedback.dead_band_n
    watchdog_period_s: 0.01              # zero feedback this often while the estimate is stale
    diagnostics_period_s: 1.0
    topics:
      image: /camera/color/image_raw
      state: /rig/state
      force: /force/estimated
      feedback: /haptic/force_feedback
      diagnostics: /diagnostics
      camera_info: /camera/color/camera_info
      tf_static: /tf_static
    feedback:
      leader_to_follower_rpy: [0.0, 0.0, 0.0]   # must equal teleop's mapping.leader_to_follower_rpy
      force_frame: tip                   # tip: rotated to the base frame by the tip pose | base
      scale: 0.3                         # rendered N per estimated N
      cutoff_hz: 15.0                    # first-order low-pass; 0 = off
      dead_band_n: 0.05                  # rendered magnitudes up to this are zero, for a checkpoint without
                                         # a measured noise: scale x `out_of_contact_noise.abs_force_N` of its
                                         # `dafoes evaluate` summary.json (its feedback_dead_band_n at scale 0.3)
      max_force_n: 1.5                   # below the Touch X continuous force (about 1.75 N)
      max_rate_n_per_s: 20.0             # largest change of the rendered force per second
      stale_timeout_s: 0.05              # estimate older than this: render zero
