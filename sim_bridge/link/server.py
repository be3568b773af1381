"""The PX4 persona: MAVLink protocol handling around the vehicle core (sans-I/O).

``handle(msg, t)`` processes one decoded message at vehicle time t and
returns a validated setpoint if the message was one (the shell applies it,
possibly after simulated latency); replies go to ``outbox``. ``telemetry(t)``
queues the streams due at t. No socket or clock here.
"""

from __future__ import annotations

import math
import random
from dataclasses import dataclass, field

from quadcore.rotations import quat_mul, quat_normalize
from sim_bridge.config import NoiseSpec, SimBridgeConfig
from sim_bridge.fc import setpoints as sp
from sim_bridge.fc.commander import (
    MAV_RESULT_ACCEPTED,
    MAV_RESULT_DENIED,
    MAV_RESULT_UNSUPPORTED,
    SEVERITY_WARNING,
    Outcome,
)
from sim_bridge.fc.loops import yaw_of
from sim_bridge.fc.modes import Mode, mode_from_px4
from sim_bridge.fc.ownership import SetpointOwnership
from sim_bridge.link.codec import COMPID, SYSID, mavlink
from sim_bridge.link.params import ParamDef, ParamTable
from sim_bridge.link.telemetry import (
    REQUESTABLE,
    STATE_MESSAGES,
    STATUS_MESSAGES,
    Status,
    TelemetryBuilder,
    TelemetryScheduler,
)
from sim_bridge.vehicle import Snapshot, Vehicle

M = mavlink
SETPOINT_TYPES = frozenset(
    {
        "HIL_ACTUATOR_CONTROLS",
        "SET_ACTUATOR_CONTROL_TARGET",
        "SET_ATTITUDE_TARGET",
        "SET_POSITION_TARGET_LOCAL_NED",
    }
)
SETPOINT_IDS = frozenset({93, 139, 82, 84})
# ids _handle acts on; any other valid message is ignored (so it may be fast-dropped)
HANDLED_IDS = SETPOINT_IDS | {76, 75, 111, 4, 21, 20, 23}
FORCE_MAGIC = 21196
SYS_STANDBY, SYS_ACTIVE, SYS_CRITICAL = 3, 4, 5


@dataclass
class ServerStats:
    commands: dict[int, int] = field(default_factory=dict)
    ignored_other_target: int = 0
    unsupported_commands: int = 0
    setpoints_received: int = 0
    setpoint_state_age_s_last: float | None = None
    handler_errors: int = 0


class StateNoise:
    """Seeded Gaussian noise on the published state (onboard loops use truth)."""

    def __init__(self, spec: NoiseSpec) -> None:
        self.spec = spec
        self.rng = random.Random(spec.seed)

    def apply(self, s: Snapshot) -> Snapshot:
        if not self.spec.enabled:
            return s
        g, n = self.rng.gauss, self.spec
        pos = tuple(v + g(0.0, n.position_std_m) for v in s.pos_ned_m)
        vel = tuple(v + g(0.0, n.velocity_std_m_s) for v in s.vel_ned_m_s)
        dq = (1.0, *(0.5 * g(0.0, n.attitude_std_rad) for _ in range(3)))
        q = quat_normalize(quat_mul(s.q_ned_frd, dq))
        om = tuple(v + g(0.0, n.rate_std_rad_s) for v in s.omega_frd_rad_s)
        return Snapshot(s.t_s, pos, vel, q, om, s.accel_frd_m_s2, s.rotor_rad_s)


