"""The PX4 persona: PX4's identity, modes, commands, parameters, streams and
setpoint reading (docs/sim_bridge.md, first half; the sources are cited there and
next to each rule). The rules of arming, OFFBOARD entry and its loss failsafe are
the PX4 commander's (sim_bridge/fc/commander.py)."""

from __future__ import annotations

import math

from quadcore.config import field_range
from sim_bridge.config import FcSpec
from sim_bridge.fc import setpoints as sp
from sim_bridge.fc.commander import (
    MAV_RESULT_ACCEPTED,
    MAV_RESULT_DENIED,
    MAV_RESULT_UNSUPPORTED,
    SEVERITY_CRITICAL,
    SEVERITY_INFO,
    SEVERITY_WARNING,
)
from sim_bridge.fc.loops import yaw_of
from sim_bridge.fc.modes import Mode, mode_from_px4
from sim_bridge.link.codec import COMPID, SYSID, UNSIGNED_ALLOWED, mavlink
from sim_bridge.link.params import ParamDef, ParamTable
from sim_bridge.link.telemetry import (
    NORMAL_MODE_HZ,
    REQUESTABLE,
    Status,
    TelemetryBuilder,
    TelemetryScheduler,
)
from sim_bridge.personas.base import Persona

M = mavlink
FORCE_MAGIC = 21196
# NAV_TAKEOFF above this over home is denied: the top of MIS_TAKEOFF_ALT's range
TAKEOFF_ALT_MAX_M = field_range(FcSpec, "takeoff_altitude_m")[1]
SYS_STANDBY, SYS_ACTIVE, SYS_CRITICAL = 3, 4, 5
# PX4's OFFBOARD setpoints (and the sim_bridge extensions HIL_ACTUATOR_CONTROLS,
# SET_ACTUATOR_CONTROL_TARGET for the motors / thrust_torque levels)
SETPOINT_TYPES = frozenset(
    {
        "HIL_ACTUATOR_CONTROLS",
        "SET_ACTUATOR_CONTROL_TARGET",
        "SET_ATTITUDE_TARGET",
        "SET_POSITION_TARGET_LOCAL_NED",
    }
)
SETPOINT_IDS = frozenset({93, 139, 82, 84})
HANDSHAKE = (M.MAVLINK_MSG_ID_ACTUATOR_OUTPUT_STATUS, M.MAVLINK_MSG_ID_ODOMETRY)


