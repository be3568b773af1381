"""The offboard session: a declared state machine driven by timestamps (pure).

No sockets and no clock: the application feeds it received messages
(:meth:`Session.on_message`), decoded states (:meth:`Session.on_state`) and
control ticks (:meth:`Session.on_tick`), and polls it (:meth:`Session.poll`)
for the messages to send. Two time bases are passed in explicitly:

- ``now_s``: the local (wall) clock, for link-level timeouts (heartbeat,
  COMMAND_ACK, PARAM_VALUE, link loss);
- the control timeline of the ticks (tick index ``k`` x ``period_s``), for
  phase durations (prestream, transfer, settle, flight). In real time it is
  the local clock; in lockstep it is the vehicle's simulated time, which does
  not advance while commands are exchanged.

The phases and their legal transitions are the table of :mod:`offboard.link.phases`
(docs/offboard.md draws it). One handler per phase (:class:`_Handler` subclasses)
says what the phase does on the wall clock (``poll``) and at its control ticks
(``tick``); what only one phase needs lives in its handler and dies with it. Phases
change only in :meth:`Session._go`, which checks the table and logs the event; a
session ends only through :meth:`Session._end`, which records a typed
:class:`~offboard.link.phases.Outcome` and takes the exit route of
:func:`~offboard.link.phases.exit_route` (safe state, disarm, or done at once).
Commands, the parameter read and TIMESYNC are helpers of their own
(:mod:`~offboard.link.commands`, :mod:`~offboard.link.param_read`,
:mod:`~offboard.link.timesync`, :mod:`~offboard.link.state_time`).

A vehicle that is already armed in OFFBOARD when the first state arrives
(sim_bridge started airborne with start_mode offboard) goes straight to FLY:
the first answered state is the scenario's t = 0.

ArduCopter (offboard/link/autopilot.py): CONFIGURE raises LOCAL_POSITION_NED +
ATTITUDE_QUATERNION (+ ESC_TELEMETRY_1_TO_4) instead of ODOMETRY and sets
GUID_OPTIONS bit 3 (thrust is thrust); then SWITCH (GUIDED) -> ARM -> CLIMB
(MAV_CMD_NAV_TAKEOFF to the reference start's height above home, flown by the
autopilot, no setpoints sent) -> TAKEOFF (the transfer) -> ... as above.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import NamedTuple

from offboard.config import SessionSpec
from offboard.link import autopilot as ap
from offboard.link.commands import (
    MAV_CMD_COMPONENT_ARM_DISARM,
    MAV_CMD_DO_SET_MODE,
    MAV_CMD_SET_MESSAGE_INTERVAL,
    CommandQueue,
    Pump,
    command_long,
    offboard_mode_params,
    safe_mode_params,
)
from offboard.link.param_read import ParamReader, param_name
from offboard.link.phases import (
    CONTROLLED_PHASES,
    ENDING_PHASES,
    NOT_FAILURES,
    STREAMING_PHASES,
    EndReason,
    ExitCode,
    Outcome,
    Phase,
    check_transition,
    exit_route,
)
from offboard.link.state_time import StateTime, StateTimeFilter
from offboard.link.telemetry import Heartbeat, StateSample, decode_heartbeat, mode_name
from offboard.link.timesync import TimesyncClient
from offboard.reference import RefSample, make_trajectory
from offboard.timing.latency import TimesyncEstimator
from quadcore.scenario import HoverSpec, PointToPointSpec, ReferenceSpec

MSG_ID_ODOMETRY = 331
MAV_CMD_NAV_TAKEOFF = 22
MAV_LANDED_STATE_ON_GROUND = 1
MAV_LANDED_STATE_TAKEOFF = 3


@dataclass(frozen=True)
class TickPlan:
    """What the application does at one control tick."""

    control: bool  # True: run the controller on ``reference``; False: hold setpoint
    reference: RefSample
    reset_controller: bool  # reset the controller's internal states first
    phase: Phase
    t_scenario_s: float | None  # scenario time in FLY, else None
    # False: send no setpoint (ArduCopter before and during its own takeoff, where a
    # SET_ATTITUDE_TARGET would take over GUIDED); in lockstep a tick answers instead
    send: bool = True


class Transition(NamedTuple):
    t_s: float  # local clock
    old: Phase
    new: Phase


@dataclass
class SessionEvents:
    """Human-readable log of what happened (the app prints and logs it)."""

    lines: list[tuple[float, str]] = field(default_factory=list)

    def add(self, t: float, text: str) -> None:
        self.lines.append((t, text))


@dataclass
class Transfer:
    """The min-jerk leg from where the vehicle was to the reference start."""

    trajectory: object
    duration_s: float
    t0_s: float  # control time of its first tick


class Session:
    def __init__(
        self,
        spec: SessionSpec,
        mav,
        reference: ReferenceSpec,
        duration_s: float,
        period_s: float,
        odometry_rate_hz: float,
        target: tuple[int, int] = (1, 1),
        lockstep: bool = False,
        hover_thrust_fallback: bool = True,
    ) -> None:
        """``hover_thrust_fallback``: without the vehicle's hover thrust parameter, fly
        with the nominal m g / thrust_max (right only for the bundled vehicle or a level
        that does not use it); False: stop before arming, exit 4 (docs/offboard.md)."""
        self.spec, self.mav, self.target, self.lockstep = spec, mav, target, lockstep
        self.trajectory = make_trajectory(reference)
        self.ref_start = self.trajectory.sample(0.0)
        self.duration_s, self.period_s = duration_s, period_s
        self.odometry_rate_hz, self.hover_thrust_fallback = odometry_rate_hz, hover_thrust_fallback
        self.events = SessionEvents()
        self.transitions: list[Transition] = []  # every phase change, in order
        self._outbox: list = []
        # the helpers
        self.commands = CommandQueue(mav, target, spec.command_timeout_s, spec.command_attempts,
                                     self._send, self.events.add)  # fmt: skip
        self.hover_param = ParamReader(spec.param_timeout_s, spec.command_attempts,
                                       lambda v: 0.0 < v < 1.0)  # fmt: skip
        self.timesync_client = TimesyncClient(mav, spec.timesync_pending_max)
        ahead_s = spec.link_timeout_s + spec.future_state_slack_s
        self.state_filter = StateTimeFilter(ahead_s, spec.restart_backstep_s,
                                            spec.restart_confirm_states)  # fmt: skip
        # what the vehicle told us
        self.heartbeat: Heartbeat | None = None
        self.autopilot = "unknown"
        self.landed_state: int | None = None
        self.guid_options: int | None = None  # ArduCopter GUID_OPTIONS as last read
        self.was_offboard = False  # seen armed in OFFBOARD
        self.last_rx_s: float | None = None
        self.latest: StateSample | None = None
        self.state_samples = 0
        # the session's own
        self.start_s: float | None = None
        self.ctrl_t = 0.0  # control time of the last tick
        self.hold_ref: RefSample | None = None  # where the vehicle was at the first tick
        self.transfer: Transfer | None = None
        self.fly_start_tick: int | None = None  # tick k of scenario t = 0
        self.output_level: str | None = None  # set by the application: checked per autopilot
        self._outcome: Outcome | None = None
        self._stop: Outcome | None = None
        self._phase = Phase.WAIT_HEARTBEAT
        self._handler: _Handler = _WaitHeartbeat(self, -math.inf)
        self._on_type = {
            "HEARTBEAT": self._on_heartbeat,
            "COMMAND_ACK": self._on_command_ack,
            "PARAM_VALUE": self._on_param_value,
            "TIMESYNC": self._on_timesync,
            "EXTENDED_SYS_STATE": self._on_extended_sys_state,
            "STATUSTEXT": self._on_statustext,
        }

    # ------------------------------------------------------------ properties
    @property
    def phase(self) -> Phase:
        return self._phase

    @property
    def done(self) -> bool:
        return self._phase is Phase.DONE

    @property
    def streaming(self) -> bool:
        return self._phase in STREAMING_PHASES

    @property
    def outcome(self) -> Outcome | None:
        """Why the session ended (None while it runs)."""
        return self._outcome

    @property
    def exit_code(self) -> ExitCode | None:
        return self._outcome.code if self._outcome is not None else None

    @property
    def exit_reason(self) -> str:
        return self._outcome.detail if self._outcome is not None else ""

    @property
    def timesync(self) -> TimesyncEstimator:
        return self.timesync_client.estimator

    @property
    def hover_thrust_norm(self) -> float | None:
        """The vehicle's hover thrust parameter, once read."""
        return self.hover_param.value

    @property
    def profile(self) -> ap.AutopilotProfile:
        return ap.profile(self.autopilot)

    @property
    def hover_thrust_param(self) -> str:
        """The configured name; ArduPilot's equivalent of PX4's MPC_THR_HOVER."""
        name = self.spec.hover_thrust_param
        if self.autopilot == "ardupilot" and name == "MPC_THR_HOVER":
            return "MOT_THST_HOVER"
        return name

    @property
    def stats(self) -> dict[str, int]:
        return {**self.commands.stats, "state_samples": self.state_samples,
                **self.state_filter.stats}  # fmt: skip

    # ------------------------------------------------------------ inputs
    def on_message(self, msg, now_s: float) -> None:
        if msg.get_srcSystem() != self.target[0]:
            return
        self.last_rx_s = now_s
        handle = self._on_type.get(msg.get_type())
        if handle is not None:
            handle(msg, now_s)

    def accept_state_time(self, time_usec: int, now_s: float) -> bool:
        """Is a decoded state with this vehicle time new (:mod:`offboard.link.state_time`)?
        A confirmed restart of the vehicle's clock ends the session safely (exit 10)."""
        latest = self.latest
        verdict = self.state_filter.judge(time_usec, None if latest is None else latest.time_usec)
        if verdict is StateTime.RESTARTED and not self.done:
            self._on_vehicle_restart(latest.time_usec, time_usec, now_s)
        return verdict is StateTime.NEW

    def on_state(self, sample: StateSample, now_s: float) -> None:
        self.latest = sample
        self.last_rx_s = now_s
        self.state_samples += 1

    def on_rotor_speeds(self, time_usec: int, rotor_speed_sum_rad_s: float) -> None:
        """Rotor speeds of the newest state's time complete it (eq 2's Omega_T)."""
        latest = self.latest
        if latest is not None and latest.time_usec == time_usec:
            st = latest.state._replace(rotor_speed_sum_rad_s=rotor_speed_sum_rad_s)
            self.latest = StateSample(time_usec, st)

    def request_stop(self, reason: EndReason, detail: str, now_s: float) -> None:
        """Ctrl-C, SIGTERM or an application failure: end in the safe state."""
        if self._stop is None:
            self._stop = Outcome(reason, detail)
            self.events.add(now_s, f"stop requested: {detail}")

    def vehicle_exited(self, detail: str, now_s: float) -> None:
        """The bundled vehicle's process ended before its first heartbeat."""
        self._end(EndReason.VEHICLE_START_FAILED, detail, now_s)

    def abort(self, reason: EndReason, detail: str, now_s: float) -> None:
        """The process leaves now (a second signal, an internal error): record why and
        end without the safe sequence; the caller sends :meth:`safe_mode_command` once."""
        outcome = Outcome(reason, detail)
        if outcome.replaces(self._outcome):
            self._outcome = outcome
        self.events.add(now_s, f"FAILED: {detail}")
        if not self.done:
            self._go(Phase.DONE, now_s)

    # ------------------------------------------------------------ outputs
    def poll(self, now_s: float) -> list:
        """Advance on the wall clock; returns the messages to send now."""
        if self.start_s is None:
            self.start_s = now_s
        if not self.done and not self._link_lost(now_s):
            stop = self._stop
            if stop is not None and self._outcome is None:
                self._end(stop.reason, stop.detail, now_s)
            if self.streaming and self.timesync_client.due(now_s, self.spec.timesync_period_s):
                # keep refining offset and round trip (the estimator keeps the best of
                # its window)
                self._send(self.timesync_client.request(now_s))
            self._handler.poll(now_s)
        out, self._outbox = self._outbox, []
        return out

    def on_tick(self, k: int, now_s: float) -> TickPlan:
        """Plan control tick ``k`` (control time k * period_s)."""
        t = k * self.period_s
        self.ctrl_t = t
        h = self._handler
        if h.first_tick_t is None:
            h.first_tick_t = t
        st = self.latest.state if self.latest is not None else None
        if self.hold_ref is None and st is not None:
            self.hold_ref = _hold(st.pos_enu, st.euler_rad[2])
        return h.tick(k, t, st, now_s)

    def safe_mode_command(self):
        """The COMMAND_LONG that puts the vehicle in the end action's mode."""
        params = safe_mode_params(self.autopilot, self.spec.end_action)
        return command_long(self.mav, self.target, MAV_CMD_DO_SET_MODE, params)

    # ------------------------------------------------------------ the one way to change phase
    def _go(self, phase: Phase, now_s: float) -> None:
        old = self._phase
        check_transition(old, phase)
        self.events.add(now_s, f"phase {old.value} -> {phase.value}")
        self.transitions.append(Transition(now_s, old, phase))
        self._phase = phase
        self.commands.clear()
        self._handler = HANDLERS[phase](self, now_s)  # its entry actions

    # ------------------------------------------------------------ the one way to end
    def _end(self, reason: EndReason, detail: str, now_s: float) -> None:
        """Record why (:meth:`Outcome.replaces`) and leave by the route of
        :func:`exit_route`: DONE at once, DISARM, or SAFE (Hold / Land)."""
        outcome = Outcome(reason, detail)
        if outcome.replaces(self._outcome):
            self._outcome = outcome
        if self.done:
            return
        armed = self.heartbeat is not None and self.heartbeat.armed
        route = exit_route(self._phase, reason, armed, self.was_offboard)
        failed = route is Phase.DONE and reason not in NOT_FAILURES
        self.events.add(now_s, f"{'FAILED' if failed else 'end of flight'}: {detail}")
        self._go(route, now_s)

    def _pump(self, now_s: float) -> bool:
        """The phase's commands: True when all are done; a failure ends the session."""
        r = self.commands.pump(now_s)
        if r is Pump.FAILED:
            f = self.commands.failure
            self._end(f.reason, f.detail, now_s)
        return r is Pump.DONE

    # ------------------------------------------------------------ internals
    def _hold_plan(self) -> TickPlan:
        return TickPlan(False, self.hold_ref or self.ref_start, False, self._phase, None)

    def _send(self, msg) -> None:
        self._outbox.append(msg)

    def _link_lost(self, now_s: float) -> bool:
        """Nothing received for link_timeout_s (+ the lockstep slack) after the first
        heartbeat: ask for the safe mode once, blind, and stop (exit 6)."""
        if self.heartbeat is None or self.last_rx_s is None:
            return False
        sp = self.spec
        timeout = sp.link_timeout_s + (sp.lockstep_link_slack_s if self.lockstep else 0.0)
        silent_s = now_s - self.last_rx_s
        if silent_s <= timeout:
            return False
        if self.was_offboard or (self.heartbeat.armed and self.streaming):
            # best effort: if only the downlink is lost, the vehicle holds now instead of
            # flying the last setpoint until its own failsafe
            self._send(self.safe_mode_command())
        self._end(
            EndReason.LINK_SILENT,
            f"the vehicle stopped talking: nothing received for {silent_s:.1f} s "
            f"(phase {self._phase.value})",
            now_s,
        )
        return True

    def _on_heartbeat(self, msg, now_s: float) -> None:
        if msg.get_srcComponent() != self.target[1]:
            return
        hb = decode_heartbeat(msg)
        if hb is None:
            return
        first = self.heartbeat is None
        self.heartbeat = hb
        if first:
            self._first_heartbeat(hb, now_s)
        if hb.in_offboard and hb.armed:
            self.was_offboard = True
        if self._phase in CONTROLLED_PHASES and self.was_offboard and self._stop is None:
            # the vehicle took over: record and stop (do not fight its failsafe)
            if not hb.armed:
                self._end(EndReason.DISARMED_BY_VEHICLE, "the vehicle disarmed on its own", now_s)
            elif not hb.in_offboard:
                self._end(
                    EndReason.LEFT_OFFBOARD,
                    f"the vehicle left OFFBOARD on its own (now {hb.mode_name}; failsafe or pilot)",
                    now_s,
                )

    def _first_heartbeat(self, hb: Heartbeat, now_s: float) -> None:
        self.autopilot = hb.autopilot
        self.events.add(
            now_s,
            f"autopilot heartbeat: {hb.autopilot}, mode {hb.mode_name}, "
            f"{'armed' if hb.armed else 'disarmed'}",
        )
        levels = self.profile.output_levels
        if self.output_level and self.output_level not in levels:
            self._end(
                EndReason.OUTPUT_LEVEL_UNSUPPORTED,
                f"{hb.autopilot} takes no '{self.output_level}' setpoints "
                f"(output levels: {', '.join(levels)})",
                now_s,
            )

    def _on_command_ack(self, msg, _now_s: float) -> None:
        self.commands.on_ack(msg.command, msg.result)

    def _on_param_value(self, msg, _now_s: float) -> None:
        if self.hover_param.on_param_value(self.hover_thrust_param, msg.param_id, msg.param_value):
            return
        if param_name(msg.param_id) == "GUID_OPTIONS" and math.isfinite(msg.param_value):
            self.guid_options = int(round(msg.param_value))  # ArduPilot: C cast

    def _on_timesync(self, msg, now_s: float) -> None:
        reply = self.timesync_client.on_timesync(msg.tc1, msg.ts1, now_s)
        if reply is not None:
            self._send(reply)

    def _on_extended_sys_state(self, msg, _now_s: float) -> None:
        self.landed_state = msg.landed_state

    def _on_statustext(self, msg, now_s: float) -> None:
        text = msg.text.decode() if isinstance(msg.text, bytes) else msg.text
        self.events.add(now_s, f"vehicle says: {text.rstrip(chr(0))}")

    def _on_vehicle_restart(self, newest_usec: int, time_usec: int, now_s: float) -> None:
        reason = (
            f"the vehicle restarted: its clock went back from "
            f"{newest_usec * 1e-6:.3f} s to {time_usec * 1e-6:.3f} s"
        )
        self.last_rx_s = now_s
        if self._phase in ENDING_PHASES:
            self.events.add(now_s, f"{reason} (already ending the flight)")
            return
        self._end(EndReason.VEHICLE_RESTARTED, reason, now_s)

    def _begin_arming(self, now_s: float) -> None:
        """After the prestream: PX4 arms (or, armed already, switches to OFFBOARD);
        ArduCopter switches to GUIDED first (in GUIDED already: arms, or climbs)."""
        hb = self.heartbeat
        armed = hb is not None and hb.armed
        if not self.profile.switch_before_arm:
            self._go(Phase.SWITCH if armed else Phase.ARM, now_s)
        elif hb is not None and hb.in_offboard:
            self._go(Phase.CLIMB if armed else Phase.ARM, now_s)
        else:
            self._go(Phase.SWITCH, now_s)

    def _start_transfer(self, st, t: float, now_s: float) -> Transfer:
        start = st.pos_enu if st is not None else self.ref_start.pos_enu
        end = self.ref_start.pos_enu
        dist = math.dist(start, end)
        duration = max(self.spec.takeoff_min_duration_s, dist / self.spec.takeoff_speed_m_s)
        trajectory = make_trajectory(
            ReferenceSpec(
                kind="point_to_point",
                point_to_point=PointToPointSpec(
                    start_enu_m=tuple(start),
                    end_enu_m=tuple(end),
                    start_time_s=0.0,
                    duration_s=duration,
                    yaw_rad=self.ref_start.yaw_rad,
                ),
            )
        )
        self.events.add(
            now_s,
            f"transfer to the reference start {tuple(round(v, 3) for v in end)} "
            f"({dist:.2f} m in {duration:.1f} s)",
        )
        return Transfer(trajectory, duration, t)


