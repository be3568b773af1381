"""MAVLink protocol handling around the vehicle core (sans-I/O), shared by the
personas (sim_bridge/personas/: PX4 and ArduCopter).

``handle(msg, t, addr)`` processes one decoded message at vehicle time t from the
peer link ``addr`` and returns a validated setpoint if the message was one (the shell
applies it, possibly after simulated latency); replies go to ``outbox`` (the shell
sends a request's replies to its sender, and HEARTBEAT/STATUSTEXT to every link) and
to ``outbox_all`` (replies that go to every link, e.g. ArduPilot's PARAM_VALUE after
a PARAM_SET). ``telemetry(t, peers)`` queues, per peer link, the streams due at t on
that link in ``streams`` as (message, link) pairs: each link has its own stream table
(PX4: one per MAVLink instance, the API link in onboard mode, the GCS link in normal
mode; ArduPilot: one per channel, its SRn_ rates). What is shared lives here
(setpoint ownership, TIMESYNC, PING, the parameter protocol, FTP, STATUSTEXT
chunking, stream scheduling); what differs is the persona's. No socket or clock here.
"""

from __future__ import annotations

import math
import random
from dataclasses import dataclass, field

from quadcore.rotations import quat_mul, quat_normalize
from sim_bridge.config import NoiseSpec, SimBridgeConfig
from sim_bridge.fc import setpoints as sp
from sim_bridge.fc.commander import MAV_RESULT_DENIED, SEVERITY_WARNING, Outcome
from sim_bridge.fc.ownership import SetpointOwnership
from sim_bridge.link.codec import COMPID, SYSID, mavlink
from sim_bridge.link.ftp import FtpServer
from sim_bridge.link.params import ParamDef
from sim_bridge.link.telemetry import Status, TelemetryScheduler
from sim_bridge.personas import make_persona
from sim_bridge.vehicle import Snapshot, Vehicle

