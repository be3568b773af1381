"""The ArduCopter persona in process (sim_bridge/personas/ardupilot.py, fc/ardupilot_*):
frames packed and decoded by pymavlink, the vehicle stepped in simulated time.
Each rule is ArduCopter's as cited in those modules."""

from __future__ import annotations

import dataclasses
import math

import pytest

from quadcore.config import load_config
from sim_bridge.config import SimBridgeConfig
from sim_bridge.fc import ardupilot_setpoints as aps
from sim_bridge.fc.loops import angle_boost, cos_tilt_of
from sim_bridge.fc.setpoints import (
    AttitudeClimbSetpoint,
    AttitudeSetpoint,
    GuidedStop,
    PositionSetpoint,
    RatesSetpoint,
    SetpointStats,
)
from sim_bridge.link.codec import mavlink as M  # noqa: N812
from sim_bridge.link.server import VehicleServer
from sim_bridge.runner import build_vehicle

CFG = load_config("configs/sim_bridge/default.yaml", SimBridgeConfig)
ME = ("127.0.0.1", 40000)
LIM = (3.8, 3.8, 3.5)


class Rig:
    """A persona vehicle + server, fed with packed-and-decoded frames."""

    def __init__(self, persona: str = "ardupilot", start: str = "landed") -> None:
        cfg = dataclasses.replace(CFG, persona=persona, start_condition=start)
        self.v = build_vehicle(cfg)
        self.s = VehicleServer(self.v, cfg)
        self.mav = M.MAVLink(None, 255, 190)

    def send(self, msg, addr=ME):  # noqa: ANN001
        frame = bytes(msg.pack(self.mav))
        decoded = M.MAVLink(None).decode(bytearray(frame))
        sp = self.s.handle(decoded, self.v.t_s, addr)
        if sp is not None:
            self.v.submit_setpoint(sp)
        return sp

    def out(self) -> list:
        o = self.s.outbox + self.s.outbox_all
        self.s.outbox, self.s.outbox_all = [], []
        return o

    def cmd(self, command: int, *p: float):
        p = (*p, *([0.0] * (7 - len(p))))
        self.send(M.MAVLink_command_long_message(1, 1, command, 0, *p))
        msgs = self.out()
        acks = [m for m in msgs if m.get_type() == "COMMAND_ACK"]
        texts = [m.text for m in msgs if m.get_type() == "STATUSTEXT"]
        return acks[0].result, texts

    def mode(self, number: int):
        return self.cmd(M.MAV_CMD_DO_SET_MODE, 1, number)

    def run(self, seconds: float, every=None) -> None:  # noqa: ANN001
        for k in range(round(seconds * self.v.physics_rate_hz)):
            if every is not None and k % 20 == 0:
                every()
            self.v.step()
            self.s.after_change()

    def hb(self):
        return self.s.builder.heartbeat(self.s.status())

    def alt_m(self) -> float:
        return -self.v.state_ned().pos_ned_m[2]


def test_heartbeat_identity_modes_and_base_mode():
    r = Rig()
    hb = r.hb()
    assert (hb.type, hb.autopilot) == (M.MAV_TYPE_QUADROTOR, M.MAV_AUTOPILOT_ARDUPILOTMEGA)
    assert hb.custom_mode == 0  # boots in STABILIZE (INITIAL_MODE)
    assert hb.system_status == M.MAV_STATE_STANDBY  # landed
    assert hb.base_mode & M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
    assert not hb.base_mode & M.MAV_MODE_FLAG_SAFETY_ARMED
    for number in (2, 4, 5, 6, 9, 17, 0):  # ALT_HOLD GUIDED LOITER RTL LAND BRAKE STABILIZE
        assert r.mode(number) == (M.MAV_RESULT_ACCEPTED, [])
        assert r.hb().custom_mode == number
    assert r.mode(4)[0] == M.MAV_RESULT_ACCEPTED
    assert r.hb().base_mode & M.MAV_MODE_FLAG_GUIDED_ENABLED  # GUIDED holds position
    assert r.cmd(M.MAV_CMD_COMPONENT_ARM_DISARM, 1)[0] == M.MAV_RESULT_ACCEPTED
    assert r.hb().base_mode & M.MAV_MODE_FLAG_SAFETY_ARMED