# ---------------------------------------------------------------- one handler per phase
class _Handler:
    """What one phase does: on the wall clock (:meth:`poll`) and at its control ticks
    (:meth:`tick`). Built on entry (its entry actions run then); its state dies with
    the phase."""

    def __init__(self, s: Session, now_s: float) -> None:
        self.s = s
        self.entered_s = now_s  # local clock at entry
        self.first_tick_t: float | None = None  # control time of its first tick

    def poll(self, now_s: float) -> None:
        """Nothing on the wall clock."""

    def tick(self, k: int, t: float, st, now_s: float) -> TickPlan:
        """Hold the last setpoint (the controller does not run)."""
        return self.s._hold_plan()


class _WaitHeartbeat(_Handler):
    """A HEARTBEAT of an autopilot from the target; none within heartbeat_timeout_s: exit 3."""

    def poll(self, now_s: float) -> None:
        s = self.s
        if s.heartbeat is not None:
            s._go(Phase.CONFIGURE, now_s)
        elif now_s - s.start_s > s.spec.heartbeat_timeout_s:
            s._end(EndReason.NO_HEARTBEAT, "no autopilot heartbeat", now_s)


class _Configure(_Handler):
    """ODOMETRY at the control rate (required), the unused streams off (best effort),
    the hover thrust parameter (or the nominal fallback), TIMESYNC round trips."""

    def __init__(self, s: Session, now_s: float) -> None:
        super().__init__(s, now_s)
        prof, add = s.profile, s.commands.add
        interval = ap.state_interval_us(prof.name, s.odometry_rate_hz)
        for msg_id in prof.state_msg_ids:
            name = "ODOMETRY" if msg_id == MSG_ID_ODOMETRY else str(msg_id)
            add(f"SET_MESSAGE_INTERVAL {name}", MAV_CMD_SET_MESSAGE_INTERVAL,
                (float(msg_id), interval), required=msg_id in prof.required_state_ids)  # fmt: skip
        if prof.name == "ardupilot":  # its streams are off by default
            add("SET_MESSAGE_INTERVAL EXTENDED_SYS_STATE", MAV_CMD_SET_MESSAGE_INTERVAL,
                (float(ap.MSG_EXTENDED_SYS_STATE), 2e5), required=False)  # fmt: skip
        for msg_id in s.spec.streams_off_ids:
            if msg_id not in prof.state_msg_ids:
                add(f"SET_MESSAGE_INTERVAL {msg_id} off", MAV_CMD_SET_MESSAGE_INTERVAL,
                    (float(msg_id), -1.0), required=False)  # fmt: skip
        self.warned_param = False
        self.guid_sent_s, self.guid_attempts = -math.inf, 0

    def poll(self, now_s: float) -> None:
        s = self.s
        if not s._pump(now_s):
            return
        if s.profile.name == "ardupilot" and not self._guid_options(now_s):
            return
        if self._hover_thrust(now_s) and self._timesync(now_s):
            s._go(Phase.WAIT_STATE, now_s)

    def _guid_options(self, now_s: float) -> bool:
        """ArduCopter: GUID_OPTIONS bit 3 on, so that SET_ATTITUDE_TARGET's thrust is
        thrust (else ArduCopter reads it as a climb rate). Reads it, sets it with the bit
        added, until a PARAM_VALUE shows the bit; fails after 2 x ``command_attempts``
        tries (exit 4)."""
        s, sp = self.s, self.s.spec
        opts, bit = s.guid_options, ap.GUID_OPTIONS_THRUST_AS_THRUST
        if opts is not None and opts & bit:
            return True
        if now_s - self.guid_sent_s < sp.param_timeout_s:
            return False
        if self.guid_attempts >= 2 * sp.command_attempts:
            reason = "GUID_OPTIONS bit 3 (thrust as thrust) could not be set"
            s.events.add(now_s, f"command failed: {reason}")
            s._end(EndReason.GUID_OPTIONS_NOT_SET, reason, now_s)
            return False
        name, (sysid, compid) = b"GUID_OPTIONS", s.target
        if opts is None:
            msg = s.mav.param_request_read_encode(sysid, compid, name, -1)
        else:
            msg = s.mav.param_set_encode(sysid, compid, name, float(opts | bit), 6)
            s.events.add(now_s, f"GUID_OPTIONS {opts} -> {opts | bit} (thrust as thrust)")
        s._send(msg)
        self.guid_sent_s = now_s
        self.guid_attempts += 1
        return False

    def _hover_thrust(self, now_s: float) -> bool:
        """The hover thrust parameter read (each request given param_timeout_s, the
        last one too); unanswered: the nominal fallback with a warning, or exit 4 where
        the nominal scale may not be the vehicle's (``hover_thrust_fallback`` False)."""
        s = self.s
        p = s.hover_param
        if p.value is not None:
            return True
        if not p.exhausted(now_s):
            msg = p.request(now_s, s.hover_thrust_param, s.mav, s.target)
            if msg is not None:
                s._send(msg)
            return False
        if not s.hover_thrust_fallback:
            s._end(
                EndReason.HOVER_THRUST_UNKNOWN,
                f"no {s.hover_thrust_param} from the vehicle after {p.requests} requests: "
                "the thrust scale of the setpoints is unknown (the nominal m g / thrust_max "
                "is right only for a vehicle built from the nominal vehicle file)",
                now_s,
            )
            return False
        if not self.warned_param:
            self.warned_param = True
            s.events.add(
                now_s,
                f"WARNING: no {s.hover_thrust_param} from the vehicle: "
                "using the nominal vehicle's m g / thrust_max",
            )
        return True

    def _timesync(self, now_s: float) -> bool:
        s, sp = self.s, self.s.spec
        ts = s.timesync_client
        if ts.estimator.samples >= sp.timesync_samples:
            return True
        # lockstep: the vehicle answers at once (its time stands still), so the next
        # request goes as soon as the last one is answered, not a wall-clock spacing later
        if ts.due(now_s, sp.timesync_burst_spacing_s) or (s.lockstep and not ts.waiting):
            s._send(ts.request(now_s))
        if now_s - self.entered_s < sp.timesync_wait_s:
            return False
        s.events.add(now_s, "WARNING: TIMESYNC unanswered; state ages unknown")
        return True


