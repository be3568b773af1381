"""A sweep run replayed over MAVLink in lockstep (tools.sweep --replay N --mavlink):
real sim_bridge and offboard processes on loopback, the true vehicle in the
vehicle and the nominal one in the controller, reproduce the in-process run."""

from __future__ import annotations

import json
import subprocess
import sys

import pytest

from tests.helpers import REPO
from tools.sweep import replay
from tools.sweep_spec import load_sweep

pytestmark = pytest.mark.slow


def test_mavlink_replay_carries_the_model_error(tmp_path):
    spec = tmp_path / "spec.yaml"
    spec.write_text(
        "name: r\nscenario: configs/scenario/paper_helix.yaml\n"
        "vehicle: configs/vehicle/paper_plus.yaml\ncontrollers: [configs/controller/ibs_cf.yaml]\n"
        "seed: 1\nduration_s: 5.0\n"
        "parameters:\n  mass_error_rel: {grid: [0.0, 0.3]}\n  disturbance_shift_s: {grid: [-2.0]}\n"
    )
    out = tmp_path / "out"
    r = subprocess.run(
        [sys.executable, "-m", "tools.sweep", str(spec), "--out", str(out), "--replay", "1",
         "--mavlink"],
        cwd=REPO, capture_output=True, text=True, timeout=600,
    )  # fmt: skip
    assert r.returncode == 0, r.stderr
    assert "does not carry" not in r.stderr  # this run has nothing the replay drops
    (summary,) = (out / "replay" / "run-000001" / "runs").glob("*/summary.json")
    rmse_mavlink = json.loads(summary.read_text())["tracking_rmse_m"]
    sw = load_sweep(spec)
    heavy, nominal = replay(sw, 1)["rmse_3d_m"], replay(sw, 0)["rmse_3d_m"]
    # the MAVLink loop differs from the in-process one by float32 rounding only ...
    assert rmse_mavlink == pytest.approx(heavy, abs=2e-4)
    # ... and a 30 % heavier true vehicle (the nominal in the controller) is visible
    assert abs(heavy - nominal) > 20 * 2e-4
