# A PX4 x500-class quadrotor: the PX4 Gazebo model x500 (PX4/PX4-gazebo-models),
# X airframe in PX4 motor order. Values read through the project's code search:
# models/x500_base/model.sdf (commit b8500374) for the mass, inertia, rotor positions
# and rotor inertia; the MulticopterMotorModel plugin block of the x500 models for the
# motor constants (quoted in several copies of the model; the x500/model.sdf file
# itself was not opened here).
mass_kg: 2.0                     # base_link <mass> 2.0
gravity_m_s2: 9.81
inertia_kg_m2: {x: 0.02166666666666667, y: 0.02166666666666667, z: 0.04000000000000001}  # base_link <inertia>
rotor_inertia_kg_m2: 2.649858234714004e-05   # rotor_N <izz> (spin axis)
thrust_coeff_N_s2: 8.54858e-06   # <motorConstant>: thrust = motorConstant w^2
drag_coeff_N_m_s2: 1.367773e-07  # <momentConstant> 0.016 m x motorConstant: torque = 0.016 thrust
arm_length_m: 0.246073          # rotors at (+-0.174, +-0.174) m: sqrt(2) x 0.174
layout: quad_x                   # rotor_0 (0.174, -0.174) front-right = PX4 motor 1, ...
# K_m: the plugin's timeConstantUp 0.0125 s / timeConstantDown 0.025 s; one first-order
# lag here, the slower (down) one: 1 / 0.025 s.
esc_gain_1_s: 40.0
rotor_speed_min_rad_s: 0.0
rotor_speed_max_rad_s: 1000.0    # <maxRotVelocity> 1000 (max thrust 34.2 N, T/W 1.74)
