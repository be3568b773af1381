# Hold a point at 2 m, no disturbance: the simplest flight.
duration_s: 10.0
physics_rate_hz: 1000.0
control_rate_hz: 250.0
seed: 0
start: {condition: hover}
reference:
  kind: hover
  hover: {position_enu_m: [0.0, 0.0, 2.0], yaw_rad: 0.0}
