"""Controllers through the deployment harness, real processes over loopback UDP in
lockstep: the SE(3) and PX4-cascade baselines on the paper scenario (and at the rates
level), the airframes by --vehicle-config, the example plug-in package found through
its installed entry point, and a controller that faults mid-flight (exit 11, the
vehicle left in Hold or Land)."""

from __future__ import annotations

import csv
import os
import subprocess
import sys

import pytest

from tests.helpers import REPO
from tests.integration.offboard_run import offboard_cmd, run_offboard, short_scenario

pytestmark = pytest.mark.slow  # real processes over UDP: seconds per test

HOVER_START = ("--lockstep", "--start", "hover", "--start-mode", "offboard", "--end", "hold")
FIX = "tests.plugin_fixtures"
EXAMPLE = REPO / "examples" / "pd_controller"


def last_truth(run_dir) -> dict:
    with open(run_dir / "vehicle" / "truth.csv") as f:
        rows = list(csv.DictReader(f))
    return rows[-1]


@pytest.mark.parametrize(
    ("controller", "rmse_max", "err_max"), [("se3", 0.10, 0.30), ("px4_cascade", 0.35, 0.65)]
)
def test_baseline_flies_the_paper_scenario_over_mavlink(tmp_path, controller, rmse_max, err_max):
    """The paper helix, 20 s, motors level. Measured with tools.compare_controllers
    --mavlink: se3 0.0779 / 0.2137 m, px4_cascade 0.3003 / 0.5464 m (RMSE / max), the
    same as in process to 4 decimals."""
    r = run_offboard("--controller", controller, *HOVER_START, "--no-figures",
                     log_dir=tmp_path / "runs", timeout=600)  # fmt: skip
    assert r.rc == 0, r
    s = r.summary
    assert s["flight_ticks"] == 5000 and s["controller"] == controller
    assert s["tracking_rmse_m"] < rmse_max and s["tracking_max_error_m"] < err_max, s
    cols = r.ticks
    assert any(k.startswith("diag_") for k in cols)  # the controller's declared columns


@pytest.mark.parametrize("controller", ["se3", "px4_cascade"])
def test_baseline_flies_at_the_rates_level(tmp_path, controller):
    """SET_ATTITUDE_TARGET body rates + thrust: the vehicle's own rate loop closes it."""
    sc = short_scenario(tmp_path, 5.0)  # the 4 s disturbance step included
    r = run_offboard("--controller", controller, "--output", "rates", "--scenario", str(sc),
                     *HOVER_START, "--no-figures", log_dir=tmp_path / "runs")  # fmt: skip
    assert r.rc == 0, r
    assert r.summary["tracking_rmse_m"] < 0.4 and r.summary["tracking_max_error_m"] < 0.8


@pytest.mark.parametrize("airframe", ["x500", "crazyflie", "paper_plus"])
def test_vehicle_config_flies_each_airframe(tmp_path, airframe):
    """--vehicle-config: the controller's nominal model and the bundled vehicle's
    physics; IBS-CF picks configs/controller_airframe/<airframe>_ibs_cf.yaml where the
    airframe needs its own thrust limits."""
    sc = short_scenario(tmp_path, 3.0)
    r = run_offboard("--controller", "ibs_cf", "--vehicle-config",
                     f"configs/vehicle/{airframe}.yaml", "--scenario", str(sc), *HOVER_START,
                     "--no-figures", log_dir=tmp_path / "runs")  # fmt: skip
    assert r.rc == 0, r
    assert r.summary["tracking_max_error_m"] < 0.4
    cfg = (r.run_dir / "config.yaml").read_text()
    assert f"vehicle/{airframe}.yaml" in cfg
    if airframe != "paper_plus":
        assert f"controller_airframe/{airframe}_ibs_cf.yaml" in cfg


@pytest.mark.parametrize(
    ("how", "end", "mode"), [("nan", "land", "Land"), ("raise", "hold", "Hold")]
)
def test_a_controller_fault_ends_the_flight_in_the_safe_mode(tmp_path, how, end, mode):
    cfg = tmp_path / "fault.yaml"
    cfg.write_text(f"after_steps: 250\nhow: {how}\n")  # 1 s into the flight
    r = run_offboard("--controller", f"{FIX}:FaultAfter", "--controller-config", str(cfg),
                     "--lockstep", "--start", "hover", "--start-mode", "offboard", "--end", end,
                     "--no-figures", log_dir=tmp_path / "runs")  # fmt: skip
    assert r.rc == 11, r
    detail = "non-finite motors output" if how == "nan" else "RuntimeError: deliberate failure"
    assert "controller fault at t = " in r.stderr and detail in r.stderr
    assert "phase fly -> safe" in r.events
    s = r.summary
    assert s["exit_name"] == "CONTROLLER_FAULT" and s["flight_ticks"] == 251
    truth = last_truth(r.run_dir)
    if end == "land":
        assert truth["armed"] in ("0", "False") and float(truth["pz_enu_m"]) < 0.05
    else:
        assert truth["mode"] == mode
    # after the fault the hover output went out, never a NaN: the vehicle stayed upright
    assert all(abs(float(v)) < 0.5 for v in r.ticks["phi_rad"])


def test_the_example_package_is_found_by_its_entry_point_and_flies(tmp_path):
    """pip installs examples/pd_controller (into a folder, not the shared venv); with it
    on the path offboard lists pd_example as an entry point and flies it. (.ci/run's
    plugin stage does the editable install into CI's venv.)"""
    target = tmp_path / "site"
    subprocess.run([sys.executable, "-m", "pip", "install", "--quiet", "--no-deps",
                    "--no-build-isolation", "--target", str(target), str(EXAMPLE)],
                   check=True, capture_output=True, timeout=300)  # fmt: skip
    env = dict(os.environ, PYTHONPATH=str(target))
    listed = subprocess.run([sys.executable, "-m", "offboard", "--list-controllers"], cwd=REPO,
                            capture_output=True, text=True, env=env, timeout=60)  # fmt: skip
    line = next(ln for ln in listed.stdout.splitlines() if ln.startswith("pd_example"))
    assert "motors, thrust_torque, rates, attitude" in line
    assert "ibs_pd_example.controller:PDController (ibs-pd-example 0.1.0)" in line
    sc = short_scenario(tmp_path, 5.0)
    cmd = offboard_cmd("--controller", "pd_example", "--scenario", str(sc), *HOVER_START,
                       "--no-figures", log_dir=tmp_path / "runs")  # fmt: skip
    p = subprocess.run(cmd, cwd=REPO, capture_output=True, text=True, env=env, timeout=300)
    assert p.returncode == 0, p.stderr[-2000:]
    assert "pd_example -> motors" in p.stdout
