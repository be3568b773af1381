"""Both personas over real UDP with a pymavlink client: the protocol tests where the
PX4 and the ArduCopter persona are meant to agree (parametrised over a small table
of what differs: identity, boot mode, parameter names), and ArduCopter's own
(modes and their refusals, arming checks, GUIDED takeoff, GUID_TIMEOUT without a
mode change, REQUEST_DATA_STREAM groups, no ODOMETRY)."""

from __future__ import annotations

import math
import time

import pytest

from tests.helpers import Client, mavutil

pytestmark = pytest.mark.slow
M = mavutil.mavlink

PERSONAS = {
    "px4": {
        "autopilot": M.MAV_AUTOPILOT_PX4,
        "boot_mode": 0x03040000,  # AUTO.LOITER (Hold)
        "param": ("COM_OF_LOSS_T", 1.0, 0.5),
        "hover_param": "MPC_THR_HOVER",
    },
    "ardupilot": {
        "autopilot": M.MAV_AUTOPILOT_ARDUPILOTMEGA,
        "boot_mode": 0,  # STABILIZE
        "param": ("GUID_TIMEOUT", 3.0, 0.5),
        "hover_param": "MOT_THST_HOVER",
    },
}
STABILIZE, ACRO, GUIDED, LAND, RTL = 0, 1, 4, 9, 6


@pytest.fixture(params=sorted(PERSONAS))
def persona(request):
    return request.param


@pytest.fixture
def ap_vehicle(vehicle_and_client):
    def make(*args: str):
        return vehicle_and_client("--persona", "ardupilot", *args)

    return make


def test_heartbeat_identity_and_rate(vehicle_and_client, persona):
    want = PERSONAS[persona]
    _sim, c = vehicle_and_client("--persona", persona)
    hbs = [m for m in c.collect(3.3, "HEARTBEAT") if m.get_srcSystem() == 1]
    assert 3 <= len(hbs) <= 5  # 1 Hz
    for hb in hbs:
        assert hb.get_srcComponent() == 1 and hb.get_msgbuf()[0] == 0xFD
        assert (hb.type, hb.autopilot) == (M.MAV_TYPE_QUADROTOR, want["autopilot"])
        assert hb.base_mode & M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
        assert not hb.base_mode & M.MAV_MODE_FLAG_SAFETY_ARMED
        assert hb.custom_mode == want["boot_mode"]
        assert hb.system_status == M.MAV_STATE_STANDBY


def test_command_ack_addressing_and_unsupported(vehicle_and_client, persona):
    _sim, c = vehicle_and_client("--persona", persona)
    other = Client.__new__(Client)
    other.conn, other.mav = c.conn, M.MAVLink(c.conn, srcSystem=42, srcComponent=7)
    other.history = []
    ack = other.command_long(31000)  # MAV_CMD_USER_1
    assert ack is not None and ack.result == M.MAV_RESULT_UNSUPPORTED
    assert (ack.target_system, ack.target_component) == (42, 7)
    c.drain()
    assert c.command_long(M.MAV_CMD_COMPONENT_ARM_DISARM, 1, target=(7, 1), timeout=1.0) is None


def test_timesync_and_ping(vehicle_and_client, persona):
    _sim, c = vehicle_and_client("--persona", persona)
    c.drain()
    c.mav.timesync_send(0, 123456789)
    ts = c.wait_for("TIMESYNC", 1.0, lambda m: m.ts1 == 123456789)
    assert ts is not None and ts.tc1 > 0
    c.mav.ping_send(42, 7, 0, 0)
    ping = c.wait_for("PING", 1.0, lambda m: m.seq == 7)
    assert ping is not None and ping.time_usec == 42


def test_params_read_set_and_read_only_hover(vehicle_and_client, persona):
    want = PERSONAS[persona]
    name, default, new = want["param"]
    _sim, c = vehicle_and_client("--persona", persona)
    c.drain()
    c.mav.param_request_read_send(1, 1, name.encode(), -1)
    pv = c.recv("PARAM_VALUE", 1.0, lambda m: m.param_id == name)
    assert pv is not None and pv.param_value == default
    c.mav.param_set_send(1, 1, name.encode(), new, M.MAV_PARAM_TYPE_REAL32)
    pv = c.recv("PARAM_VALUE", 1.0, lambda m: m.param_id == name)
    assert pv is not None and pv.param_value == new
    hover = want["hover_param"]
    c.mav.param_set_send(1, 1, hover.encode(), 0.9, M.MAV_PARAM_TYPE_REAL32)
    pv = c.recv("PARAM_VALUE", 1.0, lambda m: m.param_id == hover)
    assert pv is not None and abs(pv.param_value - 2.25 * 9.81 / 64.8) < 1e-5  # unchanged


