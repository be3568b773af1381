"""The study's metrics say what they are (tools/study_metrics.py), on logs whose
answers are known by construction, and the loop's divergence test checks the tilt."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from offboard.controllers import load_controller_params
from quadcore.airframe import VehicleParams
from quadcore.config import load_config
from quadcore.rotations import quat_from_euler
from quadcore.scenario import load_scenario
from sim_bridge.dynamics.plant import QuadrotorPlant
from tools.closed_loop import DIVERGED_TILT_RAD, RunLog, initial_state, run_closed_loop
from tools.study_metrics import SETTLED_ERR_M, STARTUP_S, metrics, peak_cmd_moment

VEHICLE = load_config("configs/vehicle/paper_plus.yaml", VehicleParams)
PAPER = load_scenario("configs/scenario/paper_helix.yaml")
HOVER = load_scenario("configs/scenario/hover.yaml")
RATE = 250.0


def synthetic(duration_s: float = 10.0, err_m: float = 0.1, diverged_at=None) -> RunLog:
    """A log with a constant 3D error err_m (along x), U2 = 1 N m commanded and
    0.5 N m applied throughout, a 4 N m commanded U3 spike after 4 s, the rotors
    saturated on every other tick, roll 10 deg and pitch 0 (tilt 10 deg)."""
    t = np.arange(0.0, duration_s, 1.0 / RATE)
    n = len(t)
    ref = np.zeros((n, 3))
    pos = ref.copy()
    pos[:, 0] = err_m
    U_cmd = np.zeros((n, 4))
    U_cmd[:, 1] = 1.0
    U_cmd[(t >= 4.0) & (t < 4.1), 2] = 4.0
    U_app = np.zeros((n, 4))
    U_app[:, 1] = 0.5
    eul = np.zeros((n, 3))
    eul[:, 0] = math.radians(10.0)
    return RunLog(
        t=t, pos_enu=pos, vel_enu=np.zeros((n, 3)), euler_rad=eul, omega_flu=np.zeros((n, 3)),
        ref_pos_enu=ref, ref_vel_enu=np.zeros((n, 3)), U_cmd=U_cmd, U_applied=U_app,
        x1d_rad=np.zeros((n, 3)), rotor_cmd_rad_s=np.zeros((n, 4)),
        rotor_saturated=np.arange(n) % 2 == 0, diverged=diverged_at is not None,
        diverged_at_s=diverged_at,
    )  # fmt: skip


def scenario(duration_s: float):
    return dataclasses.replace(PAPER, duration_s=duration_s)


def test_metrics_of_a_known_log():
    m = metrics(synthetic(), scenario(10.0))
    assert m["stable"] and m["rmse_3d_m"] == pytest.approx(0.1) and m["rmse_y_m"] == 0.0
    assert m["settled"] and m["final_max_err_m"] == pytest.approx(0.1)
    # efforts: integral of U2^2 + U3^2 over time; commanded vs applied
    spike = 4.0**2 * 0.1
    assert m["effort_cmd_U2U3_N2m2s"] == pytest.approx(10.0 * 1.0 + spike, rel=1e-2)
    assert m["effort_applied_U2U3_N2m2s"] == pytest.approx(10.0 * 0.25, rel=1e-3)
    after = 10.0 - STARTUP_S
    assert m["effort_applied_U2U3_after_startup_N2m2s"] == pytest.approx(after * 0.25, rel=1e-2)
    assert m["peak_cmd_U3_after_4s_Nm"] == 4.0 and m["peak_applied_U3_after_4s_Nm"] == 0.0
    assert m["peak_cmd_U2_after_4s_Nm"] == 1.0 and peak_cmd_moment(m) == 4.0
    assert m["saturated_time_share"] == pytest.approx(0.5, abs=1e-3)
    assert m["max_tilt_deg"] == pytest.approx(10.0)
    assert m["final_att_err_deg"] == pytest.approx(10.0)


def test_a_run_off_the_reference_at_the_end_is_stable_but_not_settled():
    m = metrics(synthetic(err_m=2 * SETTLED_ERR_M), scenario(10.0))
    assert m["stable"] and not m["settled"] and m["rmse_3d_m"] == pytest.approx(0.4)


def test_a_diverged_run_reports_no_tracking_or_effort_figures():
    m = metrics(synthetic(diverged_at=9.9), scenario(10.0))
    assert not m["stable"] and not m["settled"] and m["diverged_at_s"] == 9.9
    for key in ("rmse_3d_m", "rmse_x_m", "max_err_after_startup_m", "effort_cmd_U2U3_N2m2s",
                "effort_applied_U2U3_after_startup_N2m2s", "peak_cmd_U3_after_4s_Nm",
                "peak_cmd_U1_N", "final_max_err_m"):  # fmt: skip
        assert m[key] is None, key
    assert peak_cmd_moment(m) is None
    assert m["max_tilt_deg"] == pytest.approx(10.0)  # what it did is kept


@pytest.mark.parametrize("phi_deg, theta_deg, cut", [(0, 82, True), (82, 0, True),
                                                    (70, 70, True), (75, 0, False)])  # fmt: skip
def test_the_loop_cuts_a_run_whose_tilt_passes_the_limit(phi_deg, theta_deg, cut):
    """Tilt (roll and pitch together: arccos(cos phi cos theta)) beyond 80 deg is
    divergence; the first tick checks the start itself."""
    x0 = initial_state(QuadrotorPlant(VEHICLE), HOVER)
    x0[6:10] = quat_from_euler(math.radians(phi_deg), math.radians(theta_deg), 0.0)
    tilt = math.acos(math.cos(math.radians(phi_deg)) * math.cos(math.radians(theta_deg)))
    assert (tilt > DIVERGED_TILT_RAD) == cut
    params = load_controller_params("configs/controller/ibs_cf.yaml")
    log = run_closed_loop(VEHICLE, params, dataclasses.replace(HOVER, duration_s=0.02), x0=x0)
    assert (log.diverged_at_s == 0.0) == cut
