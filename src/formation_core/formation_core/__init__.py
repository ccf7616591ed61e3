"""ROS-free core of formation: dynamics, control laws, graphs, formations, scenarios.

Nothing in this package imports rclpy; the nodes only convert messages and call it.
"""
