# What the leader node sends the leader agent each tick (formation_core.tracking).
# header.stamp: the tick k of the agents' consensus samples it was computed from; the
# leader agent applies it at tick k + 2 (formation_core.timing.LEADER_LAG).
uint8 MODE_PAPER=0
uint8 MODE_PAPER_FEEDFORWARD=1
uint8 MODE_CONSENSUS=2
std_msgs/Header header

# Paper modes: u_CM per horizontal axis [m/s^4], eq. (77) (zero in MODE_CONSENSUS).
float64 u_x
float64 u_y

# Centroid of the agents' consensus variables, w_CM [m/s^3].
float64 w_centroid_x
float64 w_centroid_y

# Reference w^d [m/s^3]: of the stamped tick in the paper modes; of the tick it is
# applied at (stamp + 2 ticks) in MODE_CONSENSUS, where the leader agent is pinned to it.
float64 w_reference_x
float64 w_reference_y

# Its rate dw^d/dt [m/s^4] at the same time (zero in MODE_PAPER).
float64 w_reference_rate_x
float64 w_reference_rate_y

# True when sat() clipped either axis (paper modes).
bool saturated

# The scenario's tracking law, MODE_*.
uint8 mode
