"""Units and field meanings of the vehicle's MAVLink protocol, against PX4 / MAVLink.

- TIMESYNC (common.xml; MAVLINK_PROFILE.md): a request has tc1 = 0; the answer
  carries tc1 = the answering system's time in nanoseconds and echoes ts1;
- MAV_CMD_DO_SET_MODE on PX4 (MAVLINK_PROFILE.md, px4_custom_mode.h): param1 base
  mode with CUSTOM_MODE_ENABLED, param2 the main mode (AUTO 4, OFFBOARD 6),
  param3 the sub mode (AUTO: LOITER 3, LAND 6);
- COM_OF_LOSS_T is in seconds; COM_OBL_RC_ACT 4 is Land, 5 Hold (PX4
  commander_params.c: "4 Land at current position"; the profile's 5 = Hold).

The vehicle core and its protocol server are driven directly (no sockets); the
frames are real pymavlink frames from a client's codec.
"""

from __future__ import annotations

import pytest

from quadcore.airframe import VehicleParams
from quadcore.config import load_config
from quadcore.scenario import load_scenario
from sim_bridge.config import SimBridgeConfig
from sim_bridge.fc import setpoints as sp
from sim_bridge.fc.modes import Mode
from sim_bridge.link.codec import Codec, mavlink
from sim_bridge.link.params import MAV_PARAM_TYPE_INT32, int_to_bytewise_float
from sim_bridge.link.server import VehicleServer
from sim_bridge.runner import build_vehicle
from sim_bridge.vehicle import Vehicle

M = mavlink
CFG = load_config("configs/sim_bridge/default.yaml", SimBridgeConfig)
CLIENT = M.MAVLink(None, srcSystem=245, srcComponent=190)


def handled(srv: VehicleServer, *msgs):
    """Send ``msgs`` through real frames; return what the server answered."""
    srv.outbox.clear()
    for m in Codec().decode(b"".join(msg.pack(CLIENT) for msg in msgs)):
        srv.handle(m, srv.vehicle.t_s)
    return list(srv.outbox)


def test_timesync_answer_is_the_vehicle_time_in_nanoseconds():
    v = build_vehicle(CFG)
    srv = VehicleServer(v, CFG)
    for _ in range(1234):
        v.step()
    (ans,) = [m for m in handled(srv, M.MAVLink_timesync_message(0, 987_654_321))
              if m.get_type() == "TIMESYNC"]  # fmt: skip
    assert ans.ts1 == 987_654_321
    assert ans.tc1 == round(v.t_s * 1e9) == 1_234_000_000


def test_do_set_mode_main_mode_is_param2_sub_mode_param3():
    v = build_vehicle(CFG)  # landed, in Hold
    srv = VehicleServer(v, CFG)
    for main, sub, mode in ((4, 6, Mode.LAND), (4, 3, Mode.HOLD)):
        out = handled(srv, M.MAVLink_command_long_message(
            1, 1, M.MAV_CMD_DO_SET_MODE, 0, 1, main, sub, 0, 0, 0, 0))  # fmt: skip
        (ack,) = [m for m in out if m.get_type() == "COMMAND_ACK"]
        assert ack.result == M.MAV_RESULT_ACCEPTED
        assert v.commander.mode is mode
        # the heartbeat shows it at once, in PX4's layout main << 16 | sub << 24
        (hb,) = [m for m in out if m.get_type() == "HEARTBEAT"]
        assert hb.custom_mode == (main << 16) | (sub << 24)


def test_offboard_main_mode_in_param2_is_offboard():
    """OFFBOARD (main 6, no sub mode) without a setpoint stream: refused for that
    reason (TEMPORARILY_REJECTED), not as an unknown mode."""
    v = build_vehicle(CFG)
    srv = VehicleServer(v, CFG)
    out = handled(srv, M.MAVLink_command_long_message(
        1, 1, M.MAV_CMD_DO_SET_MODE, 0, 1, 6, 0, 0, 0, 0, 0))  # fmt: skip
    (ack,) = [m for m in out if m.get_type() == "COMMAND_ACK"]
    assert ack.result == M.MAV_RESULT_TEMPORARILY_REJECTED


def test_offboard_loss_failsafe_after_com_of_loss_t_seconds_of_vehicle_time():
    params = load_config(CFG.vehicle_config, VehicleParams)
    v = Vehicle(params, load_scenario("configs/scenario/hover.yaml"), CFG.fc, "hover")
    srv = VehicleServer(v, CFG)
    (pv,) = [m for m in handled(srv, M.MAVLink_param_request_read_message(
        1, 1, b"COM_OF_LOSS_T", -1)) if m.get_type() == "PARAM_VALUE"]  # fmt: skip
    timeout_s = pv.param_value
    assert timeout_s == pytest.approx(CFG.fc.offboard_loss_timeout_s)  # seconds, as configured
    hover = sp.RatesSetpoint((0.0, 0.0, 0.0), v.onboard.hover_thrust_norm)
    v.submit_setpoint(hover)
    assert v.commander.set_mode(0.0, Mode.OFFBOARD, v.state_ned().pos_ned_m, 0.0).accepted
    last = 0.2
    while v.t_s < last:
        v.submit_setpoint(hover)
        v.step()
    while v.t_s < last + timeout_s - 2 * v.dt:
        v.step()
        assert v.commander.mode is Mode.OFFBOARD, v.t_s
    while v.t_s < last + timeout_s + 2 * v.dt:
        v.step()
    assert v.commander.mode is Mode.HOLD and v.commander.failsafe


@pytest.mark.parametrize(("code", "action"), [(4, "land"), (5, "hold")])
def test_com_obl_rc_act_codes_are_px4s(code, action):
    v = build_vehicle(CFG)
    srv = VehicleServer(v, CFG)
    out = handled(srv, M.MAVLink_param_set_message(
        1, 1, b"COM_OBL_RC_ACT", int_to_bytewise_float(code), MAV_PARAM_TYPE_INT32))  # fmt: skip
    assert v.fc_params.offboard_loss_action == action
    (pv,) = [m for m in out if m.get_type() == "PARAM_VALUE"]
    assert pv.param_value == int_to_bytewise_float(code)
