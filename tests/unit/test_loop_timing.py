"""Timing of the in-process closed loop against the scenario's declared rates.

The scenario says the controller runs at control_rate_hz and the plant at
physics_rate_hz; the period T = 1 / control_rate_hz is then the time the plant
advances between two controller samples, and the time step the controller's
integrals and filters must use. Both are checked from what is observed, not
from the loop's own arithmetic: the positions of consecutive samples must
differ by the integral of the velocity over T (trapezoid rule, error O(T^3)),
and xi2 (eq 25) must grow by z3 T per step.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from offboard.controllers import load_controller_params
from quadcore.airframe import VehicleParams
from quadcore.config import ConfigError, load_config
from quadcore.scenario import control_period, load_scenario
from sim_bridge.dynamics.plant import QuadrotorPlant
from tools.closed_loop import run_closed_loop

VEHICLE = load_config("configs/vehicle/paper_plus.yaml", VehicleParams)
SCENARIO = load_scenario("configs/scenario/hover.yaml")


def short_run(kind: str, seconds: float = 0.6):
    """A hover run from a moving start, recording each tick's diag."""
    scenario = dataclasses.replace(SCENARIO, duration_s=seconds)
    plant = QuadrotorPlant(VEHICLE)
    x0 = plant.hover_state((0.5, -0.3, 2.2))
    x0[3:6] = [0.8, -0.6, 0.4]
    diags = []

    def actuate(out, _plant, _time_usec):
        diags.append(out.diag)
        return out.rotor_speeds_rad_s

    params = load_controller_params(f"configs/controller/{kind}.yaml")
    log = run_closed_loop(VEHICLE, params, scenario, x0=x0, actuate_fn=actuate)
    return log, diags


@pytest.mark.parametrize("kind", ["ibs", "ibs_cf"])
def test_samples_are_one_control_period_apart_in_plant_time(kind):
    log, _ = short_run(kind)
    T = 1.0 / SCENARIO.control_rate_hz
    assert log.t[1] - log.t[0] == pytest.approx(T)
    dx = np.diff(log.pos_enu, axis=0)
    travelled = 0.5 * (log.vel_enu[1:] + log.vel_enu[:-1]) * T
    # the trapezoid rule's error is at most T^3 / 12 max|jerk|; the jerk is estimated
    # from the samples (x10 for the estimate), and a wrong period (e.g. one physics
    # step more or less per period) would be a 25 % error of the travel
    jerk = np.abs(np.diff(log.vel_enu, n=2, axis=0)).max() / T**2
    bound = 10.0 * T**3 / 12.0 * jerk
    assert np.abs(dx - travelled).max() < bound
    assert bound < 0.01 * np.abs(travelled).max()


@pytest.mark.parametrize("kind", ["ibs", "ibs_cf"])
def test_controller_integrates_with_the_control_period(kind):
    log, diags = short_run(kind)
    T = 1.0 / SCENARIO.control_rate_hz
    xi2 = np.array([d["xi2"] for d in diags])  # after each step's update
    z3 = np.array([d["z3"] for d in diags])
    assert xi2[1:] - xi2[:-1] == pytest.approx(z3[1:] * T, abs=1e-12)
    assert np.abs(z3).max() > 0.1


@pytest.mark.parametrize(("physics_hz", "control_hz", "steps"), [(1000, 250, 4), (1000, 1000, 1),
                                                                  (1000, 1000 / 3, 3)])  # fmt: skip
def test_the_control_period_is_whole_physics_steps(physics_hz, control_hz, steps):
    p = control_period(physics_hz, control_hz)
    assert p.physics_steps == steps and p.period_s == steps * (1.0 / physics_hz)


@pytest.mark.parametrize("control_hz", [300.0, 2000.0, 999.0])
def test_a_rate_that_does_not_divide_the_physics_rate_is_a_config_error_naming_both_keys(
    control_hz,
):
    # 300 Hz against 1 kHz physics would be stepped 3 ms per 3.333 ms period
    with pytest.raises(ConfigError) as e:
        control_period(1000.0, control_hz, "scheduler.rate_hz", "scenario.yaml")
    msg = str(e.value)
    assert "'scheduler.rate_hz'" in msg and "'physics_rate_hz' of scenario.yaml" in msg
    for hz in msg.split("do: ")[1].replace(" Hz", "").split(" or "):  # the suggestions work
        assert control_period(1000.0, float(hz)).physics_steps >= 1
    scenario = dataclasses.replace(SCENARIO, duration_s=0.1)
    params = load_controller_params("configs/controller/ibs.yaml")
    with pytest.raises(ConfigError, match="'control_rate_hz'"):
        run_closed_loop(VEHICLE, params, scenario, control_rate_hz=control_hz)
