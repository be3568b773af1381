"""The PX4 persona: MAVLink protocol handling around the vehicle core (sans-I/O).

``handle(msg, t, addr)`` processes one decoded message at vehicle time t from the
peer link ``addr`` and returns a validated setpoint if the message was one (the shell
applies it, possibly after simulated latency); replies go to ``outbox`` (the shell
sends a request's replies to its sender, and HEARTBEAT/STATUSTEXT to every link).
``telemetry(t, peers)`` queues, per peer link, the streams due at t on that link in
``streams`` as (message, link) pairs: each link has its own stream table, as each PX4
MAVLink instance has (the API link in PX4's onboard mode, the GCS link in normal
mode; see link/telemetry.py). No socket or clock here.
"""

from __future__ import annotations

import math
import random
from dataclasses import dataclass, field

from quadcore.config import field_range
from quadcore.rotations import quat_mul, quat_normalize
from sim_bridge.config import FcSpec, NoiseSpec, SimBridgeConfig
from sim_bridge.fc import setpoints as sp
from sim_bridge.fc.commander import (
    MAV_RESULT_ACCEPTED,
    MAV_RESULT_DENIED,
    MAV_RESULT_UNSUPPORTED,
    SEVERITY_CRITICAL,
    SEVERITY_INFO,
    SEVERITY_WARNING,
    Outcome,
)
from sim_bridge.fc.loops import yaw_of
from sim_bridge.fc.modes import Mode, mode_from_px4
from sim_bridge.fc.ownership import SetpointOwnership
from sim_bridge.link.codec import COMPID, SYSID, mavlink
from sim_bridge.link.ftp import FtpServer
from sim_bridge.link.params import ParamDef, ParamTable
from sim_bridge.link.telemetry import (
    NORMAL_MODE_HZ,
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
HANDLED_IDS = SETPOINT_IDS | {76, 75, 111, 4, 21, 20, 23, 110}
FORCE_MAGIC = 21196
DENIED_EARLY = False  # a command handler's answer: refused before anything changed
# NAV_TAKEOFF above this over home is denied: the top of MIS_TAKEOFF_ALT's range
TAKEOFF_ALT_MAX_M = field_range(FcSpec, "takeoff_altitude_m")[1]
SYS_STANDBY, SYS_ACTIVE, SYS_CRITICAL = 3, 4, 5
STATUSTEXT_CHUNK = 50  # bytes of text per STATUSTEXT (MAVLink 2 chunks longer ones)
Address = tuple[str, int]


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
        link = cfg.link
        # the GCS link's address (normal-mode streams); every other link (the API
        # link, learned peers, and None = a link without address) is an onboard link
        self.gcs_addr: Address | None = (
            (link.peer_address, link.gcs_port) if link.gcs_port else None
        )
        self.links: dict[Address | None, TelemetryScheduler] = {}
        self.link((link.peer_address, link.api_port))  # the API link's, from the start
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
        # real time: the vehicle clock [s] when the datagram being handled arrived
        # (between physics steps); TIMESYNC answers carry it. None: the step time t
        self.rx_clock_s: float | None = None
        self._refusal_text_t: dict[tuple[int, int], float] = {}
        self.outbox: list[M.MAVLink_message] = []
        self.streams: list[tuple[M.MAVLink_message, Address | None]] = []  # per link
        self.ftp = FtpServer()
        self._owner_addr: Address | None = None  # the link OFFBOARD was claimed on
        self._rx_addr: Address | None = None  # the link of the message being handled
        self._statustext_id = 0  # the id of the last multi-chunk STATUSTEXT
        self.log_texts: list[tuple[int, str]] | None = None  # [] once a log wants them
        self._last_shown = self._shown()
        self._snap: Snapshot | None = None
        self._dispatch_tables()

    # ------------------------------------------------------------ status
    def link(self, addr: Address | None) -> TelemetryScheduler:
        """The stream table of the peer link ``addr`` (created at first use)."""
        sched = self.links.get(addr)
        if sched is None:
            gcs = addr is not None and addr == self.gcs_addr
            sched = TelemetryScheduler(NORMAL_MODE_HZ if gcs else self.cfg.telemetry)
            self.links[addr] = sched
        return sched

    def status(self) -> Status:
        v, c = self.vehicle, self.vehicle.commander
        if c.failsafe:
            sys_status = SYS_CRITICAL
        else:
            sys_status = SYS_ACTIVE if c.armed else SYS_STANDBY
        prearm = c.armed or c.arming_denial(v.t_s, v.landed) is None
        thrust = v.onboard.mixer.forward(v.w_cmd)[0] / v.onboard.thrust_max_N if c.armed else 0.0
        return Status(c.armed, c.mode.custom_mode, sys_status, v.landed_state(), prearm, thrust)

    def _shown(self) -> tuple:
        c = self.vehicle.commander
        return (c.armed, c.mode, c.failsafe)

    def _text(self, severity: int, text: str) -> None:
        """STATUSTEXT; a text longer than 50 bytes goes in 50-byte chunks sharing one
        nonzero ``id``, ``chunk_seq`` 0, 1, ... (MAVLink 2, as PX4's STATUSTEXT stream
        sends it), the last one NUL-padded: an empty last chunk follows a text whose
        length is a multiple of 50, so that a receiver knows it is complete. A text
        that fits in one chunk has id 0 ("the only chunk", the spec's meaning)."""
        if self.log_texts is not None and len(self.log_texts) < 1000:
            self.log_texts.append((severity, text))
        raw = text.encode()
        if len(raw) <= STATUSTEXT_CHUNK:
            self.outbox.append(M.MAVLink_statustext_message(severity, raw, 0, 0))
            return
        self._statustext_id = self._statustext_id % 0xFFFF + 1  # 1..65535
        chunks = [raw[i : i + STATUSTEXT_CHUNK] for i in range(0, len(raw), STATUSTEXT_CHUNK)]
        if len(chunks[-1]) == STATUSTEXT_CHUNK:
            chunks.append(b"")
        for seq, chunk in enumerate(chunks[:256]):
            self.outbox.append(
                M.MAVLink_statustext_message(severity, chunk, self._statustext_id, seq)
            )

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

    def telemetry(
        self, t: float, peers: list[Address] | tuple = (None,), force: tuple[int, ...] = ()
    ) -> None:
        """Queue, for each peer link, the streams due at t on it in ``streams``, plus
        the ``force``d ones on the onboard links (not the GCS link), each at most once.
        A message due on several links is built once."""
        built: dict[int, M.MAVLink_message] = {}
        st = snap = None
        for addr in peers:
            due = self.link(addr).due(t)
            if force and (addr is None or addr != self.gcs_addr):
                due += [m for m in force if m not in due]
            for m in due:
                msg = built.get(m)
                if msg is None:
                    if st is None and m in STATUS_MESSAGES:
                        st = self.status()
                    if snap is None and m in STATE_MESSAGES:
                        snap = self.snapshot()
                    msg = built[m] = self.builder.stream(m, snap or self.snapshot(), st)
                self.streams.append((msg, addr))

    def drain_log_texts(self) -> list[tuple[int, str]]:
        """The (severity, text) of the STATUSTEXTs since the last call (for a log)."""
        out = self.log_texts or []
        if out:
            self.log_texts = []
        return out

    def take_streams(self) -> list[tuple[M.MAVLink_message, Address | None]]:
        """The (message, link) pairs queued by :meth:`telemetry`, emptied."""
        out, self.streams = self.streams, []
        return out

    @property
    def last_snapshot(self) -> Snapshot | None:
        """The newest published (noisy) state built for telemetry, if any (no new
        noise drawn: logging it does not change what the links get)."""
        return self._snap

    def heartbeat(self) -> None:
        self.outbox.append(self.builder.heartbeat(self.status()))

    # ----------------------------------------------------------- inbound
    def handle(
        self, msg: M.MAVLink_message, t: float, addr: Address | None = None
    ) -> sp.Setpoint | None:
        """``addr``: the peer link it came from (None: the default link)."""
        self._rx_addr = addr
        try:
            return self._handle(msg, t)
        except Exception:  # defined behaviour for anything unforeseen: count, go on
            self.stats.handler_errors += 1
            return None

    def _handle(self, msg: M.MAVLink_message, t: float) -> sp.Setpoint | None:
        mtype = msg.get_type()
        if mtype in SETPOINT_TYPES:
            return self._setpoint(msg, mtype)
        on = self._on_type.get(mtype)
        if on is not None:
            on(msg, t)
        return None

    # one method per message type the vehicle answers (self._on_type)
    def _on_command_long(self, msg: M.MAVLink_message, t: float) -> None:
        if self._for_us(msg):
            p = (msg.param1, msg.param2, msg.param3, msg.param4, msg.param5, msg.param6,
                 msg.param7)  # fmt: skip
            self._command(msg, msg.command, p, t)

    def _on_command_int(self, msg: M.MAVLink_message, t: float) -> None:
        if self._for_us(msg):
            p = (msg.param1, msg.param2, msg.param3, msg.param4, float(msg.x), float(msg.y),
                 msg.z)  # fmt: skip
            self._command(msg, msg.command, p, t)

    def _on_timesync(self, msg: M.MAVLink_message, t: float) -> None:
        if msg.tc1 == 0:
            t_now = t if self.rx_clock_s is None else self.rx_clock_s
            self.outbox.append(M.MAVLink_timesync_message(int(round(t_now * 1e9)), msg.ts1))

    def _on_ping(self, msg: M.MAVLink_message, _t: float) -> None:
        if msg.target_system == 0 and msg.target_component == 0:
            self.outbox.append(
                M.MAVLink_ping_message(
                    msg.time_usec, msg.seq, msg.get_srcSystem(), msg.get_srcComponent()
                )
            )

    def _on_param_request_list(self, msg: M.MAVLink_message, _t: float) -> None:
        if self._for_us(msg):
            for i, d in enumerate(self.params.defs):
                self._param_value(d, i)

    def _on_param_request_read(self, msg: M.MAVLink_message, _t: float) -> None:
        if self._for_us(msg):
            d = self.params.lookup(_param_id(msg.param_id), msg.param_index)
            if d is not None:
                self._param_value(d, self.params.index_of(d.name))

    def _on_param_set(self, msg: M.MAVLink_message, _t: float) -> None:
        if self._for_us(msg):
            name = _param_id(msg.param_id)
            d, refusal = self.params.set(name, msg.param_value)
            if refusal:
                self._text(SEVERITY_WARNING, refusal)
            if d is not None:
                self._param_value(d, self.params.index_of(d.name))

    def _on_ftp(self, msg: M.MAVLink_message, _t: float) -> None:
        if msg.target_system in (0, SYSID) and msg.target_component in (0, COMPID):
            src = (msg.get_srcSystem(), msg.get_srcComponent())
            reply = self.ftp.reply(msg.payload, src)
            if reply is not None:
                self.outbox.append(
                    M.MAVLink_file_transfer_protocol_message(0, src[0], src[1], list(reply))
                )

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
        if self.ownership.owner == src:
            self._owner_addr = self._rx_addr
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
        handler = self._on_command.get(command)
        if handler is None:
            self.stats.unsupported_commands += 1
            self._ack(msg, command, MAV_RESULT_UNSUPPORTED)
        elif handler(msg, command, p, t) is DENIED_EARLY:
            return  # refused before anything changed
        self.after_change()

    # one method per command (self._on_command); DENIED_EARLY: refused, nothing changed
    def _src_state_yaw(self, msg: M.MAVLink_message):
        st = self.vehicle.state_ned()
        return (msg.get_srcSystem(), msg.get_srcComponent()), st, yaw_of(st.q_ned_frd)

    def _cmd_arm_disarm(self, msg: M.MAVLink_message, command: int, p: tuple, t: float):
        v, c = self.vehicle, self.vehicle.commander
        src = (msg.get_srcSystem(), msg.get_srcComponent())
        force = _finite(p[1]) and round(p[1]) == FORCE_MAGIC
        if _finite(p[0]) and round(p[0]) == 1:
            if not self.ownership.allows_command(src, c.mode):
                self._ack(msg, command, MAV_RESULT_DENIED)
                self._refused(src, "Arming")
                return DENIED_EARLY
            self._outcome(msg, command, c.arm(t, v.landed, force))
        elif _finite(p[0]) and round(p[0]) == 0:
            self._outcome(msg, command, c.disarm(t, v.landed, force))
        else:
            self._ack(msg, command, MAV_RESULT_DENIED)
            self._text(SEVERITY_WARNING, "Arm/disarm denied: param1 must be 0 or 1")
        return None

    def _cmd_set_mode(self, msg: M.MAVLink_message, command: int, p: tuple, t: float) -> None:
        c, own = self.vehicle.commander, self.ownership
        src, st, yaw = self._src_state_yaw(msg)
        mode = None
        if (int(p[0]) if _finite(p[0]) else 0) & M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED:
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
                self._owner_addr = self._rx_addr
            own.sync(c.mode)
            self._outcome(msg, command, o)

    def _cmd_takeoff(self, msg: M.MAVLink_message, command: int, p: tuple, t: float):
        v, c = self.vehicle, self.vehicle.commander
        src, st, yaw = self._src_state_yaw(msg)
        if not self.ownership.allows_command(src, c.mode, Mode.TAKEOFF):
            self._ack(msg, command, MAV_RESULT_DENIED)
            self._refused(src, "Takeoff")
            return DENIED_EARLY
        # p7 = target altitude AMSL (PX4); as PX4's Navigator (takeoff.cpp, commit
        # 3e1c9d75): at least MIS_TAKEOFF_ALT above the current altitude, a lower
        # target is raised to that with a critical "Using minimum takeoff altitude"
        # (unless within 0.1 m), NaN uses it with an info one
        home_alt, min_climb = self.cfg.fc.home_alt_m, v.fc_params.takeoff_altitude_m
        alt_amsl = home_alt - st.pos_ned_m[2]
        note = None
        if _finite(p[6]):
            if p[6] - home_alt > TAKEOFF_ALT_MAX_M:
                self._text(
                    SEVERITY_WARNING, f"Takeoff denied: above {TAKEOFF_ALT_MAX_M:g} m over home"
                )
                self._ack(msg, command, MAV_RESULT_DENIED)
                return DENIED_EARLY
            climb = p[6] - alt_amsl
            if climb < min_climb - 0.1:
                note = SEVERITY_CRITICAL
            climb = max(climb, min_climb)
        else:
            climb, note = min_climb, SEVERITY_INFO
        o = c.takeoff(t, climb, st.pos_ned_m, yaw)
        self._outcome(msg, command, o)
        if note is not None and o.accepted:
            self._text(note, f"Using minimum takeoff altitude: {min_climb:.2f} m")
        return None

    def _cmd_land(self, msg: M.MAVLink_message, command: int, _p: tuple, t: float) -> None:
        _src, st, yaw = self._src_state_yaw(msg)
        self._outcome(
            msg, command, self.vehicle.commander.set_mode(t, Mode.LAND, st.pos_ned_m, yaw)
        )

    def _cmd_request_message(self, msg: M.MAVLink_message, command: int, p: tuple, _t) -> None:
        mid = int(p[0]) if _finite(p[0]) else -1
        if mid in REQUESTABLE:
            self._send_once(mid)
            self._ack(msg, command, MAV_RESULT_ACCEPTED)
        else:
            self._ack(msg, command, MAV_RESULT_DENIED)
            self._text(SEVERITY_WARNING, f"Request denied: message {mid} not available")

    def _cmd_send_once(self, mid: int):
        """REQUEST_AUTOPILOT_CAPABILITIES, GET_HOME_POSITION: the message, then ACK."""

        def handler(msg: M.MAVLink_message, command: int, _p: tuple, _t: float) -> None:
            self._send_once(mid)
            self._ack(msg, command, MAV_RESULT_ACCEPTED)

        return handler

    def _cmd_set_interval(self, msg: M.MAVLink_message, command: int, p: tuple, t: float):
        # acts on the requester's link only; refused to others than the OFFBOARD
        # owner only on the owner's own link
        addr = self._rx_addr
        src = (msg.get_srcSystem(), msg.get_srcComponent())
        if addr == self._owner_addr and not self.ownership.allows_command(
            src, self.vehicle.commander.mode
        ):
            self._ack(msg, command, MAV_RESULT_DENIED)
            self._refused(src, "Interval change")
            return DENIED_EARLY
        mid = int(p[0]) if _finite(p[0]) else -1
        sched = self.link(addr)
        others = sum(s.total_rate_hz() for a, s in self.links.items() if a != addr)
        ok = _finite(p[1]) and sched.set_interval_us(mid, p[1], t, others)
        self._ack(msg, command, MAV_RESULT_ACCEPTED if ok else MAV_RESULT_DENIED)
        if not ok:
            self._text(SEVERITY_WARNING, f"Interval denied: message {mid} not streamed")
        return None

    def _cmd_get_interval(self, msg: M.MAVLink_message, command: int, p: tuple, _t) -> None:
        mid = int(p[0]) if _finite(p[0]) else -1
        sched = self.link(self._rx_addr)
        if mid in sched.interval_s:
            self.outbox.append(M.MAVLink_message_interval_message(mid, sched.interval_us(mid)))
            self._ack(msg, command, MAV_RESULT_ACCEPTED)
        else:
            self._ack(msg, command, MAV_RESULT_DENIED)

    def _dispatch_tables(self) -> None:
        self._on_type = {
            "COMMAND_LONG": self._on_command_long,
            "COMMAND_INT": self._on_command_int,
            "TIMESYNC": self._on_timesync,
            "PING": self._on_ping,
            "PARAM_REQUEST_LIST": self._on_param_request_list,
            "PARAM_REQUEST_READ": self._on_param_request_read,
            "FILE_TRANSFER_PROTOCOL": self._on_ftp,
            "PARAM_SET": self._on_param_set,
        }
        self._on_command = {
            M.MAV_CMD_COMPONENT_ARM_DISARM: self._cmd_arm_disarm,
            M.MAV_CMD_DO_SET_MODE: self._cmd_set_mode,
            M.MAV_CMD_NAV_TAKEOFF: self._cmd_takeoff,
            M.MAV_CMD_NAV_LAND: self._cmd_land,
            M.MAV_CMD_REQUEST_MESSAGE: self._cmd_request_message,
            M.MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES: self._cmd_send_once(
                M.MAVLINK_MSG_ID_AUTOPILOT_VERSION
            ),
            M.MAV_CMD_GET_HOME_POSITION: self._cmd_send_once(M.MAVLINK_MSG_ID_HOME_POSITION),
            M.MAV_CMD_SET_MESSAGE_INTERVAL: self._cmd_set_interval,
            M.MAV_CMD_GET_MESSAGE_INTERVAL: self._cmd_get_interval,
        }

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
