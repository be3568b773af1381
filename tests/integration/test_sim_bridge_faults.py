"""Vehicle-side faults over real UDP in real time.

Outcome rule (docs/safety.md): an uplink outage of length W on a client streaming
every P seconds leaves the vehicle without setpoints for W + (up to) P; the offboard
loss failsafe fires iff that exceeds COM_OF_LOSS_T. Windows are chosen with margins
well above P = 20 ms plus scheduling jitter so that outcomes are deterministic:
0.2 s: nothing happens; 1 s with COM_OF_LOSS_T 1.2 s: nothing; 1 s with 0.8 s:
failsafe (Hold); 5 s with COM_OF_LOSS_T 1 s and COM_OBL_RC_ACT Land: failsafe Land,
touchdown, auto-disarm - the vehicle ends on the ground, disarmed, and does not go
back to OFFBOARD when the link returns. Downlink outages (0.2, 1, 5 s) do not
change what the vehicle does (it still receives setpoints). Outage windows are in
vehicle time; the test follows vehicle time through the state messages it stamps.
"""

from __future__ import annotations

import csv
import signal
import struct
import subprocess
import sys
import time

import pytest

from tests.helpers import REPO, Client, SimBridge, free_udp_port, mavutil

pytestmark = pytest.mark.slow  # real processes over UDP: seconds per test

M = mavutil.mavlink
HOLD, LAND, OFFBOARD = 0x03040000, 0x06040000, 0x00060000
BASE = M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED


def _param(c: Client, name: str, value: float, ptype: int = M.MAV_PARAM_TYPE_REAL32) -> None:
    wire = struct.unpack("<f", struct.pack("<i", int(value)))[0] if ptype == 6 else value
    c.mav.param_set_send(1, 1, name.encode(), wire, ptype)


class Flight:
    """The owner: streams a position hold at 50 Hz; tracks vehicle time and modes."""

    def __init__(self, c: Client) -> None:
        self.c = c
        lp = c.recv("LOCAL_POSITION_NED", 3.0)
        self.p0 = (lp.x, lp.y, lp.z)
        self.t_vehicle = lp.time_boot_ms * 1e-3
        self.modes: list[tuple[float, int, int]] = []  # (t_vehicle, custom_mode, armed)
        self.state: list[tuple[float, float]] = []  # (t_vehicle, z)

    def run_until(self, t_vehicle: float, stream: bool = True, timeout: float = 30.0) -> None:
        end = time.monotonic() + timeout
        while self.t_vehicle < t_vehicle and time.monotonic() < end:
            if stream:
                self.c.mav.set_position_target_local_ned_send(
                    0, 1, 1, M.MAV_FRAME_LOCAL_NED, 0x0FF8, *self.p0, 0, 0, 0, 0, 0, 0, 0, 0
                )
            for m in self.c.collect(0.02, ["LOCAL_POSITION_NED", "HEARTBEAT"]):
                if m.get_type() == "LOCAL_POSITION_NED":
                    self.t_vehicle = max(self.t_vehicle, m.time_boot_ms * 1e-3)
                    self.state.append((self.t_vehicle, m.z))
                elif m.get_srcSystem() == 1:
                    armed = int(bool(m.base_mode & M.MAV_MODE_FLAG_SAFETY_ARMED))
                    self.modes.append((self.t_vehicle, m.custom_mode, armed))

    def modes_between(self, a: float, b: float) -> set[int]:
        return {m for t, m, _ in self.modes if a <= t < b}


def test_uplink_outages_02_1_and_5_s(tmp_path):
    sim = SimBridge(
        "--start", "hover", "--log", str(tmp_path),
        "--uplink-outage", "3.0:0.2", "--uplink-outage", "4.5:1.0",
        "--uplink-outage", "7.0:1.0", "--uplink-outage", "10.5:5.0",
    )  # fmt: skip
    c = Client(sim.api_port)
    try:
        assert c.wait_heartbeat(5.0) is not None
        f = Flight(c)
        f.run_until(1.5)
        assert c.command_long(M.MAV_CMD_DO_SET_MODE, BASE, 6, 0).result == 0
        f.run_until(4.0)  # 0.2 s window at 3.0 with COM_OF_LOSS_T 1.0: nothing
        _param(c, "COM_OF_LOSS_T", 1.2)
        f.run_until(6.5)  # 1 s window at 4.5, COM_OF_LOSS_T 1.2: nothing
        _param(c, "COM_OF_LOSS_T", 0.8)
        f.run_until(8.5)  # 1 s window at 7.0, COM_OF_LOSS_T 0.8: failsafe Hold ~7.8
        assert f.modes_between(1.7, 7.0) == {OFFBOARD}
        hold = [t for t, m, _ in f.modes if m == HOLD and t > 7.0]
        assert hold and 7.7 <= hold[0] <= 8.2, hold[:1]  # 7.0 + 0.8 (+ P, + 1 telemetry gap)
        # back to OFFBOARD for the 5 s window, loss action Land
        _param(c, "COM_OF_LOSS_T", 1.0)
        _param(c, "COM_OBL_RC_ACT", 4, M.MAV_PARAM_TYPE_INT32)
        f.run_until(9.5)
        assert f.modes_between(hold[0], 9.5) == {HOLD}  # the link is back: stays in Hold
        assert c.command_long(M.MAV_CMD_DO_SET_MODE, BASE, 6, 0).result == 0
        f.run_until(16.5)  # 5 s window at 10.5: Land ~11.5, touchdown, auto-disarm
        land = [t for t, m, _ in f.modes if m == LAND and t > 10.5]
        assert land and 11.4 <= land[0] <= 11.9, land[:1]
        assert OFFBOARD not in f.modes_between(11.9, 16.5)
        assert f.modes[-1][2] == 0  # disarmed (COM_DISARM_LAND 2 s after touchdown)
        assert abs(f.state[-1][1]) < 0.05  # on the ground
        assert sim.stop() == 0
    finally:
        c.close()
        sim.stop()
    # the vehicle's own record (truth.csv, vehicle time): no failsafe before 7.0
    with open(tmp_path / "truth.csv") as fh:
        rows = [(float(r["t_s"]), r["mode"]) for r in csv.DictReader(fh)]
    assert {m for t, m in rows if 1.8 <= t < 7.0} == {"Offboard"}
    first_hold = next(t for t, m in rows if t > 7.0 and m == "Hold")
    # last setpoint in [7.0 - P - scheduling slack, 7.0), failsafe 0.8 s after it;
    # truth rows every 4 ms
    assert 7.8 - 0.02 - 0.05 <= first_hold <= 7.8 + 0.005, first_hold


