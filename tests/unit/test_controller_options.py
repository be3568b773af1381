"""The controller options of the study (issue 11), each held against its definition.

- IBS ``derivative_filter``: x1d-dot (roll, pitch) and v1-dot are the first-order
  lag d' = w (delta - d) of the backward difference delta, held over the period,
  solved over each period (RK4 of the ODE here, the exact step in the code);
- IBS-CF ``eps_compensation: false``: eps stays zero, so zbar1 = z1~;
- IBS-CF ``filter_start: measured``: the first step's filters start at the
  measured attitude, Euler rates (g0 x2) and body rates;
- the mixer's ``clip`` rule: each squared rotor speed clamped on its own;
- the defaults are the plain laws (the shipped paper configs keep them).
"""

from __future__ import annotations

import dataclasses
import math
import random

import numpy as np
import pytest

from offboard.controllers import VehicleState, load_controller_params, make_controller
from offboard.controllers.common import DerivativeFilterParams
from offboard.reference import make_trajectory
from quadcore.airframe import Mixer, VehicleParams
from quadcore.config import ConfigError, load_config
from quadcore.scenario import load_scenario
from tests.paper_equations import g0, rk4

VEHICLE = load_config("configs/vehicle/paper_plus.yaml", VehicleParams)
IBS = load_controller_params("configs/controller/ibs.yaml")
CF = load_controller_params("configs/controller/ibs_cf.yaml")
FILTERED = load_controller_params("configs/controller/ibs_filtered.yaml")
DT = 1 / 250


def flight(params, n: int = 40, seed: int = 5, dt: float = DT):
    """(state, output) of n steps from tilted, rotating, off-reference states."""
    traj = make_trajectory(load_scenario("configs/scenario/paper_helix.yaml").reference)
    ctrl = make_controller(VEHICLE, params)
    rng = random.Random(seed)
    out = []
    for k in range(n):
        ref = traj.sample(k * dt)._replace(yaw_rate_rad_s=0.3)
        x = VehicleState(
            tuple(p + rng.uniform(-0.3, 0.3) for p in ref.pos_enu),
            tuple(rng.uniform(-0.5, 0.5) for _ in range(3)),
            (rng.uniform(-0.25, 0.25), rng.uniform(-0.25, 0.25), rng.uniform(-0.8, 0.8)),
            tuple(rng.uniform(-1.0, 1.0) for _ in range(3)),
            rng.uniform(-300.0, 300.0),
        )
        out.append((x, ref, ctrl.step(x, ref, dt)))
    return out


def test_shipped_paper_configs_keep_the_plain_laws():
    for p in (IBS, CF):
        assert p.mixer_saturation == "prioritised" and p.derivative_filter is None
        assert p.eps_compensation and p.filter_start == "bumpless"
    assert FILTERED.derivative_filter == DerivativeFilterParams((30.0, 30.0), (40.0, 40.0, 40.0))


@pytest.mark.parametrize("dt", [1 / 50, 1 / 250])
def test_ibs_filtered_derivatives_solve_their_lag_over_each_period(dt):
    """d_k is d' = w (delta_k - d) solved over one period from d_k-1, delta_k =
    (u_k - u_k-1) / dt the backward difference of x1d (roll, pitch) and v1."""
    f = FILTERED.derivative_filter
    wx = np.array([*f.x1d_bandwidth_1_s])
    wv = np.array(f.v1_bandwidth_1_s)
    fl = flight(FILTERED, dt=dt)
    moved = 0.0
    for (_x0, _r0, o0), (_x1, r1, o1) in zip(fl, fl[1:], strict=False):
        d0, d1 = o0.diag, o1.diag
        dx = (np.array(o1.x1d_rad[:2]) - np.array(o0.x1d_rad[:2])) / dt
        want = rk4(lambda d, u=dx: wx * (u - d), np.array(d0["dx1d"][:2]), dt)
        assert d1["dx1d"][:2] == pytest.approx(want, rel=1e-9, abs=1e-9)
        assert d1["dx1d"][2] == r1.yaw_rate_rad_s  # psi_d-dot stays analytic
        dv = (np.array(d1["v1"]) - np.array(d0["v1"])) / dt
        want = rk4(lambda d, u=dv: wv * (u - d), np.array(d0["dv1"]), dt)
        assert d1["dv1"] == pytest.approx(want, rel=1e-9, abs=1e-9)
        moved = max(moved, float(np.abs(np.array(d1["dv1"]) - dv).max()))
    assert moved > 1.0  # the filter really differs from the raw difference here
    assert fl[0][2].diag["dv1"] == (0.0, 0.0, 0.0)  # first step: no previous sample


def test_ibs_without_the_filter_takes_the_raw_differences():
    fl = flight(IBS)
    for (_x0, _r0, o0), (_x1, _r1, o1) in zip(fl, fl[1:], strict=False):
        dv = tuple((a - b) / DT for a, b in zip(o1.diag["v1"], o0.diag["v1"], strict=True))
        assert o1.diag["dv1"] == dv