class _WaitState(_Handler):
    """The first ODOMETRY; already armed in OFFBOARD: straight to FLY."""

    def poll(self, now_s: float) -> None:
        s = self.s
        if s.latest is not None:
            hb = s.heartbeat
            if hb is not None and hb.armed and hb.in_offboard:
                s.was_offboard = True
                s.events.add(now_s, "vehicle already armed in OFFBOARD: flight t = 0 now")
                s._go(Phase.FLY, now_s)
            else:
                s._go(Phase.PRESTREAM, now_s)
        elif now_s - self.entered_s > s.spec.heartbeat_timeout_s:
            s._end(EndReason.NO_STATE_STREAM, "heartbeat but no ODOMETRY state stream", now_s)


class _Prestream(_Handler):
    """prestream_s of setpoints that hold the vehicle where it is, then arm (or, if it
    is armed already, switch)."""

    def tick(self, k: int, t: float, st, now_s: float) -> TickPlan:
        s = self.s
        prestream_s = 0.0 if s.profile.switch_before_arm else s.spec.prestream_s
        if t - self.first_tick_t >= prestream_s:
            s._begin_arming(now_s)
        return _hold_where_it_is(s, Phase.PRESTREAM)


class _Arm(_Handler):
    def __init__(self, s: Session, now_s: float) -> None:
        super().__init__(s, now_s)
        s.commands.add("arm", MAV_CMD_COMPONENT_ARM_DISARM, (1.0,))

    def poll(self, now_s: float) -> None:
        s, sp = self.s, self.s.spec
        if not s._pump(now_s):
            return
        armed = s.heartbeat is not None and s.heartbeat.armed
        if s.profile.switch_before_arm:  # ArduCopter: armed in GUIDED, then its climb
            if armed:
                s._go(Phase.CLIMB, now_s)
            elif now_s - self.entered_s > max(sp.mode_shown_timeout_s, sp.heartbeat_timeout_s):
                s._end(EndReason.NOT_ARMED, "never armed", now_s)
        elif armed:
            s._go(Phase.SWITCH, now_s)
        elif now_s - self.entered_s > sp.heartbeat_timeout_s:
            s._end(EndReason.NOT_ARMED, "arm accepted but never armed", now_s)

    def tick(self, k: int, t: float, st, now_s: float) -> TickPlan:
        if self.s.profile.autopilot_takeoff:
            return _send_nothing(self.s, Phase.ARM)
        return _hold_where_it_is(self.s, Phase.ARM)


