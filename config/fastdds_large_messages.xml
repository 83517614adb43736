<?xml version="1.0" encoding="UTF-8" ?>
<!--
  Fast DDS (rmw_fastrtps_cpp) profile for references and setpoints of more than
  about 0.5 MB on one host: a JointTrajectory of 1e4 points with positions,
  velocities, accelerations and effort is 0.72 MB.  Fast DDS's default
  shared-memory segment is 0.5 MB, so larger messages take slower paths;
  benchmarks/bench_transport.py measures both.  UDP stays on for other hosts.

    export FASTRTPS_DEFAULT_PROFILES_FILE=$(ros2 pkg prefix pgnn_ffw_ros)/share/pgnn_ffw_ros/config/fastdds_large_messages.xml

  Every process on the host that exchanges these messages should use it.

  Its writers also send their periodic heartbeat every 20 ms instead of Fast
  DDS's 3 s, so that readers acknowledge a 1 kHz keep-all stream (commands,
  joint_states) every 20 samples rather than every 3,000: with thousands of
  samples unacknowledged in its history, a reliable writer's publish blocked
  for over 0.5 ms (up to 1.4-3.3 ms) 10-15 times in 10,000 ticks on the
  2-core machine, and 0-2 times (under 0.8 ms) with 20 ms.  The periodic
  heartbeat goes out while samples wait for acknowledgement.
-->
<profiles xmlns="http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles">
  <transport_descriptors>
    <transport_descriptor>
      <transport_id>shm_32mb</transport_id>
      <type>SHM</type>
      <segment_size>33554432</segment_size>
      <maxMessageSize>16777216</maxMessageSize>
    </transport_descriptor>
    <transport_descriptor>
      <transport_id>udp</transport_id>
      <type>UDPv4</type>
    </transport_descriptor>
  </transport_descriptors>
  <participant profile_name="pgnn_ffw_large_messages" is_default_profile="true">
    <rtps>
      <userTransports>
        <transport_id>shm_32mb</transport_id>
        <transport_id>udp</transport_id>
      </userTransports>
      <useBuiltinTransports>false</useBuiltinTransports>
    </rtps>
  </participant>
  <data_writer profile_name="pgnn_ffw_writer" is_default_profile="true">
    <times>
      <heartbeatPeriod><sec>0</sec><nanosec>20000000</nanosec></heartbeatPeriod>
    </times>
  </data_writer>
</profiles>
