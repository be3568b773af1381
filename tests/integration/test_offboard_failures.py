"""Failures: each a clear message, a defined exit code and complete logs."""

from __future__ import annotations

import os
import subprocess
import time

from pymavlink import mavutil

from tests.helpers import REPO, SimBridge, free_udp_port
from tests.integration.offboard_run import (
    Result,
    offboard_cmd,
    run_offboard,
    sim_config_with,
    wait_for_phase,
)

os.environ["MAVLINK20"] = "1"


def assert_complete_logs(r: Result, exit_code: int) -> None:
    for f in ("ticks.csv", "events.log", "config.yaml", "summary.json", "offboard.tlog"):
        assert (r.run_dir / f).exists(), f
    assert r.summary["exit_code"] == exit_code


def test_no_vehicle_is_exit_3_naming_the_port(tmp_path):
    port = free_udp_port()
    t0 = time.monotonic()
    r = run_offboard(
        "--vehicle", "external", "--heartbeat-timeout-s", "1.5", port=port,
        log_dir=tmp_path / "runs",
    )  # fmt: skip
    assert r.rc == 3, r
    assert time.monotonic() - t0 < 10.0
    assert f"127.0.0.1:{port}" in r.stderr and f"sim_bridge --udp {port}" in r.stderr
    assert_complete_logs(r, 3)


def test_bad_config_is_exit_2_naming_the_key(tmp_path):
    bad = tmp_path / "bad.yaml"
    text = (REPO / "configs/offboard/default.yaml").read_text()
    bad.write_text(text.replace("stale_state_s: 0.02", "stale_state_s: -0.02"))
    r = run_offboard("--config", str(bad), log_dir=tmp_path / "runs")
    assert r.rc == 2, r
    assert "scheduler.stale_state_s" in r.stderr and str(bad) in r.stderr
    assert r.run_dir is None  # nothing started


def test_bad_cli_value_is_exit_2(tmp_path):
    r = run_offboard("--rate-hz", "fast", log_dir=tmp_path / "runs")
    assert r.rc == 2 and "--rate-hz" in r.stderr and "not a number" in r.stderr, r
    r = run_offboard("--controller", "pid", log_dir=tmp_path / "runs")
    assert r.rc == 2 and "invalid choice: 'pid'" in r.stderr, r


def _external_flight(tmp_path, action):
    """offboard --vehicle external against a real-time sim_bridge that starts
    airborne in OFFBOARD; ``action(sim)`` is done once the flight runs."""
    port = free_udp_port()
    cfg = sim_config_with(tmp_path, start_mode="offboard")
    sim = SimBridge("--config", str(cfg), "--start", "hover", api_port=port)
    log_dir = tmp_path / "runs"
    cmd = offboard_cmd("--vehicle", "external", "--no-figures", port=port, log_dir=log_dir)
    proc = subprocess.Popen(
        cmd, cwd=REPO, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True
    )
    try:
        wait_for_phase(log_dir, "fly", timeout=20)
        time.sleep(0.5)
        action(sim)
        out, err = proc.communicate(timeout=20)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.communicate()
        sim.stop(9)
    return Result(subprocess.CompletedProcess(cmd, proc.returncode, out, err), log_dir)


def test_vehicle_killed_mid_flight_is_exit_6(tmp_path):
    r = _external_flight(tmp_path, lambda sim: sim.proc.kill())
    assert r.rc == 6, r
    assert "stopped talking" in r.stderr or "state stream stopped" in r.stderr
    assert_complete_logs(r, 6)
    assert r.summary["flight_ticks"] > 50


def test_vehicle_failsafe_mode_change_is_exit_5(tmp_path):
    def force_hold(sim: SimBridge) -> None:
        # A GCS (or the vehicle's own failsafe) switches to Hold: offboard must notice.
        gcs = mavutil.mavlink_connection(
            f"udpout:127.0.0.1:{sim.bind_port}", source_system=255, source_component=190
        )
        gcs.mav.command_long_send(1, 1, 176, 0, 1, 4, 3, 0, 0, 0, 0)  # AUTO.LOITER (Hold)
        gcs.close()

    r = _external_flight(tmp_path, force_hold)
    assert r.rc == 5, r
    assert "left OFFBOARD on its own (now AUTO.HOLD" in r.stderr
    assert_complete_logs(r, 5)
