# IBS with filtered derivatives: the same law and gains as ibs.yaml, but x1d-dot
# (roll, pitch) and v1-dot are first-order low-passed backward differences
# (offboard/controllers/ibs.py, common.DerivativeFilterParams) instead of raw
# ones. The bandwidths are IBS-CF's (ibs_cf.yaml): 30 rad/s for x1d (its
# tracking differentiator's w_n) and 40 rad/s for v1 (its command filter's
# Gamma), so that the two differ only in what IBS-CF adds beyond filtering
# the derivatives (filtered x1d and v1 in the errors, eps). A fair baseline
# for the command filter (docs/paper_claims.md).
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
derivative_filter:
  x1d_bandwidth_1_s: [30.0, 30.0]         # phi_d, theta_d (psi_d-dot is analytic)
  v1_bandwidth_1_s: [40.0, 40.0, 40.0]
