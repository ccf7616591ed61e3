# The leader node's centroid term u_CM = N k sat(w_CM^d - w_CM), eq. (77), injected into
# the leader agent. header.stamp: the tick whose consensus variables gave w_CM.
std_msgs/Header header

# u_CM per horizontal axis [m/s^4].
float64 u_x
float64 u_y

# Centroid of the agents' consensus variables, w_CM [m/s^3].
float64 w_centroid_x
float64 w_centroid_y

# Its reference w_CM^d [m/s^3].
float64 w_reference_x
float64 w_reference_y

# True when sat() clipped either axis.
bool saturated
