<?xml version="1.0" encoding="UTF-8"?>
<!--
  Fast DDS profile of the dhc containers: UDPv4 only, the shared-memory transport off.

  With network_mode: host, every container of docker/compose.fake-team.yaml sees the
  others as processes of the same host, so Fast DDS (rmw_fastrtps_cpp, Jazzy) sends them
  user data through shared memory; but each container has its own /dev/shm, so the
  segments it opens are not the ones its peers read: discovery (UDP) works and no data
  flows. With only UDPv4 here, all traffic, same-host included, goes over UDP.
  Selected by FASTRTPS_DEFAULT_PROFILES_FILE (Fast DDS 2.x; FASTDDS_DEFAULT_PROFILES_FILE
  for 3.x); tests/integration/test_fastdds_profile.py checks it with the Fast DDS of the
  ROS wheels, between processes that each have a private /dev/shm.
-->
<profiles xmlns="http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles">
  <transport_descriptors>
    <transport_descriptor>
      <transport_id>dhc_udpv4</transport_id>
      <type>UDPv4</type>
    </transport_descriptor>
  </transport_descriptors>
  <participant profile_name="dhc_udp_only" is_default_profile="true">
    <rtps>
      <userTransports>
        <transport_id>dhc_udpv4</transport_id>
      </userTransports>
      <useBuiltinTransports>false</useBuiltinTransports>
    </rtps>
  </participant>
</profiles>
