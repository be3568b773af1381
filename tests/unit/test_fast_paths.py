"""The per-physics-step code written out for speed computes what its plain form computes.

QuadrotorPlant.step inlines derivative() into RK4, Disturbances.sample caches
piecewise-constant sums, and the rate and attitude loops are unrolled per
axis. Each is checked here against a plain version of the same arithmetic,
built from the public pieces (derivative(), the profile definitions, one
scalar PID per axis): the floats must be the same, not only close.
"""

from __future__ import annotations

import dataclasses
import math
import random

import pytest

from quadcore.airframe import VehicleParams
from quadcore.config import load_config
from quadcore.rotations import quat_conj, quat_mul, quat_normalize
from quadcore.scenario import DisturbanceSpec
from sim_bridge.config import SimBridgeConfig, Vec3Gains
from sim_bridge.disturbances import Disturbances
from sim_bridge.dynamics.plant import ZERO_DIST, QuadrotorPlant
from sim_bridge.fc.loops import AttitudeControl, RateControl

VEHICLES = ["configs/vehicle/paper_plus.yaml", "configs/vehicle/px4_quad_x.yaml"]
GAINS = load_config("configs/sim_bridge/default.yaml", SimBridgeConfig).fc.gains


def _clip(v: float, lo: float, hi: float) -> float:
    return lo if v < lo else hi if v > hi else v


def rk4_of_derivative(plant, x, w_cmd, dt, dist=ZERO_DIST):
    """Classic RK4 of derivative()'s 13 rigid-body states, the rotor speeds at the
    stage times from eq 5's exact solution, then the quaternion renormalised."""
    p = plant.params
    c = [_clip(w, p.rotor_speed_min_rad_s, p.rotor_speed_max_rad_s) for w in w_cmd]
    Km = p.esc_gain_1_s
    if Km is None:
        w_a = w_b = w_c = c
    else:
        eh, ef = math.exp(-Km * dt / 2), math.exp(-Km * dt)
        w_a = list(x[13:17])
        w_b = [ci + (wi - ci) * eh for ci, wi in zip(c, w_a, strict=True)]
        w_c = [ci + (wi - ci) * ef for ci, wi in zip(c, w_a, strict=True)]

    def f(x13, w):
        return plant.derivative([*x13, *w], c, dist)[:13]

    x13 = list(x[:13])
    h = 0.5 * dt
    k1 = f(x13, w_a)
    k2 = f([xi + h * ki for xi, ki in zip(x13, k1, strict=True)], w_b)
    k3 = f([xi + h * ki for xi, ki in zip(x13, k2, strict=True)], w_b)
    k4 = f([xi + dt * ki for xi, ki in zip(x13, k3, strict=True)], w_c)
    s = dt / 6.0
    out = [
        xi + s * (a + 2.0 * b + 2.0 * cc + d)
        for xi, a, b, cc, d in zip(x13, k1, k2, k3, k4, strict=True)
    ]
    n = 1.0 / math.sqrt(out[6] * out[6] + out[7] * out[7] + out[8] * out[8] + out[9] * out[9])
    return [*out[:6], *(v * n for v in out[6:10]), *out[10:], *w_c]


@pytest.mark.parametrize("esc_gain", [50.0, None, 5.0])
@pytest.mark.parametrize("path", VEHICLES)
def test_plant_step_is_rk4_of_derivative(path, esc_gain):
    plant = QuadrotorPlant(
        dataclasses.replace(load_config(path, VehicleParams), esc_gain_1_s=esc_gain)
    )
    rng = random.Random(11)
    for i in range(400):
        x = [rng.uniform(-50, 50) for _ in range(6)]
        x += quat_normalize(tuple(rng.gauss(0, 1) for _ in range(4)))
        x += [rng.uniform(-8, 8) for _ in range(3)] + [rng.uniform(0, 900) for _ in range(4)]
        w = [rng.uniform(-100, 1100) for _ in range(4)]  # some beyond the rotor limits
        dt = rng.choice([1e-3, 1e-3, 5e-4, 0.01])  # a changed dt renews the cached ESC factors
        if i % 3 == 0:
            got, want = plant.step(x, w, dt), rk4_of_derivative(plant, x, w, dt)
        else:
            dist = tuple(rng.uniform(-3, 3) for _ in range(6))
            got, want = plant.step(x, w, dt, dist), rk4_of_derivative(plant, x, w, dt, dist)
        # the inlined step does the same float operations in the same order
        assert got == want, max(abs(a - b) for a, b in zip(got, want, strict=True))


def plain_disturbance_sum(specs, gm_state, rng, t, dt):
    """The profiles of DisturbanceSpec, evaluated from their definitions at t."""
    out = [0.0] * 6
    for spec, gm in zip(specs, gm_state, strict=True):
        vec = (*spec.accel_m_s2, *spec.torque_N_m)
        active = t >= spec.start_s and (spec.end_s is None or t < spec.end_s)
        if spec.kind == "gauss_markov":
            a = math.exp(-dt / spec.correlation_time_s)
            k = math.sqrt(max(1.0 - a * a, 0.0))
            for i in range(6):
                if vec[i]:
                    gm[i] = a * gm[i] + vec[i] * k * rng.gauss(0.0, 1.0)
            if active:
                out = [o + g for o, g in zip(out, gm, strict=True)]
        elif active:
            if spec.kind == "sine":
                arg = 2.0 * math.pi * spec.frequency_hz * (t - spec.start_s) + spec.phase_rad
                f = math.sin(arg)
            else:
                f = 1.0
            out = [o + f * v for o, v in zip(out, vec, strict=True)]
    return tuple(out)


