"""Steps 3-4 (eqs 25-40), shared by IBS and IBS-CF, held against the paper.

The acceleration the law asks of the thrust vector is, from eqs 32-37,
x4-dot = z3 + v3-dot + A4 z4. The test takes v3-dot not from eq 40 but by
differentiating eq 28's v3 numerically along the motion (x3 moving with x4,
xi2 with z3, the reference with its analytic samples): eq 40 is what that
derivative must be, whatever way it is written. Then eq 1 run forward with
the law's U1 and desired attitude must give that acceleration: the z row with
the current tilt (ERRATA 2), the horizontal rows with the desired angles at the
current yaw. States are chosen so that no domain clamp is active (asserted).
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
from tests.paper_equations import rotation_zyx

VEHICLE = load_config("configs/vehicle/paper_plus.yaml", VehicleParams)
KINDS = ["ibs", "ibs_cf"]
PARAMS = {k: load_controller_params(f"configs/controller/{k}.yaml") for k in KINDS}
DT = 1 / 250
TRAJ = make_trajectory(load_scenario("configs/scenario/paper_helix.yaml").reference)
M, GRAV = VEHICLE.mass_kg, VEHICLE.gravity_m_s2


def v3_of(gains, xi2, x3d, dx3d, x3) -> np.ndarray:
    """Eq 28 with eq 25's z3: v3 = Lambda2 xi2 + x3d-dot + A3 (x3d - x3)."""
    L2, A3 = np.array(gains.Lambda2_1_s2), np.array(gains.A3_1_s)
    return L2 * xi2 + np.asarray(dx3d) + A3 * (np.asarray(x3d) - x3)


def demanded_acceleration(gains, xi2, x3, x4, t, h=1e-4) -> np.ndarray:
    """x4-dot = z3 + v3-dot + A4 z4 (eqs 32-37), v3-dot by a central difference."""
    r0, rp, rm = TRAJ.sample(t), TRAJ.sample(t + h), TRAJ.sample(t - h)
    z3 = np.asarray(r0.pos_enu) - x3
    v3 = v3_of(gains, xi2, r0.pos_enu, r0.vel_enu, x3)
    # along the motion: x3(t +- h) = x3 +- h x4, xi2(t +- h) = xi2 +- h z3(t) (+ O(h^2),
    # which the central difference cancels)
    vp = v3_of(gains, xi2 + h * z3, rp.pos_enu, rp.vel_enu, x3 + h * x4)
    vm = v3_of(gains, xi2 - h * z3, rm.pos_enu, rm.vel_enu, x3 - h * x4)
    dv3 = (vp - vm) / (2.0 * h)
    z4 = v3 - x4
    return z3 + dv3 + np.array(gains.A4_1_s) * z4


def cases(n: int = 30, seed: int = 11):
    rng = random.Random(seed)
    for _ in range(n):
        t = rng.uniform(0.0, 20.0)
        ref = TRAJ.sample(t)
        x3 = np.array(ref.pos_enu) + [rng.uniform(-0.15, 0.15) for _ in range(3)]
        x4 = np.array(ref.vel_enu) + [rng.uniform(-0.25, 0.25) for _ in range(3)]
        euler = (rng.uniform(-0.3, 0.3), rng.uniform(-0.3, 0.3), rng.uniform(-3.0, 3.0))
        yield t, ref, x3, x4, euler


@pytest.mark.parametrize("kind", KINDS)
def test_eqs_28_to_40_acceleration_and_eq_1_thrust_vector(kind):
    params = PARAMS[kind]
    lim = params.limits
    big_phi = 0
    for t, ref, x3, x4, euler in cases():
        ctrl = make_controller(VEHICLE, params)
        xi2 = np.array([0.1, -0.1, 0.05])
        ctrl.translational.xi2 = tuple(xi2)
        # the yaw reference is the vehicle's yaw: the horizontal block must rotate
        # by the current yaw (the paper's R(psi)); psi_d only enters step 1
        ref = ref._replace(yaw_rad=euler[2])
        x = VehicleState(tuple(x3), tuple(x4), euler, (0.0, 0.0, 0.0), 0.0)
        out = ctrl.step(x, ref, DT)
        want = demanded_acceleration(params.gains, xi2, x3, x4, t)
        assert out.diag["a_cmd"] == pytest.approx(want, abs=1e-6)
        U1 = out.U[0]
        phi_d, theta_d, _ = out.x1d_rad
        assert lim.thrust_min_N < U1 < lim.thrust_max_N
        assert max(abs(phi_d), abs(theta_d)) < lim.tilt_max_rad - 1e-3
        # eq 37 z row with the current attitude: c_phi c_theta U1 / m - g = a_z
        assert math.cos(euler[0]) * math.cos(euler[1]) * U1 / M - GRAV == pytest.approx(
            want[2], abs=1e-9
        )
        # eq 1 with the desired roll and pitch at the current yaw: the horizontal rows
        acc = rotation_zyx(phi_d, theta_d, euler[2]) @ np.array([0.0, 0.0, U1 / M])
        assert acc[:2] == pytest.approx(want[:2], abs=1e-9)
        big_phi += abs(phi_d) > 0.1
    assert big_phi >= 5  # the eq 39 coupling (theta_d through c_phi_d) was exercised


@pytest.mark.parametrize("kind", KINDS)
def test_eq25_xi2_is_the_rectangle_rule_integral_of_z3(kind):
    ctrl = make_controller(VEHICLE, PARAMS[kind])
    xi2 = np.zeros(3)
    for _t, ref, x3, x4, euler in cases(10):
        out = ctrl.step(VehicleState(tuple(x3), tuple(x4), euler, (0.0, 0.0, 0.0), 0.0), ref, DT)
        xi2 = xi2 + (np.array(ref.pos_enu) - x3) * DT
        assert out.diag["xi2"] == pytest.approx(xi2, abs=1e-13)
    assert np.abs(xi2).max() > 1e-3


@pytest.mark.parametrize("kind", KINDS)
def test_integrals_are_clamped_at_their_limits(kind):
    """A position error of 3 m and a roll error held for 8 s would integrate to
    24 m s and about 2.4 rad s: both integrals stop at their configured limits."""
    params = PARAMS[kind]
    lim = params.limits
    ctrl = make_controller(VEHICLE, params)
    ref = RefSample((0.0, 0.0, 2.0), (0.0, 0.0, 0.0), (0.0, 0.0, 0.0), 0.0, 0.0)
    x = VehicleState((0.0, 0.0, 5.0), (0.0, 0.0, 0.0), (0.3, 0.0, 0.0), (0.0, 0.0, 0.0), 0.0)
    for _ in range(round(8.0 / DT)):
        out = ctrl.step(x, ref, DT)
    assert out.diag["xi2"][2] == pytest.approx(-lim.position_integral_max_m_s, abs=1e-12)
    assert out.diag["xi1"][0] == pytest.approx(-lim.attitude_integral_max_rad_s, abs=1e-12)
