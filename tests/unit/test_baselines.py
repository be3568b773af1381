"""The SE(3) (Lee 2010) and PX4-cascade baselines: each key term's sign and size against
the equation it implements, the paper scenario in process with tracking bounds, and
every airframe x controller pair of the library on a short scenario."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from offboard.config import airframe_controller_config
from offboard.controllers import BUILTINS, VehicleState, load_params
from offboard.controllers.px4_cascade import PX4CascadeController
from offboard.controllers.se3 import SE3Controller
from offboard.reference.trajectories import RefSample
from quadcore.airframe import VehicleParams
from quadcore.config import load_config
from quadcore.scenario import load_scenario
from quadcore.wire.scales import WireScales
from tools.closed_loop import run_closed_loop

VEHICLE = load_config("configs/vehicle/px4_quad_x.yaml", VehicleParams)
M, G = VEHICLE.mass_kg, VEHICLE.gravity_m_s2
I = VEHICLE.inertia_kg_m2
DT = 1.0 / 250.0
REF = RefSample((0.0, 0.0, 1.0), (0.0, 0.0, 0.0), (0.0, 0.0, 0.0), 0.0, 0.0)
AIRFRAMES = ("paper_plus", "px4_quad_x", "x500", "crazyflie")


def state(pos=(0.0, 0.0, 1.0), vel=(0.0, 0.0, 0.0), eul=(0.0, 0.0, 0.0), om=(0.0, 0.0, 0.0)):
    return VehicleState(pos, vel, eul, om, 0.0)


def se3():
    return SE3Controller(VEHICLE, load_params(SE3Controller, None))


def px4():
    c = PX4CascadeController(VEHICLE, load_params(PX4CascadeController, None))
    c.prepare(DT)
    return c


# ------------------------------------------------------------------ SE(3)
def test_se3_hovers_on_the_reference_with_the_weight_and_nothing_else():
    out = se3().step(state(), REF, DT)
    assert out.U == pytest.approx((M * G, 0.0, 0.0, 0.0), abs=1e-12)
    assert out.x1d_rad == pytest.approx((0.0, 0.0, 0.0), abs=1e-12)
    assert out.rates_cmd_flu == pytest.approx((0.0, 0.0, 0.0), abs=1e-12)


def test_se3_position_and_velocity_errors_tilt_the_thrust_back():
    g = se3().params.gains
    # +x of the reference: F_x = -m kx e_x -> thrust tilted to -x (pitch down, FLU)
    out = se3().step(state(pos=(0.1, 0.0, 1.0)), REF, DT)
    assert out.x1d_rad[1] == pytest.approx(math.atan2(-g.kx_1_s2[0] * 0.1, G), abs=1e-12)
    # +y of it: thrust tilted to -y, which is a positive roll in FLU
    out = se3().step(state(pos=(0.0, 0.1, 1.0)), REF, DT)
    assert out.x1d_rad[0] == pytest.approx(math.atan2(g.kx_1_s2[1] * 0.1, G), abs=1e-12)
    # moving +x: -kv e_v; a reference acceleration is fed forward (+ m x_d-ddot)
    out = se3().step(state(vel=(0.2, 0.0, 0.0)), REF, DT)
    assert out.x1d_rad[1] == pytest.approx(math.atan2(-g.kv_1_s[0] * 0.2, G), abs=1e-12)
    acc = RefSample((0.0, 0.0, 1.0), (0.0, 0.0, 0.0), (1.0, 0.0, 0.0), 0.0, 0.0)
    assert se3().step(state(), acc, DT).x1d_rad[1] == pytest.approx(math.atan2(1.0, G), abs=1e-12)
    # below the reference: f = (m g + m kx e) . R e3
    out = se3().step(state(pos=(0.0, 0.0, 0.9)), REF, DT)
    assert out.U[0] == pytest.approx(M * (G + g.kx_1_s2[2] * 0.1), rel=1e-12)


def test_se3_thrust_is_the_desired_force_projected_on_the_body_axis():
    out = se3().step(state(eul=(0.1, 0.0, 0.0)), REF, DT)  # eq 12: f = F_d . R e3
    assert out.U[0] == pytest.approx(M * G * math.cos(0.1), rel=1e-12)


def test_se3_attitude_error_and_damping_give_eq_13s_moments():
    g = se3().params.gains
    # pure roll phi: e_R = (sin phi, 0, 0) (eq 10), M = -J kR e_R
    out = se3().step(state(eul=(0.1, 0.0, 0.0)), REF, DT)
    assert out.U[1] == pytest.approx(-I.x * g.kR_1_s2[0] * math.sin(0.1), rel=1e-9)
    assert out.rates_cmd_flu[0] == pytest.approx(
        -g.kR_1_s2[0] / g.kOmega_1_s[0] * math.sin(0.1), rel=1e-9
    )
    # pure yaw psi against psi_d = 0: e_R = (0, 0, sin psi)
    out = se3().step(state(eul=(0.0, 0.0, 0.2)), REF, DT)
    assert out.U[3] == pytest.approx(-I.z * g.kR_1_s2[2] * math.sin(0.2), rel=1e-9)
    # body rate on the reference attitude: -J kOmega e_Omega + Omega x J Omega
    om = (0.3, 0.4, 0.0)
    out = se3().step(state(om=om), REF, DT)
    assert out.U[1] == pytest.approx(-I.x * g.kOmega_1_s[0] * 0.3, rel=1e-9)
    assert out.U[2] == pytest.approx(-I.y * g.kOmega_1_s[1] * 0.4, rel=1e-9)
    assert out.U[3] == pytest.approx(0.3 * 0.4 * (I.y - I.x), rel=1e-9)  # gyroscopic term


def test_se3_moments_match_eq_13_in_matrix_form_at_a_general_state():
    """Eq 13 written with numpy matrices (an independent transcription)."""
    c = se3()
    x = state(pos=(0.2, -0.1, 1.1), vel=(0.1, 0.2, -0.1), eul=(0.05, -0.08, 0.3),
              om=(0.2, -0.3, 0.1))  # fmt: skip
    ref = RefSample((0.0, 0.0, 1.0), (0.5, 0.0, 0.0), (0.0, 0.3, 0.0), 0.1, 0.2)
    out = c.step(x, ref, DT)
    from quadcore.rotations import rot_from_euler

    R = np.array(rot_from_euler(*x.euler_rad))
    Rd = np.array(rot_from_euler(*out.x1d_rad))
    J = np.diag([I.x, I.y, I.z])
    g = c.params.gains
    kR, kW = np.diag(g.kR_1_s2), np.diag(g.kOmega_1_s)
    E = Rd.T @ R - R.T @ Rd
    eR = 0.5 * np.array([E[2, 1], E[0, 2], E[1, 0]])
    Wd = Rd.T @ np.array([0.0, 0.0, ref.yaw_rate_rad_s])
    W = np.array(x.omega_flu)
    eW = W - R.T @ Rd @ Wd
    Mref = J @ (-kR @ eR - kW @ eW) + np.cross(W, J @ W) - J @ np.cross(W, R.T @ Rd @ Wd)
    assert out.U[1:] == pytest.approx(tuple(Mref), rel=1e-9, abs=1e-12)
    assert np.linalg.det(Rd) == pytest.approx(1.0) and np.allclose(Rd.T @ Rd, np.eye(3))


# ------------------------------------------------------------------ PX4 cascade
def test_px4_cascade_hovers_on_the_reference_with_the_weight_and_nothing_else():
    out = px4().step(state(), REF, DT)
    assert out.U == pytest.approx((M * G, 0.0, 0.0, 0.0), abs=1e-12)
    assert out.rates_cmd_flu == pytest.approx((0.0, 0.0, 0.0), abs=1e-12)


def test_px4_position_p_then_velocity_p_then_thrust_vector():
    p = px4().params
    out = px4().step(state(pos=(0.1, 0.0, 1.0)), REF, DT)
    ax = p.velocity.P_1_s[0] * (-p.position.P_1_s[0] * 0.1)  # vel_sp = -P e; acc = P_v e_v
    assert out.x1d_rad[1] == pytest.approx(math.atan2(ax, G), abs=1e-12)
    # U1 = m (a_z + g) / b3d_z, the thrust projected on the tilted body axis
    assert out.U[0] == pytest.approx(M * math.hypot(ax, G), rel=1e-12)
    out = px4().step(state(pos=(0.0, 0.0, 0.9)), REF, DT)
    az = p.velocity.P_1_s[2] * p.position.P_1_s[2] * 0.1
    assert out.U[0] == pytest.approx(M * (az + G), rel=1e-12)


def test_px4_velocity_pid_integrates_the_error_and_damps_the_acceleration():
    V = px4().params.velocity
    c = px4()  # the same velocity error twice: the integral adds I e dt
    c.step(state(vel=(-0.1, 0.0, 0.0)), REF, DT)
    out = c.step(state(vel=(-0.1, 0.0, 0.0)), REF, DT)
    ax = V.P_1_s[0] * 0.1 + V.I_1_s2[0] * 0.1 * DT
    assert out.x1d_rad[1] == pytest.approx(math.atan2(ax, G), abs=1e-12)
    c = px4()  # the velocity rises by 0.1 in one tick: -D vel_dot (low-passed)
    c.step(state(), REF, DT)
    out = c.step(state(vel=(0.1, 0.0, 0.0)), REF, DT)
    a = math.exp(-2.0 * math.pi * V.derivative_cutoff_hz * DT)
    ax = -V.P_1_s[0] * 0.1 - V.D[0] * (1.0 - a) * 0.1 / DT
    assert out.x1d_rad[1] == pytest.approx(math.atan2(ax, G), abs=1e-12)


def test_px4_attitude_p_on_quaternions_and_rate_p_to_torque():
    p = px4().params
    tq_rp = WireScales.from_vehicle(VEHICLE).torque_rp_max_N_m
    out = px4().step(state(eul=(0.1, 0.0, 0.0)), REF, DT)
    rate_x = 2.0 * -math.sin(0.05) * p.attitude.P_1_s[0]  # 2 imag(q^-1 qd) P
    assert out.rates_cmd_flu[0] == pytest.approx(rate_x, rel=1e-9)
    assert out.U[1] == pytest.approx(p.rate.P_s[0] * rate_x * tq_rp, rel=1e-9)


def test_px4_yaw_is_weighted_and_its_gain_compensated():
    p = px4().params
    yw, P = p.attitude.yaw_weight, p.attitude.P_1_s[2]
    out = px4().step(state(eul=(0.0, 0.0, 0.2)), REF, DT)  # yaw error -0.2, no tilt error
    assert out.rates_cmd_flu[2] == pytest.approx(2.0 * math.sin(-0.2 * yw / 2.0) * P / yw, rel=1e-9)
    # the reference yaw rate is fed forward about the world z axis (in body axes)
    turning = RefSample((0.0, 0.0, 1.0), (0.0,) * 3, (0.0,) * 3, 0.0, 0.5)
    out = px4().step(state(eul=(0.1, 0.0, 0.0)), turning, DT)
    ff = (0.0, 0.5 * math.sin(0.1), 0.5 * math.cos(0.1))  # R^T e3 psi_d-dot
    assert out.rates_cmd_flu[2] == pytest.approx(ff[2], rel=1e-9)
    assert out.rates_cmd_flu[1] == pytest.approx(ff[1], rel=1e-9)


def test_px4_rate_pid_integrates_the_error_and_damps_the_angular_acceleration():
    c = px4()
    Rg = c.params.rate
    tq_rp = WireScales.from_vehicle(VEHICLE).torque_rp_max_N_m
    x0 = state(eul=(0.0, 0.0, 0.0), om=(-0.2, 0.0, 0.0))  # rate error +0.2 on roll
    c.step(x0, REF, DT)
    x1 = state(eul=(0.0, 0.0, 0.0), om=(-0.1, 0.0, 0.0))  # the rate rose by 0.1 in one tick
    out = c.step(x1, REF, DT)
    a = math.exp(-2.0 * math.pi * Rg.derivative_cutoff_hz * DT)
    rate_dot = (1.0 - a) * 0.1 / DT  # low-passed backward difference
    i_fac = 1.0 - (0.2 / math.radians(400.0)) ** 2
    tq = Rg.P_s[0] * 0.1 + Rg.I[0] * i_fac * 0.2 * DT - Rg.D_s2[0] * rate_dot
    assert out.U[1] == pytest.approx(tq * tq_rp, rel=1e-9)


# ------------------------------------------------------------------ closed loop
@pytest.mark.slow
@pytest.mark.parametrize(
    ("name", "rmse_max", "err_max"), [("se3", 0.10, 0.30), ("px4_cascade", 0.35, 0.65)]
)
def test_baseline_flies_the_paper_scenario_in_process_within_bounds(name, rmse_max, err_max):
    """Measured (tools.compare_controllers): se3 0.078 / 0.216 m, px4_cascade 0.300 /
    0.546 m (RMSE / max); the bounds leave ~20 % and fail for a wrong sign or term."""
    sc = load_scenario("configs/scenario/paper_helix.yaml")
    log = run_closed_loop(VEHICLE, load_params(BUILTINS[name], None), sc)
    e = np.linalg.norm(log.pos_enu - log.ref_pos_enu, axis=1)
    assert not log.diverged
    assert np.sqrt(np.mean(e**2)) < rmse_max and e.max() < err_max


@pytest.mark.slow
def test_every_airframe_flies_every_controller_in_process():
    """configs/vehicle x the built-ins, each with the gains offboard would pick for the
    airframe (configs/controller_airframe or the normalised file), 5 s of the helix with
    the 4 s disturbance step, physics at 500 Hz (2 steps per control period) to halve
    the cost."""
    sc = dataclasses.replace(
        load_scenario("configs/scenario/paper_helix.yaml"), duration_s=5.0, physics_rate_hz=500.0
    )
    worst = {}
    for af in AIRFRAMES:
        path = f"configs/vehicle/{af}.yaml"
        veh = load_config(path, VehicleParams)
        for name, cls in BUILTINS.items():
            log = run_closed_loop(veh, load_params(cls, airframe_controller_config(path, name)), sc)
            e = np.linalg.norm(log.pos_enu - log.ref_pos_enu, axis=1)
            assert not log.diverged, (af, name)
            worst[(af, name)] = float(e[250:].max())  # after the first second's start error
    assert max(worst.values()) < 0.6, worst
    # the normalised gains are what makes the pairs alike: each controller's error is
    # within a factor 1.5 across the airframes
    for name in BUILTINS:
        errs = [worst[(af, name)] for af in AIRFRAMES]
        assert max(errs) < 1.5 * min(errs), (name, errs)


def test_the_comparison_tool_scores_each_controller_with_the_study_metrics(tmp_path):
    import json

    import yaml

    from tools.compare_controllers import main

    sc = yaml.safe_load(open("configs/scenario/paper_helix.yaml"))
    sc["duration_s"] = 1.0
    (tmp_path / "sc.yaml").write_text(yaml.safe_dump(sc))
    args = ["--controllers", "ibs_cf,se3", "--scenario", str(tmp_path / "sc.yaml")]
    assert main([*args, "--out", str(tmp_path / "out")]) == 0
    data = json.loads((tmp_path / "out" / "compare.json").read_text())
    md = (tmp_path / "out" / "compare.md").read_text()
    for name in ("ibs_cf", "se3"):
        m = data["in_process"][name]
        assert m["stable"] and 0.0 < m["rmse_3d_m"] < 0.3 and m["U1_rms_N"] > 20.0
        assert f"| {name} | {m['rmse_3d_m']:.4f} |" in md
    assert data["mavlink"] is None and "--controllers ibs_cf,se3" in data["command"]
