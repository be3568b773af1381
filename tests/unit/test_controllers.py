"""IBS and IBS-CF: closed-loop convergence, total outputs, replay, domain limits."""

from __future__ import annotations

import dataclasses
import math
import random

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from offboard.controllers import VehicleState, load_controller_params, make_controller
from offboard.controllers.filters import lag_factor, lag_input_gain, td_transition
from offboard.reference import RefSample
from quadcore.airframe import VehicleParams
from quadcore.config import load_config
from quadcore.rotations import quat_from_euler
from quadcore.scenario import load_scenario
from sim_bridge.dynamics.plant import QuadrotorPlant
from tools.closed_loop import run_closed_loop

VEHICLE = load_config("configs/vehicle/paper_plus.yaml", VehicleParams)
KINDS = ["ibs", "ibs_cf"]
PARAMS = {k: load_controller_params(f"configs/controller/{k}.yaml") for k in KINDS}
DT = 1 / 250
HOVER_REF = RefSample((0.0, 0.0, 2.0), (0.0, 0.0, 0.0), (0.0, 0.0, 0.0), 0.0, 0.0)


def state(pos=(0.0, 0.0, 2.0), vel=(0.0, 0.0, 0.0), euler=(0.0, 0.0, 0.0), omega=(0.0, 0.0, 0.0)):
    return VehicleState(pos, vel, euler, omega, 0.0)


@pytest.mark.slow
@pytest.mark.parametrize("kind", KINDS)
@pytest.mark.parametrize("seed", [1, 2, 3])
def test_converges_from_perturbed_start(kind, seed):
    """From a random offset (1 m, 0.5 m/s, 0.3 rad, 1 rad/s), hover is regained."""
    scenario = load_scenario("configs/scenario/hover.yaml")
    plant = QuadrotorPlant(VEHICLE)
    rng = random.Random(seed)
    u = lambda a: rng.uniform(-a, a)  # noqa: E731
    x0 = plant.hover_state((u(1.0), u(1.0), 2.0 + u(1.0)))
    x0[3:6] = [u(0.5) for _ in range(3)]
    x0[6:10] = quat_from_euler(u(0.3), u(0.3), u(0.3))
    x0[10:13] = [u(1.0) for _ in range(3)]
    log = run_closed_loop(VEHICLE, PARAMS[kind], scenario, x0=x0)
    assert not log.diverged
    err = np.linalg.norm(log.pos_enu - log.ref_pos_enu, axis=1)
    assert err[0] > 0.2  # it really started off the reference
    # the rotors saturate at the start and the integrals wind up; they unwind
    # within the 10 s run
    late = log.t > 9.0
    assert err[late].max() < 0.03 and err[late].max() < 0.1 * err[0]
    assert np.abs(log.euler_rad[late]).max() < 0.01  # level, yaw back at 0


@pytest.mark.parametrize("kind", KINDS)
def test_on_reference_in_hover_commands_hover(kind):
    ctrl = make_controller(VEHICLE, PARAMS[kind])
    for _ in range(5):
        out = ctrl.step(state(), HOVER_REF, DT)
    assert out.U == pytest.approx((VEHICLE.mass_kg * VEHICLE.gravity_m_s2, 0, 0, 0), abs=1e-12)
    assert out.x1d_rad == pytest.approx((0, 0, 0), abs=1e-12)
    assert out.rotor_speeds_rad_s == pytest.approx([VEHICLE.hover_rotor_speed_rad_s] * 4)


finite = st.floats(allow_nan=False, allow_infinity=False)
vec3 = st.tuples(finite, finite, finite)


