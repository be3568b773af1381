"""Composition root: builds vehicle, server, link and logs from config and runs a loop.

The only place that reads the wall clock (injected, so tests may replace it).

- Real time: physics steps on absolute deadlines t0 + k * dt (timer slack 1 us
  via prctl); until a deadline the loop sleeps on the socket and handles each
  datagram as it arrives (replies leave at once); at the deadline: telemetry
  of the state at t_k -> one physics step (with the newest setpoint). Steps whose
  start state is not published may run late, back to back (run_realtime).
- Lockstep: the vehicle owns time; see docs/sim_bridge.md for the handshake.
"""

from __future__ import annotations

import gc
import json
import math
import random
import socket
import time
from collections import deque
from collections.abc import Callable

from quadcore.airframe import VehicleParams
from quadcore.config import load_config, resolve_path
from quadcore.io.keyfile import load_signing_key
from quadcore.io.realtime import set_fifo_priority, set_normal_scheduling, set_timer_slack
from quadcore.scenario import ScenarioSpec, control_period
from quadcore.stats import percentile
from quadcore.wire.datagram import frame_msgid, frame_source
from sim_bridge.config import SimBridgeConfig
from sim_bridge.fc.setpoints import (
    AttitudeClimbSetpoint,
    AttitudeSetpoint,
    MotorsSetpoint,
    PositionSetpoint,
    RatesSetpoint,
    ThrustTorqueSetpoint,
)
from sim_bridge.link.codec import Codec, mavlink
from sim_bridge.link.impairment import Impairment
from sim_bridge.link.server import VehicleServer
from sim_bridge.link.transport import AnswerRateLimit, UdpTransport
from sim_bridge.logs import Logs
from sim_bridge.setpoint_latency import Arrival, SetpointLatency, SetpointRecord
from sim_bridge.vehicle import Vehicle

M = mavlink
LOCKSTEP_EPOCH_S = 1.7e9  # tlog timestamps in lockstep: this epoch + simulated time
# lockstep: the messages of every period are the persona's ``handshake_ids`` (PX4:
# ACTUATOR_OUTPUT_STATUS + ODOMETRY; ArduPilot: ESC_TELEMETRY_1_TO_4 +
# LOCAL_POSITION_NED + ATTITUDE_QUATERNION), in that order (the rotor speeds first, so
# a client has them when the state arrives)
REANCHOR_S = 0.2  # real time: this far behind, the schedule restarts from now
# real time: the next on-time physics step is at most this many steps ahead, so at
# most LAZY_MAX_STEPS - 1 steps run late, back to back: what arrives meanwhile is
# handled after that catch-up (a few steps' compute) and what the FC says (STATUSTEXT,
# a HEARTBEAT on a mode change) waits at most this many steps. 4: one published state
# in four at 250 Hz over 1 kHz physics, two wake-ups per 4 ms instead of four
LAZY_MAX_STEPS = 4
# caused by a request but sent to every peer (the rest of a request's replies go to its
# sender only, real time)
BROADCAST_IDS = frozenset({M.MAVLINK_MSG_ID_HEARTBEAT, M.MAVLINK_MSG_ID_STATUSTEXT})
# real time: datagrams are handled as they arrive between physics steps. Each read
# takes at most RX_READ_MAX datagrams (cheap) into two queues, the OFFBOARD owner's
# and everybody else's; the owner's are handled first, then the others in arrival
# order, for at most RX_BUDGET_S per read and never past the next physics deadline
# (at least RX_GUARANTEED datagrams). What is left waits for the next reads; the
# others' queue holds at most RX_BACKLOG_MAX, newer ones beyond are shed and counted.
# So a burst is delayed, not lost, a flood costs the physics rate little, and it
# cannot starve the owner (unless it spoofs the owner's ids: signing prevents that)
RX_READ_MAX = 64
RX_BUDGET_S = 0.0005
RX_GUARANTEED = 4
RX_BACKLOG_MAX = 4096
# requests the vehicle answers (commands, PING, TIMESYNC, parameter requests): from
# sources other than the OFFBOARD owner at most this many per second per source and in
# total (real time); the excess is dropped unparsed and counted (link.rx_rate_limited)
ANSWERED_IDS = frozenset({75, 76, 4, 111, 20, 21, 23, 110})
ANSWER_RATE_PER_SOURCE_HZ = 500.0
ANSWER_RATE_TOTAL_HZ = 1500.0
SETPOINT_KIND = {
    MotorsSetpoint: "motors",
    ThrustTorqueSetpoint: "thrust_torque",
    RatesSetpoint: "rates",
    AttitudeSetpoint: "attitude",
    AttitudeClimbSetpoint: "attitude_climb",  # ArduCopter's attitude/rates + climb rate
    PositionSetpoint: "position",
}