M = mavlink
# the messages the server itself handles for every persona (the persona adds its own)
SHARED_HANDLED_IDS = frozenset({76, 75, 111, 4, 21, 20, 23, 110})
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
        self.noise = StateNoise(cfg.noise)
        self.stats = ServerStats()
        self.ownership = SetpointOwnership()
        self.refused_last = False  # the last setpoint handled was refused (ownership)
        self.outbox: list[M.MAVLink_message] = []
        self.outbox_all: list[M.MAVLink_message] = []  # replies for every link
        self.persona = make_persona(cfg.persona, self)
        self.builder = self.persona.builder
        self.params = self.persona.params
        self.handled_ids = SHARED_HANDLED_IDS | self.persona.handled_ids
        self.link((link.peer_address, link.api_port))  # the API link's, from the start
        # the time field of the last setpoint returned by handle(): (us, resolution us)
        self.setpoint_stamp_us: tuple[int, int] = (0, 1)
        # real time: the vehicle clock [s] when the datagram being handled arrived
        # (between physics steps); TIMESYNC answers carry it. None: the step time t
        self.rx_clock_s: float | None = None
        self._refusal_text_t: dict[tuple[int, int], float] = {}
        self.streams: list[tuple[M.MAVLink_message, Address | None]] = []  # per link
        self.ftp = FtpServer()
        self._owner_addr: Address | None = None  # the link OFFBOARD was claimed on
        self._rx_addr: Address | None = None  # the link of the message being handled
        self._statustext_id = 0  # the id of the last multi-chunk STATUSTEXT
        self.log_texts: list[tuple[int, str]] | None = None  # [] once a log wants them
        self._last_shown = self._shown()
        self._snap: Snapshot | None = None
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

    # ------------------------------------------------------------ status
    def link(self, addr: Address | None) -> TelemetryScheduler:
        """The stream table of the peer link ``addr`` (created at first use)."""
        sched = self.links.get(addr)
        if sched is None:
            gcs = addr is not None and addr == self.gcs_addr
            sched = self.persona.link_schedule(gcs)
            self.links[addr] = sched
            self.persona.link_created(addr, sched)
        return sched

    def status(self) -> Status:
        return self.persona.status()

    def _shown(self) -> tuple:
        c = self.vehicle.commander
        return (c.armed, c.custom_mode, c.failsafe)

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
        c = self.vehicle.commander
        if c.events:  # called after every physics step (real time): mostly none
            for severity, text in c.drain_events():
                self._text(severity, text)
        self.ownership.sync(c.in_offboard)  # released on leaving it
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
            b = self.builder
            for m in due:
                msg = built.get(m)
                if msg is None:
                    if st is None and m in b.status_messages:
                        st = self.status()
                    if snap is None and m in b.state_messages:
                        snap = self.snapshot()
                    msg = built[m] = b.stream(m, snap or self.snapshot(), st)
                if msg is not None:  # None: a message with nothing to say now
                    self.streams.append((msg, addr))

    def next_stream_due_s(self, peers: list[Address] | tuple = (None,)) -> float:
        """The earliest vehicle time [s] at which a stream is due on one of the
        ``peers``' links (0: a link with no stream table yet, it starts at once;
        inf: none), so that the real-time loop knows which physics steps it publishes."""
        t = math.inf
        for addr in peers:
            sched = self.links.get(addr)
            if sched is None:
                return 0.0
            t = min(t, sched.next_due_s())
        return t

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
        if mtype in self.persona.setpoint_types:
            return self._setpoint(msg, mtype)
        on = self._on_type.get(mtype)
        if on is None:
            self.persona.handle_other(msg, mtype, t)
        else:
            on(msg, t)
        return None

    # one method per message type both personas answer alike (self._on_type)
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

    def _on_ftp(self, msg: M.MAVLink_message, _t: float) -> None:
        if msg.target_system in (0, SYSID) and msg.target_component in (0, COMPID):
            src = (msg.get_srcSystem(), msg.get_srcComponent())
            reply = self.ftp.reply(msg.payload, src)
            if reply is not None:
                self.outbox.append(
                    M.MAVLink_file_transfer_protocol_message(0, src[0], src[1], list(reply))
                )

    def _on_param_set(self, msg: M.MAVLink_message, _t: float) -> None:
        if self._for_us(msg):
            name = _param_id(msg.param_id)
            d, refusal = self.params.set(name, msg.param_value)
            if refusal:
                self._text(SEVERITY_WARNING, refusal)
            if d is not None:
                if not refusal:
                    self.persona.apply_params()
                self.persona.param_set_reply(d)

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
        if msgid not in self.handled_ids:
            return True
        return msgid in self.persona.setpoint_ids and self.ownership.foreign(
            (sysid, compid), self.vehicle.commander.in_offboard
        )

    def note_fast_drop(self, msgid: int, sysid: int, compid: int) -> None:
        """Count a fast-dropped message as ``handle`` would have."""
        if msgid in self.persona.setpoint_ids:
            self.ownership.stats.setpoints_refused += 1
            self._refused((sysid, compid), "Setpoint", self.vehicle.t_s)

    def _for_us(self, msg: M.MAVLink_message) -> bool:
        ok = msg.target_system in (0, SYSID) and msg.target_component in (0, COMPID)
        if not ok:
            self.stats.ignored_other_target += 1
        return ok

    def _param_value(self, d: ParamDef, index: int, every_link: bool = False) -> None:
        out = self.outbox_all if every_link else self.outbox
        out.append(
            M.MAVLink_param_value_message(
                d.name.encode(), self.params.wire_value(d), d.ptype, len(self.params), index
            )
        )

    # -------------------------------------------------------- setpoints
    def _setpoint(self, msg: M.MAVLink_message, mtype: str) -> sp.Setpoint | None:
        """Ownership and accounting (shared), then the persona reads the fields."""
        self.refused_last = False
        if mtype != "HIL_ACTUATOR_CONTROLS" and msg.target_system not in (0, SYSID):
            self.stats.ignored_other_target += 1
            return None
        src = (msg.get_srcSystem(), msg.get_srcComponent())
        c = self.vehicle.commander
        self.refused_last = not self.ownership.allows_setpoint(src, c.in_offboard)
        if self.refused_last:
            self._refused(src, "Setpoint", self.vehicle.t_s)
            return None
        if self.ownership.owner == src:
            self._owner_addr = self._rx_addr
        self.stats.setpoints_received += 1
        out = self.persona.read_setpoint(msg, mtype)
        stamp_s = msg.time_usec * 1e-6 if hasattr(msg, "time_usec") else msg.time_boot_ms * 1e-3
        if out is not None and stamp_s > 0:
            self.stats.setpoint_state_age_s_last = self.vehicle.t_s - stamp_s
        if out is not None:
            ms = mtype in ("SET_ATTITUDE_TARGET", "SET_POSITION_TARGET_LOCAL_NED")
            self.setpoint_stamp_us = (msg.time_boot_ms * 1000, 1000) if ms else (msg.time_usec, 1)
        return out

    # --------------------------------------------------------- commands
    def ack(self, msg: M.MAVLink_message, command: int, result: int) -> None:
        self.outbox.append(
            M.MAVLink_command_ack_message(
                command, result, 0, 0, msg.get_srcSystem(), msg.get_srcComponent()
            )
        )

    def outcome(self, msg: M.MAVLink_message, command: int, o: Outcome) -> None:
        self.ack(msg, command, o.result)
        if o.text:
            self.text(*o.text)

    def text(self, severity: int, text: str) -> None:
        self._text(severity, text)

    def refused(self, src: tuple[int, int], what: str) -> None:
        self._refused(src, what)

    def deny_not_owner(self, msg: M.MAVLink_message, command: int, what: str) -> bool:
        """Ownership (docs/safety.md): True (DENIED + text sent) if ``msg``'s source
        may not send this command while another source owns the offboard mode."""
        src = (msg.get_srcSystem(), msg.get_srcComponent())
        if self.ownership.allows_command(src, self.vehicle.commander.in_offboard):
            return False
        self.ack(msg, command, MAV_RESULT_DENIED)
        self._refused(src, what)
        return True

    def claim_offboard(self, msg: M.MAVLink_message) -> None:
        """The source of ``msg`` switched the vehicle into its offboard mode."""
        self.ownership.claim((msg.get_srcSystem(), msg.get_srcComponent()))
        self._owner_addr = self._rx_addr

    def on_owner_link(self) -> bool:
        """The message being handled came on the OFFBOARD owner's link."""
        return self._rx_addr == self._owner_addr

    def _command(self, msg: M.MAVLink_message, command: int, p: tuple, t: float) -> None:
        self.stats.commands[command] = self.stats.commands.get(command, 0) + 1
        self.persona.command(msg, command, p, t)
        self.after_change()

    def send_once(self, mid: int) -> None:
        if mid == M.MAVLINK_MSG_ID_AUTOPILOT_VERSION:
            self.outbox.append(self.builder.autopilot_version())
        else:
            m = self.builder.stream(mid, self.snapshot(), self.status())
            if m is not None:
                self.outbox.append(m)


def _finite(v: float) -> bool:
    return v is not None and math.isfinite(v)


def _param_id(raw: str | bytes) -> str:
    if isinstance(raw, bytes):
        raw = raw.decode(errors="replace")
    return raw.split("\x00", 1)[0]
