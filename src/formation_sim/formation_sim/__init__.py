"""Simulator node: flies the plant (nonlinear 6-DOF dynamics) of every vehicle; publishes
/clock and odometry."""