def test_downlink_outages_do_not_change_what_the_vehicle_does(tmp_path):
    sim = SimBridge(
        "--start", "hover", "--log", str(tmp_path),
        "--downlink-outage", "2.5:0.2", "--downlink-outage", "3.5:1.0",
        "--downlink-outage", "5.0:5.0",
    )  # fmt: skip
    c = Client(sim.api_port)
    try:
        assert c.wait_heartbeat(5.0) is not None
        f = Flight(c)
        f.run_until(1.5)
        assert c.command_long(M.MAV_CMD_DO_SET_MODE, BASE, 6, 0).result == 0
        gap_t0 = time.monotonic()
        f.run_until(10.6)  # blind streaming through the windows
        assert time.monotonic() - gap_t0 >= 8.5  # vehicle time really passed
        ts = [t for t, _ in f.state]
        gaps = sorted(b - a for a, b in zip(ts, ts[1:], strict=False))
        assert 4.9 <= gaps[-1] <= 5.2 and 0.9 <= gaps[-2] <= 1.2  # the windows were cut
        assert f.modes_between(1.7, 11.0) == {OFFBOARD}
        assert sim.stop() == 0
    finally:
        c.close()
        sim.stop()
    with open(tmp_path / "truth.csv") as fh:
        rows = [(float(r["t_s"]), r["mode"]) for r in csv.DictReader(fh)]
    assert {m for t, m in rows if 1.8 <= t} == {"Offboard"}


def test_offboard_process_killed_mid_flight_vehicle_fails_safe(tmp_path):
    """SIGKILL the streaming client: the vehicle's tlog (its own wall-clock stamps)
    shows the failsafe HEARTBEAT COM_OF_LOSS_T (1 s) after the last setpoint it
    received, plus at most one setpoint period (20 ms) and 50 ms for the physics tick
    and scheduling of a shared machine."""
    gcs = free_udp_port()
    sim = SimBridge("--start", "hover", "--log", str(tmp_path), "--gcs-port", str(gcs))
    mon = Client(gcs)
    streamer = subprocess.Popen(
        [sys.executable, "-m", "tests.integration.setpoint_streamer", str(sim.api_port)],
        cwd=REPO, stdout=subprocess.PIPE, text=True,
    )  # fmt: skip
    try:
        assert streamer.stdout.readline().strip() == "OFFBOARD"
        assert mon.recv("HEARTBEAT", 2.0, lambda m: m.custom_mode == OFFBOARD) is not None
        mon.collect(1.0)
        streamer.send_signal(signal.SIGKILL)
        t_kill = time.monotonic()
        streamer.wait(5)
        hb = mon.recv(
            "HEARTBEAT", 3.0, lambda m: m.get_srcSystem() == 1 and m.custom_mode != 0x60000
        )
        t_fs = time.monotonic() - t_kill
        assert hb is not None and hb.custom_mode == HOLD
        assert hb.system_status == M.MAV_STATE_CRITICAL
        assert 0.9 <= t_fs <= 1.5, t_fs  # test-side view, with scheduling slack
        mon.collect(0.5)
        lp = mon.recv("LOCAL_POSITION_NED", 2.5)  # the GCS link: 1 Hz (PX4 normal mode)
        assert lp.z < -1.0  # still flying, holding
        assert sim.stop() == 0
    finally:
        if streamer.poll() is None:
            streamer.kill()
        mon.close()
        sim.stop()
    log = mavutil.mavlink_connection(str(tmp_path / "sim_bridge.tlog"))
    last_sp, t_fs_log = None, None
    while (m := log.recv_match()) is not None:
        if m.get_type() == "SET_POSITION_TARGET_LOCAL_NED":
            last_sp = m._timestamp
        elif m.get_type() == "HEARTBEAT" and m.get_srcSystem() == 1 and m.custom_mode == HOLD:
            if last_sp is not None and t_fs_log is None:
                t_fs_log = m._timestamp
    dt = t_fs_log - last_sp
    print(f"\nkilled client: failsafe {dt * 1e3:.1f} ms after the last setpoint (vehicle "
          f"stamps), {t_fs * 1e3:.0f} ms after SIGKILL (test clock)")  # fmt: skip
    # 1 s of vehicle time; the wall-clock stamps of the two ticks may each be late by a
    # little (tick lateness), hence the 2 ms below
    assert 1.0 - 0.002 <= dt <= 1.0 + 0.02 + 0.05, dt
