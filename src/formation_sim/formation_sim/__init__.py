"""Simulator node: integrates the nonlinear 6-DOF dynamics of every vehicle and publishes /clock and odometry."""
