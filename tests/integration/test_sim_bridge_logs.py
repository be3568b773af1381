"""``--log DIR``: a pymavlink-readable .tlog of both directions and a truth CSV, both
complete after SIGTERM (and SIGINT)."""

from __future__ import annotations

import csv
import math
import signal

from sim_bridge.logs import TRUTH_COLUMNS
from tests.helpers import mavutil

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
