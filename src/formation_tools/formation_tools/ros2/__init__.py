"""The subset of ros2cli that formation's users need, for pip-only installs without ros2cli.

``ros2 run``, ``ros2 topic list|info|echo|hz|pub``, ``ros2 node list|info``, ``ros2 param
list|get|set|dump``, ``ros2 service list|call``, ``ros2 interface show``, ``ros2 bag info``
and ``ros2 daemon start|stop|status``; output and error messages follow ros2cli's and
rosbag2's (docs/ros2-cli.md). It is installed as ``ros2`` only where no real ros2cli
exists (scripts/install_ros2_shim.py).

Layout as ros2cli's: ``cli`` (the parser and main), one module per verb group under
``verbs`` (arguments and printing only), ``api`` (what talks to ROS, and the graph as this
process discovers it), ``daemon`` (the discovery cache the graph verbs ask; it builds on
``api``) and ``views`` (which of the two graphs a verb reads).
"""
