"""The benchmark's baselines are the same computation, and the command runs."""

from __future__ import annotations

import json

import numpy as np
import pytest

from offboard.controllers import VehicleState, load_controller_params, make_controller
from offboard.reference import make_trajectory
from quadcore.airframe import VehicleParams
from quadcore.config import load_config
from quadcore.scenario import load_scenario
from sim_bridge.dynamics.plant import QuadrotorPlant
from tools.bench import main
from tools.bench_baselines import NumpyIBSCF, NumpyPlant

VEHICLE = load_config("configs/vehicle/paper_plus.yaml", VehicleParams)


def test_numpy_plant_is_the_same_model():
    plant, naive = QuadrotorPlant(VEHICLE), NumpyPlant(VEHICLE)
    x = plant.hover_state((0.0, 0.0, 2.0))
    x[6:10] = [0.99, 0.05, -0.08, 0.1]
    x[10:13] = [0.3, -0.2, 0.1]
    w, dist = [600.0, 480.0, 550.0, 510.0], [0.2, -0.1, 0.3, 0.01, 0.0, -0.02]
    xn = np.array(x)
    for _ in range(50):
        x = plant.step(x, w, 1e-3, dist)
        xn = naive.step(xn, np.array(w), 1e-3, np.array(dist))
    assert x == pytest.approx(xn.tolist(), rel=1e-10, abs=1e-12)


def test_numpy_controller_is_the_same_law():
    params = load_controller_params("configs/controller/ibs_cf.yaml")
    ours, naive = make_controller(VEHICLE, params), NumpyIBSCF(VEHICLE, params, 1 / 250)
    traj = make_trajectory(load_scenario("configs/scenario/paper_helix.yaml").reference)
    rng = np.random.default_rng(0)
    for k in range(100):
        ref = traj.sample(k / 250)
        x = VehicleState(
            tuple((np.array(ref.pos_enu) + 0.05 * rng.normal(size=3)).tolist()),
            tuple(rng.normal(size=3).tolist()),
            tuple((0.05 * rng.normal(size=3)).tolist()),
            tuple((0.2 * rng.normal(size=3)).tolist()),
            0.0,
        )
        a = ours.step(x, ref, 1 / 250)
        U, x1d, w = naive.step(x.pos_enu, x.vel_enu, x.euler_rad, x.omega_flu, 0.0, ref, 1 / 250)
        assert a.U == pytest.approx(U.tolist(), rel=1e-9, abs=1e-12)
        assert a.x1d_rad == pytest.approx(x1d.tolist(), abs=1e-12)


@pytest.mark.slow
def test_bench_quick_sections_run(tmp_path):
    assert main(["--only", "plant,codec", "--out", str(tmp_path)]) == 0
    data = json.loads((tmp_path / "bench.json").read_text())
    plant = data["sections"]["plant"]
    assert plant["per_call_us"]["plant_rk4_step"]["median"] > 0
    assert "ratios" in plant and "ODOMETRY" in data["sections"]["codec"]


def test_bench_unknown_section_is_an_error(tmp_path, capsys):
    assert main(["--only", "nope", "--out", str(tmp_path)]) == 2
    assert "unknown section" in capsys.readouterr().err
