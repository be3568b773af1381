"""One short real-time flight against the bundled vehicle, and SIGTERM."""

from __future__ import annotations

import json
import signal
import subprocess
import time

import numpy as np
import pytest

from tests.helpers import REPO
from tests.integration.offboard_run import (
    Result,
    offboard_cmd,
    run_offboard,
    short_scenario,
    wait_for_phase,
)

pytestmark = pytest.mark.slow  # real processes over UDP: seconds per test


def test_short_real_time_flight(tmp_path):
    sc = short_scenario(tmp_path, 4.0)
    r = run_offboard("--scenario", str(sc), "--no-figures", log_dir=tmp_path / "runs", timeout=90)
    assert r.rc == 0, r
    s = r.summary
    t = s["timing"]
    # Behaviour, not performance (a shared 2-core CI machine): in flight the loop
    # keeps its absolute deadlines (ticks served + deadlines skipped = 250 per second
    # of wall clock whatever the load: 249.9 and 246.3 Hz measured, the latter while
    # serving 153 Hz on a loaded machine; the last tick's lateness is in the span; a
    # loop paced by sleep(period) plus work falls behind and skips none; the served
    # rate is a benchmark figure), the state it uses is recent (TIMESYNC-mapped age
    # below 5 periods = the stale bound, 20 ms), and the helix is tracked as in
    # lockstep (bounds 2x).
    assert abs(s["timing_flight"]["deadline_rate_hz"] - 250.0) < 5.0, s["timing_flight"]
    assert t["state_age_p50_ms"] < 20.0, t
    assert s["timesync_rtt_ms"] is not None and s["timesync_rtt_ms"] < 50.0
    assert 3.9 < s["flight_time_s"] <= 4.0
    assert s["tracking_rmse_m"] < 0.3 and s["tracking_max_error_m"] < 0.6, s
    ticks = r.ticks
    tc = np.array(ticks["t_ctrl_s"])
    # tick times are k * period (deadline indices): skipped ticks leave gaps,
    # never duplicates
    assert np.all(np.diff(tc) > 0)
    assert "land: ACCEPTED" in r.events and "disarm: ACCEPTED" in r.events
    assert (r.run_dir / "offboard.tlog").stat().st_size > 10_000
    # motors output (a direct level): in OFFBOARD the vehicle applies each setpoint
    # on arrival, within the physics step under way (delay 0); only the setpoints
    # streamed before the switch (~1.2 s of the run) wait for a step
    stats_line = (r.run_dir / "vehicle.log").read_text().rsplit("sim_bridge: stats ", 1)[1]
    vstats = json.loads(stats_line.splitlines()[0])
    assert vstats["setpoint_apply_delay_p50_ms"] == 0.0, vstats


def test_sigterm_in_flight_ends_in_hold_with_complete_logs(tmp_path):
    log_dir = tmp_path / "runs"
    cmd = offboard_cmd("--end", "hold", "--no-figures", log_dir=log_dir)
    proc = subprocess.Popen(
        cmd, cwd=REPO, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True
    )
    try:
        run_dir = wait_for_phase(log_dir, "fly", timeout=40)
        # the events log can show "-> fly" before the first flight tick (it is
        # flushed every 0.5 s): let ~75 ticks at 250 Hz run, then stop
        time.sleep(0.3)
        proc.send_signal(signal.SIGTERM)
        out, err = proc.communicate(timeout=20)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.communicate()
    r = Result(subprocess.CompletedProcess(cmd, proc.returncode, out, err), log_dir)
    assert r.run_dir == run_dir
    assert r.rc == 143, r
    assert "SIGTERM" in r.events and "hold: ACCEPTED" in r.events
    s = r.summary
    assert s["exit_name"] == "TERMINATED" and s["flight_ticks"] > 0
    assert "bundled vehicle stopped (exit code 0)" in r.events
    assert r.ticks["phase"][-1] in ("safe", "done", "fly")
