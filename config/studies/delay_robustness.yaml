# How the consensus copes with its links: the same delay and drop probability on every
# edge of the paper scenario, three seeds of the links' random draws (docs/faults.md).
# formation sweep config/studies/delay_robustness.yaml
name: delay_robustness
description: paper_cyclic with every edge delayed and lossy
scenario: ../paper_cyclic.yaml
set:
  timing.duration: 30.0
grid:
  links.delay: [0.0, 0.05, 0.1, 0.2, 0.5]
  links.drop: [0.0, 0.2]
seeds: [0, 1, 2]
metrics: [settling_time_1cm_s, formation_error_final_m, max_tilt_deg]
