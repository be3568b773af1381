# Integral backstepping (paper section III). The paper gives no gains; these
# place the position error dynamics (xi2, z3, z4; char. polynomial
# s^3 + (A3+A4) s^2 + (A3 A4 + 1 + Lambda2) s + Lambda2 A4) at about 1.5-2 rad/s,
# and the attitude/rate cascade (A1, A2) about 5-10x faster, below the
# 50 rad/s ESC bandwidth of the vehicle.
kind: ibs
gains:
  Lambda1_1_s2: [2.0, 2.0, 2.0]
  A1_1_s: [8.0, 8.0, 4.0]
  A2_1_s: [20.0, 20.0, 10.0]
  Lambda2_1_s2: [1.0, 1.0, 1.0]
  A3_1_s: [2.0, 2.0, 2.0]
  A4_1_s: [3.0, 3.0, 3.0]
limits:
  tilt_max_rad: 0.6            # 34 deg: eq 39's arcsin arguments are clamped to sin(0.6)
  g0_pitch_max_rad: 1.4        # 80 deg: g0 (tan, 1/cos) is evaluated no closer to 90 deg
  thrust_min_N: 2.2            # 10 % of the weight: U1 never reaches 0
  thrust_max_N: 64.8           # 4 b w_max^2 of configs/vehicle/paper_plus.yaml
  attitude_integral_max_rad_s: 1.0
  position_integral_max_m_s: 5.0
