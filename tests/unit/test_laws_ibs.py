"""IBS's steps 1-2 (eqs 9-22) held against the paper, equation by equation.

From consecutive steps the test computes what the paper says: x1d-dot and
v1-dot by the documented backward differences (psi_d-dot analytic), z1 = x1d -
x1 (yaw wrapped), v1 = g0^-1 (Lambda1 xi1 + x1d-dot + A1 z1) with eq 3's g0
inverted numerically, and the moments of eq 22 with -f1 from Euler's equations
and the rotors' angular momentum (tests/paper_equations.py, independent of the
code's c_f coefficients). Eq 22's shared -f1 / g1^-1 part is the same for
IBS-CF (common.RotationalModel); the gyroscopic and inertia-coupling terms are
also checked alone, from first principles.
"""

from __future__ import annotations

import math
import random

import numpy as np
import pytest

from offboard.controllers import VehicleState, load_controller_params, make_controller
from offboard.reference import RefSample, make_trajectory
from quadcore.airframe import VehicleParams
from quadcore.config import load_config
from quadcore.scenario import load_scenario
from tests.paper_equations import g0, torque_for, wrap

VEHICLE = load_config("configs/vehicle/paper_plus.yaml", VehicleParams)
PARAMS = {k: load_controller_params(f"configs/controller/{k}.yaml") for k in ("ibs", "ibs_cf")}
G = PARAMS["ibs"].gains
L1, A1, A2 = (np.array(v) for v in (G.Lambda1_1_s2, G.A1_1_s, G.A2_1_s))
INERTIA = (VEHICLE.inertia_kg_m2.x, VEHICLE.inertia_kg_m2.y, VEHICLE.inertia_kg_m2.z)
IPZ = VEHICLE.rotor_inertia_kg_m2
DT = 1 / 250


def flight(n: int = 40, seed: int = 3):
    """(state, reference, output) of n IBS steps on the helix from tilted, rotating,
    off-reference states, a yaw reference that turns, and Omega_T != 0."""
    traj = make_trajectory(load_scenario("configs/scenario/paper_helix.yaml").reference)
    ctrl = make_controller(VEHICLE, PARAMS["ibs"])
    rng = random.Random(seed)
    out = []
    for k in range(n):
        ref = traj.sample(k * DT)._replace(yaw_rad=0.5 * math.sin(2.0 * k * DT),
                                           yaw_rate_rad_s=math.cos(2.0 * k * DT))  # fmt: skip
        x = VehicleState(
            tuple(p + rng.uniform(-0.3, 0.3) for p in ref.pos_enu),
            tuple(rng.uniform(-0.5, 0.5) for _ in range(3)),
            (rng.uniform(-0.25, 0.25), rng.uniform(-0.25, 0.25), rng.uniform(-0.8, 0.8)),
            tuple(rng.uniform(-1.0, 1.0) for _ in range(3)),
            rng.uniform(-300.0, 300.0),
        )
        out.append((x, ref, ctrl.step(x, ref, DT)))
    return out


FLIGHT = flight()


def test_eqs_10_13_17_22_from_consecutive_steps():
    """Every step after the first: the paper's v1 and v2 from the step's inputs."""
    for (_xa, _ra, a), (x, ref, b), (_xc, _rc, _c) in zip(
        FLIGHT, FLIGHT[1:], FLIGHT[2:], strict=False
    ):
        phi, theta, _ = x.euler_rad
        x1d = np.array(b.x1d_rad)
        dx1d = np.array([(b.x1d_rad[0] - a.x1d_rad[0]) / DT, (b.x1d_rad[1] - a.x1d_rad[1]) / DT,
                         ref.yaw_rate_rad_s])  # fmt: skip
        z1 = np.array(
            [x1d[0] - x.euler_rad[0], x1d[1] - x.euler_rad[1], wrap(x1d[2] - x.euler_rad[2])]
        )
        assert b.diag["z1"] == pytest.approx(z1, abs=1e-12)  # eq 10
        v1 = np.linalg.solve(g0(phi, theta), L1 * np.array(b.diag["xi1"]) + dx1d + A1 * z1)
        assert b.diag["v1"] == pytest.approx(v1, rel=1e-9, abs=1e-12)  # eq 13
        z2 = v1 - np.array(x.omega_flu)  # eq 17
        dv1 = (v1 - np.array(a.diag["v1"])) / DT
        alpha = g0(phi, theta).T @ z1 + dv1 + A2 * z2
        tau = torque_for(INERTIA, IPZ, x.rotor_speed_sum_rad_s, x.omega_flu, alpha)
        assert b.U[1:] == pytest.approx(tau, rel=1e-8, abs=1e-10)  # eq 22


def test_eq10_xi1_is_the_rectangle_rule_integral_of_z1():
    for (_x, _r, a), (_x2, _r2, b) in zip(FLIGHT, FLIGHT[1:], strict=False):
        lim = PARAMS["ibs"].limits.attitude_integral_max_rad_s
        want = np.clip(np.array(a.diag["xi1"]) + np.array(a.diag["z1"]) * DT, -lim, lim)
        assert b.diag["xi1"] == pytest.approx(want, abs=1e-13)
    assert max(abs(v) for v in FLIGHT[-1][2].diag["xi1"]) > 1e-3