def test_modes_it_cannot_fly_are_refused_with_arducopter_texts():
    r = Rig()
    assert r.mode(8) == (M.MAV_RESULT_FAILED, ["No such mode 8"])
    res, texts = r.mode(7)
    assert res == M.MAV_RESULT_FAILED and texts == ["Mode change to CIRCLE failed: not emulated"]
    res, _ = r.cmd(M.MAV_CMD_DO_SET_MODE, 0, 4)  # no CUSTOM_MODE_ENABLED
    assert res == M.MAV_RESULT_DENIED and r.hb().custom_mode == 0
    assert r.mode(3)[0] == M.MAV_RESULT_ACCEPTED  # AUTO disarmed: accepted, sits
    res, texts = r.cmd(M.MAV_CMD_COMPONENT_ARM_DISARM, 1)
    assert res == M.MAV_RESULT_FAILED and texts == ["Arm: AUTO mode not armable"]
    r.mode(4)
    r.cmd(M.MAV_CMD_COMPONENT_ARM_DISARM, 1)
    res, texts = r.mode(3)  # AUTO armed, no mission
    assert res == M.MAV_RESULT_FAILED and "Mode change to AUTO failed: init failed" in texts
    assert r.hb().custom_mode == 4


def test_arming_results_and_texts():
    r = Rig()
    r.mode(9)
    res, texts = r.cmd(M.MAV_CMD_COMPONENT_ARM_DISARM, 1)
    assert (res, texts) == (M.MAV_RESULT_FAILED, ["Arm: LAND mode not armable"])
    assert r.cmd(M.MAV_CMD_COMPONENT_ARM_DISARM, 1, 2989)[0] == M.MAV_RESULT_ACCEPTED  # forced
    assert r.cmd(M.MAV_CMD_COMPONENT_ARM_DISARM, 0) == (M.MAV_RESULT_ACCEPTED,
                                                         ["Disarming motors"])  # fmt: skip
    r.mode(4)
    assert r.cmd(M.MAV_CMD_COMPONENT_ARM_DISARM, 1) == (M.MAV_RESULT_ACCEPTED, ["Arming motors"])
    assert r.cmd(M.MAV_CMD_COMPONENT_ARM_DISARM, 3)[0] == M.MAV_RESULT_UNSUPPORTED
    r.cmd(M.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, 0, 0, 0, 2.0)
    r.run(2.0)
    assert not r.v.landed
    assert r.cmd(M.MAV_CMD_COMPONENT_ARM_DISARM, 0) == (M.MAV_RESULT_FAILED, [])  # in the air
    assert r.cmd(M.MAV_CMD_COMPONENT_ARM_DISARM, 0, 21196)[0] == M.MAV_RESULT_ACCEPTED


def test_guided_takeoff_climbs_to_param7_above_home_then_holds_in_guided():
    r = Rig()
    r.mode(4)
    assert r.cmd(M.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, 0, 0, 0, 3.0)[0] == M.MAV_RESULT_FAILED  # disarmed
    r.cmd(M.MAV_CMD_COMPONENT_ARM_DISARM, 1)
    assert r.cmd(M.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, 0, 0, 0, 3.0)[0] == M.MAV_RESULT_ACCEPTED
    r.run(0.5)
    assert r.v.landed_state() == 3  # MAV_LANDED_STATE_TAKEOFF
    r.run(6.0)
    assert abs(r.alt_m() - 3.0) < 0.15 and r.hb().custom_mode == 4
    assert r.v.landed_state() == 2  # in air
    assert r.cmd(M.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, 0, 0, 0, 5.0)[0] == M.MAV_RESULT_FAILED  # airborne


