<?xml version="1.0" encoding="UTF-8" ?>
<!-- rotor_twin's default Fast DDS profile (rotor_twin.ros.safe_environment points
     FASTRTPS_DEFAULT_PROFILES_FILE here unless you name your own profiles file).
     Two changes from Fast DDS's defaults:
     * participants re-announce themselves every 1 s instead of every 3 s. A subscriber
       that was running before a twin started sometimes (one start in three on the test
       machine) became known to the twin only at its own next periodic announcement, and
       the twin's first blocks of up to 3 s never reached it.
       See docs/reliability.md, "discovery of a new twin".
     * reliable writers send a HEARTBEAT every 100 ms instead of every 3 s, so that a
       sample lost in a reader's full transport queue is resent within ~0.1 s, not 3 s
       later (or never, once the writer's history has moved on). See
       docs/reliability.md, "the writers' heartbeat". -->
<profiles xmlns="http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles">
  <participant profile_name="rotor_twin_participant" is_default_profile="true">
    <rtps>
      <builtin>
        <discovery_config>
          <leaseAnnouncement>
            <sec>1</sec>
            <nanosec>0</nanosec>
          </leaseAnnouncement>
        </discovery_config>
      </builtin>
    </rtps>
  </participant>
  <publisher profile_name="rotor_twin_writers" is_default_profile="true">
    <times>
      <heartbeatPeriod>
        <sec>0</sec>
        <nanosec>100000000</nanosec>
      </heartbeatPeriod>
    </times>
  </publisher>
</profiles>
