# The paper's helix with body torque steps instead of the acceleration steps:
# a roll moment at 4 s and a pitch moment at 10 s, held to the end (the
# paper's steps act on the position loop only, so its attitude integral,
# eqs 10 and 44, is never exercised; these steps need it).
duration_s: 20.0
physics_rate_hz: 1000.0
control_rate_hz: 250.0
seed: 0
start: {condition: hover}
reference:
  kind: helix
  helix:
    radius_m: 2.0              # as paper_helix.yaml
    angular_rate_rad_s: 0.5
    center_enu_m: [0.0, 0.0]
    z_start_m: 1.0
    z_end_m: 5.0
    climb_time_s: 10.0
    yaw_rad: 0.0
disturbances:
  # 0.3 N m: about a tenth of the roll moment the rotors give at hover thrust
  # (2.8 N m), e.g. a displaced payload (1.2 kg at 25 mm).
  - {kind: step, start_s: 4.0, torque_N_m: [0.3, 0.0, 0.0]}
  - {kind: step, start_s: 10.0, torque_N_m: [0.0, 0.3, 0.0]}
