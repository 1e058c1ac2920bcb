# Parameters of `forceps_sim`, the simulated ESP32 forceps controller on a pty
# (dafoes_ros/devices/forceps/sim.py). `link` is made a symbolic link to the pty; in sim
# launch/teleop.launch.py points forceps_bridge's forceps.port at it.
forceps_sim:
  ros__parameters:
    link: /tmp/dafoes_forceps_sim   # '' : no link (the pty name is logged)
    step_period_s: 0.005            # the board advances this much per step
    realtime_priority: 45           # SCHED_FIFO of its thread under ros2 run, if granted (0: none)
    state_rate_hz: 100.0
    heartbeat_period_s: 0.2
    command_hold_s: 0.5             # a PC COMMAND overrides the handle this long
    squeeze_period_s: 2.0           # scripted handle: pressure 0 -> 1 -> 0 in this time
    map:                            # the firmware's pressure -> grasp -> motor map
      pressure_min: 0.0
      pressure_max: 1.0
      dead_zone: 0.05
      saturation: 0.95
      invert: false
      motor_open: 0.0
      motor_closed: 1.0
