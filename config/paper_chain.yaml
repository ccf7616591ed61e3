# The paper's Section V scenario on the undirected chain uav1 - uav2 - uav3:
# three Crazyflie-class quadrotors from the paper's initial positions and velocities
# fly into the equilateral triangle of (72)-(75) (side 1 m, eq. (74) corrected,
# errata 4) at 1 m altitude, the centroid held at the origin by the leader's term (77).
name: paper_chain
description: Guerrero et al., Section V, chain topology (undirected), triangle of side 1 m
seed: 1
agents: [uav1, uav2, uav3]
leader: uav1
graph:
  directed: false
  edges:                 # each undirected edge: both agents use each other's data
    - [uav1, uav2]
    - [uav2, uav3]
formation:
  relative:              # p_a - p_b = offset [m], (72)-(75) with the sign of (74) corrected
    - {a: uav1, b: uav2, offset: [0.8660254037844386, -0.5]}
    - {a: uav2, b: uav3, offset: [0.0, 1.0]}
gains:
  lambda: 1.0            # [1/s] triple pole of each agent's four-integrator chain
  altitude: {a1: 0.12, a2: 0.12}   # (20) [N s/m], [N/m]: z'' = -4 z' - 4 (z - 1) for m = 0.03 kg
  yaw_damping: 1.0       # (57) [1/s]
  centroid: {k: 0.5, saturation: 1.0}   # (77): k [1/s], sat bound [m/s^3]
initial:                 # Section V
  uav1: {position: [2.0, -1.0, 0.0], velocity: [-0.1, -0.1, 0.2]}
  uav2: {position: [-1.0, 2.0, 0.0], velocity: [-0.1, -0.2, 0.3]}
  uav3: {position: [-1.0, -1.0, 0.0], velocity: [0.2, 0.3, -0.5]}
reference:
  type: hover
  position: [0.0, 0.0]   # centroid set-point x^d [m]
  altitude: 1.0          # z^d [m]
timing:
  duration: 30.0         # [s]
  control_rate: 100.0    # [Hz]
  physics_rate: 1000.0   # [Hz] RK4 step 1 ms
logging:
  compression: zstd
  chunk_size: 262144
