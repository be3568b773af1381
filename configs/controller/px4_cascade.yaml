# PX4-style cascade (offboard/controllers/px4_cascade.py): PX4's default gains,
# each with its PX4 parameter (PX4-Autopilot src/modules/mc_pos_control,
# mc_att_control, mc_rate_control parameter files; commits in the module docstring).
# Gains are in PX4's units: velocity gains in acceleration per velocity error (mass
# free), rate gains in normalised torque, scaled to N m by the airframe's torque
# authority (TQ_RP, TQ_Y), so this one file flies every airframe of configs/vehicle/.
kind: px4_cascade
position:
  P_1_s: [0.95, 0.95, 1.0]             # MPC_XY_P, MPC_XY_P, MPC_Z_P
velocity:
  P_1_s: [1.8, 1.8, 4.0]               # MPC_XY_VEL_P_ACC, MPC_Z_VEL_P_ACC
  I_1_s2: [0.4, 0.4, 2.0]              # MPC_XY_VEL_I_ACC, MPC_Z_VEL_I_ACC
  D: [0.2, 0.2, 0.0]                   # MPC_XY_VEL_D_ACC, MPC_Z_VEL_D_ACC
  integral_max_m_s2: [9.81, 9.81, 9.81]  # PX4 limits the z integral to g (PositionControl.cpp)
  derivative_cutoff_hz: 5.0            # MPC_VELD_LP (velocity derivative low-pass)
attitude:
  P_1_s: [6.5, 6.5, 2.8]               # MC_ROLL_P, MC_PITCH_P, MC_YAW_P
  yaw_weight: 0.4                      # MC_YAW_WEIGHT
  rate_max_rad_s: [3.84, 3.84, 3.49]   # MC_ROLLRATE_MAX, MC_PITCHRATE_MAX 220 deg/s, MC_YAWRATE_MAX 200 deg/s
rate:
  P_s: [0.15, 0.15, 0.2]               # MC_ROLLRATE_P, MC_PITCHRATE_P, MC_YAWRATE_P
  I: [0.2, 0.2, 0.1]                   # MC_ROLLRATE_I, MC_PITCHRATE_I, MC_YAWRATE_I
  D_s2: [0.003, 0.003, 0.0]            # MC_ROLLRATE_D, MC_PITCHRATE_D, MC_YAWRATE_D
  FF_s: [0.0, 0.0, 0.0]                # MC_ROLLRATE_FF, MC_PITCHRATE_FF, MC_YAWRATE_FF
  integral_max: [0.3, 0.3, 0.3]        # MC_RR_INT_LIM, MC_PR_INT_LIM, MC_YR_INT_LIM
  derivative_cutoff_hz: 30.0           # IMU_DGYRO_CUTOFF (angular acceleration low-pass)
limits:
  tilt_max_rad: 0.785                  # MPC_TILTMAX_AIR 45 deg
  thrust_min_weight_frac: 0.1          # (PX4: MPC_THR_MIN 0.12 of full thrust)
  thrust_max_frac: 1.0                 # MPC_THR_MAX 1.0
