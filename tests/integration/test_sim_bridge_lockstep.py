"""Lockstep over real UDP: one ODOMETRY per control period stamped t_k = k T, the
vehicle waits for the answer, and runs repeat bit for bit (with impairment and
noise on, seeded in simulated time)."""

from __future__ import annotations

import math
import socket
import time

import pytest

from quadcore.wire.datagram import frame_msgid, split_frames
from tests.helpers import SimBridge, free_udp_port
from tools.lockstep_client import LockstepClient, M

pytestmark = pytest.mark.slow  # real processes over UDP: seconds per test

HOVER_THRUST = 2.25 * 9.81 / 64.8
Q_LEVEL_EAST = [math.sqrt(0.5), 0.0, 0.0, math.sqrt(0.5)]  # hover.yaml's start yaw (NED pi/2)
T_US = 4000  # 250 Hz (hover.yaml control_rate_hz)


def _run(tmp_path, name: str, steps: int, *extra: str) -> tuple[bytes, list[int]]:  # noqa: ANN001
    port = free_udp_port()
    log = tmp_path / name
    client = LockstepClient(port)
    sim = SimBridge("--lockstep", "--start", "hover", "--log", str(log),
                    "--max-time-s", str(steps * T_US * 1e-6), *extra, api_port=port)  # fmt: skip
    assert "lockstep at 250 Hz" in sim.banner
    stamps = []
    try:
        odom = client.wait_odometry()
        stamps.append(odom.time_usec)
        ack = client.command(
            M.MAV_CMD_DO_SET_MODE, M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, 6, 0
        )  # refused: no setpoint yet
        assert ack.result == M.MAV_RESULT_TEMPORARILY_REJECTED
        for k in range(steps):
            thrust = HOVER_THRUST + (0.08 if k < steps // 2 else -0.04)
            client.attitude_target(odom, Q_LEVEL_EAST, thrust)
            if k == 10:  # after the (simulated) link latency has passed
                ack = client.command(
                    M.MAV_CMD_DO_SET_MODE, M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, 6, 0
                )
                assert ack.result == M.MAV_RESULT_ACCEPTED
            if k < steps - 1:
                odom = client.wait_odometry()
                stamps.append(odom.time_usec)
        assert sim.proc.wait(10) == 0
    finally:
        client.close()
        sim.stop()
    return (log / "truth.csv").read_bytes(), stamps


def test_lockstep_handshake_and_bit_for_bit_repeatable(tmp_path):
    steps = 300
    truth_a, stamps = _run(tmp_path, "a", steps)
    assert stamps == [k * T_US for k in range(steps)]  # one ODOMETRY per step, t_k = k T
    truth_b, _ = _run(tmp_path, "b", steps)
    assert truth_a == truth_b
    rows = truth_a.decode().splitlines()
    assert len(rows) == 1 + steps  # truth_rate_hz 250: one row per control period
    z = [float(r.split(",")[6]) for r in rows[1:]]  # pz_enu_m
    assert max(z) > 2.05  # the offboard thrust above hover made it climb


def test_lockstep_with_impairment_and_noise_repeatable(tmp_path):
    extra = ("--latency-s", "0.01", "--jitter-s", "0.004", "--loss-prob", "0.1", "--noise")
    truth_a, _ = _run(tmp_path, "a", 200, *extra)
    truth_b, _ = _run(tmp_path, "b", 200, *extra)
    assert truth_a == truth_b
    truth_c, _ = _run(tmp_path, "c", 200)
    assert truth_c != truth_a  # the impairment really changed the run


def test_lockstep_waits_and_resends_heartbeat(tmp_path):
    port = free_udp_port()
    client = LockstepClient(port)
    sim = SimBridge("--lockstep", "--start", "hover", "--log", str(tmp_path), api_port=port)
    try:
        first = client.wait_odometry()
        assert first.time_usec == 0
        t0 = time.monotonic()
        client.inbox.clear()
        hb = client.recv_until(lambda m: m.get_type() == "HEARTBEAT")
        assert hb is not None
        hb2 = client.recv_until(lambda m: m.get_type() in ("HEARTBEAT", "ODOMETRY"))
        assert hb2.get_type() == "HEARTBEAT"  # no new state while nobody answers
        assert 0.8 <= time.monotonic() - t0 <= 3.0  # about one per wall-clock second
    finally:
        client.close()
        assert sim.stop() == 0
    truth = (tmp_path / "truth.csv").read_text().splitlines()
    assert len(truth) == 1  # header only: time never advanced


def test_lockstep_spin_changes_timing_only(tmp_path):
    """--lockstep-spin-s polls for the answer before sleeping: same run, bit for bit."""
    truth_a, stamps_a = _run(tmp_path, "a", 150)
    truth_b, stamps_b = _run(tmp_path, "b", 150, "--lockstep-spin-s", "0.0005")
    assert truth_a == truth_b and stamps_a == stamps_b


def test_lockstep_handshake_datagram_rotor_speeds_then_state():
    """Each period starts with one datagram: ACTUATOR_OUTPUT_STATUS, then ODOMETRY, of t_k."""
    port = free_udp_port()
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    sock.bind(("127.0.0.1", port))
    sock.settimeout(5.0)
    sim = SimBridge("--lockstep", "--start", "hover", api_port=port)
    mav = M.MAVLink(None, srcSystem=255, srcComponent=190)
    try:
        for _ in range(50):  # the first state datagram (heartbeats may come first)
            data, peer = sock.recvfrom(65535)
            frames = split_frames(data)
            assert frames is not None  # whole frames only
            if M.MAVLINK_MSG_ID_ODOMETRY in [frame_msgid(f) for f in frames]:
                break
        ids = [frame_msgid(f) for f in frames]
        assert ids[:2] == [M.MAVLINK_MSG_ID_ACTUATOR_OUTPUT_STATUS, M.MAVLINK_MSG_ID_ODOMETRY]
        aos, odom = (mav.decode(bytearray(f)) for f in frames[:2])
        assert aos.time_usec == odom.time_usec == 0
        assert all(r > 0 for r in aos.actuator[:4])  # hovering rotors, rpm
    finally:
        sock.close()
        assert sim.stop() == 0
