# Parameters of `touch_x_sim`, the simulated Touch X (dafoes_ros/devices/touch_x/sim.py). It connects
# to `touch_x_bridge` (config/touch_x_bridge.yaml: server.bind_host, server.port) like the haptic PC.
touch_x_sim:
  ros__parameters:
    realtime_priority: 45         # SCHED_FIFO of its streaming thread under ros2 run, if granted (0: none)
    motion: demo                  # demo (looping square), still, or a motion CSV file (looped)
    demo_side_m: 0.04             # side of the demo square (m)
    demo_period_s: 4.0            # one lap (s)
    diagnostics_topic: /diagnostics
    diagnostics_period_s: 1.0     # status `touch_x_sim`: feedback count, its age p50/p99/max, rendered force
    sender:
      host: 127.0.0.1
      port: 5600
      rate_hz: 1000.0             # STATEs per second of the host clock
      name: touch_x_sim           # sent in HELLO
      connect_timeout_s: 1.0
      link_timeout_s: 1.0         # bridge silent this long: reconnect
      feedback_timeout_s: 0.1     # feedback older than this renders zero
      max_force_n: 3.0            # the device's own feedback force limit
      reconnect_initial_s: 0.1
      reconnect_max_s: 2.0
      passivity: true             # passivity controller on the rendered force (dafoes_ros/core/passivity.py)
      passivity_max_energy_j: 0.001  # most energy its observer holds, and its start (J; 0: unbounded)
      passivity_damping_n_s_m: 10.0  # damping added while a force is commanded (N s/m)
      passivity_reserve_j: 0.001  # below this observed energy the force fades in proportion (J)
      passivity_damping_rate_n_per_s: 20.0  # most change of that damping's force per second (N/s; 0: none)
    hand:                         # the operator's hand on the stylus (dafoes_ros/devices/touch_x/hand.py)
      enabled: false              # true: the rendered force pushes the stylus from the script
      mass_kg: 0.5                # hand, fingers and stylus (assumed)
      stiffness_n_m: 800.0        # grip stiffness about the intended position (assumed)
      damping_n_s_m: 20.0         # grip damping (assumed)
      max_step_s: 0.001           # longest integration step
