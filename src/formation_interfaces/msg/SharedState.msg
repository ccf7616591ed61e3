# What an agent flying a law other than the paper's sends the agents that listen to it
# (its out-neighbours in the scenario's graph) and the leader node, once per control tick,
# on /<agent>/consensus (formation_core.law; docs/laws.md). The paper's law sends
# ConsensusState instead. One message type for every law: a law declares the names of
# the values it shares, and no law needs an interface package of its own.
# header.stamp: the tick's simulation time; header.frame_id: world.
std_msgs/Header header

# The values, in the law's order (its `shares`): w_x, w_y [m/s^3] and rate_x, rate_y
# [m/s^4] first (the leader node's centroid takes them), then the law's own.
float64[] values

# Horizontal position, world ENU [m] (range-limited links).
float64 x
float64 y

# False: from this tick on the sender does not fly the formation (its vehicle crashed
# or flies the failsafe); receivers drop the edge until it flies again.
bool flying

# The name of each value, same order and length as values (what `ros2 topic echo` shows
# beside them).
string[] names
