"""``--log DIR``: a pymavlink-readable .tlog of both directions and a truth CSV, both
complete after SIGTERM (and SIGINT)."""

from __future__ import annotations

import csv
import math
import signal

import pytest

from sim_bridge.logs import TRUTH_COLUMNS
from tests.helpers import mavutil

pytestmark = pytest.mark.slow  # real processes over UDP: seconds per test

M = mavutil.mavlink


def test_logs_complete_after_sigterm(vehicle_and_client, tmp_path):
    sim, c = vehicle_and_client("--log", str(tmp_path))
    ack = c.command_long(M.MAV_CMD_COMPONENT_ARM_DISARM, 1)
    assert ack.result == M.MAV_RESULT_ACCEPTED
    c.collect(1.0)
    assert sim.stop(signal.SIGTERM) == 0
    log = mavutil.mavlink_connection(str(tmp_path / "sim_bridge.tlog"))
    seen: dict[tuple[str, int], int] = {}
    stamps = []
    while (m := log.recv_match()) is not None:
        if m.get_type() == "BAD_DATA":
            raise AssertionError("corrupt tlog record")
        key = (m.get_type(), m.get_srcSystem())
        seen[key] = seen.get(key, 0) + 1
        stamps.append(m._timestamp)
    assert seen[("HEARTBEAT", 1)] >= 1
    assert seen[("COMMAND_LONG", 255)] == 1  # inbound traffic is logged too
    assert seen[("COMMAND_ACK", 1)] == 1
    assert seen[("ODOMETRY", 1)] >= 20
    assert stamps == sorted(stamps)
    with open(tmp_path / "truth.csv") as f:
        rows = list(csv.reader(f))
    assert tuple(rows[0]) == tuple(TRUTH_COLUMNS)
    body = rows[1:]
    assert len(body) > 250  # >1 s at 250 Hz
    assert all(len(r) == len(TRUTH_COLUMNS) for r in body)  # last row complete
    t = [float(r[0]) for r in body]
    assert all(b > a for a, b in zip(t, t[1:], strict=False))
    assert body[-1][2] == "1"  # armed column
    assert all(math.isfinite(float(v)) for v in body[-1][4:])


def test_logs_complete_after_sigint(vehicle_and_client, tmp_path):
    sim, c = vehicle_and_client("--log", str(tmp_path))
    c.collect(0.5)
    assert sim.stop(signal.SIGINT) == 0
    lines = (tmp_path / "truth.csv").read_text().splitlines()
    assert len(lines) > 100 and lines[-1].count(",") == len(TRUTH_COLUMNS) - 1


@pytest.mark.parametrize("how", ["SIGINT", "SIGTERM", "error"])
def test_nothing_lost_when_stopped_mid_flight(tmp_path, how):
    """Flying in OFFBOARD, the vehicle is stopped by SIGINT, SIGTERM or an internal
    error (``--fail-at-s``): both logs are readable to the end and hold the records
    up to the stop (the last truth row within one row period + the signal's delivery
    of the stop; the last tlog record within 0.1 s of it)."""
    import time

    from tests.helpers import Client, SimBridge

    extra = ("--fail-at-s", "3.0") if how == "error" else ()
    sim = SimBridge("--start", "hover", "--log", str(tmp_path), *extra)
    c = Client(sim.api_port)
    t_seen = 0.0
    try:
        assert c.wait_heartbeat(5.0) is not None
        lp = c.recv("LOCAL_POSITION_NED", 2.0)
        p0 = (lp.x, lp.y, lp.z)
        n_sp = 0
        base = M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
        end = time.monotonic() + (4.0 if how == "error" else 2.0)
        while time.monotonic() < end and sim.alive():
            c.mav.set_position_target_local_ned_send(
                0, 1, 1, M.MAV_FRAME_LOCAL_NED, 0x0FF8, *p0, 0, 0, 0, 0, 0, 0, 0, 0
            )
            n_sp += 1
            if n_sp == 5:
                c.mav.command_long_send(1, 1, M.MAV_CMD_DO_SET_MODE, 0, base, 6, 0, 0, 0, 0, 0)
            for m in c.collect(0.02, "LOCAL_POSITION_NED"):
                t_seen = max(t_seen, m.time_boot_ms * 1e-3)
        t_stop_unix = time.time()
        rc = sim.stop(getattr(signal, how) if how != "error" else signal.SIGINT)
    finally:
        c.close()
        sim.stop()
    if how == "error":
        assert rc == 1
        assert "sim_bridge: error: RuntimeError: injected fault" in sim.stats_line
    else:
        assert rc == 0
    log = mavutil.mavlink_connection(str(tmp_path / "sim_bridge.tlog"))
    n, last_ts, last_sp, modes = 0, 0.0, None, set()
    while (m := log.recv_match()) is not None:
        assert m.get_type() != "BAD_DATA", "corrupt tlog record"
        n += 1
        last_ts = m._timestamp
        if m.get_type() == "SET_POSITION_TARGET_LOCAL_NED":
            last_sp = m._timestamp
        if m.get_type() == "HEARTBEAT" and m.get_srcSystem() == 1:
            modes.add(m.custom_mode)
    assert n > 500 and 0x00060000 in modes  # it flew in OFFBOARD
    with open(tmp_path / "truth.csv") as f:
        rows = list(csv.reader(f))
    assert all(len(r) == len(TRUTH_COLUMNS) for r in rows)
    t_last = float(rows[-1][0])
    assert all(math.isfinite(float(v)) for v in rows[-1][4:])
    assert rows[-1][1] == "Offboard" and rows[-1][2] == "1"  # flying when it stopped
    if how == "error":
        assert 3.0 - 0.004 - 1e-9 <= t_last < 3.0  # every row up to the fault
        assert last_sp is not None and last_ts - last_sp < 0.1
    else:
        assert t_seen - 0.01 <= t_last <= t_seen + 0.5, (t_seen, t_last)
        assert t_stop_unix - 0.1 <= last_ts <= t_stop_unix + 0.5
        assert last_sp is not None and t_stop_unix - last_sp < 0.1
