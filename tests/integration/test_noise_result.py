"""The noise result (slow): at the vehicle's own default sensor noise the
raw-difference IBS does not fly the paper scenario and IBS-CF does, in process
and over MAVLink (real sim_bridge and offboard processes, lockstep, loopback).

The noise levels are read from sim_bridge's default config, not typed here.
"""

from __future__ import annotations

import pytest

from quadcore.airframe import VehicleParams
from quadcore.config import load_config
from quadcore.scenario import load_scenario
from sim_bridge.config import SimBridgeConfig
from tools.closed_loop import LoopImpairments, RunSetup
from tools.study_metrics import metrics
from tools.study_scenarios import load_study_controller
from tools.sweep_mavlink import fly_setup_mavlink

pytestmark = pytest.mark.slow
VEHICLE = load_config("configs/vehicle/paper_plus.yaml", VehicleParams)
PAPER = load_scenario("configs/scenario/paper_helix.yaml")
NOISE = load_config("configs/sim_bridge/default.yaml", SimBridgeConfig).noise
STD = (NOISE.position_std_m, NOISE.velocity_std_m_s, NOISE.attitude_std_rad, NOISE.rate_std_rad_s)
RMSE_FLIES_M = 0.1  # IBS-CF's noise-free RMSE on this scenario is about 0.06 m


def setup(name: str, seed: int = 1) -> RunSetup:
    imp = LoopImpairments(noise_std=STD, seed=seed)
    return RunSetup(VEHICLE, load_study_controller(name), PAPER, impairments=imp)


def test_default_noise_is_the_vehicles_and_not_zero():
    assert min(STD) > 0.0


@pytest.mark.parametrize("seed", [1, 2])
def test_in_process_ibs_raw_does_not_fly_and_ibs_cf_does(seed):
    ibs, cf = (metrics(s.run(), s.scenario) for s in (setup("ibs", seed), setup("ibs_cf", seed)))
    assert not ibs["settled"]
    assert cf["settled"] and cf["rmse_3d_m"] < RMSE_FLIES_M


def test_over_mavlink_ibs_raw_fails_and_ibs_cf_flies(tmp_path):
    """offboard exits 7 (diverged) or 8 (not settled) with IBS; 0 with IBS-CF."""
    ibs = fly_setup_mavlink(setup("ibs"), tmp_path / "ibs", timeout_s=300)
    cf = fly_setup_mavlink(setup("ibs_cf"), tmp_path / "ibs_cf", timeout_s=300)
    assert ibs["exit_code"] in (7, 8), ibs["stderr"][-2000:]
    assert cf["exit_code"] == 0, cf["stderr"][-2000:]
    assert cf["summary"]["tracking_rmse_m"] < RMSE_FLIES_M
