# Parameters of `teleop` (Touch X -> Elfin3, paper Sec. II): the rig's servo loop, which owns the
# Elfin3 link. Types follow ROS 2: 1.0 for a double. The `tool` section must match the one of
# config/ft_compensation.yaml. A managed node: `ros2 lifecycle set /teleop configure`, then
# `activate` (or `ros2 run dafoes_ros lifecycle teleop configure activate`); `autostart: true`
# does both at start (config/sim.yaml sets it for the simulated rig).
teleop:
  ros__parameters:
    autostart: false
    period_s: 0.005                      # the servo period (200 Hz): the loop's, and StartServo's servoTime
    loop:
      priority: 50                       # SCHED_FIFO priority of the loop thread (0: normal scheduling)
      force_timeout_s: 0.05              # the arm servos only with a compensated force this fresh
      require_force: true                # false: a rig without the F/T sensor
      outbox_cycles: 400                 # cycles the executor may lag before outputs are dropped (counted)
      exchange_timeout_s: 0.0            # longest wait for one controller reply in a cycle (0: 0.35 periods)
      process: true                      # the loop in a process of its own: no GIL shared with the executor
    elfin:                               # the Elfin3 controller (Hans remote-command interface)
      host: 127.0.0.1                    # the controller's address (the simulated one by default)
      port: 10003
      robot_id: 0
      connect_timeout_s: 1.0
      reply_timeout_s: 0.1               # at configure; in the loop, loop.exchange_timeout_s
      lookahead_s: 0.05                  # StartServo lookaheadTime (vendor: 0.05-0.2 s)
      reconnect_initial_s: 0.1
      reconnect_max_s: 2.0
    mapping:
      scale: 0.5                         # tip displacement per stylus displacement
      leader_to_follower_rpy: [0.0, 0.0, 0.0]   # haptic frame -> robot base frame (rad); calibrate
      orientation: true                  # map stylus orientation changes to the forceps
      max_speed: 0.1                     # tip target speed limit (m/s)
      max_angular_speed: 1.0             # tip target angular speed limit (rad/s)
      deadman: false                     # false: hold the grey button to reposition the stylus
    workspace:
      centre: [0.30, 0.0, 0.04]          # calibrated box centre in the base frame (m); default:
                                         # the home tip, where the whole box is reachable
      size: [0.150, 0.100, 0.030]        # the paper's 150 x 100 x 30 mm
      target_margin: 0.0005              # targets stay this far inside the box (m)
    safety:
      # Stylus silent this long: hold, keeping the leader reference (the arm catches up, rate
      # limited, when samples resume). 20 ms = 4 samples of the 200 Hz haptic stream: DDS
      # jitter (10-15 ms inter-arrival) seldom trips it, a cut link holds the arm within
      # 5 servo cycles, and meanwhile the target moves at most 2 mm (0.1 m/s x 20 ms).
      leader_timeout_s: 0.02
      rereference_timeout_s: 0.5         # silent this long: re-reference the stylus on resume
      force_limit_n: 8.0                 # compensated force above this: stop until re-engaged
    grasp:
      grasp_min: 0.0
      grasp_max: 1.0
      max_rate: 4.0                      # grasp change per second
      timeout_s: 0.2                     # forceps state older than this: hold the grasp
      map:                               # the linear pressure map (dafoes_ros/core/forceps_map.py)
        pressure_min: 0.0
        pressure_max: 1.0
        dead_zone: 0.05
        saturation: 0.95
        invert: false
        motor_open: 0.0
        motor_closed: 1.0
    ik:
      damping: 0.001                     # DLS damping
      singular_sigma: 0.03               # damping grows below this smallest singular value
      singular_damping: 0.05             # extra damping at a singularity
      iterations: 1                      # DLS steps per cycle
      joint_margin: 0.02                 # kept from the joint limits (rad)
      velocity_fraction: 1.0             # of the Elfin3 velocity limits
    tool:                                # flange -> frames (m, rad); the tip offset must be calibrated
      tip_xyz: [0.0, 0.0, 0.25]
      tip_rpy: [0.0, 0.0, 0.0]
      sensor_xyz: [0.0, 0.0, 0.0]
      sensor_rpy: [0.0, 0.0, 0.0]
    topics:
      haptic_state: /haptic/state
      joint_states: /robot/joint_states  # published: the measured joints, every cycle
      force: /force/compensated
      forceps_state: /forceps/state
      servo_command: /robot/servo_command
      rig_state: /rig/state
      ee_pose: /robot/ee_pose
      forceps_command: /forceps/command
      diagnostics: /diagnostics
      reengage: /teleop/reengage         # std_msgs/Empty: lift a force stop
      base_frame: elfin_base_link
      diagnostics_period_s: 1.0
