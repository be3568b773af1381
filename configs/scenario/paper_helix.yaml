# The paper's study (section V, eq 55): start hovering at the helix start,
# step disturbances in x at 4 s and in y at 10 s.
duration_s: 20.0
physics_rate_hz: 1000.0
control_rate_hz: 250.0
seed: 0
start: {condition: hover}
reference:
  kind: helix
  helix:
    # R and w are not given in the paper. R = 2 m at 0.5 rad/s: 1 m/s along
    # the circle, 0.5 m/s^2 centripetal (~3 deg tilt), 1.6 turns in 20 s.
    radius_m: 2.0
    angular_rate_rad_s: 0.5
    center_enu_m: [0.0, 0.0]
    # The min-jerk climb (eq 55, a_z2 = 0) from 1 m to 5 m in 10 s.
    z_start_m: 1.0
    z_end_m: 5.0
    climb_time_s: 10.0
    yaw_rad: 0.0          # psi_d = 0 (ERRATA 5)
disturbances:
  # Magnitudes are not given: 1 m/s^2 (2.25 N on this vehicle, a moderate gust,
  # ~6 deg of tilt to reject), held to the end of the run.
  - {kind: step, start_s: 4.0, accel_m_s2: [1.0, 0.0, 0.0]}
  - {kind: step, start_s: 10.0, accel_m_s2: [0.0, 1.0, 0.0]}
