"""The PX4 persona over real UDP with a pymavlink client: identity, commands, modes,
offboard entry and loss, streams, params, landed state and auto-disarm.

Real-time tests: the vehicle runs on the wall clock on a shared 2-core machine, so
time bounds allow ~0.3-0.5 s of scheduling slack on top of the nominal value and
rate bounds allow +-25 %.
"""

from __future__ import annotations

import json
import math
import time

import pytest

from tests.helpers import Client, mavutil

M = mavutil.mavlink
HOLD, LAND, OFFBOARD = 0x03040000, 0x06040000, 0x00060000
NAN = math.nan


def _level_attitude_target(client: Client, thrust: float = 0.3) -> None:
    client.mav.set_attitude_target_send(0, 1, 1, 0x07, [1.0, 0.0, 0.0, 0.0], 0, 0, 0, thrust)


def _stream(client: Client, seconds: float, rate_hz: float = 20.0, thrust: float = 0.3) -> None:
    end = time.monotonic() + seconds
    while time.monotonic() < end:
        _level_attitude_target(client, thrust)
        time.sleep(1.0 / rate_hz)


@pytest.mark.slow
def test_heartbeat_identity_and_rate(vehicle_and_client):
    sim, c = vehicle_and_client()
    assert "listening on udp 127.0.0.1:" in sim.banner and "real-time" in sim.banner
    hbs = [m for m in c.collect(3.3, "HEARTBEAT") if m.get_srcSystem() == 1]
    assert 3 <= len(hbs) <= 5  # 1 Hz
    for hb in hbs:
        assert hb.get_srcComponent() == 1
        assert hb.get_msgbuf()[0] == 0xFD  # MAVLink 2 framing
        assert (hb.type, hb.autopilot) == (M.MAV_TYPE_QUADROTOR, M.MAV_AUTOPILOT_PX4)
        assert hb.base_mode & M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
        assert not hb.base_mode & M.MAV_MODE_FLAG_SAFETY_ARMED
        assert hb.custom_mode == HOLD
        assert hb.system_status == M.MAV_STATE_STANDBY


@pytest.mark.slow
def test_command_ack_addressing_and_unknown_and_foreign(vehicle_and_client):
    _sim, c = vehicle_and_client()
    other = Client.__new__(Client)  # a second identity on the same socket
    other.conn, other.mav = c.conn, M.MAVLink(c.conn, srcSystem=42, srcComponent=7)
    other.history = []
    ack = other.command_long(31000)  # MAV_CMD_USER_1: not supported
    assert ack is not None and ack.result == M.MAV_RESULT_UNSUPPORTED
    assert (ack.target_system, ack.target_component) == (42, 7)
    assert (ack.get_srcSystem(), ack.get_srcComponent()) == (1, 1)
    # COMMAND_INT, answered the same way
    c.mav.command_int_send(1, 1, 0, M.MAV_CMD_REQUEST_MESSAGE, 0, 0, 148, 0, 0, 0, 0, 0, 0)
    ack = c.recv("COMMAND_ACK", 2.0, lambda m: m.command == M.MAV_CMD_REQUEST_MESSAGE)
    assert ack is not None and ack.result == M.MAV_RESULT_ACCEPTED
    assert (ack.target_system, ack.target_component) == (255, 190)
    # a command for system 7 is ignored: no ACK, no arming
    c.drain()
    assert c.command_long(M.MAV_CMD_COMPONENT_ARM_DISARM, 1, target=(7, 1), timeout=1.0) is None
    hb = c.wait_heartbeat(2.0)
    assert not hb.base_mode & M.MAV_MODE_FLAG_SAFETY_ARMED


@pytest.mark.slow
def test_mode_changes_show_in_heartbeat_at_once(vehicle_and_client):
    _sim, c = vehicle_and_client()
    base = M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
    t0 = time.monotonic()
    ack = c.command_long(M.MAV_CMD_DO_SET_MODE, base, 4, 6)  # AUTO.LAND
    assert ack.result == M.MAV_RESULT_ACCEPTED
    hb = c.recv("HEARTBEAT", 2.0, lambda m: m.get_srcSystem() == 1 and m.custom_mode == LAND)
    assert hb is not None and time.monotonic() - t0 < 0.5  # sent with the change, not at 1 Hz
    assert c.command_long(M.MAV_CMD_DO_SET_MODE, base, 4, 3).result == M.MAV_RESULT_ACCEPTED
    assert c.recv("HEARTBEAT", 2.0, lambda m: m.custom_mode == HOLD) is not None
    ack = c.command_long(M.MAV_CMD_DO_SET_MODE, base, 3, 0)  # POSCTL: not flown here
    assert ack.result == M.MAV_RESULT_UNSUPPORTED


