"""The stability map's boundaries hold in nonlinear runs on each side (slow).

For a controller and rate, tools/stability.py finds the critical ESC gain K_m
and the latency margin from the linearised loop. Here the nonlinear loop
(tools/closed_loop.py) is flown from hover, started a little along the mode
that crosses the unit circle there: 10 % below the critical K_m the offset must
grow and 10 % above it decay, at the map's predicted rate; at the latency
margin it must decay and one physics step (1 ms) later grow. A wrong boundary
(a wrong Jacobian, a wrong delay model, a map that is not the loop) fails one
side.
"""

from __future__ import annotations

import pytest

from quadcore.airframe import VehicleParams
from quadcore.config import load_config
from quadcore.scenario import load_scenario
from tools.linearise import PeriodMap, controller_jacobian, fly_to
from tools.stability import (
    CONFIRM_DK,
    HOVER,
    confirm_setup,
    crossing,
    km_boundary,
    latency_boundary,
    measured_growth,
    tracked_mode,
)
from tools.study_scenarios import load_study_controller

pytestmark = pytest.mark.slow
VEHICLE = load_config("configs/vehicle/paper_plus.yaml", VehicleParams)
TOL_1_S = 0.05  # measured vs predicted growth rate


def _hover(name: str, rate: float):
    params = load_study_controller(name)
    pm = PeriodMap(VEHICLE, params, load_scenario(HOVER), control_rate_hz=rate)
    op = fly_to(pm, [2])[0]
    return params, pm, op, controller_jacobian(pm, op)


@pytest.mark.parametrize(
    "name, rate", [("ibs", 250.0), ("ibs_cf", 100.0), ("ibs_cf_robust", 500.0)]
)
def test_the_km_boundary_against_nonlinear_runs_on_each_side(name, rate):
    params, pm, op, cj = _hover(name, rate)
    kc = km_boundary(pm, op, cj)["km_crit_1_s"]
    assert 2.0 < kc < 50.0  # a boundary between a very slow ESC and the vehicle's
    z_c = crossing(pm, op, cj, kc, 0)
    assert abs(abs(z_c) - 1.0) < 1e-6  # the boundary is where a mode crosses
    for factor, sign in ((1 - CONFIRM_DK, +1), (1 + CONFIRM_DK, -1)):
        predicted, offset = tracked_mode(pm, op, cj, kc * factor, 0, z_c)
        log = confirm_setup(VEHICLE, params, rate, kc * factor, 0, offset).run()
        measured = measured_growth(log)
        assert sign * measured > 0.1, (factor, measured)  # grows below, decays above
        assert abs(measured - predicted) < TOL_1_S, (factor, measured, predicted)


@pytest.mark.parametrize("name, rate", [("ibs", 250.0), ("ibs_cf", 200.0)])
def test_the_latency_margin_against_nonlinear_runs_on_each_side(name, rate):
    params, pm, op, cj = _hover(name, rate)
    km = VEHICLE.esc_gain_1_s
    L = latency_boundary(pm, op, cj, km)["latency_margin_steps"]
    assert 5 <= L <= 60
    z_c = crossing(pm, op, cj, km, L + 1)
    for steps, sign in ((L, -1), (L + 1, +1)):
        predicted, offset = tracked_mode(pm, op, cj, km, steps, z_c)
        log = confirm_setup(VEHICLE, params, rate, km, steps, offset).run()
        measured = measured_growth(log)
        assert sign * predicted > 0.0
        assert abs(measured - predicted) < TOL_1_S, (steps, measured, predicted)
        if abs(predicted) > 2 * TOL_1_S:
            assert sign * measured > 0.0, (steps, measured)
