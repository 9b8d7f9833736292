<?xml version="1.0" encoding="UTF-8" ?>
<!--
  What rmw_fastrtps_cpp does for ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST (no multicast, initial
  peer 127.0.0.1 on up to 32 participant ports, shared memory and UDP), with every UDP socket
  bound to 127.0.0.1: the rmw's own UDP transport listens on all interfaces. Used with
  ROS_AUTOMATIC_DISCOVERY_RANGE=SYSTEM_DEFAULT (so the rmw adds nothing); both are set by
  line_follow_contract.dds_environment.confine_to_loopback.
-->
<profiles xmlns="http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles">
  <transport_descriptors>
    <transport_descriptor>
      <transport_id>loopback_udp</transport_id>
      <type>UDPv4</type>
      <maxInitialPeersRange>32</maxInitialPeersRange>
      <interfaceWhiteList>
        <address>127.0.0.1</address>
      </interfaceWhiteList>
    </transport_descriptor>
    <transport_descriptor>
      <transport_id>shared_memory</transport_id>
      <type>SHM</type>
    </transport_descriptor>
  </transport_descriptors>
  <participant profile_name="line_follow_dqn_loopback" is_default_profile="true">
    <rtps>
      <builtin>
        <metatrafficUnicastLocatorList>
          <locator><udpv4><address>127.0.0.1</address></udpv4></locator>
        </metatrafficUnicastLocatorList>
        <initialPeersList>
          <locator><udpv4><address>127.0.0.1</address></udpv4></locator>
        </initialPeersList>
      </builtin>
      <userTransports>
        <transport_id>shared_memory</transport_id>
        <transport_id>loopback_udp</transport_id>
      </userTransports>
      <useBuiltinTransports>false</useBuiltinTransports>
    </rtps>
  </participant>
</profiles>