class _Switch(_Handler):
    """DO_SET_MODE OFFBOARD (GUIDED); it must show in a HEARTBEAT within
    mode_shown_timeout_s. The transfer setpoints start with the request: the vehicle
    may enter OFFBOARD before its heartbeat tells us, and must then find a meaningful
    setpoint (not an idle one)."""

    def __init__(self, s: Session, now_s: float) -> None:
        super().__init__(s, now_s)
        name = "switch to GUIDED" if s.profile.switch_before_arm else "switch to OFFBOARD"
        s.commands.add(name, MAV_CMD_DO_SET_MODE, offboard_mode_params(s.autopilot))

    def poll(self, now_s: float) -> None:
        s, sp = self.s, self.s.spec
        if not s._pump(now_s):
            return
        hb = s.heartbeat
        if s.profile.switch_before_arm:  # ArduCopter: in GUIDED, then arm (or climb)
            if hb is not None and hb.in_offboard:
                s._go(Phase.CLIMB if hb.armed else Phase.ARM, now_s)
            elif now_s - self.entered_s > max(sp.mode_shown_timeout_s, sp.heartbeat_timeout_s):
                s._end(EndReason.MODE_NOT_SHOWN, "GUIDED accepted but not shown", now_s)
        elif hb is not None and hb.in_offboard and hb.armed:
            s.was_offboard = True
            s._go(Phase.TAKEOFF, now_s)
        elif now_s - self.entered_s > sp.mode_shown_timeout_s:
            detail = f"OFFBOARD accepted but not shown in {sp.mode_shown_timeout_s:g} s"
            s._end(EndReason.MODE_NOT_SHOWN, detail, now_s)

    def tick(self, k: int, t: float, st, now_s: float) -> TickPlan:
        if self.s.profile.autopilot_takeoff:
            return _send_nothing(self.s, Phase.SWITCH)
        return _transfer_tick(self.s, Phase.SWITCH, t, st, now_s)