def test_takeoff_refused_in_stabilize_and_below_the_current_height():
    r = Rig()
    r.cmd(M.MAV_CMD_COMPONENT_ARM_DISARM, 1)  # STABILIZE: armable, no user takeoff
    assert r.cmd(M.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, 0, 0, 0, 3.0)[0] == M.MAV_RESULT_FAILED
    r.mode(4)
    assert r.cmd(M.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, 0, 0, 0, 0.0)[0] == M.MAV_RESULT_FAILED
    assert r.cmd(M.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, 0, 0, 0, math.nan)[0] == M.MAV_RESULT_FAILED


def _airborne_guided() -> Rig:
    r = Rig()
    r.mode(4)
    r.cmd(M.MAV_CMD_COMPONENT_ARM_DISARM, 1)
    r.cmd(M.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, 0, 0, 0, 3.0)
    r.run(6.0)
    return r


def _att(r: Rig, thrust: float, mask: int = 0x07, q=(1, 0, 0, 0), rates=(0, 0, 0)):  # noqa: ANN001
    return r.send(M.MAVLink_set_attitude_target_message(0, 1, 1, mask, list(q), *rates, thrust))


def test_attitude_target_is_ignored_outside_guided_and_read_as_climb_rate_by_default():
    r = Rig()
    assert _att(r, 0.9) is None and r.v.setpoint is None  # STABILIZE: ignored
    r = _airborne_guided()
    z0 = r.alt_m()
    r.run(2.0, lambda: _att(r, 0.5))  # 0.5 = hold the altitude
    assert isinstance(r.v.setpoint, AttitudeClimbSetpoint) and abs(r.alt_m() - z0) < 0.1
    r.run(2.0, lambda: _att(r, 0.75))  # climb at half WPNAV_SPEED_UP = 1.25 m/s
    vz_up = -r.v.state_ned().vel_ned_m_s[2]
    assert 1.0 < vz_up < 1.5 and r.alt_m() > z0 + 1.5


def test_attitude_target_thrust_as_thrust_with_guid_options_and_the_angle_boost():
    r = _airborne_guided()
    r.send(M.MAVLink_param_set_message(1, 1, b"GUID_OPTIONS", 8, 6))
    hover = r.v.onboard.hover_thrust_norm
    z0 = r.alt_m()
    r.run(3.0, lambda: _att(r, hover))
    assert isinstance(r.v.setpoint, AttitudeSetpoint) and r.v.setpoint.angle_boost
    assert abs(r.alt_m() - z0) < 0.6  # open loop: the hover thrust roughly holds height
    # tilted 20 deg in roll: ArduCopter boosts the thrust by 1 / cos 20 deg, so the
    # vertical force stays the weight (the height holds while it accelerates sideways)
    a = math.radians(20.0)
    q = (math.cos(a / 2), math.sin(a / 2), 0.0, 0.0)
    z1 = r.alt_m()
    r.run(1.5, lambda: _att(r, hover, q=q))
    assert abs(r.alt_m() - z1) < 0.4 and r.v.state_ned().vel_ned_m_s[1] > 2.0


def test_guided_timeout_levels_and_holds_altitude_without_a_mode_change():
    r = _airborne_guided()
    r.send(M.MAVLink_param_set_message(1, 1, b"GUID_TIMEOUT", 1.0, 9))
    a = math.radians(10.0)
    q = (math.cos(a / 2), 0.0, math.sin(a / 2), 0.0)  # pitched 10 deg
    r.run(1.0, lambda: _att(r, 0.5, q=q))
    assert r.v.commander.override_setpoint is None
    r.run(0.9)  # within GUID_TIMEOUT: still the last target
    assert r.v.commander.override_setpoint is None
    z = r.alt_m()
    r.run(3.0)  # beyond it: level, climb rate 0, still GUIDED
    assert r.hb().custom_mode == 4 and r.v.commander.guided_timed_out
    q_now = r.v.state_ned().q_ned_frd
    assert cos_tilt_of(q_now) > math.cos(math.radians(1.0))
    assert abs(r.alt_m() - z) < 0.5
    assert r.s.status().system_status == M.MAV_STATE_ACTIVE  # no failsafe
    _att(r, 0.5, q=q)  # the next target takes over again
    assert r.v.commander.override_setpoint is None


