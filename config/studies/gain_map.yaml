# Settling time and accuracy of the paper scenario over the gains: lambda (the triple pole
# of each agent's chain) x k (the centroid term (77)). formation sweep config/studies/gain_map.yaml
name: gain_map
description: paper_cyclic, settling time and errors over lambda x centroid k
scenario: ../paper_cyclic.yaml
set:
  timing.duration: 25.0
grid:
  gains.lambda: [0.5, 1.0, 2.0, 4.0]
  gains.centroid.k: [0.25, 0.5, 1.0]
metrics: [settling_time_5cm_s, settling_time_1cm_s, formation_error_final_m, max_tilt_deg]
