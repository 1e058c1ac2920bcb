# What `sim:=true` (launch/teleop.launch.py, launch/elfin_driver.launch.py) sets over the nodes'
# own config/<node>.yaml: the simulated peers' start state, and the rig nodes pointed at those
# peers. The launch passes this file after each node's own file(s), composed or not; every node
# reads only its own section. Values repeated from another file are checked equal by
# tests/test_teleop_launch.py and tests/test_elfin_driver_launch.py:
#   teleop elfin.host/port          = elfin_sim host/port           (config/elfin_sim.yaml)
#   elfin_driver elfin.host/port    = elfin_sim host/port           (config/elfin_sim.yaml)
#   ft_sensor sensor.host/port      = ft_sim host/port              (config/ft_sim.yaml)
#   touch_x_sim sender.host/port    = touch_x_bridge server.bind_host/port (config/touch_x_bridge.yaml)
#   forceps_bridge forceps.port     = forceps_sim link              (config/forceps_sim.yaml)
#   elfin_sim sim.initial_joints_rad = ELFIN3_HOME                  (dafoes_ros/core/kinematics)
elfin_sim:
  ros__parameters:
    sim:
      initial_joints_rad: [0.0, 0.0894, 1.6986, 0.0, 1.5324, 0.0]   # ELFIN3_HOME: forceps down, tip at the workspace centre
ft_sim:
  ros__parameters:
    compensation_file: config/ft_compensation.yaml   # weigh the tool as ft_compensation models it
ft_sensor:
  ros__parameters:
    sensor:
      host: 127.0.0.1
      port: 4008
touch_x_sim:
  ros__parameters:
    sender:
      host: 127.0.0.1
      port: 5600
forceps_bridge:
  ros__parameters:
    forceps:
      transport: serial
      port: /tmp/dafoes_forceps_sim
camera:
  ros__parameters:
    camera:
      source: sim
teleop:
  ros__parameters:
    autostart: true   # configure and activate at start: the simulated rig needs no operator action
    elfin:
      host: 127.0.0.1
      port: 10003
    mapping:
      deadman: true   # the scripted operator holds the grey button while drawing
elfin_driver:
  ros__parameters:
    autostart: true   # configure and activate at start: servo the simulated controller at once
    elfin:
      host: 127.0.0.1
      port: 10003