def test_arming_denied_with_reason_in_land_mode(vehicle_and_client):
    _sim, c = vehicle_and_client()
    c.command_long(M.MAV_CMD_DO_SET_MODE, M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, 4, 6)
    c.drain()
    ack = c.command_long(M.MAV_CMD_COMPONENT_ARM_DISARM, 1)
    assert ack.result == M.MAV_RESULT_TEMPORARILY_REJECTED
    txt = c.wait_for("STATUSTEXT", 1.0)
    assert txt is not None and "Arming denied" in txt.text


@pytest.mark.slow
def test_offboard_refused_without_stream_accepted_with_one_then_loss_failsafe(
    vehicle_and_client,
):
    _sim, c = vehicle_and_client()
    base = M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
    ack = c.command_long(M.MAV_CMD_DO_SET_MODE, base, 6, 0)
    assert ack.result == M.MAV_RESULT_TEMPORARILY_REJECTED
    txt = c.wait_for("STATUSTEXT", 1.0)
    assert txt is not None and "Offboard" in txt.text
    assert c.command_long(M.MAV_CMD_COMPONENT_ARM_DISARM, 1).result == M.MAV_RESULT_ACCEPTED
    _stream(c, 0.5)  # MAVSDK switches after ~0.5 s of streaming; must be accepted
    _level_attitude_target(c)
    assert c.command_long(M.MAV_CMD_DO_SET_MODE, base, 6, 0).result == M.MAV_RESULT_ACCEPTED
    assert c.recv("HEARTBEAT", 1.0, lambda m: m.custom_mode == OFFBOARD) is not None
    _stream(c, 1.0)
    t_last = time.monotonic()
    _level_attitude_target(c)
    hb = c.recv("HEARTBEAT", 3.0, lambda m: m.get_srcSystem() == 1 and m.custom_mode != OFFBOARD)
    elapsed = time.monotonic() - t_last
    assert hb is not None and hb.custom_mode == HOLD  # default action: Hold
    assert hb.system_status == M.MAV_STATE_CRITICAL
    assert 0.9 <= elapsed <= 1.5, elapsed  # COM_OF_LOSS_T = 1.0 s
    txt = c.wait_for("STATUSTEXT", 1.0, lambda m: "Failsafe" in m.text)
    assert txt is not None and "offboard" in txt.text.lower()


@pytest.mark.slow
def test_request_message_and_set_message_interval(vehicle_and_client):
    _sim, c = vehicle_and_client()
    c.drain()
    ack = c.command_long(M.MAV_CMD_REQUEST_MESSAGE, 148)
    assert ack.result == M.MAV_RESULT_ACCEPTED
    av = c.wait_for("AUTOPILOT_VERSION", 1.0)
    assert av is not None and av.capabilities & M.MAV_PROTOCOL_CAPABILITY_MAVLINK2
    c.command_long(M.MAV_CMD_REQUEST_MESSAGE, 242)
    home = c.wait_for("HOME_POSITION", 1.0)
    assert home is not None and home.latitude != 0
    assert c.command_long(M.MAV_CMD_REQUEST_MESSAGE, 9999).result == M.MAV_RESULT_DENIED

    def count(msg_type: str, seconds: float) -> int:
        c.collect(0.2)
        c.drain()
        return len(c.collect(seconds, msg_type))

    def rate(msg_type: str, seconds: float = 1.0) -> float:
        return count(msg_type, seconds) / seconds

    assert 20 <= rate("ODOMETRY") <= 40  # default 30 Hz
    ack = c.command_long(M.MAV_CMD_SET_MESSAGE_INTERVAL, 331, 4000)  # 250 Hz
    assert ack.result == M.MAV_RESULT_ACCEPTED
    assert 190 <= rate("ODOMETRY") <= 310
    c.command_long(M.MAV_CMD_SET_MESSAGE_INTERVAL, 331, -1)
    assert rate("ODOMETRY", 0.5) == 0
    c.command_long(M.MAV_CMD_SET_MESSAGE_INTERVAL, 331, 0)
    assert 20 <= rate("ODOMETRY") <= 40
    c.command_long(M.MAV_CMD_SET_MESSAGE_INTERVAL, 245, 1_000_000)  # EXTENDED_SYS_STATE 1 Hz
    # 1 Hz: 3 or 4 in 3.1 s (2 if one is late); the default 5 Hz gives ~15, a stopped
    # stream 0, and both fail
    assert 2 <= count("EXTENDED_SYS_STATE", 3.1) <= 4


