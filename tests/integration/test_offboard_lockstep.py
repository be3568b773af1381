"""offboard against the bundled vehicle in lockstep: every controller x output
level flies the paper helix within bounds; the MAVLink loop reproduces the
in-process loop, and a rate for which it could not is refused on every side; the
full session (arm, takeoff, settle, fly, land, disarm)."""

from __future__ import annotations

import subprocess
import sys
import time

import numpy as np
import pytest

from offboard.controllers import load_controller_params
from quadcore.airframe import VehicleParams
from quadcore.config import ConfigError, load_config
from quadcore.scenario import load_scenario
from tests.helpers import REPO, SimBridge, free_udp_port
from tests.integration.offboard_run import run_offboard, short_scenario
from tools.closed_loop_mavlink_view import run_closed_loop_mavlink

pytestmark = pytest.mark.slow  # real processes over UDP: seconds per test

HOVER_START = ("--lockstep", "--start", "hover", "--start-mode", "offboard", "--end", "hold")


@pytest.mark.parametrize("output", ["motors", "thrust_torque", "rates", "attitude"])
@pytest.mark.parametrize("controller", ["ibs", "ibs_cf"])
def test_each_controller_and_output_level_tracks_the_helix(tmp_path, controller, output):
    # 8 s of the paper helix: the climb and the x step disturbance at 4 s.
    sc = short_scenario(tmp_path, 8.0)
    r = run_offboard(
        "--controller", controller, "--output", output, "--scenario", str(sc), *HOVER_START,
        "--no-figures", log_dir=tmp_path / "runs",
    )  # fmt: skip
    assert r.rc == 0, r
    s = r.summary
    assert s["flight_ticks"] == 2000  # 8 s at 250 Hz, every state answered once
    # Bounds: the in-process loop gives RMSE 0.05-0.07 m, max 0.2-0.25 m on the
    # full 20 s run at every level; a broken conversion (sign, frame, scale)
    # diverges (> 5 m) or leaves metres of error.
    assert s["tracking_rmse_m"] < 0.15, s
    assert s["tracking_max_error_m"] < 0.4, s
    assert s["timing"]["stale_ticks"] == 0 and s["timing"]["overruns"] == 0
    t = r.ticks
    fly = [i for i, p in enumerate(t["phase"]) if p == "fly"]
    assert len(fly) == 2000
    assert t["t_scenario_s"][fly[0]] == 0.0
    # every state answered exactly once: vehicle times strictly increase by one period
    vt = np.array([t["vehicle_time_us"][i] for i in fly])
    assert np.all(np.diff(vt) == 4000)
    for f in ("offboard.tlog", "config.yaml", "summary.json", "vehicle/truth.csv"):
        assert (r.run_dir / f).exists(), f


@pytest.mark.parametrize("controller", ["ibs", "ibs_cf"])
def test_lockstep_mavlink_loop_reproduces_the_in_process_loop(tmp_path, controller):
    r = run_offboard(
        "--controller", controller, "--output", "motors", *HOVER_START, "--no-figures",
        log_dir=tmp_path / "runs",
    )  # fmt: skip
    assert r.rc == 0, r
    t = r.ticks
    fly = [i for i, p in enumerate(t["phase"]) if p == "fly"]
    pos = np.array([[t[c][i] for c in ("x_m", "y_m", "z_m")] for i in fly])
    vehicle = load_config(REPO / "configs/vehicle/px4_quad_x.yaml", VehicleParams)
    scenario = load_scenario(str(REPO / "configs/scenario/paper_helix.yaml"))
    params = load_controller_params(str(REPO / f"configs/controller/{controller}.yaml"))
    ref = run_closed_loop_mavlink(vehicle, params, scenario)
    assert pos.shape == ref.pos_enu.shape == (5000, 3)
    # ticks.csv keeps 9 significant digits (5e-9 m at 5 m): well below 1e-6 m
    assert np.abs(pos - ref.pos_enu).max() < 1e-6


