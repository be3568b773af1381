"""The batched loop (tools/batched_loop.py) flies what the scalar loop flies.

The same RunSetups (true and nominal vehicles, K_m, ideal ESC, latency,
jitter, sensor noise, start offsets, scaled and shifted disturbances, both
controllers) go through run_closed_loop one by one and through run_batched
together: positions agree to 1e-9 m at every tick (here they are the same
floats), and runs that diverge do so at the same tick.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from offboard.controllers import load_controller_params
from offboard.controllers.common import DerivativeFilterParams
from quadcore.airframe import Inertia, VehicleParams
from quadcore.config import load_config
from quadcore.rotations import quat_from_euler
from quadcore.scenario import DisturbanceSpec, load_scenario
from sim_bridge.dynamics.plant import QuadrotorPlant
from tools.batched_loop import NOISE_BLOCK_TICKS, batch_plan, run_batched, run_many
from tools.closed_loop import LoopImpairments, RunSetup, initial_state

VEHICLE = load_config("configs/vehicle/paper_plus.yaml", VehicleParams)
PAPER = load_scenario("configs/scenario/paper_helix.yaml")
PARAMS = {k: load_controller_params(f"configs/controller/{k}.yaml") for k in ("ibs", "ibs_cf")}


def _setups(kind: str, duration_s: float) -> list[RunSetup]:
    sc = dataclasses.replace(PAPER, duration_s=duration_s)
    p = PARAMS[kind]
    I = VEHICLE.inertia_kg_m2
    heavy = dataclasses.replace(
        VEHICLE, mass_kg=2.5, esc_gain_1_s=10.0, inertia_kg_m2=Inertia(I.x * 1.1, I.y, I.z)
    )
    shifted = dataclasses.replace(
        sc,
        disturbances=tuple(
            dataclasses.replace(d, start_s=d.start_s + 0.37, accel_m_s2=(1.7 * d.accel_m_s2[0],
                                1.7 * d.accel_m_s2[1], 0.0))
            for d in sc.disturbances
        ),
    )  # fmt: skip
    x0 = initial_state(QuadrotorPlant(VEHICLE), sc)
    x0[0:3] = [x0[0] + 0.4, x0[1] - 0.3, x0[2] + 0.2]
    x0[6:10] = quat_from_euler(0.1, -0.05, 0.2)
    x0[10:13] = [0.3, -0.2, 0.1]
    noisy = LoopImpairments(
        latency_steps=3, jitter_steps=5, noise_std=(0.01, 0.02, 0.002, 0.005), seed=7
    )
    return [
        RunSetup(VEHICLE, p, sc),
        RunSetup(dataclasses.replace(VEHICLE, esc_gain_1_s=None), p, sc),  # ideal ESC
        RunSetup(heavy, p, sc, nominal_vehicle=VEHICLE),  # diverges (K_m 10, model error)
        RunSetup(VEHICLE, p, sc, impairments=noisy),
        RunSetup(VEHICLE, p, shifted, x0=tuple(x0), impairments=LoopImpairments(latency_steps=9)),
    ]


def _assert_same(setups: list[RunSetup]) -> tuple[list[float], list]:
    """-> the largest position difference of each run, and the scalar logs."""
    blog = run_batched(setups)
    diffs, logs = [], []
    for b, s in enumerate(setups):
        want, got = s.run(), blog.run_log(b)
        assert got.diverged_at_s == want.diverged_at_s, b
        assert got.pos_enu.shape == want.pos_enu.shape, b
        d = float(np.abs(got.pos_enu - want.pos_enu).max())
        assert d <= 1e-9, (b, d)
        np.testing.assert_allclose(got.U_cmd, want.U_cmd, rtol=0, atol=1e-9)
        np.testing.assert_allclose(got.rotor_cmd_rad_s, want.rotor_cmd_rad_s, rtol=0, atol=1e-6)
        assert np.array_equal(got.rotor_saturated, want.rotor_saturated), b
        diffs.append(d)
        logs.append(want)
    return diffs, logs


def _option_setups(kind: str, duration_s: float) -> list[RunSetup]:
    """The controller options, each beside the plain law in one batch (the per-run
    masks mixed), from a large-error start that saturates the mixer."""
    sc = dataclasses.replace(PAPER, duration_s=duration_s)
    p = PARAMS[kind]
    x0 = initial_state(QuadrotorPlant(VEHICLE), sc)
    x0[3:6] = [0.8, -0.5, 0.3]
    x0[6:10] = quat_from_euler(0.35, -0.3, 0.2)
    x0[10:13] = [2.0, -1.5, 0.8]
    opts = [{}, {"mixer_saturation": "clip"}]
    if kind == "ibs":
        opts.append({"derivative_filter": DerivativeFilterParams((30.0, 25.0), (40.0, 35.0, 20.0))})
        opts.append({**opts[-1], "mixer_saturation": "clip"})
    else:
        opts += [
            {"eps_compensation": False},
            {"filter_start": "measured"},
            {"filter_start": "measured", "eps_compensation": False, "mixer_saturation": "clip"},
        ]
    setups = [RunSetup(VEHICLE, dataclasses.replace(p, **o), sc, x0=tuple(x0)) for o in opts]
    setups.append(RunSetup(VEHICLE, dataclasses.replace(p, **opts[-1]), sc))  # the plain start
    return setups


@pytest.mark.parametrize("kind", ["ibs", "ibs_cf"])
def test_batched_equals_scalar_with_the_controller_options(kind):
    setups = _option_setups(kind, 1.05)
    _diffs, logs = _assert_same(setups)
    # the options change the flight (else this would not test them)
    plain = logs[0].U_cmd
    for log in logs[1:-1]:
        assert np.abs(log.U_cmd[: len(plain)] - plain[: len(log.U_cmd)]).max() > 1e-3
    assert logs[0].rotor_saturated.any()  # the start saturates: the mixer rule matters


def test_latency_compensation_flies_on_the_scalar_path():
    sc = dataclasses.replace(PAPER, duration_s=0.1)
    comp = RunSetup(
        VEHICLE, PARAMS["ibs"], sc, impairments=LoopImpairments(latency_steps=5),
        latency_compensation=True,
    )  # fmt: skip
    plan = batch_plan([comp] * 9 + [RunSetup(VEHICLE, PARAMS["ibs"], sc)] * 8)
    assert plan == [("batched", list(range(9, 17))), ("scalar", list(range(9)))]
    with pytest.raises(ValueError, match="latency compensation"):
        run_batched([comp])


@pytest.mark.parametrize("kind", ["ibs", "ibs_cf"])
def test_batched_equals_scalar_short(kind):
    # 1.05 s: past the heavy run's divergence (IBS-CF 0.89 s) and a noise block
    setups = _setups(kind, 1.05)
    assert 1.05 * 250 > NOISE_BLOCK_TICKS
    _assert_same(setups[2:4])  # the diverging one and the impaired one


@pytest.mark.slow
@pytest.mark.parametrize("kind", ["ibs", "ibs_cf"])
def test_batched_equals_scalar_over_the_paper_scenario(kind):
    setups = _setups(kind, PAPER.duration_s)
    diffs, logs = _assert_same(setups)
    assert logs[2].diverged and not logs[0].diverged  # the mix has both
    print(kind, "max |batched - scalar| position per run [m]:", diffs)


def test_run_many_groups_rates_and_kinds_and_keeps_order():
    sc = dataclasses.replace(PAPER, duration_s=0.2)
    gm = dataclasses.replace(
        sc, disturbances=(DisturbanceSpec(kind="gauss_markov", accel_m_s2=(0.1, 0.0, 0.0)),)
    )
    setups = [
        RunSetup(VEHICLE, PARAMS["ibs"], sc, control_rate_hz=100.0),
        RunSetup(VEHICLE, PARAMS["ibs_cf"], sc),
        RunSetup(VEHICLE, PARAMS["ibs"], sc),
        RunSetup(VEHICLE, PARAMS["ibs_cf"], sc, control_rate_hz=100.0),
        RunSetup(VEHICLE, PARAMS["ibs"], gm),
        RunSetup(dataclasses.replace(VEHICLE, mass_kg=2.3), PARAMS["ibs"], sc),
    ]
    plan = batch_plan(setups, min_batch=2)
    assert sorted(plan) == [("batched", [2, 5]), ("scalar", [0, 1, 3, 4])]
    assert batch_plan(setups, batch=False) == [("scalar", list(range(6)))]
    for s, got in zip(setups, run_many(setups, min_batch=1), strict=True):
        want = s.run()
        assert np.array_equal(got.t, want.t)
        assert np.abs(got.pos_enu - want.pos_enu).max() <= 1e-9


def test_a_batch_refuses_runs_it_cannot_share():
    sc = dataclasses.replace(PAPER, duration_s=0.1)
    with pytest.raises(ValueError, match="controller kind"):
        run_batched([RunSetup(VEHICLE, PARAMS["ibs"], sc), RunSetup(VEHICLE, PARAMS["ibs_cf"], sc)])
    with pytest.raises(ValueError, match="control rate"):
        run_batched(
            [RunSetup(VEHICLE, PARAMS["ibs"], sc),
             RunSetup(VEHICLE, PARAMS["ibs"], sc, control_rate_hz=100.0)]
        )  # fmt: skip
    gm = dataclasses.replace(
        sc, disturbances=(DisturbanceSpec(kind="gauss_markov", accel_m_s2=(0.1, 0.0, 0.0)),)
    )
    with pytest.raises(ValueError, match="Gauss-Markov"):
        run_batched([RunSetup(VEHICLE, PARAMS["ibs"], gm)])
