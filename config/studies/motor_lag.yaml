# Where the paper's law still holds the formation on the Crazyflie as its motors get slower
# and weaker: the motor time constant tau_m (0.072 s published) x the top rotor speed
# (2500 rad/s published; 1790 rad/s hovers). formation sweep config/studies/motor_lag.yaml
# docs/vehicle.md has the table; formation check predicts the divergence at tau_m >= 0.5 s.
name: motor_lag
description: paper_cyclic_crazyflie, settling and errors over motor lag x rotor speed limit
scenario: ../paper_cyclic_crazyflie.yaml
set:
  timing.duration: 25.0
grid:
  vehicle.tau_m: [0.02, 0.072, 0.15, 0.3, 0.5]
  vehicle.rotor_speed_max: [1900.0, 2000.0, 2200.0, 2500.0]
metrics: [settling_time_1cm_s, formation_error_final_m, max_tilt_deg, saturated_ticks_total]