def test_ibs_cf_without_eps_keeps_eps_zero_and_zbar1_the_error():
    no_eps = flight(dataclasses.replace(CF, eps_compensation=False))
    with_eps = flight(CF)
    for _x, _r, o in no_eps:
        assert o.diag["eps"] == (0.0, 0.0, 0.0)
        assert o.diag["zbar1"] == o.diag["z1"]
    assert max(max(map(abs, o.diag["eps"])) for _x, _r, o in with_eps) > 1e-3
    # the same flight otherwise: the first step (eps = 0 in both) is the same
    assert no_eps[0][2].U == with_eps[0][2].U and no_eps[5][2].U != with_eps[5][2].U


def test_ibs_cf_measured_start_starts_the_filters_at_the_measured_state():
    x, _ref, o = flight(dataclasses.replace(CF, filter_start="measured"), n=1)[0]
    d = o.diag
    assert d["alpha1"] == x.euler_rad
    phi, theta, _ = x.euler_rad
    assert d["alpha2"] == pytest.approx(g0(phi, theta) @ np.array(x.omega_flu), abs=1e-12)
    assert d["v1f"] == x.omega_flu
    # the bumpless start: alpha1 = x1d, alpha2 = 0, v1f = v1
    x, _ref, o = flight(CF, n=1)[0]
    assert o.diag["alpha1"] == o.x1d_rad and o.diag["alpha2"] == (0.0, 0.0, 0.0)
    assert o.diag["v1f"] == o.diag["v1"]


def test_clip_mixer_clamps_each_rotor_alone():
    prio, clip = Mixer(VEHICLE), Mixer(VEHICLE, "clip")
    lo, hi = VEHICLE.rotor_speed_min_rad_s**2, VEHICLE.rotor_speed_max_rad_s**2
    inv = np.array(prio.inverse)
    rng = random.Random(2)
    beyond = 0
    for _ in range(200):
        U = (rng.uniform(5, 60), rng.uniform(-6, 6), rng.uniform(-6, 6), rng.uniform(-1, 1))
        sq = inv @ np.array(U)  # the exact inverse of eq 4: w_i^2
        w, sat = clip.rotor_speeds(U)
        assert np.array(w) ** 2 == pytest.approx(np.clip(sq, lo, hi), rel=1e-12, abs=1e-6)
        out = bool(((sq < lo) | (sq > hi)).any())
        assert sat == out
        wp, satp = prio.rotor_speeds(U)
        assert satp == out
        if out:
            beyond += 1
            assert not np.allclose(w, wp)  # the rules differ where the request does not fit
        else:
            assert w == wp  # and agree where it does
    assert beyond > 50


def test_clip_loses_the_roll_moment_the_prioritised_mixer_keeps():
    """Full thrust and a roll command: clipping cuts the rotor that must speed up,
    the prioritised rule lowers the collective to make room for the moment."""
    U = (VEHICLE.thrust_max_N * 0.98, 2.0, 0.0, 0.0)
    for rule, keeps in (("prioritised", True), ("clip", False)):
        w, sat = Mixer(VEHICLE, rule).rotor_speeds(U)
        assert sat
        U2 = Mixer(VEHICLE).forward(w)[1]
        assert (abs(U2 - 2.0) < 1e-6) == keeps, (rule, U2)


def test_an_unknown_mixer_rule_is_refused():
    with pytest.raises(ValueError, match="saturation rule"):
        Mixer(VEHICLE, "airmode")


@pytest.mark.parametrize(
    "path, add, msg",
    [
        ("ibs", "eps_compensation: false\n", "IBS-CF's"),
        ("ibs", "filter_start: measured\n", "IBS-CF's"),
        ("ibs_cf", "derivative_filter: {x1d_bandwidth_1_s: [1, 1], v1_bandwidth_1_s: [1, 1, 1]}\n",
         "IBS's"),
        ("ibs_cf", "mixer_saturation: airmode\n", "must be one of"),
        ("ibs_cf", "filter_start: late\n", "must be one of"),
        ("ibs_filtered", "", None),
    ],
)  # fmt: skip
def test_option_keys_are_checked_strictly(tmp_path, path, add, msg):
    p = tmp_path / "c.yaml"
    p.write_text(open(f"configs/controller/{path}.yaml").read() + add)
    if msg is None:
        assert load_controller_params(str(p)).derivative_filter is not None
        return
    with pytest.raises(ConfigError, match=msg):
        load_controller_params(str(p))


def test_derivative_filter_x1d_bandwidth_is_roll_and_pitch_only(tmp_path):
    p = tmp_path / "c.yaml"
    text = open("configs/controller/ibs_filtered.yaml").read()
    bad = text.replace("x1d_bandwidth_1_s: [30.0, 30.0]", "x1d_bandwidth_1_s: [30.0, 30.0, 3]")
    p.write_text(bad)
    with pytest.raises(ConfigError, match="derivative_filter.x1d_bandwidth_1_s.*2 entries"):
        load_controller_params(str(p))
    assert math.isfinite(FILTERED.derivative_filter.x1d_bandwidth_1_s[0])
