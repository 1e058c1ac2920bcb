# Parameters of `ft_sim`, the simulated SRI F/T box (dafoes_ros/devices/sri_ft/sim.py) loaded by
# the tool's weight at the robot's pose. It serves the box protocol where `ft_sensor` connects in sim.
# The box weighs the tool with `gravity`, `load` and `tool`, which must match those of `ft_compensation`
# for the compensated force at rest to be the noise alone: `compensation_file` names ft_compensation's
# parameter file to take them from instead, but for those of the three set here to other than their
# defaults (config/sim.yaml, used by launch/teleop.launch.py sim:=true, sets it to
# config/ft_compensation.yaml; a relative path is looked up in the package share directory).
ft_sim:
  ros__parameters:
    host: 127.0.0.1
    port: 4008
    realtime_priority: 45                # SCHED_FIFO of the box's threads under ros2 run, if granted (0: none)
    joint_states_topic: /robot/joint_states
    compensation_file: ''                # '': the three below; a path: that file's, where these are defaults
    gravity: [0.0, 0.0, -9.81]           # robot base frame (m/s^2)
    load:                                # the tool beyond the sensor, sensor frame (kg, m, N, N m)
      mass: 0.0
      com: [0.0, 0.0, 0.0]
      force_bias: [0.0, 0.0, 0.0]
      torque_bias: [0.0, 0.0, 0.0]
    tool:                                # flange -> frames (m, rad)
      tip_xyz: [0.0, 0.0, 0.25]
      tip_rpy: [0.0, 0.0, 0.0]
      sensor_xyz: [0.0, 0.0, 0.0]
      sensor_rpy: [0.0, 0.0, 0.0]
    sim:
      bias: [0.0, 0.0, 0.0, 0.0, 0.0, 0.0]   # extra offset the compensation does not know (drift)
      force_noise_std: 0.01              # N, per axis
      torque_noise_std: 0.0005           # N m, per axis
      drop_probability: 0.0              # frames skipped at random (package numbers still advance)
      sample_rate_hz: 200                # until ft_sensor sets AT+SMPR
      max_sample_rate_hz: 2000           # a higher AT+SMPR is refused
      seed: 0
