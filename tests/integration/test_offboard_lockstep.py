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
from tests.integration.offboard_run import run_offboard, short_scenario, vertical_error_m
from tests.integration.scale_check import check_scale
from tools.closed_loop_mavlink_view import run_closed_loop_mavlink

pytestmark = pytest.mark.slow  # real processes over UDP: seconds per test

HOVER_START = ("--lockstep", "--start", "hover", "--start-mode", "offboard", "--end", "hold")


HELIX_S = 8.0  # the climb and the x step disturbance at 4 s


@pytest.fixture(scope="module")
def helix_flight(tmp_path_factory):
    """(controller, output) -> the lockstep flight of HELIX_S s of the paper helix
    from hover, flown once for the module (lockstep is deterministic: the motors
    flights serve two tests)."""
    flights = {}

    def fly(controller: str, output: str):
        if (controller, output) not in flights:
            tmp = tmp_path_factory.mktemp(f"{controller}_{output}")
            sc = short_scenario(tmp, HELIX_S)
            flights[controller, output] = sc, run_offboard(
                "--controller", controller, "--output", output, "--scenario", str(sc),
                *HOVER_START, "--no-figures", log_dir=tmp / "runs",
            )  # fmt: skip
        return flights[controller, output]

    return fly


@pytest.mark.slow
@pytest.mark.parametrize("output", ["motors", "thrust_torque", "rates", "attitude"])
@pytest.mark.parametrize("controller", ["ibs", "ibs_cf"])
def test_each_controller_and_output_level_tracks_the_helix(helix_flight, controller, output):
    _sc, r = helix_flight(controller, output)
    assert r.rc == 0, r
    s = r.summary
    assert s["flight_ticks"] == 2000  # 8 s at 250 Hz, every state answered once
    # Bounds, measured over the 8 combinations (lockstep is deterministic: repeated
    # runs give the same numbers, so the spread is the one across controllers and
    # levels), against a deliberate 5 % thrust-scale error in the vehicle (x1.05 and
    # x0.95 on the thrust of every level, temporary patch, 2026-12-17):
    # - vertical error (where a thrust scale shows): baseline RMSE 0.0007-0.0028 m,
    #   max 0.0026-0.0105 m; with +-5 % RMSE 0.0250-0.0281 m, max 0.0494-0.0566 m.
    #   Bounds near the geometric means: RMSE 0.008 m (2.9x above the worst
    #   baseline, 3.1x below the best 5 % case), max 0.02 m (1.9x, 2.5x).
    # - 3D error: dominated by the helix start (the reference moves off while the
    #   vehicle is at rest), the same for any thrust scale: baseline RMSE
    #   0.070-0.093 m, max 0.207-0.249 m; with +-5 % RMSE 0.073-0.100 m, max
    #   0.205-0.257 m: no bound separates them; kept 1.2-1.3x above the baseline
    #   for gross errors (a broken sign or frame diverges, > 5 m).
    ez_rmse, ez_max = vertical_error_m(r.ticks)
    assert ez_rmse < 0.008 and ez_max < 0.02, (ez_rmse, ez_max)
    assert s["tracking_rmse_m"] < 0.12, s
    assert s["tracking_max_error_m"] < 0.3, s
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
    # cross-process scale on the bundled quad-X (tests/integration/test_offboard_scale.py
    # has the other airframes): the force and moments applied are the asked ones
    assert s["hover_thrust_norm"] == pytest.approx(22.0725 / 64.8, abs=1e-4)  # MPC_THR_HOVER
    check_scale(r.run_dir, output)


@pytest.mark.slow
@pytest.mark.parametrize("controller", ["ibs", "ibs_cf"])
def test_lockstep_mavlink_loop_reproduces_the_in_process_loop(helix_flight, controller):
    """The motors flight of the test above against the in-process loop over the same
    HELIX_S s (the y step at 10 s is the same mechanism on the other axis)."""
    sc, r = helix_flight(controller, "motors")
    assert r.rc == 0, r
    t = r.ticks
    fly = [i for i, p in enumerate(t["phase"]) if p == "fly"]
    pos = np.array([[t[c][i] for c in ("x_m", "y_m", "z_m")] for i in fly])
    vehicle = load_config(REPO / "configs/vehicle/px4_quad_x.yaml", VehicleParams)
    params = load_controller_params(str(REPO / f"configs/controller/{controller}.yaml"))
    ref = run_closed_loop_mavlink(vehicle, params, load_scenario(str(sc)))
    assert pos.shape == ref.pos_enu.shape == (round(HELIX_S * 250), 3)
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


@pytest.mark.slow
def test_full_session_from_the_ground_in_lockstep(ground_session_lockstep):
    r = ground_session_lockstep  # tests/integration/conftest.py: 3 s of the helix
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
    # vertical error: baseline RMSE 0.0032 m, max 0.0077 m; with a 5 % thrust-scale
    # error in the vehicle (x1.05 / x0.95, temporary patch) RMSE 0.038 / 0.043 m,
    # max 0.050 / 0.056 m (deterministic: no spread between runs). Bounds near the
    # geometric means: RMSE 0.01 m, max 0.02 m.
    ez_rmse, ez_max = vertical_error_m(r.ticks)
    assert ez_rmse < 0.01 and ez_max < 0.02, (ez_rmse, ez_max)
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


@pytest.mark.slow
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
    # 3D RMSE 0.145 m (the helix start; 0.141 / 0.161 m with a 5 % thrust error);
    # vertical: baseline RMSE 0.0038 m, max 0.0078 m; x1.05 / x0.95 thrust in the
    # vehicle (temporary patch): RMSE 0.039 / 0.046 m, max 0.050 / 0.056 m
    # (deterministic). Bounds near the geometric means: RMSE 0.012 m, max 0.02 m.
    assert r.summary["tracking_rmse_m"] < 0.15
    ez_rmse, ez_max = vertical_error_m(r.ticks)
    assert ez_rmse < 0.012 and ez_max < 0.02, (ez_rmse, ez_max)
