# A formation change accepted by the leader node (service ~/set_formation). From `start`
# every agent blends its offset, and its neighbours', from the shape in force to this one
# over `duration` with the C4 degree-9 profile (formation_core.smooth), so no command jumps.
# header.stamp: simulation time at which the change was accepted; frame_id: world.
std_msgs/Header header

# 1, 2, ... in the order the changes were accepted.
uint32 sequence

# Every agent of the formation, in scenario order.
string[] agents

# The new offsets d_i, x and y per agent, world ENU [m], mean zero (2 N values).
float64[] offsets

# Simulation time at which the transition starts [s].
float64 start

# Length of the transition [s].
float64 duration
