"""The plant from first principles: forces and moments of each rotor, Euler's
equations with the rotors' angular momentum, and attitude kinematics.

The rotor positions and spin directions are written here from the documented
layouts (docs/design.md "Mixer": plus = rotor 1 left, 2 rear, 3 right, 4 front,
1 and 3 counter-clockwise; quad_x = PX4's motor order 1 front-right, 2 rear-left,
3 front-left, 4 rear-right, 1 and 2 counter-clockwise), not read from
quadcore.airframe. Each rotor pushes b w^2 along +z_body at its position and
its drag torque d w^2 turns it against its spin, which pushes the body the
other way (reaction -s d w^2 about +z_body, s = +1 for CCW). The plant's
accelerations at zero body rate must be exactly what these forces and moments
give; at non-zero rates Euler's equations add -omega x (I omega + h), h the
rotors' angular momentum I_pz Omega_T along +z_body.
"""

from __future__ import annotations

import dataclasses
import math
import random

import numpy as np
import pytest

from quadcore.airframe import Mixer, VehicleParams
from quadcore.config import load_config
from quadcore.rotations import quat_from_euler
from sim_bridge.dynamics.plant import QuadrotorPlant
from tests.paper_equations import rotation_zyx, torque_for

PLUS = load_config("configs/vehicle/paper_plus.yaml", VehicleParams)
QUAD_X = load_config("configs/vehicle/px4_quad_x.yaml", VehicleParams)


def documented_rotors(v: VehicleParams) -> list[tuple[np.ndarray, float]]:
    """(position in FLU [m], spin s: +1 CCW seen from above) of rotors 1..4."""
    l = v.arm_length_m
    if v.layout == "plus":
        pos = [(0.0, l), (-l, 0.0), (0.0, -l), (l, 0.0)]  # left, rear, right, front
        spin = [1.0, -1.0, 1.0, -1.0]
    else:
        a = l / math.sqrt(2.0)
        pos = [(a, -a), (-a, a), (a, a), (-a, -a)]  # FR, RL, FL, RR (FLU: y is left)
        spin = [1.0, 1.0, -1.0, -1.0]
    return [(np.array([x, y, 0.0]), s) for (x, y), s in zip(pos, spin, strict=True)]


def wrench(v: VehicleParams, w) -> tuple[float, np.ndarray]:
    """Total thrust [N] along +z_body and moment [N m] (FLU) of rotor speeds w."""
    thrust, moment = 0.0, np.zeros(3)
    for (r, s), wi in zip(documented_rotors(v), w, strict=True):
        f = v.thrust_coeff_N_s2 * wi * wi
        thrust += f
        moment += np.cross(r, (0.0, 0.0, f)) + (0.0, 0.0, -s * v.drag_coeff_N_m_s2 * wi * wi)
    return thrust, moment


@pytest.mark.parametrize("v", [PLUS, QUAD_X], ids=["plus", "quad_x"])
def test_rotor_forces_and_moments_give_the_accelerations(v):
    """At rest, at random attitudes and rotor speeds: the linear acceleration is
    R e_z T / m - g e_z + F_d (F_d an acceleration: ERRATA) and the angular
    acceleration is I^-1 (moment + tau_d)."""
    plant = QuadrotorPlant(v)
    rng = random.Random(4)
    inertia = np.array([v.inertia_kg_m2.x, v.inertia_kg_m2.y, v.inertia_kg_m2.z])
    for _ in range(50):
        eul = (rng.uniform(-1, 1), rng.uniform(-1, 1), rng.uniform(-3, 3))
        w = [rng.uniform(100.0, 900.0) for _ in range(4)]
        dist = tuple(rng.uniform(-2, 2) for _ in range(3)) + tuple(
            rng.uniform(-0.1, 0.1) for _ in range(3)
        )
        x = [0.0, 0.0, 5.0, 0.0, 0.0, 0.0, *quat_from_euler(*eul), 0.0, 0.0, 0.0, *w]
        dx = plant.derivative(x, w, dist)
        thrust, moment = wrench(v, w)
        acc = rotation_zyx(*eul) @ (0.0, 0.0, thrust / v.mass_kg)
        acc = acc + (0.0, 0.0, -v.gravity_m_s2) + np.array(dist[:3])
        assert dx[3:6] == pytest.approx(acc, rel=1e-9, abs=1e-9)
        assert dx[10:13] == pytest.approx((moment + dist[3:]) / inertia, rel=1e-9, abs=1e-9)


