# The paper's Section V scenario (config/paper_cyclic.yaml) flown by a law of the user's
# kind: the high-order consensus example of examples/laws (docs/laws.md). Same agents,
# graph, triangle, start and centroid term (77); only `controller` differs.
name: high_order_cyclic
description: the paper scenario flown by the high-order consensus example law (docs/laws.md)
seed: 1
agents: [uav1, uav2, uav3]
leader: uav1
graph:
  directed: true
  edges:                 # [sender, receiver]: the receiver uses the sender's data
    - [uav1, uav2]
    - [uav2, uav3]
    - [uav3, uav1]
formation:
  relative:              # p_a - p_b = offset [m], (66)-(71) with r = 1, (69) corrected
    - {a: uav1, b: uav2, offset: [0.8660254037844386, -0.5]}
    - {a: uav3, b: uav1, offset: [-0.8660254037844386, -0.5]}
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
controller:              # docs/laws.md: the law every agent flies, and its parameters
  law: formation_example_laws.high_order:HighOrderConsensus
  params: {gamma0: 1.0, gamma1: 4.0, gamma2: 6.0, gamma3: 4.0, kappa1: 0.5, kappa2: 2.0, kappa3: 2.0}
