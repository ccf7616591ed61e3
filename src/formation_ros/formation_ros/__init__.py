"""ROS 2 glue shared by the formation nodes (QoS, topic names, message conversions)."""
