"""Faults as offboard sees them, with real processes over loopback UDP:
vehicle restarted mid-flight, a stalled controller tick, link loss windows
(0.2 s, 1 s, 5 s) in each direction. Each has its documented outcome
(docs/offboard.md, "Faults").

Real time on a shared machine: the assertions are about behaviour (exit code,
phase, counts with tolerances of several periods), never about speed.
"""

from __future__ import annotations

import time

import numpy as np
import pytest

from tests.integration.offboard_faults_common import (
    Flight,
    event_time,
    offboard_config,
    read_tlog,
    wait_for_event,
)
from tests.integration.offboard_run import short_scenario

pytestmark = pytest.mark.slow  # real processes over UDP: seconds per test

PERIOD = 0.004  # 250 Hz


def test_vehicle_restarted_mid_flight_is_detected_and_ends_safely_exit_10(tmp_path):
    # link_timeout_s and stale_abort_s 3 s: long enough for a restart (~1 s to start
    # sim_bridge) to be seen as a restart; with the defaults a restart slower than
    # 0.5 s ends as a lost state stream first (exit 6) - also safe
    cfg = offboard_config(tmp_path, session={"link_timeout_s": 3.0, "stale_abort_s": 3.0})
    sc = short_scenario(tmp_path, 30.0)
    f = Flight(tmp_path, sc, "--config", str(cfg), "--end", "hold")
    try:
        wait_for_event(f.log_dir, "-> fly", 30)
        time.sleep(1.5)  # the vehicle clock is now well past restart_backstep_s
        f.vehicle.kill()
        f.vehicle.start()  # same ports, same command line: airborne, armed, OFFBOARD
        r = f.wait(30)
    finally:
        f.close()
    assert r.rc == 10, r
    assert "the vehicle restarted: its clock went back" in r.stderr
    ev = r.events
    assert "hold: ACCEPTED" in ev  # the restarted vehicle was put in Hold
    assert r.summary["exit_name"] == "VEHICLE_RESTARTED"
    assert r.summary["session"]["states_behind"] >= 3


@pytest.mark.parametrize("stall_s", [0.3])
def test_stalled_tick_is_skipped_and_counted_never_burst(tmp_path, stall_s):
    cfg = offboard_config(tmp_path, faults={"stall_at_s": 1.0, "stall_s": stall_s})
    sc = short_scenario(tmp_path, 3.0)
    f = Flight(tmp_path, sc, "--config", str(cfg), "--end", "hold")
    try:
        r = f.wait(40)
    finally:
        f.close()
    # the stall (0.3 s) is shorter than the vehicle's COM_OF_LOSS_T (1 s): it keeps
    # flying the last setpoint and offboard completes the scenario
    assert r.rc == 0, r
    assert "fault injection: stalling the tick" in r.events
    s = r.summary
    stats = s["link"]["scheduler"]
    # the deadlines missed during the stall are skipped (counted), within a few
    # periods of stall / period (the exact count depends on where in the period
    # the stall starts and on machine load)
    assert stats["overruns"] >= stall_s / PERIOD - 5, stats
    assert s["timing_flight"]["overruns"] >= stall_s / PERIOD - 5
    t = r.ticks
    fly = [i for i, p in enumerate(t["phase"]) if p == "fly"]
    tc = np.array([t["t_ctrl_s"][i] for i in fly])
    late = np.array([t["lateness_ms"][i] for i in fly])
    gaps = np.diff(tc)
    i = int(np.argmax(gaps))
    assert gaps[i] == pytest.approx(stall_s, abs=0.05)  # one jump over the stall ...
    # ... and no catch-up burst after it: a burst would run the missed ticks at
    # once, with lateness up to the stall length; skipped ticks resume on the grid
    assert late[i + 1 :].max() < stall_s * 1e3 / 2, late[i + 1 : i + 10]
    assert np.all(gaps > 0)
    assert s["tracking_max_error_m"] < 0.6  # the vehicle kept flying


