# The paper's law against the example high-order consensus law (examples/laws,
# docs/laws.md) on the paper scenario, on ideal and on delayed links: the same agents,
# graph, start and centroid term, each law with its own default parameters.
# formation sweep config/studies/law_comparison.yaml
name: law_comparison
description: paper_cyclic flown by the paper's law and by the high-order consensus example
scenario: ../paper_cyclic.yaml
set:
  timing.duration: 30.0
grid:
  controller.law: [formation_core.paper_law:PaperLaw, formation_example_laws.high_order:HighOrderConsensus]
  links.delay: [0.0, 0.1, 0.2]
metrics: [settling_time_5cm_s, settling_time_1cm_s, formation_error_final_m, max_tilt_deg]