@pytest.mark.slow
@pytest.mark.parametrize("kind", KINDS)
@given(
    steps=st.lists(st.tuples(vec3, vec3, vec3, vec3, finite, vec3, vec3), min_size=1, max_size=4)
)
@settings(max_examples=150, deadline=None)
def test_no_nan_or_inf_for_any_finite_state(kind, steps):
    ctrl = make_controller(VEHICLE, PARAMS[kind])
    for pos, vel, eul, om, OT, rpos, rvel in steps:
        out = ctrl.step(
            VehicleState(pos, vel, eul, om, OT), RefSample(rpos, rvel, (0, 0, 0), 0.0, 0.0), DT
        )
        flat = [*out.U, *out.x1d_rad, *out.rates_cmd_flu, *out.rotor_speeds_rad_s]
        assert all(math.isfinite(v) for v in flat)
        lo, hi = VEHICLE.rotor_speed_min_rad_s, VEHICLE.rotor_speed_max_rad_s
        assert all(lo <= w <= hi for w in out.rotor_speeds_rad_s)


def _thrust_vector_acc(U1: float, phi: float, theta: float, psi: float) -> tuple[float, float]:
    """Eq 1's horizontal rows: the acceleration of thrust U1 at attitude (phi, theta, psi)
    per unit mass."""
    s, c = math.sin, math.cos
    return (
        (s(phi) * s(psi) + c(phi) * s(theta) * c(psi)) * U1,
        (-s(phi) * c(psi) + c(phi) * s(theta) * s(psi)) * U1,
    )


@pytest.mark.parametrize("kind", KINDS)
@given(
    pos=st.tuples(*[st.floats(-50.0, 50.0)] * 3),
    vel=st.tuples(*[st.floats(-5.0, 5.0)] * 3),
    eul=st.tuples(st.floats(-0.3, 0.3), st.floats(-0.3, 0.3), st.floats(-3.1, 3.1)),
    tilt_frac=st.tuples(st.floats(-0.95, 0.95), st.floats(-0.95, 0.95)),
    thrust_frac=st.floats(0.02, 0.98),
)
@settings(max_examples=100, deadline=None)
def test_thrust_vector_delivers_commanded_acceleration(kind, pos, vel, eul, tilt_frac, thrust_frac):
    """Eqs 37/39: with U1 and the desired attitude, eq 1 gives the acceleration the law
    asked for. Every example is inside the unclamped domain by construction: the
    vehicle is on the reference (so the law asks exactly the reference acceleration)
    and that acceleration is what eq 1 gives for a thrust and a tilt drawn inside
    their limits (the clamped case is tested below)."""
    lim, m, g = PARAMS[kind].limits, VEHICLE.mass_kg, VEHICLE.gravity_m_s2
    phi, theta, psi = eul
    phi_d, theta_d = (f * lim.tilt_max_rad for f in tilt_frac)
    U1_d = lim.thrust_min_N + thrust_frac * (lim.thrust_max_N - lim.thrust_min_N)
    ax, ay = (a / m for a in _thrust_vector_acc(U1_d, phi_d, theta_d, psi))
    # the z row uses the current attitude (ERRATA 2): c_phi c_theta U1 / m - g = a_z
    az = math.cos(phi) * math.cos(theta) * U1_d / m - g
    ctrl = make_controller(VEHICLE, PARAMS[kind])
    out = ctrl.step(state(pos, vel, eul), RefSample(pos, vel, (ax, ay, az), psi, 0.0), DT)
    assert out.diag["a_cmd"] == pytest.approx((ax, ay, az), abs=1e-9)
    # unclamped, so the law's thrust and tilt are the unique ones that deliver it
    assert out.U[0] == pytest.approx(U1_d, rel=1e-9)
    assert out.x1d_rad[:2] == pytest.approx((phi_d, theta_d), abs=1e-9)
    got = _thrust_vector_acc(out.U[0], out.x1d_rad[0], out.x1d_rad[1], psi)
    assert (got[0] / m, got[1] / m) == pytest.approx((ax, ay), abs=1e-9)
    assert math.cos(phi) * math.cos(theta) * out.U[0] / m - g == pytest.approx(az, abs=1e-9)


