"""Physics of the plant (eqs 1-5) and the mixer (eq 4, corrected yaw row)."""

from __future__ import annotations

import dataclasses
import functools
import math
import random

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from quadcore.airframe import Mixer, VehicleParams, rotor_geometry
from quadcore.config import load_config
from quadcore.rotations import euler_from_quat, quat_from_euler
from quadcore.scenario import DisturbanceSpec
from sim_bridge.disturbances import Disturbances
from sim_bridge.dynamics.plant import QuadrotorPlant

VEHICLES = ["configs/vehicle/paper_plus.yaml", "configs/vehicle/px4_quad_x.yaml"]


@functools.cache
def vehicle(path: str) -> VehicleParams:
    """The vehicle config, parsed once (VehicleParams is frozen): the property tests
    below use it in every example (~12 ms a parse, 2 x 300 examples)."""
    return load_config(path, VehicleParams)


@pytest.fixture(params=VEHICLES, ids=["plus", "quad_x"])
def params(request) -> VehicleParams:
    return load_config(request.param, VehicleParams)


def run(plant, x, w_cmd, seconds, dt=1e-3, dist=(0.0,) * 6):
    for _ in range(round(seconds / dt)):
        x = plant.step(x, w_cmd, dt, dist)
    return x


def test_hover_equilibrium(params):
    plant = QuadrotorPlant(params)
    x0 = plant.hover_state((1.0, -2.0, 3.0), yaw_rad=0.7)
    w_h = params.hover_rotor_speed_rad_s
    # the hover speed is the one at which eq 4 gives U1 = m g
    assert plant.mixer.forward([w_h] * 4)[0] == pytest.approx(params.mass_kg * params.gravity_m_s2)
    x = run(plant, x0, [w_h] * 4, 2.0)
    assert math.dist(x[:3], x0[:3]) < 1e-9
    assert max(abs(v) for v in x[3:6] + x[10:13]) < 1e-9


def test_free_fall_is_g(params):
    """Rotors stopped (ideal ESC): z(t) = z0 - g t^2 / 2; RK4 is exact for it."""
    plant = QuadrotorPlant(dataclasses.replace(params, esc_gain_1_s=None))
    x = plant.hover_state((0.0, 0.0, 100.0))
    x = run(plant, x, [0.0] * 4, 1.5)
    assert x[2] == pytest.approx(100.0 - 0.5 * params.gravity_m_s2 * 1.5**2, abs=1e-9)
    assert x[5] == pytest.approx(-params.gravity_m_s2 * 1.5, abs=1e-9)
    assert abs(x[0]) + abs(x[1]) < 1e-12


@given(
    tau=st.tuples(*[st.floats(-2.0, 2.0)] * 3),
)
@settings(max_examples=50, deadline=None)
def test_pure_torque_gives_inverse_inertia_times_torque(tau):
    params = load_config(VEHICLES[0], VehicleParams)
    plant = QuadrotorPlant(params)
    x = plant.hover_state()
    w_h = [params.hover_rotor_speed_rad_s] * 4
    dx = plant.derivative(x, w_h, (0.0, 0.0, 0.0, *tau))
    I = params.inertia_kg_m2
    assert dx[10:13] == pytest.approx([tau[0] / I.x, tau[1] / I.y, tau[2] / I.z], abs=1e-12)


def test_mixer_moment_gives_angular_acceleration(params):
    """Rotor speeds from the inverse mixer for a pure roll moment: p-dot = U2 / Ix."""
    plant = QuadrotorPlant(params)
    U = (params.mass_kg * params.gravity_m_s2, 0.3, -0.2, 0.05)
    w, sat = plant.mixer.rotor_speeds(U)
    assert not sat
    x = [*plant.hover_state()[:13], *w]
    dx = plant.derivative(x, w)
    I = params.inertia_kg_m2
    assert dx[10:13] == pytest.approx([U[1] / I.x, U[2] / I.y, U[3] / I.z], rel=1e-9)


