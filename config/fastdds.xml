<?xml version="1.0" encoding="UTF-8"?>
<!--
  Fast DDS profile of the rig's processes (Fast DDS 2.14, ROS 2 Jazzy's rmw_fastrtps), given to
  every process by launch/teleop.launch.py (FASTRTPS_DEFAULT_PROFILES_FILE; launch argument
  fastdds_profile). What it changes from Fast DDS's built-in transports, and why:

  * Shared memory with a segment that holds camera frames: the built-in SHM segment is 512 KiB,
    smaller than one 848x480 rgb8 frame (1.2 MB), so frames went over UDP on loopback, in 64 KB
    fragments, each a copy and a system call. 16 MiB holds a dozen frames in flight.
  * UDPv4 stays for discovery and for peers on other machines.

  Publication stays synchronous (rmw_fastrtps' default): the servo loop never publishes (teleop
  hands its state to the executor through a queue), so a publish that waits, e.g. on the SHM
  port health check when a new participant joins, delays the executor, never a servo cycle.
  docs/realtime.md has the A/B measurements behind these choices.
-->
<dds xmlns="http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles">
  <profiles>
    <transport_descriptors>
      <transport_descriptor>
        <transport_id>dafoes_shm</transport_id>
        <type>SHM</type>
        <segment_size>16777216</segment_size>
        <port_queue_capacity>512</port_queue_capacity>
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
