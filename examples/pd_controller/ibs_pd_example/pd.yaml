# PDController's parameters (ibs_pd_example/controller.py Params), loaded strictly:
# an unknown or missing key is an error naming this file and the key.
position_kp_1_s2: 6.0      # position error -> acceleration
position_kd_1_s: 4.0       # velocity error -> acceleration
position_ki_1_s3: 3.0      # position error integral -> acceleration (s^3 + 4 s^2 + 6 s + 3: stable)
integral_max_m_s: 2.0
attitude_kp_1_s2: 144.0    # attitude error -> angular acceleration (w_n = 12 rad/s)
attitude_kd_1_s: 24.0      # body rate -> angular acceleration (critically damped)
tilt_max_rad: 0.5