def test_gyroscopic_term_sign():
    """Eq 2: p-dot has -I_pz q Omega_T / Ix, q-dot has +I_pz p Omega_T / Iy."""
    params = load_config(VEHICLES[0], VehicleParams)
    plant = QuadrotorPlant(params)
    w = (600.0, 500.0, 600.0, 500.0)  # plus layout: Omega_T = w1 - w2 + w3 - w4 = 200
    assert plant.mixer.signed_speed_sum(w) == pytest.approx(200.0)
    base = [*plant.hover_state()[:10], 0.0, 0.0, 0.0, *w]
    I, Ipz = params.inertia_kg_m2, params.rotor_inertia_kg_m2
    x = list(base)
    x[11] = 0.5  # q only: p-dot changes by -Ipz q Omega_T / Ix
    d0 = plant.derivative(base, w)
    d1 = plant.derivative(x, w)
    assert d1[10] - d0[10] == pytest.approx(-Ipz * 0.5 * 200.0 / I.x, rel=1e-9)
    x = list(base)
    x[10] = 0.5  # p only: q-dot changes by +Ipz p Omega_T / Iy
    d2 = plant.derivative(x, w)
    assert d2[11] - d0[11] == pytest.approx(Ipz * 0.5 * 200.0 / I.y, rel=1e-9)


def test_layout_plus_is_eq4():
    """The plus layout reproduces the printed rows of eq 4 and ERRATA 1's yaw row."""
    params = load_config(VEHICLES[0], VehicleParams)
    b, d, l = params.thrust_coeff_N_s2, params.drag_coeff_N_m_s2, params.arm_length_m
    m = Mixer(params).matrix
    assert m[0] == pytest.approx((b, b, b, b))
    assert m[1] == pytest.approx((b * l, 0, -b * l, 0))
    assert m[2] == pytest.approx((0, b * l, 0, -b * l))
    assert m[3] == pytest.approx((-d, d, -d, d))


def test_quad_x_is_px4_order():
    geo = rotor_geometry("quad_x", 1.0)
    # 1 front-right, 2 rear-left, 3 front-left, 4 rear-right (FLU: +x front, +y left)
    signs = [(math.copysign(1, x), math.copysign(1, y), s) for x, y, s in geo]
    assert signs == [(1, -1, 1), (-1, 1, 1), (1, 1, -1), (-1, -1, -1)]


@pytest.mark.slow
@given(w=st.tuples(*[st.floats(50.0, 900.0)] * 4))
@settings(max_examples=200, deadline=None)
def test_mixer_inverse_round_trip(w):
    for path in VEHICLES:
        mixer = Mixer(vehicle(path))
        w_back, sat = mixer.rotor_speeds(mixer.forward(w))
        assert not sat
        assert w_back == pytest.approx(w, rel=1e-9, abs=1e-6)


def test_mixer_saturation_is_flagged_and_clipped(params):
    mixer = Mixer(params)
    w, sat = mixer.rotor_speeds((10 * params.thrust_max_N, 0.0, 0.0, 0.0))
    assert sat and w == pytest.approx([params.rotor_speed_max_rad_s] * 4)
    w, sat = mixer.rotor_speeds((-5.0, 0.0, 0.0, 0.0))
    assert sat and w == pytest.approx([params.rotor_speed_min_rad_s] * 4)


def test_positive_yaw_moment_yaws_counter_clockwise(params):
    """U4 > 0 (about +z up) must increase psi: the vehicle turns CCW seen from above."""
    plant = QuadrotorPlant(params)
    U = (params.mass_kg * params.gravity_m_s2, 0.0, 0.0, 0.2)
    w, _ = plant.mixer.rotor_speeds(U)
    # the CW rotors (spin -1) speed up: their reaction torque is +z
    for wi, s in zip(w, plant.mixer.spin, strict=True):
        assert (wi > params.hover_rotor_speed_rad_s) == (s < 0)
    x = run(plant, [*plant.hover_state()[:13], *w], w, 0.5)
    assert euler_from_quat(tuple(x[6:10]))[2] > 0.05
    assert x[12] > 0


def test_esc_step_time_constant(params):
    """Eq 5: after one time constant 1/K_m a step is 1 - 1/e complete."""
    plant = QuadrotorPlant(params)
    w_h = params.hover_rotor_speed_rad_s
    x = plant.hover_state((0.0, 0.0, 50.0))
    tau = 1.0 / params.esc_gain_1_s
    x = run(plant, x, [w_h + 100.0] * 4, tau, dt=tau / 100)
    assert x[13] == pytest.approx(w_h + 100.0 * (1 - math.exp(-1)), rel=1e-8)