def test_attitude_target_type_mask_rules():
    st = SetpointStats()

    def f(mask, q=(1, 0, 0, 0), rates=(0.1, 0.2, 0.3), thrust=0.6, use=True):  # noqa: ANN001
        return aps.attitude_target(mask, list(q), rates, thrust, use, 2.5, 1.5, LIM, st)

    assert isinstance(f(64), GuidedStop)  # thrust ignored
    assert isinstance(f(0x07, q=(0.9, 0, 0, 0)), GuidedStop)  # |q|^2 = 0.81
    assert isinstance(f(0x01), GuidedStop)  # some rates ignored
    att = f(0x07)
    assert isinstance(att, AttitudeSetpoint) and att.thrust_norm == 0.6 and att.angle_boost
    both = f(0x00)
    assert isinstance(both, AttitudeSetpoint) and both.yaw_rate_ff_rad_s == 0.3
    rates = f(0x80)
    assert isinstance(rates, RatesSetpoint) and rates.omega_frd_rad_s == (0.1, 0.2, 0.3)
    hold = f(0x87)  # attitude and all rates ignored: rates 0 (hold the rates)
    assert isinstance(hold, RatesSetpoint) and hold.omega_frd_rad_s == (0.0, 0.0, 0.0)
    assert f(0x07, thrust=-0.5).thrust_norm == 0.0
    assert f(0x07, thrust=math.nan).thrust_norm == 0.0  # constrain_float: middle of [-1, 1]
    climb = f(0x07, use=False, thrust=1.0)
    assert isinstance(climb, AttitudeClimbSetpoint) and climb.climb_rate_m_s == 2.5
    assert f(0x07, use=False, thrust=0.0).climb_rate_m_s == -1.5
    assert f(0x07, use=False, thrust=0.5).climb_rate_m_s == 0.0
    assert f(0x07, use=False, thrust=math.nan).climb_rate_m_s == 0.0  # middle of [0, 1]


def test_position_target_local_ned_masks_and_frames():
    st = SetpointStats()
    here, vel, yaw = (1.0, 2.0, -3.0), (0.0, 0.0, 0.0), math.pi / 2

    def f(frame, mask, pos=(1, 0, -1), v=(0.5, 0, 0), a=(0, 0, 0), y=0.3):  # noqa: ANN001
        return aps.position_target_local_ned(frame, mask, pos, v, a, y, 0.0, here, vel, yaw, st)

    pos_only = f(1, 0b100111111000)  # velocity, acceleration, yaw rate ignored
    assert isinstance(pos_only, PositionSetpoint) and pos_only.pos_ned_m == (1.0, 0.0, -1.0)
    assert pos_only.vel_ned_m_s == (None, None, None) and pos_only.yaw_rad == 0.3
    vel_only = f(1, 0b110111000111)
    assert vel_only.pos_ned_m == (None, None, None) and vel_only.vel_ned_m_s == (0.5, 0.0, 0.0)
    posvel = f(1, 0b110111000000)
    assert posvel.pos_ned_m[0] == 1.0 and posvel.vel_ned_m_s[0] == 0.5
    assert isinstance(f(1, 0b110111000001), PositionSetpoint)  # one position bit: ignored
    assert isinstance(f(1, 0b111111111111), GuidedStop)  # nothing to fly
    assert isinstance(f(1, 0b110000111000), GuidedStop)  # position + acceleration
    assert isinstance(f(1, 0b110000111111), PositionSetpoint)  # acceleration only
    assert isinstance(f(1, 0b111000111111 & ~0x1C0 | 0x200), GuidedStop)  # force + accel
    assert isinstance(f(6, 0b110111111000), GuidedStop)  # frame not supported
    assert isinstance(f(1, 0b110111000111, v=(1e4, 0, 0)), GuidedStop)  # insane velocity
    off = f(7, 0b110111111000)  # LOCAL_OFFSET_NED: from where the vehicle is
    assert off.pos_ned_m == (2.0, 2.0, -4.0)
    body = f(9, 0b100111111000)  # BODY_OFFSET_NED: x forward = east at yaw 90 deg
    assert body.pos_ned_m[0] == pytest.approx(1.0) and body.pos_ned_m[1] == pytest.approx(3.0)
    assert body.yaw_rad == pytest.approx(0.3 + yaw)  # relative to the heading