def test_stall_longer_than_com_of_loss_t_lets_the_vehicle_fail_safe_exit_5(tmp_path):
    # 1.5 s without setpoints > COM_OF_LOSS_T (1 s): the vehicle holds on its own;
    # offboard, back from the stall, reports it and does not fight it
    cfg = offboard_config(tmp_path, faults={"stall_at_s": 0.5, "stall_s": 1.5})
    f = Flight(tmp_path, short_scenario(tmp_path, 3.0), "--config", str(cfg), "--end", "hold")
    try:
        r = f.wait(40)
    finally:
        f.close()
    assert r.rc == 5, r
    assert "left OFFBOARD on its own (now AUTO.HOLD" in r.stderr
    assert r.summary["link"]["scheduler"]["overruns"] >= 1.5 / PERIOD - 5


# (direction, window s, offboard config, vehicle args, exit code, what offboard sees)
LOSS = {
    # downlink (vehicle -> offboard) cut: offboard's state goes stale after
    # stale_state_s (20 ms); it re-sends the last setpoint, counted as stale ticks
    "down-0.2": ("down", 0.2, {}, (), 0),
    # longer than stale_abort_s (0.5 s): safe state (Hold) requested, exit 6 (at the
    # motors level 1 s of the last rotor speeds would drift metres)
    "down-1": ("down", 1.0, {}, (), 6),
    "down-5": ("down", 5.0, {}, (), 6),
    # uplink (offboard -> vehicle) cut: the vehicle misses setpoints; shorter than
    # its COM_OF_LOSS_T (1 s) it flies on, nothing for offboard to see
    "up-0.2": ("up", 0.2, {}, (), 0),
    # longer than COM_OF_LOSS_T (here 0.5 s): the vehicle fails safe to Hold and
    # offboard reports "left OFFBOARD on its own", exit 5
    "up-1": ("up", 1.0, {}, ("--offboard-loss-timeout-s", "0.5"), 5),
    "up-5": ("up", 5.0, {}, (), 5),
}


@pytest.mark.parametrize("case", list(LOSS))
def test_link_loss_window(tmp_path, case):
    direction, window, session, vargs, code = LOSS[case]
    cfg = offboard_config(tmp_path, session=session) if session else None
    sc = short_scenario(tmp_path, 4.0)
    args = ("--end", "hold") + (("--config", str(cfg)) if cfg else ())
    f = Flight(tmp_path, sc, *args, proxy=True, vehicle_args=vargs)
    try:
        wait_for_event(f.log_dir, "-> fly", 30)
        time.sleep(1.0)
        t_cut = f.proxy.cut(direction, window)
        r = f.wait(40)
        dropped = dict(f.proxy.dropped)
    finally:
        f.close()
    assert r.rc == code, r
    assert dropped[direction] > 0 and dropped["up" if direction == "down" else "down"] == 0
    s = r.summary
    stale = s["timing_flight"]["stale_ticks"]
    if direction == "down" and code == 0:
        # stale from stale_state_s after the cut to the first state after it (the
        # tolerances: scheduling and arrival phase, and hiccups of a loaded machine)
        expected = (window - 0.02) / PERIOD
        assert expected - 25 <= stale <= expected + 25, stale
        assert s["flight_time_s"] > 3.9  # flew the whole scenario
    if direction == "up" and code == 0:
        # offboard saw nothing wrong (a cut downlink would give ~45 stale ticks; a
        # few may come from scheduling hiccups on a loaded machine)
        assert stale < 25, s["timing_flight"]
        assert s["flight_time_s"] > 3.9
    if code == 6:
        assert "state stream stopped" in r.stderr, r
        # stale_abort_s after the last state before the cut (tolerance: scheduling)
        dt = event_time(r.events, "stop requested: no fresh state") - t_cut
        assert 0.45 < dt < 0.8, dt
        sent = [m for m in read_tlog(r.run_dir / "offboard.tlog")
                if m.get_type() == "COMMAND_LONG" and m.command == 176]  # fmt: skip
        assert sent and sent[-1].param2 == 4.0 and sent[-1].param3 == 3.0  # Hold requested
        assert s["tracking_max_error_m"] < 1.0  # stopped before the open loop drifted far
    if code == 5:
        assert "left OFFBOARD on its own (now AUTO.HOLD" in r.stderr, r
