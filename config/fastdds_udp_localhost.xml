<?xml version="1.0" encoding="UTF-8" ?>
<!--
  Fast DDS participant profile: every participant talks UDPv4 on 127.0.0.1 only (no shared
  memory, no multicast; discovery through the initial peer 127.0.0.1).

  Use it with ROS_AUTOMATIC_DISCOVERY_RANGE=SYSTEM_DEFAULT and
  FASTRTPS_DEFAULT_PROFILES_FILE=<this file>: with LOCALHOST, rmw_fastrtps configures its own
  transports (shared memory and UDP) and this profile's, like FASTDDS_BUILTIN_TRANSPORTS, has no
  effect. Shared memory keeps state between processes in /dev/shm; after a participant is
  SIGKILLed, a restarted one can receive large samples (the height map) seconds late or never.
  Over UDP a restarted process shares nothing with the dead one.
-->
<dds xmlns="http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles">
  <profiles>
    <transport_descriptors>
      <transport_descriptor>
        <transport_id>udp_localhost</transport_id>
        <type>UDPv4</type>
        <interfaceWhiteList><address>127.0.0.1</address></interfaceWhiteList>
        <!-- participants found per host through the initial peer, as rmw_fastrtps sets for LOCALHOST -->
        <maxInitialPeersRange>32</maxInitialPeersRange>
      </transport_descriptor>
    </transport_descriptors>
    <participant profile_name="ldog_udp_localhost" is_default_profile="true">
      <rtps>
        <builtin>
          <!-- a unicast metatraffic locator stops Fast DDS creating the default multicast one -->
          <metatrafficUnicastLocatorList>
            <locator><udpv4><address>127.0.0.1</address></udpv4></locator>
          </metatrafficUnicastLocatorList>
          <initialPeersList>
            <locator><udpv4><address>127.0.0.1</address></udpv4></locator>
          </initialPeersList>
        </builtin>
        <userTransports><transport_id>udp_localhost</transport_id></userTransports>
        <useBuiltinTransports>false</useBuiltinTransports>
      </rtps>
    </participant>
  </profiles>
</dds>
