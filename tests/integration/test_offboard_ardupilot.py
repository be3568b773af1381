"""offboard against sim_bridge's ArduCopter persona: the paper scenario through
GUIDED (arm, GUIDED NAV_TAKEOFF, stream, land, disarm) at the attitude and rates
levels, bundled (``--persona ardupilot``) and external, lockstep and real time;
the state built from LOCAL_POSITION_NED + ATTITUDE_QUATERNION; the session's
ArduPilot rules (mode numbers, GUIDED as "offboard accepted", MOT_THST_HOVER)."""

from __future__ import annotations

import time

import pytest
import yaml

from tests.helpers import REPO, SimBridge
from tests.integration.offboard_run import run_offboard, short_scenario

pytestmark = pytest.mark.slow

GUIDED_SESSION = [
    "autopilot heartbeat: ardupilot, mode STABILIZE, disarmed",
    "SET_MESSAGE_INTERVAL 32: ACCEPTED",  # LOCAL_POSITION_NED
    "SET_MESSAGE_INTERVAL 31: ACCEPTED",  # ATTITUDE_QUATERNION
    "GUID_OPTIONS 0 -> 8 (thrust as thrust)",
    "switch to GUIDED: ACCEPTED",
    "vehicle says: Arming motors",
    "arm: ACCEPTED",
    "GUIDED takeoff: ACCEPTED",
    "phase climb -> takeoff",
    "settled at the reference start: flight t = 0",
    "end of flight: scenario complete",
    "land: ACCEPTED",
    "vehicle says: Disarming motors",  # ArduCopter LAND disarms on touchdown
    "phase landing -> done",
]


def test_bundled_lockstep_session_through_guided(tmp_path):
    """The whole GUIDED session, attitude level. (The rates level from the ground
    through the same session: test_external_lockstep_ardupilot_vehicle_from_the_ground;
    the session's steps do not depend on the level.)"""
    sc = short_scenario(tmp_path, 3.0)
    r = run_offboard(
        "--persona", "ardupilot", "--lockstep", "--controller", "ibs_cf", "--output", "attitude",
        "--scenario", str(sc), "--no-figures", log_dir=tmp_path / "runs", timeout=240,
    )  # fmt: skip
    assert r.rc == 0, r
    ev = r.events
    pos = [ev.index(o) for o in GUIDED_SESSION]
    assert pos == sorted(pos), ev
    assert "ODOMETRY" not in ev  # ArduCopter has no ODOMETRY stream
    s = r.summary
    assert s["autopilot"] == "ardupilot"
    # MOT_THST_HOVER read for the hover thrust (the vehicle's own value)
    assert s["hover_thrust_norm"] == pytest.approx(22.0725 / 64.8, abs=1e-4)
    assert s["flight_ticks"] == 750 and s["tracking_max_error_m"] < 0.3
    t = r.ticks
    assert t["z_m"][-1] < 0.1  # landed


def test_the_two_personas_fly_the_same_lockstep_loop(tmp_path):
    """Airborne at the helix start in OFFBOARD / GUIDED, rates level: the same plant
    and the same rate loop, so the tracking agrees. (At the attitude level it need
    not: the vehicle's angle loop has each autopilot's gains, ArduCopter's
    ATC_ANG_RLL_P 4.5 against PX4's MC_ROLL_P 6.5.)"""
    sc = short_scenario(tmp_path, 4.0)
    rmse = {}
    for persona in ("px4", "ardupilot"):
        r = run_offboard(
            "--persona", persona, "--lockstep", "--controller", "ibs_cf", "--output",
            "rates", "--start", "hover", "--start-mode", "offboard", "--end", "hold",
            "--scenario", str(sc), "--no-figures", log_dir=tmp_path / persona, timeout=240,
        )  # fmt: skip
        assert r.rc == 0, r
        assert r.summary["flight_ticks"] == 1000
        rmse[persona] = r.summary["tracking_rmse_m"]
    assert rmse["ardupilot"] == pytest.approx(rmse["px4"], rel=0.1, abs=0.005), rmse


def test_external_lockstep_ardupilot_vehicle_from_the_ground(tmp_path):
    sc = short_scenario(tmp_path, 2.0)
    sim = SimBridge("--persona", "ardupilot", "--lockstep", "--scenario", str(sc))
    try:
        time.sleep(1.0)  # the vehicle waits in lockstep before offboard listens
        r = run_offboard(
            "--vehicle", "external", "--controller", "ibs_cf", "--output", "rates",
            "--scenario", str(sc), "--lockstep", "--no-figures", log_dir=tmp_path / "runs",
            port=sim.api_port, timeout=240,
        )  # fmt: skip
    finally:
        assert sim.stop() == 0
    assert r.rc == 0, r
    assert "switch to GUIDED: ACCEPTED" in r.events
    assert r.summary["flight_ticks"] == 500 and r.summary["tracking_max_error_m"] < 0.3


def test_real_time_bundled_attitude_through_guided(tmp_path):
    sc = short_scenario(tmp_path, 4.0)
    # offboard's staleness bounds relaxed for a shared, loaded machine (as in
    # tests/integration/test_mavproxy_gcs.py): what is tested is the GUIDED session
    cfg = yaml.safe_load((REPO / "configs/offboard/default.yaml").read_text())
    cfg["session"]["link_timeout_s"], cfg["session"]["stale_abort_s"] = 2.0, 1.5
    (tmp_path / "offboard.yaml").write_text(yaml.safe_dump(cfg))
    r = run_offboard(
        "--config", str(tmp_path / "offboard.yaml"),
        "--persona", "ardupilot", "--controller", "ibs_cf", "--output", "attitude",
        "--rate-hz", "100", "--scenario", str(sc), "--no-figures",
        log_dir=tmp_path / "runs", timeout=240,
    )  # fmt: skip
    assert r.rc == 0, r
    assert "GUIDED takeoff: ACCEPTED" in r.events
    assert r.summary["tracking_rmse_m"] < 0.5  # loose: a shared, loaded machine


def test_motor_level_refused_against_arducopter(tmp_path):
    sc = short_scenario(tmp_path, 2.0)
    r = run_offboard(
        "--persona", "ardupilot", "--lockstep", "--output", "motors", "--scenario", str(sc),
        "--no-figures", log_dir=tmp_path / "runs", timeout=120,
    )  # fmt: skip
    assert r.rc == 2, r
    assert "ardupilot takes no 'motors' setpoints" in r.stderr + r.stdout