STEP = DisturbanceSpec(kind="step", accel_m_s2=(1.0, 0.0, 0.0), start_s=4.0)
PULSE = DisturbanceSpec(
    kind="step", accel_m_s2=(-0.3, 0.7, 0.0), torque_N_m=(0.0, 0.01, 0.0), start_s=2.5, end_s=6.0
)
CONSTANT = DisturbanceSpec(kind="constant", torque_N_m=(0.0, 0.0, 0.02), end_s=5.0)
SINE = DisturbanceSpec(kind="sine", accel_m_s2=(0.0, 2.0, 0.0), frequency_hz=1.5, start_s=1.0)
GAUSS_MARKOV = DisturbanceSpec(
    kind="gauss_markov", accel_m_s2=(0.5, 0.0, 0.2), correlation_time_s=0.05, start_s=0.5
)


@pytest.mark.parametrize(
    "specs",
    [
        [],
        [STEP],
        [STEP, PULSE, CONSTANT],
        [PULSE, SINE],
        [GAUSS_MARKOV, STEP],
        [SINE, GAUSS_MARKOV],
    ],
    ids=["none", "step", "steps_and_constant", "with_sine", "with_gauss_markov", "sine_gm"],
)
def test_disturbances_match_profile_definitions(specs):
    """Also at times that go backwards or land exactly on a start or end, where a
    stale cached sum would show."""
    d = Disturbances(specs, random.Random(3))
    rng_ref, gm_ref, t_last = random.Random(3), [[0.0] * 6 for _ in specs], 0.0
    times = random.Random(4)
    edges = [0.0, 0.5, 1.0, 2.5, 4.0, 5.0, 6.0]
    for k in range(6000):
        u = times.random()
        t = k * 1e-3 if u < 0.7 else times.choice(edges) if u < 0.85 else times.uniform(0, 8)
        want = plain_disturbance_sum(specs, gm_ref, rng_ref, t, max(t - t_last, 0.0))
        t_last = t
        assert d.sample(t) == want, t
    assert d._rng.random() == rng_ref.random()  # the same number of draws


def _distinct_gains():
    """Different gains on each axis, so that an axis reading another's gain shows."""
    return dataclasses.replace(
        GAINS,
        attitude_p_1_s=Vec3Gains(6.5, 5.0, 2.8),
        max_rate_rad_s=Vec3Gains(3.8, 3.0, 2.0),
        rate_p_1_s=Vec3Gains(20.0, 15.0, 8.0),
        rate_i_1_s2=Vec3Gains(10.0, 7.0, 4.0),
        rate_d=Vec3Gains(0.3, 0.2, 0.1),
    )


def test_rate_control_is_one_scalar_pid_per_axis():
    gains, params = _distinct_gains(), load_config(VEHICLES[1], VehicleParams)
    rc = RateControl(gains, params)
    J = params.inertia_kg_m2
    axes = [
        (gains.rate_p_1_s.x, gains.rate_i_1_s2.x, gains.rate_d.x, J.x),
        (gains.rate_p_1_s.y, gains.rate_i_1_s2.y, gains.rate_d.y, J.y),
        (gains.rate_p_1_s.z, gains.rate_i_1_s2.z, gains.rate_d.z, J.z),
    ]
    lim = gains.rate_integral_limit_rad_s2
    integ, prev = [0.0, 0.0, 0.0], None
    rng = random.Random(5)
    for _ in range(3000):
        om = tuple(rng.uniform(-4, 4) for _ in range(3))
        om_sp = tuple(rng.uniform(-4, 4) for _ in range(3))
        dt = rng.choice([1e-3, 4e-3, 0.0])
        sat, landed = rng.random() < 0.2, rng.random() < 0.05
        want = []
        for i, (kp, ki, kd, Ji) in enumerate(axes):
            e = om_sp[i] - om[i]
            if landed:
                integ[i] = 0.0
            elif not sat:
                integ[i] = _clip(integ[i] + ki * e * dt, -lim, lim)
            d_om = om[i] - (om if prev is None else prev)[i]
            want.append(Ji * (kp * e + integ[i] - kd * d_om * (1.0 / dt if dt > 0.0 else 0.0)))
        prev = om
        assert rc.update(om, om_sp, dt, sat, landed) == tuple(want)
        assert rc.integral == integ


def test_attitude_control_is_one_p_per_axis():
    gains = _distinct_gains()
    att = AttitudeControl(gains)
    k = (gains.attitude_p_1_s.x, gains.attitude_p_1_s.y, gains.attitude_p_1_s.z)
    r = (gains.max_rate_rad_s.x, gains.max_rate_rad_s.y, gains.max_rate_rad_s.z)
    rng = random.Random(6)
    for _ in range(3000):
        q = quat_normalize(tuple(rng.gauss(0, 1) for _ in range(4)))
        q_sp = quat_normalize(tuple(rng.gauss(0, 1) for _ in range(4)))
        ff = rng.choice([0.0, rng.uniform(-3, 3)])
        qe = quat_mul(quat_conj(q), q_sp)
        s = 2.0 if qe[0] >= 0.0 else -2.0
        want = [s * qe[i + 1] * k[i] for i in range(3)]
        want[2] += ff
        assert att.update(q, q_sp, ff) == tuple(_clip(want[i], -r[i], r[i]) for i in range(3))
