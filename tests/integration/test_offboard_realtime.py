"""One short real-time flight against the bundled vehicle, and SIGTERM."""

from __future__ import annotations

import json
import signal
import subprocess
import sys
import time

import numpy as np
import pytest

from tests.helpers import REPO
from tests.integration.offboard_run import (
    Result,
    offboard_cmd,
    run_offboard,
    short_scenario,
    vertical_error_m,
    wait_for_phase,
)
from tests.integration.scale_check import read_columns

pytestmark = pytest.mark.slow  # real processes over UDP: seconds per test


@pytest.mark.slow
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
    # Tracking bounds from this very run measured 5 times (load 3.4-4.8 on the shared
    # 2-core machine, 0-167 stale ticks) against a deliberate 5 % thrust-scale error
    # in the vehicle (x1.05: 3 runs, x0.95: 2 runs; temporary patch), 2026-12-17:
    # - vertical error: baseline RMSE 0.0033-0.0038 m, max 0.0086-0.0173 m; with
    #   +-5 % RMSE 0.035-0.043 m, max 0.050-0.087 m. Bounds near the geometric
    #   means: RMSE 0.012 m (3.2x above the worst baseline, 2.9x below the best
    #   5 % run), max 0.03 m (1.7x, 1.7x).
    # - 3D error, dominated by the helix start and the same for any thrust scale:
    #   baseline RMSE 0.135-0.138 m, max 0.180-0.185 m (5 % runs 0.130-0.145 m,
    #   0.174-0.198 m); bounds 1.45x and 1.9x above the baseline (were 0.3 / 0.6 m)
    ez_rmse, ez_max = vertical_error_m(r.ticks)
    assert ez_rmse < 0.012 and ez_max < 0.03, (ez_rmse, ez_max)
    assert s["tracking_rmse_m"] < 0.2 and s["tracking_max_error_m"] < 0.35, s
    ticks = r.ticks
    tc = np.array(ticks["t_ctrl_s"])
    # tick times are k * period (deadline indices): skipped ticks leave gaps,
    # never duplicates
    assert np.all(np.diff(tc) > 0)
    assert "land: ACCEPTED" in r.events and "disarm: ACCEPTED" in r.events
    assert (r.run_dir / "offboard.tlog").stat().st_size > 10_000
    # motors output (a direct level): in OFFBOARD the vehicle applies each setpoint
    # on arrival, within the physics step under way; one that arrives just after a
    # step ended, while the (late) vehicle has not integrated the next, drives that
    # next step from its start, which on the vehicle clock is no later than the
    # arrival. So no OFFBOARD setpoint takes effect after it arrived (waiting for a
    # physics step would put it up to 1 ms after). The setpoints streamed outside
    # OFFBOARD (before the switch, during the landing) do wait for a step, hence
    # the property is checked on those that arrived in OFFBOARD. in_offboard says
    # where a setpoint took effect, and the first to take effect in OFFBOARD may have
    # arrived just before the DO_SET_MODE that switched (offboard streams the
    # transfer setpoints with the request; seen in CI: the setpoint at 1.32020 s, the
    # command after it, effect at the 1.321 s step, in OFFBOARD), so a row counts
    # only if the setpoint before it took effect in OFFBOARD too.
    sps = read_columns(r.run_dir / "vehicle" / "setpoints.csv")
    rows = list(zip(sps["rx_vehicle_s"], sps["effect_vehicle_s"], sps["in_offboard"], strict=True))
    offboard = [(rx, eff) for (rx, eff, off), (*_, before) in zip(rows[1:], rows, strict=False)
                if off == 1.0 and before == 1.0]  # fmt: skip
    assert len(offboard) > 900 and len(rows) - len(offboard) > 250  # > 1 s of prestream
    late = [(rx, eff) for rx, eff in offboard if eff > rx + 1e-9]
    assert not late, late[:5]
    vstats = json.loads((r.run_dir / "vehicle" / "stats.json").read_text())
    on_arrival = sum(d == 0.0 for d in sps["apply_delay_ms"])  # within the step under way
    assert vstats["e2e_latency"]["setpoints"] >= on_arrival > 0
    # the vehicle's CPU time over the flight phase, read by offboard from its /proc at
    # the flight's two ends: a window of the flight's length (it closes on the tick
    # after the last FLY tick), and less than the vehicle's whole run (start-up too)
    window, fly_cpu = s["flight_cpu_vehicle_window_s"], s["flight_cpu_vehicle_s"]
    assert abs(window - s["flight_wall_s"]) < 0.1, s
    assert 0.0 < fly_cpu < s["cpu_vehicle_s"], s
    # both loops run under SCHED_FIFO 20 (scheduler.fifo_priority) where this machine
    # allows it, and say why not where it does not
    may = "import os; os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(20))"
    allowed = subprocess.run([sys.executable, "-c", may], capture_output=True).returncode == 0
    for got in (s["realtime_cpu"]["scheduling"], vstats["scheduling"]):
        assert got == "SCHED_FIFO 20" if allowed else got.startswith("SCHED_OTHER (SCHED_FIFO"), got


@pytest.mark.slow
def test_sigterm_in_flight_ends_in_hold_with_complete_logs(tmp_path):
    log_dir = tmp_path / "runs"
    # from hover in OFFBOARD (the bundled vehicle airborne at the helix start): in
    # flight within a second or two, without the takeoff the flight above covers
    cmd = offboard_cmd(
        "--start", "hover", "--start-mode", "offboard", "--end", "hold", "--no-figures",
        log_dir=log_dir,
    )  # fmt: skip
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
