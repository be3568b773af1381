"""The evidence of docs/paper_claims.md's corrections, flown again (slow).

Each test flies its own runs (the in-process loop, the paper scenario) and
fails if a corrected claim's evidence were wrong:

- the K_m band that reverses "IBS-CF is robust to ESC dynamics": on the map
  IBS-CF tolerates the slower ESC at 50 Hz and IBS at 250 Hz; on the paper
  scenario at 250 Hz there is a K_m where IBS flies and IBS-CF does not;
- the 50 Hz, K_m = 25 1/s cell that carried the old verdict is a saturated
  start-up transient after which IBS tracks; with per-rotor clipping it has no
  such transient and flies;
- the effort IBS-CF saves is commanded: applied effort is about equal, and the
  commanded saving disappears with the filters started at the measured state;
- the applied-peak ratio is the ESC lag's (with an ideal ESC it falls to the
  commanded one's order);
- eps (eqs 50, 53) changes IBS-CF's RMSE by less than 0.2 %.
"""

from __future__ import annotations

import dataclasses

import pytest

from quadcore.airframe import VehicleParams
from quadcore.config import load_config
from quadcore.scenario import load_scenario
from tools.closed_loop import RunSetup
from tools.linearise import PeriodMap, controller_jacobian, fly_to
from tools.paper_claims import peak_both
from tools.stability import HOVER, km_boundary
from tools.study_runs import fly_many
from tools.study_scenarios import load_study_controller, run_metrics

pytestmark = pytest.mark.slow
VEHICLE = load_config("configs/vehicle/paper_plus.yaml", VehicleParams)
PAPER = load_scenario("configs/scenario/paper_helix.yaml")
IDEAL = dataclasses.replace(VEHICLE, esc_gain_1_s=None)
K_BAND = 14.0  # 1/s: between IBS's and IBS-CF's boundaries on the paper scenario at 250 Hz


def _with_km(km: float | None) -> VehicleParams:
    return dataclasses.replace(VEHICLE, esc_gain_1_s=km)


@pytest.fixture(scope="module")
def flights() -> dict[str, dict]:
    c = load_study_controller
    setups = {
        "ibs": RunSetup(VEHICLE, c("ibs"), PAPER),
        "ibs_cf": RunSetup(VEHICLE, c("ibs_cf"), PAPER),
        "ibs_cf_measured_start": RunSetup(VEHICLE, c("ibs_cf_measured_start"), PAPER),
        "ibs_cf_no_eps": RunSetup(VEHICLE, c("ibs_cf_no_eps"), PAPER),
        "ibs ideal": RunSetup(IDEAL, c("ibs"), PAPER),
        "ibs_cf ideal": RunSetup(IDEAL, c("ibs_cf"), PAPER),
        "ibs band": RunSetup(_with_km(K_BAND), c("ibs"), PAPER),
        "ibs_cf band": RunSetup(_with_km(K_BAND), c("ibs_cf"), PAPER),
        "ibs 50 Hz K25": RunSetup(_with_km(25.0), c("ibs"), PAPER, control_rate_hz=50.0),
        "ibs_clip 50 Hz K25": RunSetup(_with_km(25.0), c("ibs_clip"), PAPER, control_rate_hz=50.0),
    }
    mets = fly_many(list(setups.values()), workers=2, reduce=run_metrics)
    return dict(zip(setups, mets, strict=True))


def _kcrit(name: str, rate: float) -> float:
    pm = PeriodMap(VEHICLE, load_study_controller(name), load_scenario(HOVER), control_rate_hz=rate)
    op = fly_to(pm, [2])[0]
    return km_boundary(pm, op, controller_jacobian(pm, op))["km_crit_1_s"]


def test_on_the_map_the_esc_verdict_reverses_between_50_and_250_hz():
    assert _kcrit("ibs_cf", 50.0) < _kcrit("ibs", 50.0)  # IBS-CF tolerates the slower ESC
    assert _kcrit("ibs", 250.0) < _kcrit("ibs_cf", 250.0)  # IBS does


def test_in_the_band_ibs_flies_the_paper_scenario_and_ibs_cf_does_not(flights):
    assert flights["ibs band"]["settled"], flights["ibs band"]
    assert not flights["ibs_cf band"]["settled"]


def test_at_50_hz_k25_ibs_has_a_saturated_transient_then_tracks(flights):
    m = flights["ibs 50 Hz K25"]
    assert m["settled"] and m["final_max_err_m"] < 0.1, m  # tracks: not a limit cycle
    assert m["max_tilt_deg"] > 45.0 and m["saturated_time_share"] > 0.1  # the transient
    clip = flights["ibs_clip 50 Hz K25"]  # per-rotor clipping: no such transient, it flies
    assert clip["settled"] and clip["rmse_3d_m"] < 0.1 and clip["max_tilt_deg"] < 45.0, clip


def test_ibs_cf_saves_commanded_effort_not_applied_effort(flights):
    a, b, ms = flights["ibs"], flights["ibs_cf"], flights["ibs_cf_measured_start"]
    key = "effort_cmd_U2U3_N2m2s"
    assert b[key] < 0.5 * a[key]  # the paper's kind of figure
    assert 0.8 < b["effort_applied_U2U3_N2m2s"] / a["effort_applied_U2U3_N2m2s"] < 1.25
    assert ms[key] > a[key]  # started at the measured state, IBS-CF commands more


def test_the_applied_peak_ratio_is_the_esc_lags(flights):
    with_esc = peak_both(flights["ibs_cf"], "applied") / peak_both(flights["ibs"], "applied")
    ideal_cf, ideal_ibs = (peak_both(flights[f"{c} ideal"], "applied") for c in ("ibs_cf", "ibs"))
    ideal = ideal_cf / ideal_ibs
    commanded = peak_both(flights["ibs_cf"]) / peak_both(flights["ibs"])
    assert with_esc > 3.0 * ideal  # the ESC lag, not saturation, narrows the applied gap
    assert ideal < 2.0 * commanded


def test_eps_changes_ibs_cf_by_less_than_0_2_percent(flights):
    a, b = flights["ibs_cf"]["rmse_3d_m"], flights["ibs_cf_no_eps"]["rmse_3d_m"]
    assert a != b  # eps is integrated (the option is not a no-op) ...
    assert abs(b / a - 1.0) < 2e-3  # ... and the flight barely feels it
