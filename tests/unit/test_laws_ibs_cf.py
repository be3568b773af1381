"""IBS-CF's steps 1-2 (eqs 41-53) held against the paper, equation by equation.

Each step's ``diag`` gives the controller's internal states (alpha1, alpha2,
v1f, eps, xi1~) and its intermediate signals. The tests recompute from them
and the measured state what the paper says they must be (tests/paper_equations.py:
eq 3's g0 and Euler's equations written out independently of the code), and
integrate the filters' ODEs (eqs 41, 43, 53) over one period with a fine RK4,
the inputs held as the controller holds them: a law that drops or flips a term,
or discretises a filter wrongly, differs by far more than the tolerances.
"""

from __future__ import annotations

import math
import random

import numpy as np
import pytest

from offboard.controllers import VehicleState, load_controller_params, make_controller
from offboard.reference import make_trajectory
from quadcore.airframe import VehicleParams
from quadcore.config import load_config
from quadcore.scenario import load_scenario
from tests.paper_equations import g0, rk4, torque_for, wrap

VEHICLE = load_config("configs/vehicle/paper_plus.yaml", VehicleParams)
PARAMS = load_controller_params("configs/controller/ibs_cf.yaml")
G = PARAMS.gains
L1, A1, A2 = (np.array(v) for v in (G.Lambda1_1_s2, G.A1_1_s, G.A2_1_s))
GAMMA = np.array(PARAMS.command_filter.Gamma_1_s)
F1 = np.array(PARAMS.tracking_differentiator.F1_1_s2)
F2 = np.array(PARAMS.tracking_differentiator.F2_1_s)
INERTIA = (VEHICLE.inertia_kg_m2.x, VEHICLE.inertia_kg_m2.y, VEHICLE.inertia_kg_m2.z)
DT = 1 / 250


def flight(n: int = 40, seed: int = 7):
    """n controller steps on the paper's helix from tilted, rotating, off-reference
    states with a non-zero signed rotor speed sum: (state, output) per step."""
    traj = make_trajectory(load_scenario("configs/scenario/paper_helix.yaml").reference)
    ctrl = make_controller(VEHICLE, PARAMS)
    rng = random.Random(seed)
    out = []
    for k in range(n):
        ref = traj.sample(k * DT)
        x = VehicleState(
            tuple(p + rng.uniform(-0.3, 0.3) for p in ref.pos_enu),
            tuple(rng.uniform(-0.5, 0.5) for _ in range(3)),
            (rng.uniform(-0.25, 0.25), rng.uniform(-0.25, 0.25), rng.uniform(-0.8, 0.8)),
            tuple(rng.uniform(-1.0, 1.0) for _ in range(3)),
            rng.uniform(-300.0, 300.0),
        )
        out.append((x, ctrl.step(x, ref, DT)))
    return out


FLIGHT = flight()


def z1_of(alpha1, euler) -> np.ndarray:
    """Eq 44: z1~ = x1f^d - x1 (yaw difference wrapped)."""
    return np.array([alpha1[0] - euler[0], alpha1[1] - euler[1], wrap(alpha1[2] - euler[2])])


def test_eq44_z1_is_the_filtered_attitude_error():
    for x, out in FLIGHT:
        assert out.diag["z1"] == pytest.approx(z1_of(out.diag["alpha1"], x.euler_rad), abs=1e-12)


def test_eq46_v1_from_the_filtered_derivative():
    """v1 = g0^-1 (Lambda1 xi1~ + alpha2 + A1 z1~), g0 inverted numerically."""
    for x, out in FLIGHT:
        d = out.diag
        rhs = L1 * np.array(d["xi1"]) + np.array(d["alpha2"]) + A1 * z1_of(d["alpha1"], x.euler_rad)
        v1 = np.linalg.solve(g0(x.euler_rad[0], x.euler_rad[1]), rhs)
        assert d["v1"] == pytest.approx(v1, rel=1e-9, abs=1e-12)


def test_eq48_z2_uses_the_filtered_command():
    for x, out in FLIGHT:
        z2 = np.array(out.diag["v1f"]) - np.array(x.omega_flu)
        assert out.diag["z2"] == pytest.approx(z2, abs=1e-12)
    # and the filtered command is not the raw one once the filter has lagged
    lag = max(
        abs(a - b) for _x, o in FLIGHT[5:] for a, b in zip(o.diag["v1"], o.diag["v1f"], strict=True)
    )
    assert lag > 1e-3


def test_eq50_53_moments_are_the_papers_v2():
    """U2..U4 = g1^-1 (-f1 + g0^T zbar1 + v1f-dot + A2 z2~) with zbar1 = z1~ - eps,
    v1f-dot = Gamma (v1 - v1f) (eq 41) and g1^-1 (-f1) from Euler's equations with
    the rotors' angular momentum (tests/paper_equations.torque_for)."""
    checked_eps = 0
    for x, out in FLIGHT:
        d = out.diag
        phi, theta, _ = x.euler_rad
        z1 = z1_of(d["alpha1"], x.euler_rad)
        zbar1 = z1 - np.array(d["eps"])  # eq 50
        v1 = np.array(d["v1"])
        v1f = np.array(d["v1f"])
        z2 = v1f - np.array(x.omega_flu)  # eq 48
        alpha = g0(phi, theta).T @ zbar1 + GAMMA * (v1 - v1f) + A2 * z2
        tau = torque_for(INERTIA, VEHICLE.rotor_inertia_kg_m2, x.rotor_speed_sum_rad_s,
                         x.omega_flu, alpha)  # fmt: skip
        assert out.U[1:] == pytest.approx(tau, rel=1e-9, abs=1e-12)
        checked_eps += max(abs(e) for e in d["eps"]) > 1e-4
    assert checked_eps > 20  # eps really was non-zero (the check would miss its sign)


