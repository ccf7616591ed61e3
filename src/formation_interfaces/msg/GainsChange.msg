# A change of gains accepted by the leader node (service ~/set_gains). Every agent applies
# the values of its own loops, the leader node those of the centroid term, from the first
# tick at or after `start` (formation_core.tuning).
# header.stamp: simulation time at which the change was accepted; frame_id: world.
std_msgs/Header header

# 1, 2, ... in the order the changes were accepted.
uint32 sequence

# Simulation time from which the change applies [s].
float64 start

# The gains it changes (formation_core.control.ControlGains field names, e.g.
# altitude_a1, centroid_k) and their new values, in the same order.
string[] names
float64[] values
