# What an agent sends the agents that listen to it (its out-neighbours in the scenario's
# graph) and the leader node, once per control tick, on /<agent>/consensus
# (formation_core.controller.Sample; docs/timing.md).
# header.stamp: the tick's simulation time; header.frame_id: world.
std_msgs/Header header

# w = (d/dt + lambda)^3 (p - d), the consensus variable per horizontal axis [m/s^3].
float64 w_x
float64 w_y

# The dw/dt the agent expects over the coming control period [m/s^4]: its command plus
# what the four-integrator model missed over its last period. Receivers predict w over
# the sample's age with it; the consensus mode uses it as the neighbour's rate.
float64 rate_x
float64 rate_y

# How fast that rate changes [m/s^5], low-passed: a sample older than one period
# (impaired links, free-running) is extrapolated with it.
float64 rate_change_x
float64 rate_change_y

# Yaw psi [rad] and yaw rate [rad/s] (yaw consensus (57)).
float64 yaw
float64 yaw_rate

# Horizontal position, world ENU [m] (range-limited links).
float64 x
float64 y

# False: from this tick on the sender does not fly the formation (its vehicle crashed
# or flies the failsafe); receivers drop the edge until it flies again.
bool flying