@pytest.mark.parametrize("v", [PLUS, QUAD_X], ids=["plus", "quad_x"])
def test_eulers_equations_with_the_rotors_angular_momentum(v):
    """At random rates: I omega-dot = moment - omega x (I omega) - omega x h with
    h = I_pz sum(s_i w_i) along +z_body (the signed sum of eq 2's Omega_T)."""
    plant = QuadrotorPlant(v)
    rng = random.Random(5)
    inertia = (v.inertia_kg_m2.x, v.inertia_kg_m2.y, v.inertia_kg_m2.z)
    spins = [s for _r, s in documented_rotors(v)]
    for _ in range(50):
        w = [rng.uniform(100.0, 900.0) for _ in range(4)]
        omega = tuple(rng.uniform(-4, 4) for _ in range(3))
        x = [0.0, 0.0, 5.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, *omega, *w]
        dx = plant.derivative(x, w)
        omega_T = sum(s * wi for s, wi in zip(spins, w, strict=True))
        _thrust, moment = wrench(v, w)
        # torque_for(alpha) = I alpha + omega x I omega + omega x h; solve for alpha
        gyro_and_coupling = torque_for(inertia, v.rotor_inertia_kg_m2, omega_T, omega, (0, 0, 0))
        alpha = (moment - gyro_and_coupling) / np.array(inertia)
        assert dx[10:13] == pytest.approx(alpha, rel=1e-9, abs=1e-9)


def test_spinning_about_the_body_x_axis_keeps_that_axis_fixed_in_the_world():
    """Body rates are measured in the body: a constant roll rate from a yawed and
    pitched attitude turns the vehicle about its own x axis, so the world
    direction of body x stays put while body y and z rotate around it (for
    world-frame rates it would be the world x axis that stays)."""
    v = dataclasses.replace(PLUS, esc_gain_1_s=None)
    plant = QuadrotorPlant(v)
    eul = (0.0, 0.4, 0.9)
    w_h = [v.hover_rotor_speed_rad_s] * 4  # plus: Omega_T = 0, no torque
    x = [0.0, 0.0, 50.0, 0.0, 0.0, 0.0, *quat_from_euler(*eul), 1.5, 0.0, 0.0, *w_h]
    R0 = rotation_zyx(*eul)
    T = 1.0
    for _ in range(1000):
        x = plant.step(x, w_h, T / 1000)
    qw, qx, qy, qz = x[6:10]
    R = np.array([
        [1 - 2 * (qy * qy + qz * qz), 2 * (qx * qy - qw * qz), 2 * (qx * qz + qw * qy)],
        [2 * (qx * qy + qw * qz), 1 - 2 * (qx * qx + qz * qz), 2 * (qy * qz - qw * qx)],
        [2 * (qx * qz - qw * qy), 2 * (qy * qz + qw * qx), 1 - 2 * (qx * qx + qy * qy)],
    ])  # fmt: skip
    assert R[:, 0] == pytest.approx(R0[:, 0], abs=1e-9)
    # and body z has turned 1.5 rad about it: R = R0 Rx(1.5)
    assert R == pytest.approx(R0 @ rotation_zyx(1.5, 0.0, 0.0), abs=1e-9)


@pytest.mark.parametrize("v", [PLUS, QUAD_X], ids=["plus", "quad_x"])
def test_roll_pitch_beyond_the_rotors_spread_keep_their_direction(v):
    """A roll/pitch demand the rotors cannot give is scaled down as a whole
    (priority 1 of the mixer): the applied (U2, U3) is parallel to the request,
    at the largest magnitude the speed limits allow."""
    mixer = Mixer(v)
    hover = v.mass_kg * v.gravity_m_s2
    for U2, U3 in ((8.0, 3.0), (-2.0, 9.0), (5.0, -5.0)):
        w, sat = mixer.rotor_speeds((hover, U2, U3, 0.0))
        assert sat and all(v.rotor_speed_min_rad_s <= wi <= v.rotor_speed_max_rad_s for wi in w)
        _t, m = wrench(v, w)
        assert m[0] * U3 == pytest.approx(m[1] * U2, rel=1e-9, abs=1e-9)  # parallel
        assert m[0] * U2 + m[1] * U3 > 0.0  # same sense
        assert math.hypot(m[0], m[1]) < math.hypot(U2, U3)
