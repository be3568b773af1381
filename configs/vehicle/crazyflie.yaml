# A Bitcraze Crazyflie 2.x nano quadrotor, X airframe (PX4 motor order for the
# simulator's mixer). Values of RotorPy 3.0.0, rotorpy/vehicles/crazyflie_params.py
# (installed with the 'bench' extra), which cites Forster, "System Identification of
# the Crazyflie 2.0 Nano Quadrocopter" (ETH 2015), Bitcraze's thrust and rpm
# measurements, and Eschmann et al. 2024 (motor delays).
mass_kg: 0.03                    # 'mass'
gravity_m_s2: 9.81
inertia_kg_m2: {x: 1.43e-5, y: 1.43e-5, z: 2.89e-5}   # 'Ixx', 'Iyy', 'Izz'
rotor_inertia_kg_m2: 0.0         # not identified there; RotorPy neglects it too
thrust_coeff_N_s2: 2.3e-8        # 'k_eta' (Forster 2015)
drag_coeff_N_m_s2: 7.8e-10       # 'k_m' yaw moment coefficient
arm_length_m: 0.043              # 'd', centre to rotor
layout: quad_x
esc_gain_1_s: 13.9               # 1 / 'tau_m' (0.072 s motor response time)
rotor_speed_min_rad_s: 0.0       # 'rotor_speed_min'
rotor_speed_max_rad_s: 2500.0    # 'rotor_speed_max' (max thrust 0.575 N, T/W 1.95)
