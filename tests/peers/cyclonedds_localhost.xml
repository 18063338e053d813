<?xml version="1.0" encoding="UTF-8"?>
<!-- Cyclone DDS on loopback only: no multicast, unicast discovery of peers on localhost.
     peers-env.sh exports CYCLONEDDS_URI=file://<this file>. -->
<CycloneDDS xmlns="https://cdds.io/config">
  <Domain id="any">
    <General>
      <Interfaces><NetworkInterface name="lo"/></Interfaces>
      <AllowMulticast>false</AllowMulticast>
    </General>
    <Discovery>
      <ParticipantIndex>auto</ParticipantIndex>
      <MaxAutoParticipantIndex>32</MaxAutoParticipantIndex>
      <Peers><Peer address="localhost"/></Peers>
    </Discovery>
  </Domain>
</CycloneDDS>