@pytest.mark.parametrize("kind", KINDS)
def test_a_target_to_the_east_pitches_nose_down_and_north_rolls_left_down(kind):
    """FLU conventions: +theta (nose down) accelerates +x, -phi accelerates +y (eq 1)."""
    ctrl = make_controller(VEHICLE, PARAMS[kind])
    east = ctrl.step(state(pos=(-1.0, 0.0, 2.0)), HOVER_REF, DT)
    assert east.x1d_rad[1] > 0.01 and abs(east.x1d_rad[0]) < 1e-9
    ctrl = make_controller(VEHICLE, PARAMS[kind])
    north = ctrl.step(state(pos=(0.0, -1.0, 2.0)), HOVER_REF, DT)
    assert north.x1d_rad[0] < -0.01 and abs(north.x1d_rad[1]) < 1e-9


@pytest.mark.parametrize("kind", KINDS)
def test_replay_gives_identical_outputs(kind):
    rng = np.random.default_rng(5)
    inputs = [
        (
            state(
                tuple(rng.normal(size=3)),
                tuple(rng.normal(size=3)),
                tuple(0.2 * rng.normal(size=3)),
                tuple(rng.normal(size=3)),
            ),
            HOVER_REF,
        )
        for _ in range(60)
    ]
    a = make_controller(VEHICLE, PARAMS[kind])
    outs_a = [a.step(s, r, DT) for s, r in inputs]
    b = make_controller(VEHICLE, PARAMS[kind])
    outs_b = [b.step(s, r, DT) for s, r in inputs]
    assert [o.U for o in outs_a] == [o.U for o in outs_b]
    # replay from a saved internal state (translational integral included)
    c = make_controller(VEHICLE, PARAMS[kind])
    for s, r in inputs[:30]:
        c.step(s, r, DT)
    saved = (c.state, c.translational.xi2)
    first = [c.step(s, r, DT).U for s, r in inputs[30:]]
    c.state, c.translational.xi2 = saved
    again = [c.step(s, r, DT).U for s, r in inputs[30:]]
    assert first == again == [o.U for o in outs_a[30:]]


@pytest.mark.parametrize("kind", KINDS)
def test_prepare_precomputes_the_period_and_changes_no_output(kind, monkeypatch):
    """prepare(dt) does before the loop what the first step would do (IBS-CF: the
    filters' exact discretisation), so the first tick in the loop is not slower."""
    x = state((0.3, -0.2, 1.8), (0.1, 0.0, 0.0), (0.05, -0.02, 0.1))
    plain = make_controller(VEHICLE, PARAMS[kind])
    ref_out = [plain.step(x, HOVER_REF, DT).U for _ in range(3)]
    ready = make_controller(VEHICLE, PARAMS[kind])
    ready.prepare(DT)
    if hasattr(ready, "_discretise"):
        monkeypatch.setattr(ready, "_discretise", lambda dt: pytest.fail("recomputed in step"))
    assert [ready.step(x, HOVER_REF, DT).U for _ in range(3)] == ref_out


@pytest.mark.parametrize("kind", KINDS)
def test_domain_limit_negative_thrust_demand_gives_minimum_thrust(kind):
    ctrl = make_controller(VEHICLE, PARAMS[kind])
    out = ctrl.step(state(pos=(0.0, 0.0, 50.0), vel=(0.0, 0.0, 10.0)), HOVER_REF, DT)
    assert out.U[0] == PARAMS[kind].limits.thrust_min_N and not out.fault


@pytest.mark.parametrize("kind", KINDS)
def test_domain_limit_arcsin_argument_is_clamped_to_tilt_max(kind):
    ctrl = make_controller(VEHICLE, PARAMS[kind])
    out = ctrl.step(state(pos=(-100.0, 80.0, 2.0)), HOVER_REF, DT)
    tilt = PARAMS[kind].limits.tilt_max_rad
    assert abs(out.x1d_rad[0]) == pytest.approx(tilt) and abs(out.x1d_rad[1]) == pytest.approx(tilt)


@pytest.mark.parametrize("kind", KINDS)
@pytest.mark.parametrize("theta", [math.pi / 2, -math.pi / 2, math.pi / 2 - 1e-12])
def test_domain_limit_pitch_at_90_degrees(kind, theta):
    ctrl = make_controller(VEHICLE, PARAMS[kind])
    out = ctrl.step(state(euler=(0.1, theta, 0.2), omega=(0.3, 0.1, -0.2)), HOVER_REF, DT)
    assert all(math.isfinite(v) for v in out.U) and not out.fault
    # the tilt compensation of U1 is capped at tilt_max
    lim = PARAMS[kind].limits
    assert out.U[0] <= VEHICLE.mass_kg * VEHICLE.gravity_m_s2 / math.cos(lim.tilt_max_rad) + 1.0