def test_rotor_limits_apply_to_commands(params):
    plant = QuadrotorPlant(dataclasses.replace(params, esc_gain_1_s=None))
    x = plant.step(plant.hover_state(), [5000.0, -10.0, 500.0, 500.0], 1e-3)
    assert x[13] == params.rotor_speed_max_rad_s and x[14] == params.rotor_speed_min_rad_s


def g0(phi, theta):
    sp, cp, tt, ct = math.sin(phi), math.cos(phi), math.tan(theta), math.cos(theta)
    return ((1, sp * tt, cp * tt), (0, cp, -sp), (0, sp / ct, cp / ct))


@pytest.mark.slow
@given(
    euler=st.tuples(st.floats(-3.0, 3.0), st.floats(-1.3, 1.3), st.floats(-3.0, 3.0)),
    omega=st.tuples(*[st.floats(-3.0, 3.0)] * 3),
    w=st.tuples(*[st.floats(100.0, 900.0)] * 4),
)
@settings(max_examples=150, deadline=None)
def test_state_derivative_matches_eqs_1_2_3(euler, omega, w):
    """At random states away from theta = +-90 deg, the quaternion model obeys
    eq 1 (translation), eq 2 (rotation) and eq 3 (Euler rates)."""
    params = vehicle(VEHICLES[0])
    plant = QuadrotorPlant(params)
    phi, theta, psi = euler
    q = quat_from_euler(phi, theta, psi)
    x = [0.0, 0.0, 5.0, 0.1, 0.2, 0.3, *q, *omega, *w]
    dist = (0.3, -0.2, 0.1, 0.0, 0.0, 0.0)
    dx = plant.derivative(x, w, dist)
    U1, U2, U3, U4 = plant.mixer.forward(w)
    m, g = params.mass_kg, params.gravity_m_s2
    s, c = math.sin, math.cos
    eq1 = (
        (s(phi) * s(psi) + c(phi) * s(theta) * c(psi)) * U1 / m + dist[0],
        (-s(phi) * c(psi) + c(phi) * s(theta) * s(psi)) * U1 / m + dist[1],
        c(phi) * c(theta) * U1 / m - g + dist[2],
    )
    assert dx[3:6] == pytest.approx(eq1, rel=1e-9, abs=1e-9)
    I, Ipz = params.inertia_kg_m2, params.rotor_inertia_kg_m2
    p, qq, r = omega
    OT = w[0] - w[1] + w[2] - w[3]
    eq2 = (
        ((I.y - I.z) * qq * r - Ipz * qq * OT + U2) / I.x,
        ((I.z - I.x) * p * r + Ipz * p * OT + U3) / I.y,
        ((I.x - I.y) * p * qq + U4) / I.z,
    )
    assert dx[10:13] == pytest.approx(eq2, rel=1e-9, abs=1e-9)
    # eq 3: d/dt of the Euler angles of q(t) = g0(x1) omega (central difference)
    h = 1e-6
    qp = [qi + h * di for qi, di in zip(q, dx[6:10], strict=True)]
    qm = [qi - h * di for qi, di in zip(q, dx[6:10], strict=True)]
    ep, em = euler_from_quat(tuple(qp)), euler_from_quat(tuple(qm))
    rates = [math.remainder(a - b, 2 * math.pi) / (2 * h) for a, b in zip(ep, em, strict=True)]
    G = g0(phi, theta)
    eq3 = [sum(G[i][j] * omega[j] for j in range(3)) for i in range(3)]
    assert rates == pytest.approx(eq3, rel=1e-5, abs=1e-5)


def test_attitude_passes_through_90_degrees_pitch():
    """No gimbal lock: a pitch rate carries the vehicle through theta = 90 deg and the
    quaternion stays unit and finite (Euler angles would be singular there)."""
    params = load_config(VEHICLES[0], VehicleParams)
    plant = QuadrotorPlant(dataclasses.replace(params, esc_gain_1_s=None))
    x = plant.hover_state((0.0, 0.0, 100.0))
    x[11] = 2.0  # q = 2 rad/s, nothing damps it with zero torque
    w = [params.hover_rotor_speed_rad_s] * 4
    T = math.radians(135) / 2.0  # 135 deg of rotation at 2 rad/s
    x = run(plant, x, w, T, dt=T / 1000)
    qn = math.sqrt(sum(v * v for v in x[6:10]))
    assert qn == pytest.approx(1.0, abs=1e-12)
    # body z now points 135 deg from up: R33 = cos(135 deg)
    r33 = 1 - 2 * (x[7] ** 2 + x[8] ** 2)
    assert r33 == pytest.approx(math.cos(math.radians(135)), abs=1e-6)