class _Climb(_Handler):
    """ArduCopter: MAV_CMD_NAV_TAKEOFF in GUIDED to the reference start's height above
    home (the ENU origin is home; p3 = 0: the autopilot navigates); offboard sends no
    setpoint until the vehicle is there and still, then the transfer begins."""

    def __init__(self, s: Session, now_s: float) -> None:
        super().__init__(s, now_s)
        self.alt_m = s.ref_start.pos_enu[2]
        nan = math.nan
        s.commands.add("GUIDED takeoff", MAV_CMD_NAV_TAKEOFF,
                       (nan, nan, 0.0, nan, nan, nan, self.alt_m))  # fmt: skip

    def poll(self, now_s: float) -> None:
        self.s._pump(now_s)  # the takeoff command; the ticks see the climb

    def tick(self, k: int, t: float, st, now_s: float) -> TickPlan:
        s = self.s
        if st is not None:
            there = abs(st.pos_enu[2] - self.alt_m) < 0.2 and abs(st.vel_enu[2]) < 0.2
            if there and s.landed_state != MAV_LANDED_STATE_TAKEOFF:
                s.events.add(now_s, f"climbed to {st.pos_enu[2]:.2f} m: transfer starts")
                s._go(Phase.TAKEOFF, now_s)
            elif t - self.first_tick_t > s.spec.settle_timeout_s:
                detail = f"GUIDED takeoff not complete within {s.spec.settle_timeout_s} s"
                s._end(EndReason.NOT_SETTLED, detail, now_s)
        return _send_nothing(s, Phase.CLIMB)