def test_lockstep_refuses_a_rate_that_does_not_divide_the_physics_rate(tmp_path):
    # 300 Hz against the scenario's 1 kHz physics: the vehicle could only step 3 ms per
    # 3.333 ms period, so the two sides would fly two clocks and lockstep would no
    # longer equal the in-process loop. All three refuse it the same way, naming both
    # keys: the in-process loop, offboard (exit 2, before any run folder or vehicle)
    # and the vehicle itself.
    vehicle = load_config(REPO / "configs/vehicle/px4_quad_x.yaml", VehicleParams)
    scenario = load_scenario(str(REPO / "configs/scenario/paper_helix.yaml"))
    params = load_controller_params(str(REPO / "configs/controller/ibs_cf.yaml"))
    with pytest.raises(ConfigError, match="'control_rate_hz' .300 Hz. must divide"):
        run_closed_loop_mavlink(vehicle, params, scenario, control_rate_hz=300.0)
    r = run_offboard("--lockstep", "--rate-hz", "300", log_dir=tmp_path / "runs")
    assert r.rc == 2 and r.run_dir is None, r
    for s in ("'scheduler.rate_hz' (300 Hz)", "'physics_rate_hz' of", "paper_helix.yaml"):
        assert s in r.stderr, r
    sim = subprocess.run(
        [sys.executable, "-m", "sim_bridge.cli", "--lockstep", "--lockstep-rate-hz", "300",
         "--udp", str(free_udp_port()), "--bind-port", "0", "--gcs-port", "0"],
        cwd=REPO, capture_output=True, text=True, timeout=60,
    )  # fmt: skip
    assert sim.returncode == 2 and "'lockstep.rate_hz' (300 Hz) must divide" in sim.stderr


def test_full_session_from_the_ground_in_lockstep(tmp_path):
    sc = short_scenario(tmp_path, 3.0)
    r = run_offboard("--lockstep", "--scenario", str(sc), log_dir=tmp_path / "runs")
    assert r.rc == 0, r
    ev = r.events
    order = [
        "autopilot heartbeat: px4",
        "SET_MESSAGE_INTERVAL ODOMETRY: ACCEPTED",
        "phase configure -> wait_state",
        "phase wait_state -> prestream",
        "arm: ACCEPTED",
        "switch to OFFBOARD: ACCEPTED",
        "phase switch -> takeoff",
        "phase takeoff -> settle",
        "settled at the reference start: flight t = 0",
        "end of flight: scenario complete",
        "land: ACCEPTED",
        "phase landing -> disarm",
        "disarm: ACCEPTED",
        "phase disarm -> done",
    ]
    pos = [ev.index(o) for o in order]
    assert pos == sorted(pos), ev
    s = r.summary
    assert s["hover_thrust_norm"] == pytest.approx(22.0725 / 64.8, abs=1e-4)
    assert s["flight_ticks"] == 750 and s["tracking_max_error_m"] < 0.3
    t = r.ticks
    phases = t["phase"]
    # > 1 s (250 states) of setpoints before the switch to OFFBOARD was requested
    assert phases.index("switch") >= 250
    # at the flight start the vehicle is at the reference start, at rest
    i0 = phases.index("fly")
    assert abs(t["z_m"][i0] - 1.0) < 0.1 and abs(t["x_m"][i0] - 2.0) < 0.1
    # landed at the end: on the ground below the end point
    assert t["z_m"][-1] < 0.1
    figs = list((r.run_dir / "figures").glob("*.png"))
    assert len(figs) == 4


def test_external_lockstep_vehicle_started_first(tmp_path):
    """`offboard --vehicle external --lockstep` against a lockstep sim_bridge that was
    already waiting (its first state went out before offboard listened): asking for
    the ODOMETRY rate makes the vehicle send the waiting step's state again."""
    sc = short_scenario(tmp_path, 2.0)
    sim = SimBridge("--lockstep", "--start", "hover", "--scenario", str(sc))
    try:
        time.sleep(1.0)  # the vehicle sent step 0 to nobody and now waits
        r = run_offboard(
            "--vehicle", "external", "--controller", "ibs_cf", "--scenario", str(sc),
            "--lockstep", "--end", "hold", "--no-figures", log_dir=tmp_path / "runs",
            port=sim.api_port,
        )  # fmt: skip
    finally:
        assert sim.stop() == 0
    assert r.rc == 0, r
    assert r.summary["flight_ticks"] == 500  # 2 s at 250 Hz, every state answered once
    assert r.summary["tracking_rmse_m"] < 0.15
