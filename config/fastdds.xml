<?xml version="1.0" encoding="UTF-8"?>
<!--
  Fast DDS profile of the rig's processes (Fast DDS 2.14, ROS 2 Jazzy's rmw_fastrtps), given to
  every process by launch/teleop.launch.py (FASTRTPS_DEFAULT_PROFILES_FILE; launch argument
  fastdds_profile). What it changes from Fast DDS's built-in transports, and why:

  * Shared memory with a segment that holds camera frames: the built-in SHM segment is 512 KiB,
    smaller than one 848x480 rgb8 frame (1.2 MB), so frames went over UDP on loopback, in 64 KB
    fragments, each a copy and a system call. 16 MiB holds a dozen frames in flight.
  * UDPv4 stays for discovery and for peers on other machines.

  * The shared-memory port health check shortened from Fast DDS's 1000 ms to 50 ms
    (healthy_check_timeout_ms). When a process dies without closing its port (a crash, SIGKILL),
    a writer that pushes to it can wait a third of this timeout before giving the port up:
    measured, publish() and delivery to every other reader stalled 333.7 ms, and a live
    subscriber of a 200 Hz reliable topic lost 56-112 samples, in 4 of 9 runs with killed peers.
    With 50 ms: no stall in 6 runs. UDP only: none in 8 (not chosen: camera frames would go
    over UDP in 64 KB fragments, as above).
    benchmarks/bench_dds_join.py is the A/B; docs/realtime.md has its table.

  Publication stays synchronous (rmw_fastrtps' default): asynchronous publication stalled as
  well (280 ms) and lost as many samples. The servo loop never publishes (teleop hands its
  state to the executor), so what is left of a stall delays the executor, never a servo cycle.
  Under ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST, rmw_fastrtps adds a default shared-memory
  transport of its own beside these (a second 512 KiB segment per process in /dev/shm).
-->
<dds xmlns="http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles">
  <profiles>
    <transport_descriptors>
      <transport_descriptor>
        <transport_id>dafoes_shm</transport_id>
        <type>SHM</type>
        <segment_size>16777216</segment_size>
        <port_queue_capacity>512</port_queue_capacity>
        <healthy_check_timeout_ms>50</healthy_check_timeout_ms>
      </transport_descriptor>
      <transport_descriptor>
        <transport_id>dafoes_udp</transport_id>
        <type>UDPv4</type>
      </transport_descriptor>
    </transport_descriptors>
    <participant profile_name="dafoes_participant" is_default_profile="true">
      <rtps>
        <userTransports>
          <transport_id>dafoes_shm</transport_id>
          <transport_id>dafoes_udp</transport_id>
        </userTransports>
        <useBuiltinTransports>false</useBuiltinTransports>
      </rtps>
    </participant>
  </profiles>
</dds>
