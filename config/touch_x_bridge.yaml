# touch_x_bridge: robot side of the Touch X TCP link (docs/protocols/touch_x.md).
touch_x_bridge:
  ros__parameters:
    server:
      bind_host: 127.0.0.1        # loopback unless the haptic PC is another machine
      port: 5600
      peer_host: 127.0.0.1        # the only address accepted (the haptic PC)
      stale_timeout_s: 0.1        # no STATE for this long: leader stale, diagnostics ERROR
      link_timeout_s: 1.0         # no frame at all for this long: connection dropped
      heartbeat_period_s: 0.2
      max_force_n: 3.0            # feedback force magnitude limit (Touch X peak is 7.9 N)
      reconnect_initial_s: 0.1    # a lost link is retried after this, doubling
      reconnect_max_s: 2.0        # up to this (a link up for 1 s resets it)
    state_topic: /haptic/state
    feedback_topic: /haptic/force_feedback
    diagnostics_topic: /diagnostics
    frame_id: touch_x_base
    poll_rate_hz: 200.0           # publish the newest STATE this often (teleop's servo rate)
    publish_all: false            # true: every 1 kHz STATE (more DDS traffic than any consumer uses)
    diagnostics_period_s: 1.0