class Px4Persona(Persona):
    name = "px4"
    setpoint_types = SETPOINT_TYPES
    setpoint_ids = SETPOINT_IDS
    handled_ids = SETPOINT_IDS
    handshake_ids = HANDSHAKE
    unsigned_allowed_ids = UNSIGNED_ALLOWED

    def __init__(self, server) -> None:  # noqa: ANN001
        super().__init__(server)
        v, cfg = server.vehicle, server.cfg
        self.builder = TelemetryBuilder(
            M.MAVLink(None, SYSID, COMPID),
            cfg.fc.home_lat_deg,
            cfg.fc.home_lon_deg,
            cfg.fc.home_alt_m,
            v.home_ned_m,
        )
        self.params = ParamTable(v.fc_params, v.onboard.hover_thrust_norm, SYSID)

    # ------------------------------------------------------------ status
    def status(self) -> Status:
        v, c = self.server.vehicle, self.server.vehicle.commander
        if c.failsafe:
            sys_status = SYS_CRITICAL
        else:
            sys_status = SYS_ACTIVE if c.armed else SYS_STANDBY
        prearm = c.armed or c.arming_denial(v.t_s, v.landed) is None
        thrust = v.onboard.mixer.forward(v.w_cmd)[0] / v.onboard.thrust_max_N if c.armed else 0.0
        return Status(c.armed, c.mode.custom_mode, sys_status, v.landed_state(), prearm, thrust)

    def link_schedule(self, gcs: bool) -> TelemetryScheduler:
        """The API link (and learned peers) in PX4's onboard mode (the config's
        ``telemetry`` rates), the GCS link in normal mode (NORMAL_MODE_HZ)."""
        return TelemetryScheduler(NORMAL_MODE_HZ if gcs else self.server.cfg.telemetry)

    def param_set_reply(self, d: ParamDef) -> None:
        self.server._param_value(d, self.params.index_of(d.name))

    # -------------------------------------------------------- setpoints
    def read_setpoint(self, msg: M.MAVLink_message, mtype: str) -> sp.Setpoint | None:
        vehicle = self.server.vehicle
        stats = vehicle.setpoint_stats
        if mtype == "HIL_ACTUATOR_CONTROLS":
            return sp.motors_from_hil_actuator_controls(list(msg.controls), stats)
        if mtype == "SET_ACTUATOR_CONTROL_TARGET":
            return sp.thrust_torque_from_actuator_control_target(
                msg.group_mlx, list(msg.controls), stats
            )
        if mtype == "SET_ATTITUDE_TARGET":
            return sp.from_attitude_target(
                msg.type_mask, list(msg.q), (msg.body_roll_rate, msg.body_pitch_rate,
                msg.body_yaw_rate), msg.thrust, vehicle.max_rate_rad_s, stats,
            )  # fmt: skip
        return sp.from_position_target_local_ned(
            msg.coordinate_frame, msg.type_mask, (msg.x, msg.y, msg.z),
            (msg.vx, msg.vy, msg.vz), msg.yaw, msg.yaw_rate, stats,
        )  # fmt: skip

    # --------------------------------------------------------- commands
    @property
    def _commands(self) -> dict:
        """One method per command PX4 answers here."""
        return {
            M.MAV_CMD_COMPONENT_ARM_DISARM: self._arm_disarm,
            M.MAV_CMD_DO_SET_MODE: self._set_mode,
            M.MAV_CMD_NAV_TAKEOFF: self._takeoff,
            M.MAV_CMD_NAV_LAND: self._land,
            M.MAV_CMD_REQUEST_MESSAGE: self._request_message,
            M.MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES: self._send_then_ack,
            M.MAV_CMD_GET_HOME_POSITION: self._send_then_ack,
            M.MAV_CMD_SET_MESSAGE_INTERVAL: self._set_interval,
            M.MAV_CMD_GET_MESSAGE_INTERVAL: self._get_interval,
        }

    def _state_yaw(self):  # noqa: ANN202
        st = self.server.vehicle.state_ned()
        return st, yaw_of(st.q_ned_frd)

    def _arm_disarm(self, msg: M.MAVLink_message, command: int, p: tuple, t: float) -> None:
        s = self.server
        v, c = s.vehicle, s.vehicle.commander
        force = _finite(p[1]) and round(p[1]) == FORCE_MAGIC
        if _finite(p[0]) and round(p[0]) == 1:
            if s.deny_not_owner(msg, command, "Arming"):
                return
            s.outcome(msg, command, c.arm(t, v.landed, force))
        elif _finite(p[0]) and round(p[0]) == 0:
            s.outcome(msg, command, c.disarm(t, v.landed, force))
        else:
            s.ack(msg, command, MAV_RESULT_DENIED)
            s.text(SEVERITY_WARNING, "Arm/disarm denied: param1 must be 0 or 1")

    def _set_mode(self, msg: M.MAVLink_message, command: int, p: tuple, t: float) -> None:
        s = self.server
        c, own = s.vehicle.commander, s.ownership
        src = (msg.get_srcSystem(), msg.get_srcComponent())
        mode = None
        if (int(p[0]) if _finite(p[0]) else 0) & M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED:
            main = int(p[1]) if _finite(p[1]) else 0
            sub = int(p[2]) if _finite(p[2]) else 0
            mode = mode_from_px4(main, sub)
        if mode is None:
            s.text(SEVERITY_WARNING, "Mode change denied: mode not supported")
            s.ack(msg, command, MAV_RESULT_UNSUPPORTED)
        elif not own.allows_command(src, c.in_offboard, mode):
            s.ack(msg, command, MAV_RESULT_DENIED)
            s.refused(src, "Mode change")
        else:
            st, yaw = self._state_yaw()
            o = c.set_mode(t, mode, st.pos_ned_m, yaw)
            if o.accepted and mode is Mode.OFFBOARD:
                s.claim_offboard(msg)
            own.sync(c.in_offboard)
            s.outcome(msg, command, o)

    def _takeoff(self, msg: M.MAVLink_message, command: int, p: tuple, t: float) -> None:
        s = self.server
        v, c = s.vehicle, s.vehicle.commander
        src = (msg.get_srcSystem(), msg.get_srcComponent())
        if not s.ownership.allows_command(src, c.in_offboard, Mode.TAKEOFF):
            s.ack(msg, command, MAV_RESULT_DENIED)
            s.refused(src, "Takeoff")
            return
        # p7 = target altitude AMSL (PX4); as PX4's Navigator (takeoff.cpp, commit
        # 3e1c9d75): at least MIS_TAKEOFF_ALT above the current altitude, a lower
        # target is raised to that with a critical "Using minimum takeoff altitude"
        # (unless within 0.1 m), NaN uses it with an info one
        st, yaw = self._state_yaw()
        home_alt, min_climb = s.cfg.fc.home_alt_m, v.fc_params.takeoff_altitude_m
        note = None
        if _finite(p[6]):
            if p[6] - home_alt > TAKEOFF_ALT_MAX_M:
                s.text(SEVERITY_WARNING, f"Takeoff denied: above {TAKEOFF_ALT_MAX_M:g} m over home")
                s.ack(msg, command, MAV_RESULT_DENIED)
                return
            climb = p[6] - (home_alt - st.pos_ned_m[2])
            if climb < min_climb - 0.1:
                note = SEVERITY_CRITICAL
            climb = max(climb, min_climb)
        else:
            climb, note = min_climb, SEVERITY_INFO
        o = c.takeoff(t, climb, st.pos_ned_m, yaw)
        s.outcome(msg, command, o)
        if note is not None and o.accepted:
            s.text(note, f"Using minimum takeoff altitude: {min_climb:.2f} m")

    def _land(self, msg: M.MAVLink_message, command: int, _p: tuple, t: float) -> None:
        st, yaw = self._state_yaw()
        o = self.server.vehicle.commander.set_mode(t, Mode.LAND, st.pos_ned_m, yaw)
        self.server.outcome(msg, command, o)

    def _request_message(self, msg: M.MAVLink_message, command: int, p: tuple, _t) -> None:
        s = self.server
        mid = int(p[0]) if _finite(p[0]) else -1
        if mid in REQUESTABLE:
            s.send_once(mid)
            s.ack(msg, command, MAV_RESULT_ACCEPTED)
        else:
            s.ack(msg, command, MAV_RESULT_DENIED)
            s.text(SEVERITY_WARNING, f"Request denied: message {mid} not available")

    def _send_then_ack(self, msg: M.MAVLink_message, command: int, _p: tuple, _t) -> None:
        """REQUEST_AUTOPILOT_CAPABILITIES, GET_HOME_POSITION: the message, then ACK."""
        mid = (M.MAVLINK_MSG_ID_AUTOPILOT_VERSION
               if command == M.MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES
               else M.MAVLINK_MSG_ID_HOME_POSITION)  # fmt: skip
        self.server.send_once(mid)
        self.server.ack(msg, command, MAV_RESULT_ACCEPTED)

    def _set_interval(self, msg: M.MAVLink_message, command: int, p: tuple, t: float) -> None:
        s = self.server
        # acts on the requester's link only; refused to others than the OFFBOARD
        # owner only on the owner's own link
        if s.on_owner_link() and s.deny_not_owner(msg, command, "Interval change"):
            return
        mid = int(p[0]) if _finite(p[0]) else -1
        addr = s._rx_addr
        sched = s.link(addr)
        others = sum(sc.total_rate_hz() for a, sc in s.links.items() if a != addr)
        ok = _finite(p[1]) and sched.set_interval_us(mid, p[1], t, others)
        s.ack(msg, command, MAV_RESULT_ACCEPTED if ok else MAV_RESULT_DENIED)
        if not ok:
            s.text(SEVERITY_WARNING, f"Interval denied: message {mid} not streamed")

    def _get_interval(self, msg: M.MAVLink_message, command: int, p: tuple, _t) -> None:
        s = self.server
        mid = int(p[0]) if _finite(p[0]) else -1
        sched = s.link(s._rx_addr)
        if mid in sched.interval_s:
            s.outbox.append(M.MAVLink_message_interval_message(mid, sched.interval_us(mid)))
            s.ack(msg, command, MAV_RESULT_ACCEPTED)
        else:
            s.ack(msg, command, MAV_RESULT_DENIED)


def _finite(v: float) -> bool:
    return v is not None and math.isfinite(v)