@pytest.mark.slow
def test_state_messages_stamped_with_sample_time(vehicle_and_client):
    _sim, c = vehicle_and_client()
    c.command_long(M.MAV_CMD_SET_MESSAGE_INTERVAL, 331, 4000)
    c.collect(0.2)
    odo = c.collect(0.5, "ODOMETRY")
    stamps = [m.time_usec for m in odo]
    assert stamps == sorted(stamps) and len(set(stamps)) == len(stamps)
    steps = {b - a for a, b in zip(stamps, stamps[1:], strict=False)}
    assert all(s % 1000 == 0 for s in steps)  # physics-step (1 ms) sample times
    assert odo[0].frame_id == M.MAV_FRAME_LOCAL_NED
    assert odo[0].child_frame_id == M.MAV_FRAME_BODY_FRD


@pytest.mark.slow
def test_params_list_read_set(vehicle_and_client):
    _sim, c = vehicle_and_client()
    c.drain()
    c.mav.param_request_list_send(1, 1)
    got = {m.param_id: m for m in c.collect(1.0, "PARAM_VALUE")}
    for name in ("COM_OF_LOSS_T", "COM_OBL_RC_ACT", "MPC_THR_HOVER", "COM_DISARM_LAND",
                 "COM_DISARM_PRFLT"):  # fmt: skip
        assert name in got
    assert got["COM_OF_LOSS_T"].param_value == 1.0
    assert abs(got["MPC_THR_HOVER"].param_value - 2.25 * 9.81 / 64.8) < 1e-5
    c.mav.param_set_send(1, 1, b"COM_OF_LOSS_T", 0.5, M.MAV_PARAM_TYPE_REAL32)
    pv = c.recv("PARAM_VALUE", 1.0, lambda m: m.param_id == "COM_OF_LOSS_T")
    assert pv is not None and pv.param_value == 0.5
    c.mav.param_set_send(1, 1, b"COM_OBL_RC_ACT", 4.0, M.MAV_PARAM_TYPE_INT32)
    pv = c.recv("PARAM_VALUE", 1.0, lambda m: m.param_id == "COM_OBL_RC_ACT")
    import struct

    assert struct.unpack("<i", struct.pack("<f", pv.param_value))[0] == 4  # PX4 bytewise int
    c.mav.param_set_send(1, 1, b"MPC_THR_HOVER", 0.9, M.MAV_PARAM_TYPE_REAL32)
    pv = c.recv("PARAM_VALUE", 1.0, lambda m: m.param_id == "MPC_THR_HOVER")
    assert abs(pv.param_value - 2.25 * 9.81 / 64.8) < 1e-5  # read-only: unchanged


@pytest.mark.slow
def test_loss_failsafe_land_action_and_param_timeout(vehicle_and_client):
    _sim, c = vehicle_and_client("--start", "hover", "--offboard-loss-action", "land")
    c.mav.param_set_send(1, 1, b"COM_OF_LOSS_T", 0.5, M.MAV_PARAM_TYPE_REAL32)
    assert c.recv("PARAM_VALUE", 1.0) is not None
    _stream(c, 0.3, thrust=0.34)
    base = M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
    assert c.command_long(M.MAV_CMD_DO_SET_MODE, base, 6, 0).result == M.MAV_RESULT_ACCEPTED
    _stream(c, 0.5, thrust=0.34)
    t_last = time.monotonic()
    hb = c.recv("HEARTBEAT", 3.0, lambda m: m.get_srcSystem() == 1 and m.custom_mode != OFFBOARD)
    assert hb is not None and hb.custom_mode == LAND
    assert 0.4 <= time.monotonic() - t_last <= 1.0  # COM_OF_LOSS_T = 0.5 s


def test_timesync_and_ping(vehicle_and_client):
    _sim, c = vehicle_and_client()
    c.drain()
    c.mav.timesync_send(0, 123456789)
    ts = c.wait_for("TIMESYNC", 1.0, lambda m: m.ts1 == 123456789)
    assert ts is not None and ts.tc1 > 0
    stream = c.recv("TIMESYNC", 1.0, lambda m: m.tc1 == 0)
    assert stream is not None  # the vehicle's own 10 Hz requests
    c.mav.ping_send(42, 7, 0, 0)
    ping = c.wait_for("PING", 1.0, lambda m: m.seq == 7)
    assert ping is not None and ping.time_usec == 42
    assert (ping.target_system, ping.target_component) == (255, 190)


