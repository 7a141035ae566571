<?xml version="1.0" encoding="UTF-8" ?>
<!-- rotor_twin's default Fast DDS profile (rotor_twin.ros.safe_environment points
     FASTRTPS_DEFAULT_PROFILES_FILE here unless you name your own profiles file).
     One change from Fast DDS's defaults: reliable writers send a HEARTBEAT every 100 ms
     instead of every 3 s, so that a sample lost in a reader's full transport queue is
     resent within ~0.1 s, not 3 s later (or never, once the writer's history has moved
     on). See docs/reliability.md, "the writers' heartbeat". -->
<profiles xmlns="http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles">
  <publisher profile_name="rotor_twin_writers" is_default_profile="true">
    <times>
      <heartbeatPeriod>
        <sec>0</sec>
        <nanosec>100000000</nanosec>
      </heartbeatPeriod>
    </times>
  </publisher>
</profiles>
