# The true states of every vehicle at one simulation tick, published by the simulator
# for the log, the analysis and 3D views. No agent listens to it: agents hear their own
# vehicle's odometry and their in-neighbours' consensus samples only.
# Arrays are per agent, in the order of `agents`.
uint8 STATUS_FLYING=0
uint8 STATUS_FAILSAFE=1
uint8 STATUS_CRASHED=2

# header.stamp: the tick's simulation time; header.frame_id: world.
std_msgs/Header header

string[] agents

# x, y, z per agent, world ENU [m] (3 N values).
float64[] position

# vx, vy, vz per agent, world ENU [m/s] (3 N values).
float64[] velocity

# Attitude quaternion body->world per agent, order x, y, z, w (4 N values).
float64[] orientation

# p, q, r per agent, body FLU [rad/s] (3 N values).
float64[] angular_velocity

# STATUS_* per agent.
uint8[] status
