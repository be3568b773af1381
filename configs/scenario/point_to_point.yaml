# A 4 m straight leg (min-jerk over 4 s) with a time-varying gust: a sine in x
# and Gauss-Markov turbulence in y from the seeded generator.
duration_s: 10.0
physics_rate_hz: 1000.0
control_rate_hz: 250.0
seed: 7
start: {condition: hover}
reference:
  kind: point_to_point
  point_to_point:
    start_enu_m: [0.0, 0.0, 2.0]
    end_enu_m: [4.0, 2.0, 3.0]
    start_time_s: 1.0
    duration_s: 4.0
    yaw_rad: 0.0
disturbances:
  - {kind: sine, start_s: 2.0, accel_m_s2: [0.5, 0.0, 0.0], frequency_hz: 0.5}
  - {kind: gauss_markov, accel_m_s2: [0.0, 0.3, 0.0], correlation_time_s: 0.5}
