# configs/controller/ibs.yaml on configs/vehicle/crazyflie.yaml, by the scaling rule of
# docs/controllers.md ("Airframes and gains"): the gains are per unit mass and inertia
# (1/s, 1/s^2) and stay; the absolute thrust limits follow the airframe:
# thrust_min_N = 10 % of its weight, thrust_max_N = 4 b w_max^2.
# offboard picks this file for --vehicle-config configs/vehicle/crazyflie.yaml.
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
  thrust_min_N: 0.02943            # 10 % of the weight 0.2943 N
  thrust_max_N: 0.575            # 4 b w_max^2 of configs/vehicle/crazyflie.yaml
  attitude_integral_max_rad_s: 1.0
  position_integral_max_m_s: 5.0