@pytest.mark.parametrize("kind", ["ibs", "ibs_cf"])
def test_gyroscopic_torque_is_cancelled_with_the_sign_of_first_principles(kind):
    """Rotor angular momentum h = I_pz Omega_T along +z_body (CCW positive): the
    body feels -omega x h = (-q h, +p h, 0). The moment law (eq 22/53, -f1) must
    add +omega x h: changing only Omega_T changes U2 by +I_pz q dOmega and U3 by
    -I_pz p dOmega, nothing else."""
    ref = RefSample((0.0, 0.0, 2.0), (0.0, 0.0, 0.0), (0.0, 0.0, 0.0), 0.0, 0.0)
    p, q = 0.7, -0.4
    outs = []
    for omega_T in (0.0, 250.0):
        ctrl = make_controller(VEHICLE, PARAMS[kind])
        x = VehicleState((0.1, 0.0, 2.0), (0.0, 0.0, 0.0), (0.05, -0.03, 0.0), (p, q, 0.2), omega_T)
        outs.append(ctrl.step(x, ref, DT).U)
    dU = np.array(outs[1]) - np.array(outs[0])
    want = np.cross((p, q, 0.2), (0.0, 0.0, IPZ * 250.0))  # omega x h
    assert dU[0] == 0.0
    assert dU[1:] == pytest.approx(want, rel=1e-9, abs=1e-15)


@pytest.mark.parametrize("kind", ["ibs", "ibs_cf"])
def test_inertia_coupling_is_cancelled_as_eulers_equations_say(kind):
    """Level and on the reference at the first step, the law reduces to
    tau = I A2 (0 - omega) + omega x (I omega): the rate error term plus the
    inertia coupling of Euler's equations, which the moments must cancel."""
    ref = RefSample((0.0, 0.0, 2.0), (0.0, 0.0, 0.0), (0.0, 0.0, 0.0), 0.0, 0.0)
    x = VehicleState((0.0, 0.0, 2.0), (0.0, 0.0, 0.0), (0.0, 0.0, 0.0), (2.0, -1.5, 1.2), 0.0)
    ctrl = make_controller(VEHICLE, PARAMS[kind])
    out = ctrl.step(x, ref, DT)
    # level, on the reference, first step: z1 = 0, v1 = 0 (IBS-CF: v1f = v1 = 0),
    # derivatives zero, eps = 0: the law reduces to tau = I A2 (-omega) + omega x I omega
    J = np.diag(INERTIA)
    w = np.array(x.omega_flu)
    want = J @ (A2 * -w) + np.cross(w, J @ w)
    assert out.diag["z1"] == pytest.approx((0.0, 0.0, 0.0), abs=1e-12)
    assert out.U[1:] == pytest.approx(want, rel=1e-9)
    assert np.abs(np.cross(w, J @ w)).max() > 1e-3  # the coupling is not negligible here


def test_yaw_error_across_pi_is_the_short_way():
    """psi = +179 deg, psi_d = -179 deg: z1's yaw is +2 deg, and the yaw moment
    turns the vehicle towards +psi (through 180 deg), not 358 deg the other way."""
    ctrl = make_controller(VEHICLE, PARAMS["ibs"])
    ref = RefSample((0.0, 0.0, 2.0), (0.0, 0.0, 0.0), (0.0, 0.0, 0.0), math.radians(-179.0), 0.0)
    x = VehicleState((0.0, 0.0, 2.0), (0.0, 0.0, 0.0), (0.0, 0.0, math.radians(179.0)),
                     (0.0, 0.0, 0.0), 0.0)  # fmt: skip
    out = ctrl.step(x, ref, DT)
    assert out.diag["z1"][2] == pytest.approx(math.radians(2.0), abs=1e-12)
    assert out.U[3] > 0.0


@pytest.mark.parametrize("kind", ["ibs", "ibs_cf"])
@pytest.mark.parametrize("theta", [math.pi / 2 - 1e-9, -(math.pi / 2 - 1e-9)])
def test_moments_stay_bounded_at_90_degrees_pitch(kind, theta):
    """ERRATA 10: g0's tan(theta) and 1/cos(theta) are evaluated at most at
    g0_pitch_max, so near theta = +-90 deg the first step's moments obey the bound
    that clamp implies, derived from eq 22 (eq 53 is the same at the first step:
    eps = 0, alpha2 = 0, v1f = v1):
    |U_i| <= |(w x I w)_i| + I_i (G max|z1| + A2_i (2 max|A1 z1| + |w_i|)),
    G = 1 + tan(pm) + 1/cos(pm) bounding a column of g0, 2 bounding a row of g0^-1."""
    params = PARAMS[kind]
    pm, tilt = params.limits.g0_pitch_max_rad, params.limits.tilt_max_rad
    ref = RefSample((0.0, 0.0, 2.0), (0.0, 0.0, 0.0), (0.0, 0.0, 0.0), 0.0, 0.0)
    euler, w = (0.3, theta, 0.4), np.array([0.5, -0.2, 0.3])
    out = make_controller(VEHICLE, params).step(
        VehicleState((0.0, 0.0, 2.0), (0.0, 0.0, 0.0), euler, tuple(w), 0.0), ref, DT
    )
    z1_max = tilt + max(abs(e) for e in euler)  # |x1d_i| <= tilt_max, psi_d = 0
    G = 1.0 + math.tan(pm) + 1.0 / math.cos(pm)
    J = np.array(INERTIA)
    bound = np.abs(np.cross(w, J * w)) + J * (G * z1_max + A2 * (2 * A1.max() * z1_max + np.abs(w)))
    assert all(math.isfinite(u) for u in out.U) and not out.fault
    assert np.all(np.abs(out.U[1:]) <= bound), (out.U, bound)