class _Takeoff(_Handler):
    """The min-jerk transfer to the reference start, flown by the controller."""

    def tick(self, k: int, t: float, st, now_s: float) -> TickPlan:
        return _transfer_tick(self.s, Phase.TAKEOFF, t, st, now_s)


class _Settle(_Handler):
    """Within the position and speed tolerances for settle_time_s; else after
    settle_timeout_s exit 8. The reference is a hold at the start position and yaw
    (no velocity or acceleration feed-forward: the vehicle is asked to be at rest there;
    the start's velocity would hold a controller without an integrator off the point)."""

    def __init__(self, s: Session, now_s: float) -> None:
        super().__init__(s, now_s)
        self.settled_since: float | None = None
        self.ref = _hold(s.ref_start.pos_enu, s.ref_start.yaw_rad)

    def tick(self, k: int, t: float, st, now_s: float) -> TickPlan:
        s, sp = self.s, self.s.spec
        ref = self.ref
        plan = TickPlan(True, ref, False, Phase.SETTLE, None)
        if t - self.first_tick_t > sp.settle_timeout_s:
            detail = f"not settled within {sp.settle_timeout_s} s at the start"
            s._end(EndReason.NOT_SETTLED, detail, now_s)
            return plan
        if st is None:
            return plan
        pos_ok = math.dist(st.pos_enu, ref.pos_enu) <= sp.settle_pos_tol_m
        vel_ok = math.hypot(*st.vel_enu) <= sp.settle_vel_tol_m_s
        if not (pos_ok and vel_ok):
            self.settled_since = None
            return plan
        if self.settled_since is None:
            self.settled_since = t
        if t - self.settled_since >= sp.settle_time_s:
            s.events.add(now_s, "settled at the reference start: flight t = 0")
            s._go(Phase.FLY, now_s)
        return plan


