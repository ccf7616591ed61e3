"""Agent node: one per quadrotor, computes the consensus formation control from its own odometry and the data of its graph neighbours."""
