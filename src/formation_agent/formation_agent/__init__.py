"""Agent node: one per quadrotor, computes its consensus formation control from its own
odometry and its in-neighbours' consensus topics."""
