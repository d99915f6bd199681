<?xml version="1.0" encoding="UTF-8"?>
<!-- Fast DDS participant profile of a `clamp launch` graph (nodes and harness; clamp_harness.launcher.graph_environment).
     UDPv4 on the loopback interface only, no shared-memory transport, discovery by unicast to 127.0.0.1 (the
     participants of one run find each other on their own ROS_DOMAIN_ID; nothing leaves the host).
     Why not SHM (rmw_fastrtps adds it whenever ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST, hence SYSTEM_DEFAULT there):
     a participant SIGKILLed while it uses a shared-memory port leaves the port inoperative, and the next writer
     that opens it blocks in a health check for up to healthy_check_timeout_ms (1000 ms by default) - on CI the
     I/O rack's clock thread stalled 1.02 s right after the controller was killed. -->
<profiles xmlns="http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles">
  <transport_descriptors>
    <transport_descriptor>
      <transport_id>clamp_loopback_udp</transport_id>
      <type>UDPv4</type>
      <interfaceWhiteList><address>127.0.0.1</address></interfaceWhiteList>
      <maxInitialPeersRange>32</maxInitialPeersRange>
    </transport_descriptor>
  </transport_descriptors>
  <participant profile_name="clamp_graph" is_default_profile="true">
    <rtps>
      <userTransports><transport_id>clamp_loopback_udp</transport_id></userTransports>
      <useBuiltinTransports>false</useBuiltinTransports>
      <builtin>
        <initialPeersList>
          <locator><udpv4><address>127.0.0.1</address></udpv4></locator>
        </initialPeersList>
      </builtin>
    </rtps>
  </participant>
</profiles>
