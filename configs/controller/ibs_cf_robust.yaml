# IBS-CF tuned for a slow ESC (docs/paper_claims.md, "A robust IBS-CF"): the
# tuning rule from the stability map (python -m tools.stability), which shows
# that the loop that loses a slow ESC is the attitude loop under the position
# loop, a mode at 2-3 Hz, not the body-rate loop: the critical K_m falls with
# the attitude gain A1 and with a stiffer rate loop A2, while the latency
# margin falls as A2 rises. So A1 (roll, pitch) comes down from 8 to 4 1/s
# and A2 goes up from 20 to 40 1/s; the position gains, the integrals and the
# filters stay those of ibs_cf.yaml (the filters bound the moment spikes).
kind: ibs_cf
gains:
  Lambda1_1_s2: [2.0, 2.0, 2.0]
  A1_1_s: [4.0, 4.0, 4.0]
  A2_1_s: [40.0, 40.0, 10.0]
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
  Gamma_1_s: [40.0, 40.0, 40.0]    # as ibs_cf.yaml (eq 41, a bandwidth: ERRATA 6)
tracking_differentiator:
  F1_1_s2: [900.0, 900.0, 900.0]   # as ibs_cf.yaml: w_n = 30 rad/s, critically damped
  F2_1_s: [60.0, 60.0, 60.0]
