<?xml version="1.0" encoding="UTF-8" ?>
<!-- Fast DDS (rclpy) peers of the tests: UDP on 127.0.0.1 only, no shared memory, and a
     receive buffer that holds a whole large cloud. ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST
     alone keeps discovery local but advertises the machine's LAN address; the node reaches
     such a peer on 127.0.0.1 all the same (tests/peers/plain_peer.py, run without this
     profile). This profile keeps the test peers' own sockets on 127.0.0.1 too. -->
<dds xmlns="http://www.eprosima.com">
  <profiles>
    <transport_descriptors>
      <transport_descriptor>
        <transport_id>udp_loopback</transport_id>
        <type>UDPv4</type>
        <!-- Room for a whole 3 MB cloud burst (the kernel caps it at net.core.rmem_max). -->
        <receiveBufferSize>8388608</receiveBufferSize>
        <maxMessageSize>65500</maxMessageSize>
        <interfaceWhiteList>
          <address>127.0.0.1</address>
        </interfaceWhiteList>
      </transport_descriptor>
    </transport_descriptors>
    <participant profile_name="loopback_only" is_default_profile="true">
      <rtps>
        <userTransports>
          <transport_id>udp_loopback</transport_id>
        </userTransports>
        <useBuiltinTransports>false</useBuiltinTransports>
      </rtps>
    </participant>
  </profiles>
</dds>
