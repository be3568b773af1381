"""The robust IBS-CF (configs/controller/ibs_cf_robust.yaml) does what issue 11
asks of it (slow):

- stable at K_m = 10 1/s at every controller rate from 100 to 500 Hz that
  divides the 1 kHz physics: on the map (K_m crit below 10) and flying the
  paper scenario (settled);
- stable with 20 ms latency at 250 Hz with the vehicle's K_m = 50 1/s;
- its commanded moment spike after the steps at least 5x smaller than IBS's;
- its RMSE on the paper scenario within 1.5x of the nominal IBS-CF's;

and, beside it, the claims page's correction of "no backstepping design that
ignores eq 5 survives K_m = 10": IBS with a softer rate loop (A2 = 8) flies there
at 250 Hz, and the nominal IBS-CF does not.
"""

from __future__ import annotations

import dataclasses

import pytest

from quadcore.airframe import VehicleParams
from quadcore.config import load_config
from quadcore.scenario import load_scenario
from tools.closed_loop import LoopImpairments, RunSetup
from tools.linearise import PeriodMap, controller_jacobian, fly_to
from tools.stability import HOVER, km_boundary
from tools.study_metrics import peak_cmd_moment
from tools.study_runs import fly_many
from tools.study_scenarios import load_study_controller, run_metrics

pytestmark = pytest.mark.slow
VEHICLE = load_config("configs/vehicle/paper_plus.yaml", VehicleParams)
PAPER = load_scenario("configs/scenario/paper_helix.yaml")
RATES_HZ = (100.0, 125.0, 200.0, 250.0, 500.0)  # 1 kHz / n for n = 10, 8, 5, 4, 2
SLOW = dataclasses.replace(VEHICLE, esc_gain_1_s=10.0)
ROBUST = load_study_controller("ibs_cf_robust")


@pytest.fixture(scope="module")
def flights():
    setups = {f"K10 {r:g}": RunSetup(SLOW, ROBUST, PAPER, control_rate_hz=r) for r in RATES_HZ}
    setups["lat20"] = RunSetup(
        VEHICLE, ROBUST, PAPER, impairments=LoopImpairments(latency_steps=20)
    )
    setups["robust"] = RunSetup(VEHICLE, ROBUST, PAPER)
    setups["ibs"] = RunSetup(VEHICLE, load_study_controller("ibs"), PAPER)
    setups["ibs_cf"] = RunSetup(VEHICLE, load_study_controller("ibs_cf"), PAPER)
    for c in ("ibs_a2_8", "ibs_cf"):
        setups[f"{c} K10"] = RunSetup(SLOW, load_study_controller(c), PAPER, control_rate_hz=250.0)
    mets = fly_many(list(setups.values()), workers=2, reduce=run_metrics)
    return dict(zip(setups, mets, strict=True))


def test_the_rates_are_every_divisor_rate_from_100_to_500_hz():
    assert RATES_HZ == tuple(1000.0 / n for n in range(10, 1, -1) if 1000 % n == 0)


@pytest.mark.parametrize("rate", RATES_HZ)
def test_the_map_puts_the_boundary_below_km_10(rate):
    pm = PeriodMap(VEHICLE, ROBUST, load_scenario(HOVER), control_rate_hz=rate)
    op = fly_to(pm, [2])[0]
    assert km_boundary(pm, op, controller_jacobian(pm, op))["km_crit_1_s"] < 10.0


@pytest.mark.parametrize("rate", RATES_HZ)
def test_it_flies_the_paper_scenario_with_a_100_ms_esc(flights, rate):
    m = flights[f"K10 {rate:g}"]
    assert m["settled"] and m["max_tilt_deg"] < 60.0, m


def test_it_flies_with_20_ms_latency(flights):
    assert flights["lat20"]["settled"]


def test_its_spike_is_at_least_5x_smaller_than_ibs(flights):
    assert peak_cmd_moment(flights["robust"]) * 5.0 <= peak_cmd_moment(flights["ibs"])


def test_its_rmse_is_within_1_5x_of_the_nominal_tuning(flights):
    assert flights["robust"]["rmse_3d_m"] <= 1.5 * flights["ibs_cf"]["rmse_3d_m"]


def test_ibs_with_a_softer_rate_loop_flies_a_100_ms_esc_and_nominal_ibs_cf_does_not(flights):
    assert flights["ibs_a2_8 K10"]["settled"], flights["ibs_a2_8 K10"]
    assert not flights["ibs_cf K10"]["settled"]
