<?xml version="1.0" encoding="UTF-8"?>
<!--
  Fast DDS 2.14 profiles for a uwoc_ros graph whose traffic may cross a lossy link
  (acoustic/optical modem, Wi-Fi, a veth with nftables loss in the tests).

  Use:  export FASTRTPS_DEFAULT_PROFILES_FILE=$UWOC_ROOT/config/fastdds_lossy_link.xml

  Only timing is changed; reliability, durability, history and depth still come from the ROS
  QoS of each publisher/subscription (rmw_fastrtps applies them over these defaults), and
  nothing here touches discovery addresses or transports, so a localhost graph behaves as
  before (ROS_AUTOMATIC_DISCOVERY_RANGE / ROS_STATIC_PEERS still decide who is discovered).

  Why: a reliable writer repairs a lost sample only after the reader NACKs it, and the reader
  NACKs when it sees a heartbeat. Fast DDS's default heartbeat period is 3 s, so each loss
  costs up to 3 s of latency (and a keep-last history may overwrite the sample meanwhile).
  With 50 ms a loss costs ~50-100 ms. See docs/networking.md for the measured table.
-->
<dds xmlns="http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles">
  <profiles>
    <participant profile_name="uwoc_lossy_link_participant" is_default_profile="true">
      <rtps>
        <builtin>
          <discovery_config>
            <!-- more, faster initial announcements: discovery survives loss sooner -->
            <initialAnnouncements>
              <count>10</count>
              <period><sec>0</sec><nanosec>100000000</nanosec></period>
            </initialAnnouncements>
            <!-- liveliness: a peer is dropped after 10 s without announcements (default 20 s) -->
            <leaseDuration><sec>10</sec><nanosec>0</nanosec></leaseDuration>
            <leaseAnnouncement><sec>1</sec><nanosec>0</nanosec></leaseAnnouncement>
          </discovery_config>
        </builtin>
      </rtps>
    </participant>

    <data_writer profile_name="uwoc_lossy_link_writer" is_default_profile="true">
      <times>
        <initialHeartbeatDelay><sec>0</sec><nanosec>5000000</nanosec></initialHeartbeatDelay>
        <heartbeatPeriod><sec>0</sec><nanosec>50000000</nanosec></heartbeatPeriod>
        <nackResponseDelay><sec>0</sec><nanosec>5000000</nanosec></nackResponseDelay>
        <nackSupressionDuration><sec>0</sec><nanosec>0</nanosec></nackSupressionDuration>
      </times>
    </data_writer>

    <data_reader profile_name="uwoc_lossy_link_reader" is_default_profile="true">
      <times>
        <initialAcknackDelay><sec>0</sec><nanosec>5000000</nanosec></initialAcknackDelay>
        <heartbeatResponseDelay><sec>0</sec><nanosec>5000000</nanosec></heartbeatResponseDelay>
      </times>
    </data_reader>
  </profiles>
</dds>
