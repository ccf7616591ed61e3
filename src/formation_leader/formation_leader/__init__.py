"""Leader node: generates the centroid reference and injects the centroid term u_CM into the leader agent."""
