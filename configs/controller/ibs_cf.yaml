# Command-filtered integral backstepping (paper section IV): the same gains
# as ibs.yaml (the paper compares the two with the same design), plus the
# command filter (eq 41) and the tracking differentiator (eqs 42-43).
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
  # Gamma of eq 41 is a bandwidth (ERRATA 6): 40 rad/s, twice the rate loop's
  # A2 = 20, so v1f follows v1, and below the 50 rad/s ESC bandwidth.
  Gamma_1_s: [40.0, 40.0, 40.0]
tracking_differentiator:
  # eq 43 as a critically damped second-order filter, w_n = 30 rad/s:
  # F1 = w_n^2, F2 = 2 w_n. Faster filters (ibs_cf_fast_filters.yaml) give
  # larger moment spikes and fail with a slow ESC at 50 Hz (docs/paper_claims.md).
  F1_1_s2: [900.0, 900.0, 900.0]
  F2_1_s: [60.0, 60.0, 60.0]