class _Fly(_Handler):
    """The scenario: t = 0 at the first tick (the controller is reset there), the
    reference sampled at (k - k0) x period; diverged beyond divergence_error_m: exit 7."""

    def tick(self, k: int, t: float, st, now_s: float) -> TickPlan:
        s = self.s
        first = s.fly_start_tick is None
        if first:
            s.fly_start_tick = k
        t_s = (k - s.fly_start_tick) * s.period_s
        if t_s >= s.duration_s - 1e-9:
            s._end(EndReason.SCENARIO_COMPLETE, "scenario complete", now_s)
            return s._hold_plan()
        ref = s.trajectory.sample(t_s)
        if st is not None:
            err = math.dist(st.pos_enu, ref.pos_enu)
            if not math.isfinite(err) or err > s.spec.divergence_error_m:
                detail = f"tracking error {err:.2f} m > {s.spec.divergence_error_m} m"
                s._end(EndReason.DIVERGED, detail, now_s)
                return s._hold_plan()
        return TickPlan(True, ref, first, Phase.FLY, t_s)


class _Safe(_Handler):
    """DO_SET_MODE AUTO.LAND or Hold (ArduPilot LAND / LOITER), then LANDING or DONE."""

    def __init__(self, s: Session, now_s: float) -> None:
        super().__init__(s, now_s)
        s.commands.add(s.spec.end_action, MAV_CMD_DO_SET_MODE,
                       safe_mode_params(s.autopilot, s.spec.end_action))  # fmt: skip

    def poll(self, now_s: float) -> None:
        s = self.s
        if s._pump(now_s):
            s._go(Phase.LANDING if s.spec.end_action == "land" else Phase.DONE, now_s)


