"""The environment variables that choose and shape a ROS 2 middleware (whatever the RMW)."""

RMW_ENV = 'RMW_IMPLEMENTATION'
DEFAULT_RMW = 'rmw_fastrtps_cpp'
"""what rclpy loads when RMW_IMPLEMENTATION is unset (and what bootstrap exports)"""
DISCOVERY_RANGE_ENV = 'ROS_AUTOMATIC_DISCOVERY_RANGE'
