# What one agent shares with its neighbours every control tick.
# header.stamp: simulation time of the odometry it was computed from (the tick);
# header.frame_id: world.
std_msgs/Header header

# Name of the sending agent.
string agent

# Consensus variable w = (d/dt + lambda)^3 (p - d) per horizontal axis, world frame [m/s^3].
float64 w_x
float64 w_y

# Yaw and yaw rate shared for the yaw consensus (57) [rad], [rad/s].
float64 yaw
float64 yaw_rate

# Position of the sender, world ENU [m] (for range-limited links and displays).
geometry_msgs/Point position
