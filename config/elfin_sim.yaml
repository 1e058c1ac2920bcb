# Parameters of `elfin_sim`, the simulated Elfin3 controller (dafoes_ros/devices/elfin/sim.py).
# It serves the Hans remote-command protocol where config/elfin_driver.yaml points the driver.
# Under `ros2 run` it runs live (wall clock, its own threads); on the in-process host it is stepped.
elfin_sim:
  ros__parameters:
    host: 127.0.0.1
    port: 10003
    step_period_s: 0.001            # the simulation advances this much per step
    realtime_priority: 45           # SCHED_FIFO of its threads under ros2 run, if granted (0: ask nothing)
    diagnostics_topic: /diagnostics
    diagnostics_period_s: 1.0       # status `elfin_sim`: pushes, servo timeouts, push gaps, joints
    sim:
      min_servo_time_s: 0.001  # 0.015 reproduces old firmware, which rejects the 5 ms cycle
      max_servo_time_s: 1.0
      min_lookahead_s: 0.05
      max_lookahead_s: 0.2
      servo_timeout_cycles: 2.0
      joint_limits_rad: [3.14, 2.35, 2.61, 3.14, 2.56, 3.14]     # a command outside is answered Fail
      max_velocity_rad_s: [1.57, 1.27, 1.57, 1.57, 1.57, 1.57]   # the joints move at most this fast
      initial_joints_rad: [0.0, 0.0, 0.0, 0.0, 0.0, 0.0]
      robot_id: 0