def test_angle_boost_inverts_offboards_thrust_correction():
    from offboard.link.autopilot import ardupilot_thrust_sent, cos_tilt

    for deg in (0.0, 10.0, 35.0, 60.0):
        a = math.radians(deg)
        q = (math.cos(a / 2), 0.0, math.sin(a / 2), 0.0)
        assert cos_tilt(q) == pytest.approx(math.cos(a))
        sent = ardupilot_thrust_sent(0.4, cos_tilt(q))
        assert angle_boost(sent, cos_tilt_of(q), cos_tilt_of(q)) == pytest.approx(0.4)
    # past 84 deg the boost fades out (10 cos tilt < 1): nothing undoes that
    assert angle_boost(0.4, math.cos(math.radians(87)), 1.0) < 0.25


def test_streams_srn_groups_request_data_stream_and_set_message_interval():
    r = Rig()
    sched = r.s.link(ME)
    due = sched.due(0.0)
    assert due == [0, 111]  # ArduCopter defaults: HEARTBEAT (and TIMESYNC every 10 s)
    r.send(M.MAVLink_request_data_stream_message(1, 1, 6, 4, 1))  # POSITION at 4 Hz
    assert sched.interval_s[33] == pytest.approx(0.25) and sched.interval_s[32] == 0.25
    assert sched.interval_s[30] is None  # EXTRA1 untouched
    ch = r.s.persona.channels[ME]
    assert r.s.params.by_name[f"SR{ch}_POSITION"].get() == 4
    r.send(M.MAVLink_request_data_stream_message(1, 1, 0, 10, 1))  # ALL at 10 Hz
    assert all(sched.interval_s[m] == pytest.approx(0.1) for m in (1, 24, 30, 74, 193, 11030))
    r.send(M.MAVLink_request_data_stream_message(1, 1, 0, 0, 0))  # stop all
    assert all(sched.interval_s[m] is None for m in (1, 24, 30, 74, 193, 11030))
    ok = M.MAV_RESULT_ACCEPTED
    assert r.cmd(M.MAV_CMD_SET_MESSAGE_INTERVAL, 31, 4000)[0] == ok
    assert sched.interval_s[31] == pytest.approx(0.004)
    assert r.cmd(M.MAV_CMD_SET_MESSAGE_INTERVAL, 31, 4000, 1)[0] == M.MAV_RESULT_DENIED  # p3 != 0
    res, texts = r.cmd(M.MAV_CMD_SET_MESSAGE_INTERVAL, 31, 2000)  # 500 Hz > 0.8 x 400 Hz
    assert res == M.MAV_RESULT_DENIED and "too fast" in texts[0]
    assert r.cmd(M.MAV_CMD_SET_MESSAGE_INTERVAL, 31, 3000)[0] == ok  # 333 Hz: the cap
    res, texts = r.cmd(M.MAV_CMD_SET_MESSAGE_INTERVAL, 331, 4000)  # no ODOMETRY on ArduPilot
    assert res == M.MAV_RESULT_DENIED and texts == ["No ap_message for mavlink id (331)"]
    assert r.cmd(M.MAV_CMD_SET_MESSAGE_INTERVAL, 375, 4000)[0] == M.MAV_RESULT_DENIED
    assert r.cmd(M.MAV_CMD_REQUEST_MESSAGE, 331)[0] == M.MAV_RESULT_FAILED
    assert r.cmd(M.MAV_CMD_SET_MESSAGE_INTERVAL, 31, -1)[0] == ok and sched.interval_s[31] is None
    assert r.cmd(M.MAV_CMD_SET_MESSAGE_INTERVAL, 0, 0)[0] == ok  # HEARTBEAT default: 1 s
    assert sched.interval_s[0] == pytest.approx(1.0)
    r.send(M.MAVLink_command_long_message(1, 1, M.MAV_CMD_GET_MESSAGE_INTERVAL, 0, 0, 0, 0, 0,
                                          0, 0, 0))  # fmt: skip
    (mi,) = [m for m in r.out() if m.get_type() == "MESSAGE_INTERVAL"]
    assert (mi.message_id, mi.interval_us) == (0, 1000000)