def test_disturbance_profiles_add_and_respect_times():
    specs = [
        DisturbanceSpec(kind="step", accel_m_s2=(1.0, 0.0, 0.0), start_s=4.0),
        DisturbanceSpec(kind="constant", torque_N_m=(0.0, 0.0, 0.01)),
        DisturbanceSpec(
            kind="sine", accel_m_s2=(0.0, 2.0, 0.0), frequency_hz=1.0, start_s=1.0, end_s=2.0
        ),
    ]
    d = Disturbances(specs, random.Random(0))
    assert d.sample(0.0) == pytest.approx((0, 0, 0, 0, 0, 0.01))
    assert d.sample(1.25) == pytest.approx((0, 2.0, 0, 0, 0, 0.01))
    assert d.sample(3.999) == pytest.approx((0, 0, 0, 0, 0, 0.01))
    assert d.sample(4.0) == pytest.approx((1.0, 0, 0, 0, 0, 0.01))


def test_gauss_markov_is_seeded_and_has_its_std():
    spec = [
        DisturbanceSpec(kind="gauss_markov", accel_m_s2=(0.5, 0.0, 0.0), correlation_time_s=0.05)
    ]
    a = Disturbances(spec, random.Random(3))
    b = Disturbances(spec, random.Random(3))
    xs = [a.sample(k * 1e-3)[0] for k in range(20000)]
    assert xs == [b.sample(k * 1e-3)[0] for k in range(20000)]
    std = math.sqrt(sum(v * v for v in xs) / len(xs))
    assert 0.4 < std < 0.6  # stationary std 0.5; 20 s is 400 correlation times


@pytest.mark.slow
@given(
    U1=st.floats(0.0, 120.0),
    U2=st.floats(-1.5, 1.5),
    U3=st.floats(-1.5, 1.5),
    U4=st.floats(-0.5, 0.5),
)
@settings(max_examples=300, deadline=None)
def test_mixer_desaturation_keeps_roll_pitch_and_limits(U1, U2, U3, U4):
    """Saturated requests: speeds stay in limits, roll/pitch are kept exactly when
    they fit, yaw is only reduced (never reversed), thrust gives way."""
    for path in VEHICLES:
        params = vehicle(path)
        mixer = Mixer(params)
        w, sat = mixer.rotor_speeds((U1, U2, U3, U4))
        assert all(params.rotor_speed_min_rad_s <= wi <= params.rotor_speed_max_rad_s for wi in w)
        got = mixer.forward(w)
        if not sat:
            assert got == pytest.approx((U1, U2, U3, U4), rel=1e-9, abs=1e-9)
            continue
        # roll/pitch moments of up to 1.5 N m always fit the spread of these rotors
        assert got[1:3] == pytest.approx((U2, U3), rel=1e-6, abs=1e-9)
        assert got[3] * U4 >= -1e-12 and abs(got[3]) <= abs(U4) + 1e-9


def test_mixer_desaturation_sheds_thrust_for_attitude_at_full_throttle():
    params = load_config(VEHICLES[0], VehicleParams)
    mixer = Mixer(params)
    w, sat = mixer.rotor_speeds((params.thrust_max_N, 1.0, 0.0, 0.0))
    U = mixer.forward(w)
    assert sat and U[1] == pytest.approx(1.0) and U[0] < params.thrust_max_N


def test_mixer_large_yaw_demand_does_not_change_thrust():
    """Yaw gives way to thrust (PX4 without airmode): a yaw demand far beyond
    the rotors' authority at hover thrust keeps U1 and roll/pitch exactly."""
    for path in VEHICLES:
        params = load_config(path, VehicleParams)
        mixer = Mixer(params)
        hover = params.mass_kg * params.gravity_m_s2
        w, sat = mixer.rotor_speeds((hover, 0.2, -0.1, 5.0))
        U = mixer.forward(w)
        assert sat and U[0] == pytest.approx(hover) and U[1:3] == pytest.approx((0.2, -0.1))
        assert 0.0 < U[3] < 5.0