@pytest.mark.parametrize("kind", KINDS)
def test_domain_limit_rotor_saturation_is_reported(kind):
    ctrl = make_controller(VEHICLE, PARAMS[kind])
    out = ctrl.step(state(omega=(20.0, 0.0, 0.0)), HOVER_REF, DT)  # huge roll rate error
    assert out.rotor_saturated
    assert max(out.rotor_speeds_rad_s) == VEHICLE.rotor_speed_max_rad_s


def test_non_finite_intermediate_falls_back_to_hover_and_keeps_state():
    ctrl = make_controller(VEHICLE, PARAMS["ibs_cf"])
    ctrl.step(state(), HOVER_REF, DT)
    before = ctrl.state
    out = ctrl.step(state(omega=(1e308, 1e308, 1e308)), HOVER_REF, DT)
    assert out.fault and out.U == (VEHICLE.mass_kg * VEHICLE.gravity_m_s2, 0.0, 0.0, 0.0)
    assert ctrl.state == before


def test_ibs_differentiates_x1d_by_backward_difference():
    ctrl = make_controller(VEHICLE, PARAMS["ibs"])
    a = ctrl.step(state(pos=(-0.5, 0.0, 2.0)), HOVER_REF, DT)
    b = ctrl.step(state(pos=(-0.4, 0.0, 2.0)), HOVER_REF, DT)
    assert a.diag["dx1d"][:2] == (0.0, 0.0)  # first step: no previous sample
    expect = ((b.x1d_rad[0] - a.x1d_rad[0]) / DT, (b.x1d_rad[1] - a.x1d_rad[1]) / DT)
    assert b.diag["dx1d"][:2] == pytest.approx(expect)


def _rk4(f, x0: float, t_end: float, n: int) -> float:
    """x(t_end) of x' = f(x), x(0) = x0, by n classical Runge-Kutta steps."""
    x, h = x0, t_end / n
    for _ in range(n):
        k1 = f(x)
        k2 = f(x + h / 2 * k1)
        k3 = f(x + h / 2 * k2)
        k4 = f(x + h * k3)
        x += h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
    return x


@given(k=st.floats(0.1, 500.0), dt=st.floats(1e-4, 0.05), x0=st.floats(-5, 5), u=st.floats(-5, 5))
@settings(max_examples=100, deadline=None)
def test_lag_discretisation_is_exact(k, dt, x0, u):
    """The discrete first-order lag equals the ODE's solution over dt with the input
    held, against an independent reference: a fine RK4 integration (k h <= 0.005 per
    step: local error ~2e-14, so ~1e-10 over the interval; a Tustin or Euler
    discretisation is off by (k dt)^3 / 12 or (k dt)^2 / 2 and fails)."""
    n = max(50, math.ceil(k * dt / 0.005))
    # x' = -k (x - u): the lag towards u (the ESC model, the command filter)
    ref = _rk4(lambda x: -k * (x - u), x0, dt, n)
    assert u + lag_factor(k, dt) * (x0 - u) == pytest.approx(ref, rel=1e-9, abs=1e-12)
    # x' = -k x + w, w held: the input-gain form
    ref = _rk4(lambda x: -k * x + u, x0, dt, n)
    assert lag_factor(k, dt) * x0 + lag_input_gain(k, dt) * u == pytest.approx(
        ref, rel=1e-9, abs=1e-12
    )