def test_parameters_names_types_cast_encoding_and_replies():
    r = Rig()
    p = r.s.params
    for name, ptype, value in (("GUID_TIMEOUT", 9, 3.0), ("WPNAV_SPEED_UP", 9, 250.0),
                               ("LAND_SPEED", 4, 50.0), ("DISARM_DELAY", 2, 10.0),
                               ("GUID_OPTIONS", 6, 0.0), ("ATC_ANG_RLL_P", 9, 4.5),
                               ("SR1_EXTRA1", 4, 0.0)):  # fmt: skip
        d = p.by_name[name]
        assert (d.ptype, p.wire_value(d)) == (ptype, value)  # integers as C-cast floats
    assert p.wire_value(p.by_name["MOT_THST_HOVER"]) == pytest.approx(r.v.onboard.hover_thrust_norm)
    r.send(M.MAVLink_param_set_message(1, 1, b"GUID_OPTIONS", 8.0, 6))
    (pv,) = r.out()
    assert pv.get_type() == "PARAM_VALUE" and pv.param_value == 8.0 and pv.param_index == 65535
    assert r.v.commander.use_thrust
    r.send(M.MAVLink_param_set_message(1, 1, b"MOT_THST_HOVER", 0.5, 9))
    out = r.out()
    assert [m.text for m in out if m.get_type() == "STATUSTEXT"] == [
        "Param write denied (MOT_THST_HOVER)"
    ]
    assert [m.param_value for m in out if m.get_type() == "PARAM_VALUE"] == [
        pytest.approx(r.v.onboard.hover_thrust_norm)
    ]
    r.send(M.MAVLink_param_set_message(1, 1, b"GUID_TIMEOUT", math.nan, 9))
    assert r.out() == [] and r.v.ap_params.GUID_TIMEOUT == 3.0  # NaN: silently ignored
    r.send(M.MAVLink_param_set_message(1, 1, b"ATC_ANG_RLL_P", 6.0, 9))
    assert r.v.onboard.att_ctl.k[0] == 6.0  # the loops take it at once


def test_lockstep_handshake_and_tick_are_the_persona_s():
    r = Rig()
    persona = r.s.persona
    assert persona.handshake_ids == (11030, 32, 31)
    tick = M.MAVLink_named_value_float_message(4, b"LOCKSTEP", 0.004)
    tick.pack(r.mav)
    assert persona.is_lockstep_tick(M.MAVLink(None).decode(bytearray(tick.get_msgbuf())))
    other = M.MAVLink_named_value_float_message(4, b"BATT", 0.0)
    other.pack(r.mav)
    assert not persona.is_lockstep_tick(M.MAVLink(None).decode(bytearray(other.get_msgbuf())))
    snap = r.s.snapshot()
    for mid in persona.handshake_ids:
        m = r.s.builder.stream(mid, snap, r.s.status())
        assert getattr(m, "time_boot_ms", 0) == round(snap.t_s * 1000)


def test_signing_accepts_unsigned_radio_only():
    r = Rig()
    assert r.s.persona.unsigned_allowed_ids == {109, 166}  # not HEARTBEAT (PX4 persona: yes)
    assert 0 in Rig("px4").s.persona.unsigned_allowed_ids
