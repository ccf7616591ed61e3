# Six quadrotors in a regular hexagon (circumradius 1 m) on an undirected ring, the
# centroid flying a figure-eight (Lissajous 1:2, 3 m x 1.5 m, one lap in about 63 s),
# with a topology switch at t = 40 s to a ring with two chords. tracking.mode
# selects the law; docs/tracking.md has the table of all three on this scenario.
name: figure8_ring6
description: hexagon of 6 on an undirected ring, centroid on a figure-eight
seed: 6
agents: [uav1, uav2, uav3, uav4, uav5, uav6]
leader: uav1
graph:
  directed: false
  edges:
    - [uav1, uav2]
    - [uav2, uav3]
    - [uav3, uav4]
    - [uav4, uav5]
    - [uav5, uav6]
    - [uav6, uav1]
  switches:              # from t = 40 s: the ring plus the chords 1-4 and 2-5
    - at: 40.0
      edges: [[uav1, uav2], [uav2, uav3], [uav3, uav4], [uav4, uav5], [uav5, uav6],
              [uav6, uav1], [uav1, uav4], [uav2, uav5]]
formation:
  offsets:               # regular hexagon, circumradius 1 m [m]
    uav1: [1.0, 0.0]
    uav2: [0.5, 0.8660254037844386]
    uav3: [-0.5, 0.8660254037844386]
    uav4: [-1.0, 0.0]
    uav5: [-0.5, -0.8660254037844386]
    uav6: [0.5, -0.8660254037844386]
gains:
  lambda: 1.0            # [1/s]
  altitude: {a1: 0.12, a2: 0.12}
  yaw_damping: 1.0       # [1/s]
  centroid: {k: 0.5, saturation: 1.0}
initial:                 # a loose cluster near the origin, on the ground
  uav1: {position: [1.8, 0.3, 0.0]}
  uav2: {position: [0.9, 1.9, 0.0]}
  uav3: {position: [-0.8, 1.6, 0.0]}
  uav4: {position: [-2.0, -0.1, 0.0]}
  uav5: {position: [-0.6, -1.8, 0.0]}
  uav6: {position: [1.2, -1.5, 0.0]}
reference:
  type: lissajous
  center: [0.0, 0.0]     # [m]
  amplitude: [3.0, 1.5]  # [m]
  frequency: [0.1, 0.2]  # [rad/s]: x once, y twice per lap: a figure-eight
  altitude: 1.0          # [m]
tracking:
  mode: consensus        # paper | paper_feedforward | consensus
  gamma: 1.0             # [1/s]
timing:
  duration: 90.0         # [s]
  control_rate: 100.0    # [Hz]
  physics_rate: 1000.0   # [Hz]
logging:
  compression: zstd
  chunk_size: 262144
