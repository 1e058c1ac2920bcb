# Parameters of `ft_sensor` (SRI M3815A1 with an M8128-type box over TCP).
# Types follow ROS 2: write 1.0 for a double parameter, not 1.
ft_sensor:
  ros__parameters:
    sensor:
      host: 192.168.0.108      # the box's factory address
      port: 4008
      connect_timeout_s: 1.0
      reply_timeout_s: 0.5     # AT command without ACK in time: link lost, reconnect
      sample_rate_hz: 200      # AT+SMPR
      zero_on_connect: false   # AT+ADJZF=1;1;1;1;1;1 after every (re)connect
      stall_timeout_s: 0.25    # streaming without a valid frame this long: link lost
      reconnect_initial_s: 0.1
      reconnect_max_s: 2.0
    topic: /ft/raw             # geometry_msgs/WrenchStamped, sensor frame, uncompensated
    diagnostics_topic: /diagnostics
    frame_id: ft_sensor
    poll_period_s: 0.005       # read every frame received, at the 200 Hz stream rate
    diagnostics_period_s: 1.0
