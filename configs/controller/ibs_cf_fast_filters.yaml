# IBS-CF with faster filters (Gamma 100 1/s, TD w_n 80 rad/s) than ibs_cf.yaml:
# kept to show the trade-off (the study's `ibs_cf_fast_filters`, on the paper
# scenario and on the stability map; docs/paper_claims.md, claim 7): less phase
# lag, yet larger moment spikes and a higher critical ESC gain K_m than the
# shipped filters, most at 50 Hz.
kind: ibs_cf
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
command_filter:
  Gamma_1_s: [100.0, 100.0, 100.0]
tracking_differentiator:
  # critically damped, w_n = 80 rad/s: F1 = w_n^2, F2 = 2 w_n
  F1_1_s2: [6400.0, 6400.0, 6400.0]
  F2_1_s: [160.0, 160.0, 160.0]
