"""Leader node: the centroid observer; injects the centroid term u_CM into the leader agent."""
