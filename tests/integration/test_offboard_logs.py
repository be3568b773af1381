"""Nothing lost: offboard stopped mid-flight by SIGINT, SIGTERM, an error exit
(the vehicle killed: exit 6) or SIGKILL; its per-tick log, .tlog, events and
summary are read back and hold the flight up to the stop.

Time references: events.log stamps are CLOCK_MONOTONIC, shared with this test
process; .tlog records carry unix time. Tolerances are a few hundred ms for
scheduling on a busy 2-core machine (a signal is handled at the next tick,
4 ms; logs are flushed every 0.5 s and at exit)."""

from __future__ import annotations

import signal
import time

import pytest

from offboard.runlog import BASE_COLUMNS
from tests.integration.offboard_faults_common import (
    Flight,
    event_time,
    read_tlog,
    wait_for_event,
)
from tests.integration.offboard_run import short_scenario

pytestmark = pytest.mark.slow  # real processes over UDP: seconds per test

CASES = {
    "SIGINT": (130, "stop requested: SIGINT"),
    "SIGTERM": (143, "stop requested: SIGTERM"),
    "error": (6, "stop requested: no fresh state"),
}


def _csv_rows(path):
    """ticks.csv as complete rows (a final partial line, possible only after
    SIGKILL, is reported separately)."""
    text = path.read_text()
    lines = text.split("\n")
    partial = lines.pop() if not text.endswith("\n") else ""
    header = lines[0].split(",")
    rows = [line.split(",") for line in lines[1:] if line]
    assert all(len(r) == len(header) for r in rows), "a row with missing columns"
    return header, rows, partial


def _fly(tmp_path):
    sc = short_scenario(tmp_path, 30.0)
    f = Flight(tmp_path, sc, "--end", "hold")
    run_dir = wait_for_event(f.log_dir, "-> fly", 30)
    time.sleep(1.5)
    return f, run_dir


@pytest.mark.parametrize("how", list(CASES))
def test_logs_complete_up_to_the_stop(tmp_path, how):
    code, needle = CASES[how]
    f, run_dir = _fly(tmp_path)
    try:
        t_kill, unix_kill = time.monotonic(), time.time()
        if how == "error":
            f.vehicle.kill()
        else:
            f.proc.send_signal(signal.SIGINT if how == "SIGINT" else signal.SIGTERM)
        r = f.wait(30)
    finally:
        f.close()
    assert r.rc == code, r
    assert r.run_dir == run_dir
    ev = r.events
    t_fly = event_time(ev, "-> fly")
    t_stop = event_time(ev, needle)
    if how == "error":  # detected after stale_abort_s (0.5 s) without a state
        assert 0.45 < t_stop - t_kill < 1.0, (t_stop, t_kill)
        assert "FAILED: the vehicle stopped talking" in ev  # and then total silence
        assert "state stream stopped" in r.stderr or "stopped talking" in r.stderr, r
        assert (r.run_dir / "config.yaml").exists()
    else:  # handled at the next tick
        assert 0.0 <= t_stop - t_kill < 0.3, (t_stop, t_kill)
    assert ev.rstrip().endswith("-> done")
    # ticks.csv: complete rows with every column, the flight up to the stop
    header, rows, partial = _csv_rows(r.run_dir / "ticks.csv")
    assert header[: len(BASE_COLUMNS)] == BASE_COLUMNS and partial == ""
    ph = header.index("phase")
    ts = header.index("t_scenario_s")
    fly = [row for row in rows if row[ph] == "fly"]
    last_fly_t = float(fly[-1][ts])
    # the last flight row is at the stop (flight time = stop - start of flight)
    assert abs(last_fly_t - (t_stop - t_fly)) < 0.3, (last_fly_t, t_stop - t_fly)
    # summary.json agrees with ticks.csv
    s = r.summary
    assert s["exit_code"] == code and s["flight_ticks"] == len(fly)
    assert s["flight_time_s"] == pytest.approx(last_fly_t, abs=1e-5)
    # the .tlog is readable to the end and holds both directions up to the stop
    msgs = read_tlog(r.run_dir / "offboard.tlog")
    sent = [m for m in msgs if m.get_srcSystem() == 245]
    got = [m for m in msgs if m.get_srcSystem() == 1]
    assert len(sent) > 300 and len(got) > 300
    if how == "error":  # the vehicle's last frames are at its death
        assert abs(got[-1]._timestamp - unix_kill) < 0.3
    else:  # after the signal offboard asked for Hold: in the tlog
        hold = [m for m in sent if m.get_type() == "COMMAND_LONG" and m.command == 176]
        assert hold and hold[-1]._timestamp >= unix_kill - 0.05
        assert sent[-1]._timestamp >= unix_kill


def test_sigkill_loses_at_most_the_last_half_second(tmp_path):
    # No handler runs on SIGKILL: what is on disk is what was flushed (every 0.5 s).
    f, run_dir = _fly(tmp_path)
    try:
        t_kill = time.monotonic()
        f.proc.kill()
        f.proc.communicate()
    finally:
        f.close()
    ev = (run_dir / "events.log").read_text()
    t_fly = event_time(ev, "-> fly")
    header, rows, _partial = _csv_rows(run_dir / "ticks.csv")
    ph, ts = header.index("phase"), header.index("t_scenario_s")
    last = max(float(r[ts]) for r in rows if r[ph] == "fly")
    assert (t_kill - t_fly) - last < 0.6 + 0.1, (last, t_kill - t_fly)
    msgs = read_tlog(run_dir / "offboard.tlog")  # readable; a cut last frame is skipped
    assert len(msgs) > 300
    assert not (run_dir / "summary.json").exists()  # no summary: the run did not end