class _Landing(_Handler):
    """Until EXTENDED_SYS_STATE says ON_GROUND (then disarm) or the vehicle disarms
    itself; not landed within land_timeout_s of control time: a warning."""

    def poll(self, now_s: float) -> None:
        s = self.s
        hb = s.heartbeat
        if hb is not None and not hb.armed:
            s.events.add(now_s, "landed and disarmed by the vehicle")
            s._go(Phase.DONE, now_s)
        elif s.landed_state == MAV_LANDED_STATE_ON_GROUND:
            s._go(Phase.DISARM, now_s)
        elif self.first_tick_t is not None and s.ctrl_t - self.first_tick_t > s.spec.land_timeout_s:
            s.events.add(now_s, f"WARNING: not landed after {s.spec.land_timeout_s} s")
            s._go(Phase.DONE, now_s)


class _Disarm(_Handler):
    def __init__(self, s: Session, now_s: float) -> None:
        super().__init__(s, now_s)
        s.commands.add("disarm", MAV_CMD_COMPONENT_ARM_DISARM, (0.0,))

    def poll(self, now_s: float) -> None:
        if self.s._pump(now_s):
            self.s._go(Phase.DONE, now_s)


class _Done(_Handler):
    pass


HANDLERS: dict[Phase, type[_Handler]] = {
    Phase.WAIT_HEARTBEAT: _WaitHeartbeat,
    Phase.CONFIGURE: _Configure,
    Phase.WAIT_STATE: _WaitState,
    Phase.PRESTREAM: _Prestream,
    Phase.ARM: _Arm,
    Phase.SWITCH: _Switch,
    Phase.CLIMB: _Climb,
    Phase.TAKEOFF: _Takeoff,
    Phase.SETTLE: _Settle,
    Phase.FLY: _Fly,
    Phase.SAFE: _Safe,
    Phase.LANDING: _Landing,
    Phase.DISARM: _Disarm,
    Phase.DONE: _Done,
}


def _send_nothing(s: Session, phase: Phase) -> TickPlan:
    """ArduCopter before and during its own takeoff: a SET_ATTITUDE_TARGET now would
    take GUIDED over (and, with thrust, lift off): no setpoint."""
    return TickPlan(False, s.hold_ref or s.ref_start, False, phase, None, send=False)


def _hold_where_it_is(s: Session, phase: Phase) -> TickPlan:
    """Hold where the vehicle is: the setpoint is valid if it is applied."""
    return TickPlan(True, s.hold_ref or s.ref_start, False, phase, None)


def _transfer_tick(s: Session, phase: Phase, t: float, st, now_s: float) -> TickPlan:
    """SWITCH and TAKEOFF fly one transfer, begun at SWITCH's first tick (the
    controller is reset then); TAKEOFF ends when it does."""
    first = s.transfer is None
    if first:
        s.transfer = s._start_transfer(st, t, now_s)
    tr = s.transfer
    tt = t - tr.t0_s
    if phase is Phase.TAKEOFF and tt >= tr.duration_s:
        s._go(Phase.SETTLE, now_s)
    return TickPlan(True, tr.trajectory.sample(tt), first, phase, None)


def _hold(pos_enu, yaw_rad: float) -> RefSample:
    return make_trajectory(
        ReferenceSpec(kind="hover", hover=HoverSpec(position_enu_m=tuple(pos_enu), yaw_rad=yaw_rad))
    ).sample(0.0)


__all__ = [
    "EndReason",
    "ExitCode",
    "Outcome",
    "Phase",
    "Session",
    "TickPlan",
    "Transition",
    "mode_name",
]
