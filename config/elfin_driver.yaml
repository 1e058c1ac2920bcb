# Parameters of `elfin_driver` (Elfin3 over the Hans TCP remote-command interface).
# The simulated controller, `elfin_sim`, reads config/elfin_sim.yaml. Types follow ROS 2: write 1.0 for a double.
# A managed node: configure connects and self-checks, activate servos (`ros2 lifecycle set
# /elfin_driver configure`, then `activate`, or `ros2 run dafoes_ros lifecycle elfin_driver
# configure activate`); `autostart: true` does both at start (config/sim.yaml sets it for the
# simulated controller, launch/elfin_driver.launch.py sim:=true).
elfin_driver:
  ros__parameters:
    autostart: false
    elfin:
      host: 127.0.0.1          # the controller's address (the simulated one by default)
      port: 10003              # remote-command port
      robot_id: 0
      connect_timeout_s: 1.0
      reply_timeout_s: 0.1     # no reply in time: link lost, reconnect with backoff
      servo_period_s: 0.005    # StartServo servoTime = PushServoJ period (200 Hz); refused if the controller rejects it
      lookahead_s: 0.05        # StartServo lookaheadTime (vendor: 0.05-0.2 s)
      joint_limits_rad: [3.14, 2.35, 2.61, 3.14, 2.56, 3.14]  # targets outside are refused
      reconnect_initial_s: 0.1
      reconnect_max_s: 2.0
    command_topic: /robot/servo_command
    joint_states_topic: /robot/joint_states
    diagnostics_topic: /diagnostics
    hold_timeout_s: 0.1        # no new command for this long: servo stops, the arm holds
    lost_timeout_s: 2.0        # link lost this long while active: given up, error transition
    diagnostics_period_s: 1.0
