# SE(3) geometric tracking (Lee, Leok, McClamroch, CDC 2010; offboard/controllers/se3.py).
# Gains per unit mass and inertia, so this one file flies every airframe of
# configs/vehicle/ (docs/controllers.md "Airframes and gains").
# Position: Lee's section V kx = 16 m, kv = 5.6 m (given there as multiples of m).
# Attitude: Lee's kR = 8.81, kOmega = 2.54 on his J = diag(0.0820, 0.0845, 0.1377)
# are kR/J ~ 107, kOmega/J ~ 31: an overdamped pair whose slow pole (~4 rad/s)
# meets the position loop's, and with the 20 ms ESC lag the paper helix then rolls
# in a +-0.5 rad limit cycle (RMSE 0.19 m, measured with tools.compare_controllers).
# Here the attitude pair is critically damped at 12 rad/s (kR/J = 144, kOmega/J = 24;
# yaw half of each), near IBS's A1 A2 = 160 1/s^2 of configs/controller/ibs.yaml.
kind: se3
gains:
  kx_1_s2: [16.0, 16.0, 16.0]          # kx / m (Lee)
  kv_1_s: [5.6, 5.6, 5.6]              # kv / m (Lee)
  kR_1_s2: [144.0, 144.0, 72.0]        # kR / J: w_n^2 = 12^2 (yaw: half)
  kOmega_1_s: [24.0, 24.0, 12.0]       # kOmega / J: 2 w_n (critical damping; yaw: half)
limits:
  tilt_max_rad: 0.6                    # 34 deg, as configs/controller/ibs.yaml
  thrust_min_weight_frac: 0.1          # f >= 10 % of the weight (as ibs.yaml's 2.2 N)
  thrust_max_frac: 1.0                 # f <= 4 b w_max^2 of the nominal vehicle