@pytest.mark.slow
def test_requests_answered_on_arrival_setpoints_applied_at_the_next_step(vehicle_and_client):
    """The vehicle serves its socket between physics steps: a TIMESYNC answer carries
    the vehicle clock at arrival (not the 1 ms physics grid), and the statistics
    report a setpoint's wait for the physics step that applies it."""
    sim, c = vehicle_and_client()
    c.drain()
    tc1 = []
    for i in range(30):  # at arbitrary phases of the 1 kHz step grid
        c.mav.timesync_send(0, 1000 + i)
        ts = c.wait_for("TIMESYNC", 1.0, lambda m, i=i: m.ts1 == 1000 + i)
        assert ts is not None
        tc1.append(ts.tc1)
        time.sleep(0.0037)
    assert tc1 == sorted(tc1)
    # answered at the step grid, every tc1 would be a whole number of ms
    off_grid = [t for t in tc1 if t % 1_000_000 != 0]
    assert len(off_grid) >= 25, tc1
    _stream(c, 1.0, rate_hz=50.0)
    sim.stop()
    stats = json.loads(sim.stats_line.rsplit("sim_bridge: stats ", 1)[1])
    # a setpoint waits for the next 1 ms step: p50 within the period (plus 0.5 ms of
    # scheduling slack on a shared machine), never negative
    assert 0.0 <= stats["setpoint_apply_delay_p50_ms"] <= 1.5
    assert stats["setpoint_apply_delay_p99_ms"] >= stats["setpoint_apply_delay_p50_ms"]


@pytest.mark.slow
def test_landed_state_takeoff_land_and_auto_disarm(vehicle_and_client):
    _sim, c = vehicle_and_client("--disarm-preflight-s", "1.5", "--disarm-land-s", "0.5")
    ess = c.recv("EXTENDED_SYS_STATE", 1.0)
    assert ess.landed_state == M.MAV_LANDED_STATE_ON_GROUND
    # armed without takeoff: disarmed after COM_DISARM_PRFLT
    assert c.command_long(M.MAV_CMD_COMPONENT_ARM_DISARM, 1).result == M.MAV_RESULT_ACCEPTED
    t0 = time.monotonic()
    hb = c.recv("HEARTBEAT", 4.0, lambda m: not m.base_mode & M.MAV_MODE_FLAG_SAFETY_ARMED)
    assert hb is not None and 1.3 <= time.monotonic() - t0 <= 2.2
    # fly: takeoff to 490.5 m AMSL (p7 is AMSL: home 488 m; MIS_TAKEOFF_ALT 2.5 m minimum)
    assert c.command_long(M.MAV_CMD_COMPONENT_ARM_DISARM, 1).result == M.MAV_RESULT_ACCEPTED
    ack = c.command_long(M.MAV_CMD_NAV_TAKEOFF, NAN, NAN, NAN, NAN, NAN, NAN, 490.5)
    assert ack.result == M.MAV_RESULT_ACCEPTED
    ess = c.recv("EXTENDED_SYS_STATE", 2.0, lambda m: m.landed_state != 1)
    assert ess.landed_state in (M.MAV_LANDED_STATE_TAKEOFF, M.MAV_LANDED_STATE_IN_AIR)
    hb = c.recv("HEARTBEAT", 5.0, lambda m: m.custom_mode == HOLD)  # takeoff done -> Hold
    assert hb is not None and hb.base_mode & M.MAV_MODE_FLAG_SAFETY_ARMED
    c.drain()
    lp = c.recv("LOCAL_POSITION_NED", 1.0)
    assert -2.65 <= lp.z <= -2.35
    assert c.command_long(M.MAV_CMD_COMPONENT_ARM_DISARM, 0).result == (
        M.MAV_RESULT_TEMPORARILY_REJECTED  # not landed
    )
    assert c.command_long(M.MAV_CMD_NAV_LAND, *[NAN] * 7).result == M.MAV_RESULT_ACCEPTED
    ess = c.recv("EXTENDED_SYS_STATE", 6.0, lambda m: m.landed_state == 1)
    assert ess is not None
    c.drain()
    lp = c.recv("LOCAL_POSITION_NED", 1.0)
    assert abs(lp.z) < 1e-6  # on the ground, not below it
    hb = c.recv("HEARTBEAT", 3.0, lambda m: not m.base_mode & M.MAV_MODE_FLAG_SAFETY_ARMED)
    assert hb is not None  # COM_DISARM_LAND after touchdown


@pytest.mark.slow
def test_real_time_link_latency_both_directions(vehicle_and_client):
    # 0.15 s each way: an ACK takes >= 0.3 s; the upper bound leaves 0.4 s of slack
    # for a shared machine.
    _sim, c = vehicle_and_client("--latency-s", "0.15")
    c.drain()
    t0 = time.monotonic()
    ack = c.command_long(M.MAV_CMD_REQUEST_MESSAGE, 148)
    rtt = time.monotonic() - t0
    assert ack is not None and ack.result == M.MAV_RESULT_ACCEPTED
    assert 0.3 <= rtt <= 0.7, rtt
