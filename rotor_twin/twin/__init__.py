"""The twin without ROS: parameter validation (:mod:`.params`) and the real-time engine
(:mod:`.engine`) that the ROS node (:mod:`rotor_twin.ros.twin_node`) wires to topics."""