def _sets_handshake_rate(msg: M.MAVLink_message, handshake: tuple[int, ...]) -> bool:
    """SET_MESSAGE_INTERVAL (COMMAND_LONG/INT) for a handshake message."""
    return (
        msg.get_type() in ("COMMAND_LONG", "COMMAND_INT")
        and msg.command == M.MAV_CMD_SET_MESSAGE_INTERVAL
        and msg.param1 in handshake
    )


def _impaired(uplink: Impairment, downlink: Impairment) -> bool:
    """A link that delays, loses or cuts datagrams by wall time (real time: then every
    physics step runs at its deadline)."""
    return not (uplink.passthrough and downlink.passthrough) or bool(
        uplink.outages or downlink.outages
    )


def build_vehicle(cfg: SimBridgeConfig) -> Vehicle:
    params = load_config(resolve_path(cfg.vehicle_config), VehicleParams)
    scenario = load_config(resolve_path(cfg.scenario_config), ScenarioSpec)
    start = cfg.start_condition or scenario.start.condition
    return Vehicle(params, scenario, cfg.fc, start, cfg.persona)


class Runner:
    def __init__(
        self,
        cfg: SimBridgeConfig,
        monotonic: Callable[[], float] = time.monotonic,
        unix_time: Callable[[], float] = time.time,
    ) -> None:
        self.cfg = cfg
        self.monotonic, self.unix_time = monotonic, unix_time
        self.vehicle = build_vehicle(cfg)
        self.server = VehicleServer(self.vehicle, cfg)
        key = None
        if cfg.link.signing_key_file:
            key = load_signing_key(resolve_path(cfg.link.signing_key_file))
        self.codec = Codec(
            signing_key=key,
            unix_time_s=unix_time(),
            unsigned_allowed=self.server.persona.unsigned_allowed_ids,
        )
        link = cfg.link
        peers = [(link.peer_address, link.api_port)]
        if link.gcs_port:
            peers.append((link.peer_address, link.gcs_port))
        self.transport = UdpTransport((link.bind_address, link.bind_port), peers)
        imp = cfg.impairment
        self.uplink: Impairment = Impairment(imp.uplink, random.Random(imp.seed))
        self.downlink: Impairment = Impairment(imp.downlink, random.Random(imp.seed + 1))
        self.logs = Logs(cfg.log.directory, self.vehicle.plant.mixer) if cfg.log.directory else None
        self.lockstep = cfg.lockstep.enabled
        self.lockstep_rate_hz = cfg.lockstep.rate_hz or self.vehicle.scenario.control_rate_hz
        self.lockstep_substeps = self._lockstep_substeps() if self.lockstep else 1
        self.truth_div = max(1, round(self.vehicle.physics_rate_hz / cfg.log.truth_rate_hz))
        self.stop = False
        self.fail_at_s: float | None = None  # fault injection (--fail-at-s)
        self.lateness_s: deque[float] = deque(maxlen=120_000)
        self.overruns = 0
        self.signal_wake: socket.socket | None = None  # lockstep: a signal ends the wait
        self.scheduling = "SCHED_OTHER"  # real time: what set_fifo_priority gave the loop
        self.rx_shed = 0  # datagrams dropped by the receive budget (load)
        self._directed: list[tuple[M.MAVLink_message, tuple]] = []  # replies to one peer
        self._rx_owner: deque[tuple[bytes, tuple]] = deque()  # received, not yet handled
        self._rx_other: deque[tuple[bytes, tuple]] = deque()
        self.answer_limit = AnswerRateLimit(ANSWER_RATE_PER_SOURCE_HZ, ANSWER_RATE_TOTAL_HZ)
        self._t0 = 0.0  # real time: monotonic time of vehicle time 0 (boot)
        self._rx_now = 0.0  # real time: when the datagrams being handled were read
        self._rx_maybe = True  # real time: a datagram may be waiting (see _serve_until)
        self._impaired = _impaired(self.uplink, self.downlink)  # real time: no late steps
        self._steps_end: int | None = None  # real time: stop after this many steps
        # real time: setpoint read -> in effect (0: applied within the step, a direct level)
        self.apply_delay_s: deque[float] = deque(maxlen=120_000)
        # state sample -> setpoint in effect, for every setpoint (sim_bridge/setpoint_latency.py)
        self.latency = SetpointLatency(self.vehicle.dt)
        self._pending: Arrival | None = None  # real time: the setpoint waiting for a step
        self._handshake_sent_s = 0.0  # lockstep: when this period's state left
        self.steps = 0
        self.lockstep_steps = 0
        self.lockstep_wait_s = 0.0  # waiting for (and handling) the client's answers
        self.lockstep_integrate_s = 0.0  # integrating the control periods
        self._lockstep_rx: deque[tuple[M.MAVLink_message, tuple]] = deque()  # (msg, its link)
        self._last_hb = 0.0  # lockstep: wall time of the last HEARTBEAT (one per second)
        self._wall0 = monotonic()

    def _lockstep_substeps(self) -> int:
        """Lockstep: physics steps per answered control period (ConfigError naming the
        rate's key and the scenario file unless it is whole)."""
        cfg = self.cfg
        key = "lockstep.rate_hz" if cfg.lockstep.rate_hz else "control_rate_hz"
        period = control_period(
            self.vehicle.physics_rate_hz, self.lockstep_rate_hz, key, cfg.scenario_config
        )
        return period.physics_steps

    # ------------------------------------------------------------ shared
    def describe(self) -> str:
        b = self.transport.bound
        dests = " and ".join(f"{a}:{p}" for a, p in self.transport.peers)
        if self.lockstep:
            mode = f"lockstep at {self.lockstep_rate_hz:g} Hz"
        else:
            mode = "real-time"
        return (
            f"sim_bridge: listening on udp {b[0]}:{b[1]}, sending to {dests}; "
            f"mode {mode}, physics {self.vehicle.physics_rate_hz:g} Hz, "
            f"start {'airborne' if not self.vehicle.landed else 'landed'}"
        )

    def _link_time_unix(self, t_sim: float) -> float:
        return LOCKSTEP_EPOCH_S + t_sim if self.lockstep else self.unix_time()

    def _flush_outbox(
        self, t_link: float, t_sim: float, exempt: tuple[int, ...] = (), impair: bool = True
    ) -> None:
        """Encode, log and send the server's outbox and per-link streams; frames due
        together on a link share datagrams. Every frame is encoded for the one link it
        goes to (each link has its own sequence numbers); what the outbox holds goes to
        every link."""
        server = self.server
        if (
            not (server.outbox or server.outbox_all or server.streams or self._directed)
            and not self.downlink.queue
        ):
            return  # most physics ticks: nothing due (and nothing allocated)
        outbox, server.outbox = server.outbox, []
        if server.outbox_all:
            outbox += server.outbox_all
            server.outbox_all = []
        streams = server.take_streams()
        if self.codec.signing is not None and (outbox or streams):
            self.codec.signing.advance_clock(self.unix_time())
        # replies first (an ACK precedes the HEARTBEAT it causes), then the streams;
        # a link None stands for every link
        items = self._directed + streams + [(m, None) for m in outbox]
        self._directed = []
        peers = self.transport.peers
        items = [(m, p) for m, d in items for p in (peers if d is None else (d,))]
        if exempt:  # lockstep: the handshake goes out first, alone, so the client
            # computes its answer while the other streams are still being encoded
            items = self._send_first(items, exempt, t_sim)
        directed = self._encode_impaired(items, exempt, impair, t_link, t_sim)
        if self.downlink.queue:
            for frame, dest in self.downlink.pop_due(t_link):
                directed.setdefault(dest, []).append(frame)
        for dest, frames in directed.items():
            self.transport.send_frames(frames, to=dest)

    def _send_first(self, items: list, exempt: tuple[int, ...], t_sim: float) -> list:
        """Send the ``exempt`` messages of ``items`` now, in ``exempt``'s order, one
        datagram per link; the rest of ``items``."""
        rest: list = []
        by_id: dict[int, list] = {}
        for it in items:
            mid = it[0].get_msgId()
            if mid in exempt:
                by_id.setdefault(mid, []).append(it)
            else:
                rest.append(it)
        if not by_id:
            return items
        first = [it for mid in exempt for it in by_id.get(mid, ())]
        by_link: dict[tuple, list[bytes]] = {}
        for msg, dest in first:
            frame = self.codec.encode(msg, dest)
            if frame is not None:
                by_link.setdefault(dest, []).append(frame)
                if self.logs:
                    self.logs.tlog.write(self._link_time_unix(t_sim), frame)
        for dest, frames in by_link.items():
            self.transport.send_frames(frames, to=dest)
        self._handshake_sent_s = self.monotonic()
        return rest

    def _encode_impaired(
        self, items: list, exempt: tuple[int, ...], impair: bool, t_link: float, t_sim: float
    ) -> dict[tuple, list[bytes]]:
        """Encode and log ``items``; those due now by link (the rest queued in the
        downlink impairment, or lost in its outage)."""
        directed: dict[tuple, list[bytes]] = {}
        cut = bool(self.downlink.outages) and self.downlink.in_outage(t_sim)
        for msg, dest in items:
            frame = self.codec.encode(msg, dest)
            if frame is None:
                continue
            if self.logs:
                self.logs.tlog.write(self._link_time_unix(t_sim), frame)
            if cut and msg.get_msgId() not in exempt:
                self.downlink.outage_lost += 1
                continue  # a downlink outage (lockstep handshake frames excepted)
            if not impair or self.downlink.passthrough or msg.get_msgId() in exempt:
                directed.setdefault(dest, []).append(frame)
            else:
                self.downlink.push(t_link, (frame, dest))
        return directed

    def _decode(self, data: bytes, t_sim: float, addr=None) -> list[M.MAVLink_message]:  # noqa: ANN001
        """Decode one datagram; its sender becomes a peer only if it held an
        accepted frame (not for garbage, nor for rejected unsigned frames)."""
        msgs = self.codec.decode(data, self.server.fast_drop)
        dropped = self.codec.fast_dropped
        if (msgs or dropped) and addr is not None:
            self.transport.learn(addr)
        if self.logs and (msgs or dropped):
            t_rx = self._rx_time_unix(t_sim)
            for frame, *_ in dropped:
                self.logs.tlog.write(t_rx, frame)
            for m in msgs:
                self.logs.tlog.write(t_rx, bytes(m.get_msgbuf()))
        for _, msgid, sysid, compid in dropped:
            self.server.note_fast_drop(msgid, sysid, compid)
        return msgs

    def _rx_time_unix(self, t_sim: float) -> float:
        """The .tlog stamp of a received frame: in real time the wake-up that saw its
        datagram (``_rx_now``, before any late physics steps were caught up), not the
        moment it is decoded; in lockstep the simulated time."""
        if self.lockstep:
            return LOCKSTEP_EPOCH_S + t_sim
        return self.unix_time() - (self.monotonic() - self._rx_now)

    def _step(self) -> None:
        """One physics step, and its truth row (every truth_div-th step): the state
        at its start and the command and disturbance over it."""
        v = self.vehicle
        if self.logs and v.k % self.truth_div == 0:
            c = v.commander
            t_s, mode, armed, landed, x = v.t_s, c.mode_label, c.armed, v.landed, v.x
            self.logs.ulog.sample(v, self.server)  # the topics due at t_s
            v.step()  # x stays the state at t_s: the step makes a new list
            self.logs.truth.write(
                t_s, mode, armed, landed, x, tuple(v.w_cmd), tuple(v.dist), v.onboard.saturated
            )
            self.logs.ulog.truth_row(t_s, x, v.w_cmd, v.dist)  # sim_truth = truth.csv
        else:
            v.step()
        self.steps += 1

    def _in_effect(self, a: Arrival, effect_mono_s: float, effect_vehicle_s: float) -> None:
        """Setpoint ``a`` (SetpointLatency.arrived) takes effect now."""
        c = self.vehicle.commander
        offboard = c.armed and c.in_offboard
        self._log_setpoint(self.latency.took_effect(a, effect_mono_s, effect_vehicle_s, offboard))

    def _log_setpoint(self, r: SetpointRecord) -> None:
        if self.logs:
            self.logs.setpoints.write(r)

    def run(self) -> None:
        gc.collect()
        gc.freeze()  # long-lived setup objects leave the collector's generations
        try:
            if self.lockstep:
                self.run_lockstep()
            else:
                self.run_realtime()
        finally:
            self.close()

    def close(self) -> None:
        if self.logs:
            try:
                self.logs.ulog.texts(self.server, round(self.vehicle.t_s * 1e6))
                self.logs.write_stats(self.statistics())
            finally:
                self.logs.close()
            self.logs = None
        self.transport.close()

    # --------------------------------------------------------- real time
    def run_realtime(self, max_steps: int | None = None) -> None:
        """Physics on absolute deadlines t0 + k dt; between deadlines the socket is
        served as datagrams arrive (as PX4's receiver thread does): replies
        (COMMAND_ACK, TIMESYNC, PING, parameters) leave at once; a motors or
        thrust_torque setpoint takes effect at its arrival (the step under way is
        split there), the others from the next physics step on.

        A step whose start state no stream publishes, with no setpoint waiting for
        it, need not run at its own deadline: the loop sleeps until the deadline of
        the step before the next published one and integrates the steps due by then
        back to back (at most LAZY_MAX_STEPS; a datagram that arrives meanwhile is
        handled after the steps due before it, so each step has the inputs it would
        have had on time: only the wall schedule changes). Lateness is that of the
        steps that run at their deadlines.

        ``realtime.fifo_priority`` > 0: the loop runs under SCHED_FIFO when the kernel
        allows it (what it got is printed and in the statistics' ``scheduling``)."""
        set_timer_slack(1)
        self.scheduling = set_fifo_priority(self.cfg.realtime.fifo_priority)
        if self.cfg.realtime.fifo_priority:
            print(f"sim_bridge: real-time loop under {self.scheduling}", flush=True)
        try:
            self._realtime_loop(max_steps)
        finally:
            set_normal_scheduling()

    def _realtime_loop(self, max_steps: int | None) -> None:
        v, server = self.vehicle, self.server
        dt = v.dt
        self._t0 = self.monotonic() - v.k * dt
        self._steps_end = None if max_steps is None else self.steps + max_steps
        next_flush = 0.0
        while not self.stop and not self._steps_done():
            k_on = self._on_time_step()
            if k_on > v.k + 1:  # v.k .. k_on - 2 may run late: wake at k_on - 1's deadline
                now = self._serve_until(self._t0 + (k_on - 1) * dt, k_on)
                self._catch_up(now, min(k_on, self._on_time_step()))
                continue
            self._check_fault()
            deadline = self._t0 + v.k * dt
            now = self._serve_until(deadline)
            late = now - deadline
            self.lateness_s.append(late)
            if late > dt:
                self.overruns += 1
            if late > REANCHOR_S:
                self._t0 += late
            t_sim = v.t_s
            self.latency.sampled(v.k, now)  # the state of t_sim, as telemetry reads it
            # what came in just now (RX_GUARANTEED of it); no read when the wait has
            # just seen the socket empty at the deadline (one system call per step less)
            self._receive(now, t_sim, now, read=self._rx_maybe)
            server.telemetry(t_sim, self.transport.peers)
            self._flush_outbox(now, t_sim)
            if self._pending is not None:  # received -> driving this step
                a, self._pending = self._pending, None
                t_eff = self.monotonic()
                self.apply_delay_s.append(t_eff - a.rx_mono_s)
                self._in_effect(a, t_eff, t_sim)
            self._step()
            if self.logs:
                self.logs.drain()  # this tick's records, after its physics step
                if now >= next_flush:
                    self.logs.flush()
                    next_flush = now + 0.5

    def _steps_done(self) -> bool:
        return self._steps_end is not None and self.steps >= self._steps_end

    def _check_fault(self) -> None:
        if self.fail_at_s is not None and self.vehicle.t_s >= self.fail_at_s:
            raise RuntimeError(f"injected fault at vehicle time {self.vehicle.t_s:.3f} s")

    def _on_time_step(self) -> int:
        """Real time: the index of the next physics step that must run at its deadline:
        the first whose start state a stream publishes (on a link not yet streaming:
        at once), the next one while a setpoint waits for it, the link is impaired or
        has a backlog; at most LAZY_MAX_STEPS ahead."""
        v = self.vehicle
        k = v.k
        if self._pending is not None or self._impaired or self._rx_owner or self._rx_other:
            return k
        t_due = self.server.next_stream_due_s(self.transport.peers)
        if t_due <= v.t_s + 1e-9:
            return k
        if t_due == math.inf:
            return k + LAZY_MAX_STEPS
        # TelemetryScheduler.due(t) sends at the first t = j dt with t + 1e-9 >= due
        return min(math.ceil((t_due - 1e-9) / v.dt - 1e-6), k + LAZY_MAX_STEPS)

    def _catch_up(self, now: float, k_limit: int) -> None:
        """Real time: integrate the steps before ``k_limit`` whose deadlines have come
        by ``now``, back to back (nothing arrived since the first of them was due,
        so each has the setpoint it would have had on time; none is published)."""
        v = self.vehicle
        while v.k < k_limit and self._t0 + v.k * v.dt <= now and not self._steps_done():
            self._check_fault()
            self._step()

    def _serve_until(self, deadline: float, lazy_until: int | None = None) -> float:
        """Wait for ``deadline``, handling what arrives meanwhile; returns the time.
        ``_rx_maybe`` is False when the wait ended with the socket seen empty at the
        deadline (nothing to read), True otherwise. ``lazy_until``: the steps before
        it may run late; the ones due by a datagram's arrival are integrated before it
        is handled, and the wait ends early if the datagram needs a step on time."""
        tr, uplink = self.transport, self.uplink
        now = self.monotonic()
        self._rx_maybe = True
        while now < deadline:
            if not (self._rx_owner or self._rx_other):  # no backlog: sleep on the socket
                wake = deadline
                due = uplink.next_due()
                if due is not None and due < wake:
                    wake = due  # an impaired datagram is due before the deadline
                if not tr.wait_readable(wake - now) and wake == deadline:
                    self._rx_maybe = False
                    return self.monotonic()
                now = self.monotonic()
            if lazy_until is not None:
                self._catch_up(now, lazy_until)  # the step under way is the last one run
            self._receive(now, self.vehicle.t_s, min(deadline, now + RX_BUDGET_S))
            now = self.monotonic()
            if lazy_until is not None and self._on_time_step() < lazy_until:
                break  # e.g. a setpoint now waits for the next step: plan again
        return now

    def _receive(self, now: float, t_sim: float, budget_end: float, read: bool = True) -> None:
        """Read (unless not ``read``), impair and handle datagrams (at most until
        ``budget_end``); send the replies they cause. ``t_sim`` is the vehicle time the
        commands act at (the next physics step's); TIMESYNC answers carry the clock at
        ``now``."""
        arrived = self.transport.recv_all(RX_READ_MAX) if read else []
        if arrived and self.uplink.outages and self.uplink.in_outage(t_sim):
            self.uplink.outage_lost += len(arrived)
            arrived = []
        if self.uplink.passthrough:
            batch = arrived
        else:
            for item in arrived:
                self.uplink.push(now, item)
            batch = self.uplink.pop_due(now) if self.uplink.queue else []
        if batch or self._rx_owner or self._rx_other:
            self._rx_now = now
            self.server.rx_clock_s = now - self._t0
            self._process(batch, t_sim, budget_end)
            self.server.rx_clock_s = None
        self.server.after_change()
        if self.server.outbox or self.server.outbox_all or self._directed or self.downlink.queue:
            self._flush_outbox(now, t_sim)

    def _process(self, batch: list[tuple[bytes, tuple]], t_sim: float, budget_end: float) -> None:
        """Queue the datagrams and deliver them until ``budget_end`` (RX_*)."""
        owner, mine, other = self.server.ownership.owner, self._rx_owner, self._rx_other
        for item in batch:
            if owner is not None and frame_source(item[0]) == owner:
                mine.append(item)
            elif len(other) < RX_BACKLOG_MAX:
                other.append(item)
            else:
                self.rx_shed += 1
        now = self.monotonic()
        n = 0
        while mine or other:
            if n >= RX_GUARANTEED and self.monotonic() > budget_end:
                break
            if mine:
                self._deliver(mine.popleft(), t_sim)
            else:
                item = other.popleft()
                if frame_msgid(item[0]) in ANSWERED_IDS and not self.answer_limit.allow(
                    frame_source(item[0]), now
                ):
                    continue  # counted in answer_limit.limited
                self._deliver(item, t_sim)
            n += 1

    def _deliver(self, item: tuple[bytes, tuple] | bytes, t_sim: float) -> None:
        """Handle one datagram. Real time: the replies it causes (ACKs, PING, TIMESYNC,
        PARAM_VALUE, requested messages) go only to its sender, as PX4 answers on the
        link a request came from; HEARTBEATs and STATUSTEXTs go to every peer."""
        data, addr = item if isinstance(item, tuple) else (item, None)
        outbox = self.server.outbox
        mark = len(outbox)
        self._handle_datagram(data, addr, t_sim)
        if addr is not None and len(self.server.outbox) > mark:
            outbox = self.server.outbox
            new = outbox[mark:]
            del outbox[mark:]
            for m in new:
                if m.get_msgId() in BROADCAST_IDS:
                    outbox.append(m)
                else:
                    self._directed.append((m, addr))

    def _apply_signing_setup(self) -> None:
        """A SETUP_SIGNING the persona accepted (ArduPilot) takes effect now."""
        req = getattr(self.server.persona, "new_signing_key", None)
        if req is not None:
            self.server.persona.new_signing_key = None
            self.codec.set_signing_key(req[0], req[1], self.unix_time())

    def _handle_datagram(self, data: bytes, addr, t_sim: float) -> None:  # noqa: ANN001
        for msg in self._decode(data, t_sim, addr):
            sp = self.server.handle(msg, t_sim, addr)
            self._apply_signing_setup()
            if sp is not None:
                v = self.vehicle
                v.submit_setpoint(sp)
                rx, rx_vehicle = self._rx_now, self._rx_now - self._t0
                a = self.latency.arrived(
                    *self.server.setpoint_stamp_us, SETPOINT_KIND[type(sp)], rx, rx_vehicle
                )
                if self._pending is not None:  # it never drove a step
                    self._log_setpoint(self.latency.replaced(self._pending))
                    self._pending = None
                # into the step last integrated (it began at deadline k - 1)
                elapsed = rx - (self._t0 + (v.k - 1) * v.dt)
                if v.apply_within_last_step(sp, elapsed):
                    self.apply_delay_s.append(0.0)  # a direct level: in effect on arrival
                    self._in_effect(a, rx, rx_vehicle)
                else:
                    self._pending = a  # drives the next step

    # ---------------------------------------------------------- lockstep
    def run_lockstep(self, max_steps: int | None = None) -> None:
        v, server = self.vehicle, self.server
        handshake = server.persona.handshake_ids
        self._last_hb = self.monotonic()
        n = 0
        while not self.stop and (max_steps is None or n < max_steps):
            t_k = v.t_s
            if self.fail_at_s is not None and t_k >= self.fail_at_s:
                raise RuntimeError(f"injected fault at vehicle time {t_k:.3f} s")
            server.after_change()
            server.telemetry(t_k, self.transport.peers, force=handshake)
            self._flush_outbox(t_k, t_k, exempt=handshake)
            self.latency.sampled(v.k, self._handshake_sent_s)
            t_wait0 = self.monotonic()
            if not self._await_answer(t_k):
                break
            t_int0 = self.monotonic()
            self.lockstep_wait_s += t_int0 - t_wait0
            self._integrate_period()
            self.lockstep_steps += 1
            self.lockstep_integrate_s += self.monotonic() - t_int0
            n += 1
        if self.logs:
            self.logs.flush()

    def _await_answer(self, t_k: float) -> bool:
        """Handle what arrives (commands are answered at once: time stands still)
        until the setpoint that answers the state of ``t_k``; False if stopped.

        A stop ends the waiting, not what already came: the datagrams in the socket
        (one read of at most 256: a sender that keeps sending cannot hold the stop
        off) are still handled, so a client's last answer, sent before it stopped
        us, is integrated (its period reaches truth.csv) whatever the signal's timing."""
        pending = self._lockstep_rx
        drained = False
        while True:
            if not pending:
                if not self.stop:
                    self._lockstep_receive(t_k)
                    continue
                if drained:
                    return False
                drained = True
                for data, addr in self.transport.recv_all():
                    pending.extend((m, addr) for m in self._decode(data, t_k, addr))
                continue
            msg, addr = pending.popleft()
            if self._lockstep_handle(msg, addr, t_k):
                return True

    def _lockstep_receive(self, t_k: float) -> None:
        """Wait (at most until the next one-per-wall-second HEARTBEAT) for one
        datagram and queue its messages; logs are written while the client computes."""
        if self.logs:
            self.logs.drain()
        now = self.monotonic()
        if now - self._last_hb >= 1.0:
            self.server.heartbeat()
            self._flush_outbox(t_k, t_k, impair=False)
            self._last_hb = now
        tr = self.transport
        if tr.wait_readable(
            min(0.1, max(0.0, self._last_hb + 1.0 - now)),
            self.cfg.lockstep.spin_s,
            self.signal_wake,
        ):
            for data, addr in tr.recv_all(1):  # one: no empty read after it
                self._lockstep_rx.extend((m, addr) for m in self._decode(data, t_k, addr))

    def _lockstep_handle(self, msg: M.MAVLink_message, addr: tuple, t_k: float) -> bool:
        """One message in lockstep; True if it is the setpoint that answers the step."""
        server = self.server
        persona = server.persona
        if self.uplink.outages and self.uplink.in_outage(t_k):
            self.uplink.outage_lost += 1  # lost; a setpoint still answers the step
            if msg.get_type() in persona.setpoint_types:
                self._last_hb = self.monotonic()
                return True
            return False
        sp = server.handle(msg, t_k, addr)
        self._apply_signing_setup()
        if (
            msg.get_type() in persona.setpoint_types and not server.refused_last
        ) or persona.is_lockstep_tick(msg):
            self._last_hb = self.monotonic()
            if sp is not None:
                a = self.latency.arrived(
                    *server.setpoint_stamp_us, SETPOINT_KIND[type(sp)], self.monotonic(), t_k
                )
                self.uplink.push(t_k, (sp, a))  # the queue of setpoints, in simulated time
            return True
        server.after_change()  # replies are not impaired in lockstep (time stands still)
        resend = _sets_handshake_rate(msg, persona.handshake_ids)
        if resend:
            # a client that came late (it missed this step's state): the handshake of
            # t_k again (a client ignores a repeated time)
            server.telemetry(t_k, (addr,), force=persona.handshake_ids)
        self._flush_outbox(t_k, t_k, impair=False)
        if resend:
            self.latency.sampled(self.vehicle.k, self.monotonic())
        return False

    def _integrate_period(self) -> None:
        """The control period's physics steps, each with the setpoints due by then."""
        v, queue = self.vehicle, self.uplink
        for _ in range(self.lockstep_substeps):
            due = queue.pop_due(v.t_s + 1e-12)
            if due:
                for _sp, a in due[:-1]:  # more than one due at once: the newest acts
                    self._log_setpoint(self.latency.replaced(a))
                sp, a = due[-1]
                v.submit_setpoint(sp)
                self._in_effect(a, self.monotonic(), v.t_s)
            self._step()

    # -------------------------------------------------------- statistics
    def statistics(self) -> dict:
        late = sorted(self.lateness_s)
        apply = sorted(self.apply_delay_s)
        v = self.vehicle
        return {
            "sim_time_s": v.t_s,
            "physics_steps": self.steps,
            "lockstep_steps": self.lockstep_steps,
            "lockstep_wait_s": round(self.lockstep_wait_s, 6),
            "lockstep_integrate_s": round(self.lockstep_integrate_s, 6),
            "lateness_p50_ms": percentile(late, 50) * 1e3 if late else None,
            "lateness_p99_ms": percentile(late, 99) * 1e3 if late else None,
            "lateness_max_ms": late[-1] * 1e3 if late else None,
            "setpoint_apply_delay_p50_ms": percentile(apply, 50) * 1e3 if apply else None,
            "setpoint_apply_delay_p99_ms": percentile(apply, 99) * 1e3 if apply else None,
            "e2e_latency": self.latency.statistics(),
            "overruns": self.overruns,
            "scheduling": None if self.lockstep else self.scheduling,
            "codec": vars(self.codec.stats),
            "signing": self.codec.signing.stats.as_dict() if self.codec.signing else None,
            "setpoints": {
                "accepted": v.setpoint_stats.accepted,
                "clamped": v.setpoint_stats.clamped,
                "dropped": v.setpoint_stats.dropped,
            },
            "server": {
                "ignored_other_target": self.server.stats.ignored_other_target,
                "unsupported_commands": self.server.stats.unsupported_commands,
                "handler_errors": self.server.stats.handler_errors,
                "setpoint_state_age_s_last": self.server.stats.setpoint_state_age_s_last,
            },
            "ownership": {
                "owner": self.server.ownership.owner,
                **vars(self.server.ownership.stats),
            },
            "link": {
                "rx_datagrams": self.transport.rx_datagrams,
                "rx_shed": self.rx_shed,
                "rx_rate_limited": self.answer_limit.limited,
                "tx_datagrams": self.transport.tx_datagrams,
                "uplink_lost": self.uplink.lost,
                "downlink_lost": self.downlink.lost,
                "uplink_outage_lost": self.uplink.outage_lost,
                "downlink_outage_lost": self.downlink.outage_lost,
            },
        }

    def statistics_json(self) -> str:
        return json.dumps(self.statistics(), default=str)