# ------------------------------------------------------------------ ArduCopter's own
def test_arducopter_modes_refusals_and_arming_checks(ap_vehicle):
    _sim, c = ap_vehicle()
    base = M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
    ack = c.command_long(M.MAV_CMD_DO_SET_MODE, base, ACRO)
    assert ack.result == M.MAV_RESULT_FAILED
    st = c.recv("STATUSTEXT", 1.0, lambda m: "ACRO" in m.text)
    assert st is not None and st.text == "Mode change to ACRO failed: not emulated"
    assert c.command_long(M.MAV_CMD_DO_SET_MODE, base, 77).result == M.MAV_RESULT_FAILED
    c.mav.set_mode_send(1, base, RTL)  # SET_MODE: ArduCopter answers with a COMMAND_ACK
    ack = c.recv("COMMAND_ACK", 1.0, lambda m: m.command == 11)  # the message id
    assert ack is not None and ack.result == M.MAV_RESULT_ACCEPTED
    assert c.recv("HEARTBEAT", 2.0, lambda m: m.custom_mode == RTL) is not None
    ack = c.command_long(M.MAV_CMD_COMPONENT_ARM_DISARM, 1)
    assert ack.result == M.MAV_RESULT_FAILED
    st = c.recv("STATUSTEXT", 1.0, lambda m: m.text.startswith("Arm"))
    assert st is not None and st.text == "Arm: RTL mode not armable"


def test_arducopter_guided_takeoff_stream_timeout_and_land(ap_vehicle):
    _sim, c = ap_vehicle()
    base = M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
    # REQUEST_DATA_STREAM POSITION (6) at 10 Hz: LOCAL_POSITION_NED + GLOBAL_POSITION_INT
    c.mav.request_data_stream_send(1, 1, M.MAV_DATA_STREAM_POSITION, 10, 1)
    time.sleep(0.3)
    got = c.collect(2.0, ["LOCAL_POSITION_NED", "GLOBAL_POSITION_INT", "ODOMETRY"])
    names = [m.get_type() for m in got]
    assert "ODOMETRY" not in names  # ArduCopter has no ODOMETRY stream
    assert 14 <= names.count("LOCAL_POSITION_NED") <= 26
    assert c.command_long(M.MAV_CMD_DO_SET_MODE, base, GUIDED).result == M.MAV_RESULT_ACCEPTED
    assert c.command_long(M.MAV_CMD_COMPONENT_ARM_DISARM, 1).result == M.MAV_RESULT_ACCEPTED
    ack = c.command_long(M.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, 0, 0, 0, 2.0)  # 2 m above home
    assert ack.result == M.MAV_RESULT_ACCEPTED
    deadline, alt = time.monotonic() + 10.0, 0.0
    while time.monotonic() < deadline and alt < 1.9:
        m = c.recv("GLOBAL_POSITION_INT", 1.0)
        alt = m.relative_alt / 1000.0 if m is not None else alt
    assert 1.9 <= alt < 2.3
    # a level attitude target + climb-rate thrust 0.5 (hover), then silence: after
    # GUID_TIMEOUT ArduCopter levels and holds height, the mode stays GUIDED
    c.mav.param_set_send(1, 1, b"GUID_TIMEOUT", 0.5, M.MAV_PARAM_TYPE_REAL32)
    assert c.recv("PARAM_VALUE", 1.0, lambda m: m.param_id == "GUID_TIMEOUT") is not None
    for _ in range(20):
        c.mav.set_attitude_target_send(0, 1, 1, 0x07, [1.0, 0.0, 0.0, 0.0], 0, 0, 0, 0.5)
        time.sleep(0.05)
    hbs = [m for m in c.collect(2.5, "HEARTBEAT") if m.get_srcSystem() == 1]
    assert hbs and all(hb.custom_mode == GUIDED for hb in hbs)
    assert all(hb.base_mode & M.MAV_MODE_FLAG_SAFETY_ARMED for hb in hbs)
    m = c.recv("GLOBAL_POSITION_INT", 1.0)
    assert abs(m.relative_alt / 1000.0 - 2.0) < 0.4  # held
    # the GCS cannot disarm in the air; LAND disarms on touchdown
    assert c.command_long(M.MAV_CMD_COMPONENT_ARM_DISARM, 0).result == M.MAV_RESULT_FAILED
    assert c.command_long(M.MAV_CMD_DO_SET_MODE, base, LAND).result == M.MAV_RESULT_ACCEPTED
    hb = c.recv(
        "HEARTBEAT",
        20.0,
        lambda m: m.get_srcSystem() == 1 and not m.base_mode & M.MAV_MODE_FLAG_SAFETY_ARMED,
    )
    assert hb is not None and hb.custom_mode == LAND


def test_arducopter_messages_clients_read(ap_vehicle):
    _sim, c = ap_vehicle()
    for mid in (193, 74, 1, 33, 242):  # EKF_STATUS_REPORT, VFR_HUD, SYS_STATUS, GPI, HOME
        c.mav.command_long_send(1, 1, M.MAV_CMD_REQUEST_MESSAGE, 0, mid, 0, 0, 0, 0, 0, 0)
    got = {m.get_type(): m for m in c.collect(1.5)}
    for name in ("EKF_STATUS_REPORT", "VFR_HUD", "SYS_STATUS", "GLOBAL_POSITION_INT",
                 "HOME_POSITION"):  # fmt: skip
        assert name in got, sorted(got)
    assert got["EKF_STATUS_REPORT"].flags & 0x1F == 0x1F  # attitude, velocities, positions
    assert math.isnan(got["HOME_POSITION"].q[0])  # ArduPilot leaves q unset (NaN)