def _consecutive():
    for (x0, o0), (_x1, o1) in zip(FLIGHT, FLIGHT[1:], strict=False):
        yield x0, o0.diag, o0.x1d_rad, o1.diag


def test_eq41_command_filter_solves_its_ode_over_a_period():
    """v1f(t_k+1) is eq 41's solution from v1f(t_k) with v1(t_k) held."""
    for _x, d0, _x1d, d1 in _consecutive():
        v1 = np.array(d0["v1"])
        want = rk4(lambda v, v1=v1: GAMMA * (v1 - v), d0["v1f"], DT)
        assert d1["v1f"] == pytest.approx(want, rel=1e-9, abs=1e-11)


def test_eq53_eps_solves_its_ode_over_a_period():
    """eps' = -Lambda1 xi1~ - A1 eps + g0 (v1 - v1f) (as printed, ERRATA 8), with
    xi1~, v1, v1f and the attitude of t_k held over the period."""
    for x, d0, _x1d, d1 in _consecutive():
        forcing = -L1 * np.array(d0["xi1"]) + g0(x.euler_rad[0], x.euler_rad[1]) @ (
            np.array(d0["v1"]) - np.array(d0["v1f"])
        )
        want = rk4(lambda e, w=forcing: -A1 * e + w, d0["eps"], DT)
        assert d1["eps"] == pytest.approx(want, rel=1e-9, abs=1e-11)


def test_eq43_tracking_differentiator_solves_its_ode_over_a_period():
    """alpha1' = alpha2, alpha2' = -F2 alpha2 - F1 (alpha1 - x1d), x1d(t_k) held (the
    yaw channel on the wrapped difference)."""
    for _x, d0, x1d, d1 in _consecutive():
        e0 = np.array(
            [d0["alpha1"][i] - x1d[i] for i in range(2)] + [wrap(d0["alpha1"][2] - x1d[2])]
        )

        def f(y):
            e, a2 = y[:3], y[3:]
            return np.concatenate([a2, -F2 * a2 - F1 * e])

        y = rk4(f, np.concatenate([e0, d0["alpha2"]]), DT, n=200)
        a1_want = [x1d[0] + y[0], x1d[1] + y[1], x1d[2] + y[2]]
        assert d1["alpha2"] == pytest.approx(y[3:], rel=1e-7, abs=1e-9)
        got = d1["alpha1"]
        assert [got[0], got[1], wrap(got[2] - a1_want[2])] == pytest.approx(
            [a1_want[0], a1_want[1], 0.0], abs=1e-9
        )


def test_eq44_xi1_is_the_rectangle_rule_integral_of_z1():
    for x, d0, _x1d, d1 in _consecutive():
        z1 = z1_of(d0["alpha1"], x.euler_rad)
        lim = PARAMS.limits.attitude_integral_max_rad_s
        want = np.clip(np.array(d0["xi1"]) + z1 * DT, -lim, lim)
        assert d1["xi1"] == pytest.approx(want, abs=1e-13)
    assert max(abs(v) for v in FLIGHT[-1][1].diag["xi1"]) > 1e-3  # it did integrate


def test_yaw_reference_across_pi_is_followed_the_short_way():
    """psi_d steps from +179 deg to -179 deg: 2 deg the short way. The filtered
    yaw and its rate stay those of a 2 deg step, not of a 358 deg one."""
    ctrl = make_controller(VEHICLE, PARAMS)
    ref_of = make_trajectory(load_scenario("configs/scenario/hover.yaml").reference).sample
    base = ref_of(0.0)
    x = VehicleState(base.pos_enu, (0.0, 0.0, 0.0), (0.0, 0.0, math.radians(179.0)),
                     (0.0, 0.0, 0.0), 0.0)  # fmt: skip
    ctrl.step(x, base._replace(yaw_rad=math.radians(179.0)), DT)
    step = math.radians(2.0)
    seen = []
    for _ in range(25):
        out = ctrl.step(x, base._replace(yaw_rad=math.radians(-179.0)), DT)
        seen.append(out.diag["alpha2"][2])
    # eq 43 per axis is linear, critically damped here (F2^2 = 4 F1, w_n = sqrt(F1)):
    # for an error step e0 the rate is alpha2(t) = -e0 w_n^2 t e^(-w_n t), whose peak
    # |e0| w_n / e is at t = 1 / w_n; e0 = -2 deg, so the rate is positive
    wn = math.sqrt(PARAMS.tracking_differentiator.F1_1_s2[2])
    assert PARAMS.tracking_differentiator.F2_1_s[2] == pytest.approx(2.0 * wn)
    peak = step * wn / math.e
    assert 0.9 * peak < max(seen) <= peak * (1.0 + 1e-9)
    assert min(seen) >= 0.0
    # after 25 periods (3 / w_n) the error is (1 + 3) e^-3 = 0.2 of the step
    assert abs(wrap(out.diag["alpha1"][2] - math.radians(-179.0))) < 0.25 * step
