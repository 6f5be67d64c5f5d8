<?xml version="1.0" encoding="UTF-8"?>
<!--
  Fast DDS (rmw_fastrtps_cpp) profile for launches that move camera images between processes:
  sim_pipeline, table and table_dry_run set FASTRTPS_DEFAULT_PROFILES_FILE to this file.

  Why: a 640 x 360 bgr8 image is 691 KB. Fast DDS's default shared-memory transport gives each
  participant a 512 KB segment, too small for the 64 KB fragments of one image; fragments are
  then overwritten before the reader has them ("Buffer is being invalidated, segment_size may
  be insufficient") and the whole best-effort image is lost. In lockstep each lost image stalls
  the game until sim_node republishes its state (0.5 s) or steps without the agents
  (lockstep_timeout): measured here, ~2 steps/s instead of hundreds. In real time at 120 Hz,
  5-18 % of the images never reached the tracker. With an 8 MB segment: no image lost in
  lockstep, 0.5 % skipped in real time.

  The transports are the default ones (shared memory, then UDPv4 for discovery and for other
  hosts), only the segment is larger. DDS discovery stays on this machine: rmw_fastrtps applies
  ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST on top of this profile. Participants without this
  profile (a test, `ros2 topic echo`) still talk to those with it.
-->
<dds xmlns="http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles">
  <profiles>
    <transport_descriptors>
      <transport_descriptor>
        <transport_id>foosball_shm</transport_id>
        <type>SHM</type>
        <segment_size>8388608</segment_size>  <!-- bytes: about 12 images in flight -->
      </transport_descriptor>
      <transport_descriptor>
        <transport_id>foosball_udp</transport_id>
        <type>UDPv4</type>
      </transport_descriptor>
    </transport_descriptors>
    <participant profile_name="foosball_camera" is_default_profile="true">
      <rtps>
        <userTransports>
          <transport_id>foosball_shm</transport_id>
          <transport_id>foosball_udp</transport_id>
        </userTransports>
        <useBuiltinTransports>false</useBuiltinTransports>
      </rtps>
    </participant>
  </profiles>
</dds>