@pytest.mark.slow
@given(
    F1=st.floats(1.0, 1e4),
    zeta=st.floats(0.3, 2.0),
    dt=st.floats(1e-3, 0.02),
    a1=st.floats(-1, 1),
    a2=st.floats(-5, 5),
    x1d=st.floats(-1, 1),
)
@settings(max_examples=50, deadline=None)
def test_tracking_differentiator_step_is_the_exact_solution(F1, zeta, dt, a1, a2, x1d):
    """Eq 43 with x1d held over dt: the discrete step equals a fine RK4 solution."""
    F2 = 2 * zeta * math.sqrt(F1)
    p11, p12, p21, p22 = td_transition(F1, F2, dt)
    e = a1 - x1d
    got = (x1d + p11 * e + p12 * a2, p21 * e + p22 * a2)

    def f(s):
        return (s[1], -F2 * s[1] - F1 * (s[0] - x1d))

    s, n = (a1, a2), 2000
    h = dt / n
    for _ in range(n):
        k1 = f(s)
        k2 = f((s[0] + h / 2 * k1[0], s[1] + h / 2 * k1[1]))
        k3 = f((s[0] + h / 2 * k2[0], s[1] + h / 2 * k2[1]))
        k4 = f((s[0] + h * k3[0], s[1] + h * k3[1]))
        s = tuple(s[i] + h / 6 * (k1[i] + 2 * k2[i] + 2 * k3[i] + k4[i]) for i in range(2))
    assert got == pytest.approx(s, rel=1e-7, abs=1e-9)


@given(
    F1=st.floats(1.0, 1e5),
    zeta=st.floats(0.05, 5.0),
    dt=st.floats(1e-4, 0.05),
)
@settings(max_examples=100, deadline=None)
def test_tracking_differentiator_transition_is_scipys_expm(F1, zeta, dt):
    """The closed form equals scipy's expm (under-, over- and critically damped)."""
    from scipy.linalg import expm

    for F2 in (2 * zeta * math.sqrt(F1), 2 * math.sqrt(F1)):
        ref = expm(np.array([[0.0, 1.0], [-F1, -F2]]) * dt)
        got = td_transition(F1, F2, dt)
        assert got == pytest.approx(ref.ravel().tolist(), rel=1e-12, abs=1e-13)


def test_tracking_differentiator_recovers_a_ramp_slope():
    """For x1d = c t (sampled at the control rate), alpha2 -> c."""
    F1, F2, dt, c = 6400.0, 160.0, DT, 0.3
    p11, p12, p21, p22 = td_transition(F1, F2, dt)
    a1, a2, seen = 0.0, 0.0, []
    for k in range(500):
        x1d = c * k * dt
        e = a1 - x1d
        a1, a2 = x1d + p11 * e + p12 * a2, p21 * e + p22 * a2
        seen.append(a2)
    # the staircase input makes alpha2 ripple around c within a period
    assert np.mean(seen[-50:]) == pytest.approx(c, rel=0.01)


def test_ibs_cf_command_filter_first_step_is_bumpless():
    ctrl = make_controller(VEHICLE, PARAMS["ibs_cf"])
    out = ctrl.step(state(pos=(-0.5, 0.0, 2.0)), HOVER_REF, DT)
    assert out.diag["v1f"] == out.diag["v1"]
    assert out.diag["alpha1"] == out.x1d_rad
    assert out.diag["eps"] == (0.0, 0.0, 0.0)


def test_controller_config_kind_sections_are_checked():
    from offboard.controllers.common import ControllerParams
    from quadcore.config import ConfigError, from_mapping, to_dict

    data = to_dict(PARAMS["ibs"])
    data["kind"] = "ibs_cf"
    with pytest.raises(ConfigError, match="command_filter"):
        from_mapping({k: v for k, v in data.items() if v is not None}, ControllerParams)


@pytest.mark.slow
def test_nominal_model_mismatch_still_tracks():
    """Robustness: the true vehicle is 20 % heavier than the controller's model."""
    heavy = dataclasses.replace(VEHICLE, mass_kg=VEHICLE.mass_kg * 1.2)
    log = run_closed_loop(
        heavy,
        PARAMS["ibs_cf"],
        load_scenario("configs/scenario/hover.yaml"),
        nominal_vehicle=VEHICLE,
    )
    err = np.linalg.norm(log.pos_enu - log.ref_pos_enu, axis=1)
    assert not log.diverged and err[log.t > 8].max() < 0.05  # the integral removes the offset