class VehicleServer:
    def __init__(self, vehicle: Vehicle, cfg: SimBridgeConfig) -> None:
        self.vehicle = vehicle
        self.cfg = cfg
        self.scheduler = TelemetryScheduler(cfg.telemetry)
        self.builder = TelemetryBuilder(
            M.MAVLink(None, SYSID, COMPID),
            cfg.fc.home_lat_deg,
            cfg.fc.home_lon_deg,
            cfg.fc.home_alt_m,
            vehicle.home_ned_m,
        )
        self.params = ParamTable(vehicle.fc_params, vehicle.onboard.hover_thrust_norm, SYSID)
        self.noise = StateNoise(cfg.noise)
        self.stats = ServerStats()
        self.ownership = SetpointOwnership()
        self.refused_last = False  # the last setpoint handled was refused (ownership)
        # the time field of the last setpoint returned by handle(): (us, resolution us)
        self.setpoint_stamp_us: tuple[int, int] = (0, 1)
        # real time: the vehicle clock [s] when the datagram being handled arrived
        # (between physics steps); TIMESYNC answers carry it. None: the step time t
        self.rx_clock_s: float | None = None
        self._refusal_text_t: dict[tuple[int, int], float] = {}
        self.outbox: list[M.MAVLink_message] = []
        self._last_shown = self._shown()
        self._snap: Snapshot | None = None

    # ------------------------------------------------------------ status
    def status(self) -> Status:
        v, c = self.vehicle, self.vehicle.commander
        if c.failsafe:
            sys_status = SYS_CRITICAL
        else:
            sys_status = SYS_ACTIVE if c.armed else SYS_STANDBY
        prearm = c.armed or c.arming_denial(v.t_s, v.landed) is None
        return Status(c.armed, c.mode.custom_mode, sys_status, v.landed_state(), prearm)

    def _shown(self) -> tuple:
        c = self.vehicle.commander
        return (c.armed, c.mode, c.failsafe)

    def _text(self, severity: int, text: str) -> None:
        self.outbox.append(M.MAVLink_statustext_message(severity, text.encode()[:50]))

    def after_change(self) -> None:
        """STATUSTEXTs of FC events, and a HEARTBEAT at once when mode/arming changed."""
        for severity, text in self.vehicle.commander.drain_events():
            self._text(severity, text)
        self.ownership.sync(self.vehicle.commander.mode)  # released on leaving OFFBOARD
        shown = self._shown()
        if shown != self._last_shown:
            self._last_shown = shown
            self.outbox.append(self.builder.heartbeat(self.status()))

    # --------------------------------------------------------- telemetry
    def snapshot(self) -> Snapshot:
        if self._snap is None or self._snap.t_s != self.vehicle.t_s:
            self._snap = self.noise.apply(self.vehicle.snapshot())
        return self._snap

    def telemetry(self, t: float, force: tuple[int, ...] = ()) -> None:
        """Queue the streams due at t (plus ``force``d ones, each at most once)."""
        due = self.scheduler.due(t)
        for m in force:
            if m not in due:
                due.append(m)
        if not due:
            return
        st = self.status() if any(m in STATUS_MESSAGES for m in due) else None
        snap = self.snapshot() if any(m in STATE_MESSAGES for m in due) else None
        for m in due:
            self.outbox.append(self.builder.stream(m, snap or self.snapshot(), st))

    def heartbeat(self) -> None:
        self.outbox.append(self.builder.heartbeat(self.status()))

    # ----------------------------------------------------------- inbound
    def handle(self, msg: M.MAVLink_message, t: float) -> sp.Setpoint | None:
        try:
            return self._handle(msg, t)
        except Exception:  # defined behaviour for anything unforeseen: count, go on
            self.stats.handler_errors += 1
            return None

    def _handle(self, msg: M.MAVLink_message, t: float) -> sp.Setpoint | None:
        mtype = msg.get_type()
        if mtype in SETPOINT_TYPES:
            return self._setpoint(msg, mtype)
        if mtype == "COMMAND_LONG":
            if self._for_us(msg):
                p = (msg.param1, msg.param2, msg.param3, msg.param4, msg.param5, msg.param6,
                     msg.param7)  # fmt: skip
                self._command(msg, msg.command, p, t)
        elif mtype == "COMMAND_INT":
            if self._for_us(msg):
                p = (msg.param1, msg.param2, msg.param3, msg.param4, float(msg.x), float(msg.y),
                     msg.z)  # fmt: skip
                self._command(msg, msg.command, p, t)
        elif mtype == "TIMESYNC":
            if msg.tc1 == 0:
                t_now = t if self.rx_clock_s is None else self.rx_clock_s
                self.outbox.append(M.MAVLink_timesync_message(int(round(t_now * 1e9)), msg.ts1))
        elif mtype == "PING":
            if msg.target_system == 0 and msg.target_component == 0:
                self.outbox.append(
                    M.MAVLink_ping_message(
                        msg.time_usec, msg.seq, msg.get_srcSystem(), msg.get_srcComponent()
                    )
                )
        elif mtype == "PARAM_REQUEST_LIST":
            if self._for_us(msg):
                for i, d in enumerate(self.params.defs):
                    self._param_value(d, i)
        elif mtype == "PARAM_REQUEST_READ":
            if self._for_us(msg):
                d = self.params.lookup(_param_id(msg.param_id), msg.param_index)
                if d is not None:
                    self._param_value(d, self.params.index_of(d.name))
        elif mtype == "PARAM_SET":
            if self._for_us(msg):
                name = _param_id(msg.param_id)
                d, refusal = self.params.set(name, msg.param_value)
                if refusal:
                    self._text(SEVERITY_WARNING, refusal)
                if d is not None:
                    self._param_value(d, self.params.index_of(d.name))
        return None

    def _refused(self, src: tuple[int, int], what: str, t: float | None = None) -> None:
        """STATUSTEXT for a refusal by ownership; for setpoints (``t`` given) at most
        one per source per second, so that a flood cannot flood the link back."""
        if t is not None:
            last = self._refusal_text_t.get(src)
            if last is not None and t - last < 1.0:
                return
            if len(self._refusal_text_t) > 256:
                self._refusal_text_t.clear()
            self._refusal_text_t[src] = t
        o = self.ownership.owner
        self._text(SEVERITY_WARNING, f"{what} denied: offboard owned by {o[0]}/{o[1]}")

    def fast_drop(self, msgid: int, sysid: int, compid: int) -> bool:
        """Would this message be ignored (pure)? Messages the vehicle does not act
        on, and setpoints from a source that does not own OFFBOARD: the codec then
        skips parsing them (load)."""
        if msgid not in HANDLED_IDS:
            return True
        return msgid in SETPOINT_IDS and self.ownership.foreign(
            (sysid, compid), self.vehicle.commander.mode
        )

    def note_fast_drop(self, msgid: int, sysid: int, compid: int) -> None:
        """Count a fast-dropped message as ``handle`` would have."""
        if msgid in SETPOINT_IDS:
            self.ownership.stats.setpoints_refused += 1
            self._refused((sysid, compid), "Setpoint", self.vehicle.t_s)

    def _for_us(self, msg: M.MAVLink_message) -> bool:
        ok = msg.target_system in (0, SYSID) and msg.target_component in (0, COMPID)
        if not ok:
            self.stats.ignored_other_target += 1
        return ok

    def _param_value(self, d: ParamDef, index: int) -> None:
        self.outbox.append(
            M.MAVLink_param_value_message(
                d.name.encode(), self.params.wire_value(d), d.ptype, len(self.params), index
            )
        )

    # -------------------------------------------------------- setpoints
    def _setpoint(self, msg: M.MAVLink_message, mtype: str) -> sp.Setpoint | None:
        stats = self.vehicle.setpoint_stats
        self.refused_last = False
        if mtype != "HIL_ACTUATOR_CONTROLS" and msg.target_system not in (0, SYSID):
            self.stats.ignored_other_target += 1
            return None
        src = (msg.get_srcSystem(), msg.get_srcComponent())
        self.refused_last = not self.ownership.allows_setpoint(src, self.vehicle.commander.mode)
        if self.refused_last:
            self._refused(src, "Setpoint", self.vehicle.t_s)
            return None
        self.stats.setpoints_received += 1
        if mtype == "HIL_ACTUATOR_CONTROLS":
            out = sp.motors_from_hil_actuator_controls(list(msg.controls), stats)
            stamp_s = msg.time_usec * 1e-6
        elif mtype == "SET_ACTUATOR_CONTROL_TARGET":
            out = sp.thrust_torque_from_actuator_control_target(
                msg.group_mlx, list(msg.controls), stats
            )
            stamp_s = msg.time_usec * 1e-6
        elif mtype == "SET_ATTITUDE_TARGET":
            out = sp.from_attitude_target(
                msg.type_mask, list(msg.q), (msg.body_roll_rate, msg.body_pitch_rate,
                msg.body_yaw_rate), msg.thrust, self.vehicle.max_rate_rad_s, stats,
            )  # fmt: skip
            stamp_s = msg.time_boot_ms * 1e-3
        else:
            out = sp.from_position_target_local_ned(
                msg.coordinate_frame, msg.type_mask, (msg.x, msg.y, msg.z),
                (msg.vx, msg.vy, msg.vz), msg.yaw, msg.yaw_rate, stats,
            )  # fmt: skip
            stamp_s = msg.time_boot_ms * 1e-3
        if out is not None and stamp_s > 0:
            self.stats.setpoint_state_age_s_last = self.vehicle.t_s - stamp_s
        if out is not None:
            ms = mtype in ("SET_ATTITUDE_TARGET", "SET_POSITION_TARGET_LOCAL_NED")
            self.setpoint_stamp_us = (msg.time_boot_ms * 1000, 1000) if ms else (msg.time_usec, 1)
        return out

    # --------------------------------------------------------- commands
    def _ack(self, msg: M.MAVLink_message, command: int, result: int) -> None:
        self.outbox.append(
            M.MAVLink_command_ack_message(
                command, result, 0, 0, msg.get_srcSystem(), msg.get_srcComponent()
            )
        )

    def _outcome(self, msg: M.MAVLink_message, command: int, o: Outcome) -> None:
        self._ack(msg, command, o.result)
        if o.text:
            self._text(*o.text)

    def _command(self, msg: M.MAVLink_message, command: int, p: tuple, t: float) -> None:
        self.stats.commands[command] = self.stats.commands.get(command, 0) + 1
        v, c = self.vehicle, self.vehicle.commander
        st = v.state_ned()
        yaw = yaw_of(st.q_ned_frd)
        src = (msg.get_srcSystem(), msg.get_srcComponent())
        own = self.ownership
        if command == M.MAV_CMD_COMPONENT_ARM_DISARM:
            force = _finite(p[1]) and round(p[1]) == FORCE_MAGIC
            if _finite(p[0]) and round(p[0]) == 1:
                if not own.allows_command(src, c.mode):
                    self._ack(msg, command, MAV_RESULT_DENIED)
                    self._refused(src, "Arming")
                    return
                self._outcome(msg, command, c.arm(t, v.landed, force))
            elif _finite(p[0]) and round(p[0]) == 0:
                self._outcome(msg, command, c.disarm(t, v.landed, force))
            else:
                self._ack(msg, command, MAV_RESULT_DENIED)
                self._text(SEVERITY_WARNING, "Arm/disarm denied: param1 must be 0 or 1")
        elif command == M.MAV_CMD_DO_SET_MODE:
            base = int(p[0]) if _finite(p[0]) else 0
            mode = None
            if base & M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED:
                main = int(p[1]) if _finite(p[1]) else 0
                sub = int(p[2]) if _finite(p[2]) else 0
                mode = mode_from_px4(main, sub)
            if mode is None:
                self._text(SEVERITY_WARNING, "Mode change denied: mode not supported")
                self._ack(msg, command, MAV_RESULT_UNSUPPORTED)
            elif not own.allows_command(src, c.mode, mode):
                self._ack(msg, command, MAV_RESULT_DENIED)
                self._refused(src, "Mode change")
            else:
                o = c.set_mode(t, mode, st.pos_ned_m, yaw)
                if o.accepted and mode is Mode.OFFBOARD:
                    own.claim(src)
                own.sync(c.mode)
                self._outcome(msg, command, o)
        elif command == M.MAV_CMD_NAV_TAKEOFF:
            if not own.allows_command(src, c.mode, Mode.TAKEOFF):
                self._ack(msg, command, MAV_RESULT_DENIED)
                self._refused(src, "Takeoff")
                return
            alt = None
            if _finite(p[6]):
                alt = p[6] - self.cfg.fc.home_alt_m  # p7 is AMSL (PX4)
                if not 0.5 <= alt <= 100.0:
                    self._text(SEVERITY_WARNING, "Takeoff denied: altitude out of range")
                    self._ack(msg, command, MAV_RESULT_DENIED)
                    return
            self._outcome(msg, command, c.takeoff(t, alt, st.pos_ned_m, yaw))
        elif command == M.MAV_CMD_NAV_LAND:
            self._outcome(msg, command, c.set_mode(t, Mode.LAND, st.pos_ned_m, yaw))
        elif command == M.MAV_CMD_REQUEST_MESSAGE:
            mid = int(p[0]) if _finite(p[0]) else -1
            if mid in REQUESTABLE:
                self._send_once(mid)
                self._ack(msg, command, MAV_RESULT_ACCEPTED)
            else:
                self._ack(msg, command, MAV_RESULT_DENIED)
                self._text(SEVERITY_WARNING, f"Request denied: message {mid} not available")
        elif command == M.MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES:
            self._send_once(M.MAVLINK_MSG_ID_AUTOPILOT_VERSION)
            self._ack(msg, command, MAV_RESULT_ACCEPTED)
        elif command == M.MAV_CMD_GET_HOME_POSITION:
            self._send_once(M.MAVLINK_MSG_ID_HOME_POSITION)
            self._ack(msg, command, MAV_RESULT_ACCEPTED)
        elif command == M.MAV_CMD_SET_MESSAGE_INTERVAL:
            if not own.allows_command(src, c.mode):
                self._ack(msg, command, MAV_RESULT_DENIED)
                self._refused(src, "Interval change")
                return
            mid = int(p[0]) if _finite(p[0]) else -1
            ok = _finite(p[1]) and self.scheduler.set_interval_us(mid, p[1], t)
            self._ack(msg, command, MAV_RESULT_ACCEPTED if ok else MAV_RESULT_DENIED)
            if not ok:
                self._text(SEVERITY_WARNING, f"Interval denied: message {mid} not streamed")
        elif command == M.MAV_CMD_GET_MESSAGE_INTERVAL:
            mid = int(p[0]) if _finite(p[0]) else -1
            if mid in self.scheduler.interval_s:
                self.outbox.append(M.MAVLink_message_interval_message(
                    mid, self.scheduler.interval_us(mid)))  # fmt: skip
                self._ack(msg, command, MAV_RESULT_ACCEPTED)
            else:
                self._ack(msg, command, MAV_RESULT_DENIED)
        else:
            self.stats.unsupported_commands += 1
            self._ack(msg, command, MAV_RESULT_UNSUPPORTED)
        self.after_change()

    def _send_once(self, mid: int) -> None:
        if mid == M.MAVLINK_MSG_ID_AUTOPILOT_VERSION:
            self.outbox.append(self.builder.autopilot_version())
        else:
            self.outbox.append(self.builder.stream(mid, self.snapshot(), self.status()))


def _finite(v: float) -> bool:
    return v is not None and math.isfinite(v)


def _param_id(raw: str | bytes) -> str:
    if isinstance(raw, bytes):
        raw = raw.decode(errors="replace")
    return raw.split("\x00", 1)[0]
