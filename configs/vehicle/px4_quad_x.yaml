# The paper's 2.25 kg quadrotor (section V) as an X airframe in PX4 motor order,
# the layout HIL_ACTUATOR_CONTROLS assumes; physics as in paper_plus.yaml.
# The parameters the paper leaves open (b, d, l_a, K_m, rotor limits) are
# chosen and explained in paper_plus.yaml, for a 2.25 kg, 10-11 inch-prop quad.
mass_kg: 2.25
gravity_m_s2: 9.81
inertia_kg_m2: {x: 0.0413, y: 0.0422, z: 0.0759}
rotor_inertia_kg_m2: 4.1e-5      # I_pz, the paper's 0.041 g m^2
# b: hover at m g / 4 = 5.52 N per rotor needs w_h = sqrt(5.52 / b) = 525 rad/s
# (~5000 rpm), typical of 10-11" props on this mass.
thrust_coeff_N_s2: 2.0e-5
# d: drag/thrust ratio d/b = 0.015 m, typical for such propellers.
drag_coeff_N_m_s2: 3.0e-7
arm_length_m: 0.25               # l_a: centre to rotor axis
layout: quad_x                   # PX4 motor order: 1 front-right, 2 rear-left, 3 front-left, 4 rear-right; 1, 2 CCW
# K_m of eq 5: a 20 ms closed-loop ESC/motor time constant, typical of BLDC
# drives at this size; null would make the ESC ideal.
esc_gain_1_s: 50.0
rotor_speed_min_rad_s: 0.0
# 900 rad/s: max thrust 4 b w^2 = 64.8 N, thrust/weight 2.9.
rotor_speed_max_rad_s: 900.0
