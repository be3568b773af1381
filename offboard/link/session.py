"""The offboard session: a pure state machine driven by timestamps.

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

Sequence (docs/offboard.md):

    WAIT_HEARTBEAT -> CONFIGURE (SET_MESSAGE_INTERVAL ODOMETRY, read hover
    thrust, TIMESYNC) -> WAIT_STATE -> PRESTREAM (>= prestream_s of
    setpoints) -> ARM -> SWITCH (OFFBOARD / GUIDED) -> TAKEOFF (min-jerk
    transfer to the reference start) -> SETTLE -> FLY (scenario t = 0) ->
    SAFE (Hold or Land) -> LANDING (wait on the ground) -> DISARM -> DONE

ArduCopter (offboard/link/autopilot.py): CONFIGURE raises LOCAL_POSITION_NED +
ATTITUDE_QUATERNION (+ ESC_TELEMETRY_1_TO_4) instead of ODOMETRY and sets
GUID_OPTIONS bit 3 (thrust is thrust); then SWITCH (GUIDED) -> ARM -> CLIMB
(MAV_CMD_NAV_TAKEOFF to the reference start's height above home, flown by the
autopilot, no setpoints sent) -> TAKEOFF (the transfer) -> ... as above.

A vehicle that is already armed in OFFBOARD when the first state arrives
(sim_bridge started airborne with start_mode offboard) goes straight to FLY:
the first answered state is the scenario's t = 0.

Every command is a COMMAND_LONG to the target, retried ``command_attempts``
times every ``command_timeout_s``; the result must be ACCEPTED. Any failure
leads to the safe state (if airborne/armed) and a non-zero :class:`ExitCode`.
"""

from __future__ import annotations

import enum
import math
from dataclasses import dataclass, field

from offboard.config import SessionSpec
from offboard.link import autopilot as ap
from offboard.link.telemetry import (
    MAV_MODE_FLAG_CUSTOM_MODE_ENABLED,
    PX4_HOLD,
    PX4_LAND,
    PX4_OFFBOARD,
    Heartbeat,
    StateSample,
    decode_heartbeat,
    mode_name,
)
from offboard.reference import RefSample, make_trajectory
from offboard.timing.latency import TimesyncEstimator
from quadcore.scenario import HoverSpec, PointToPointSpec, ReferenceSpec

MAV_CMD_NAV_TAKEOFF = 22
MAV_CMD_DO_SET_MODE = 176
MAV_CMD_COMPONENT_ARM_DISARM = 400
MAV_CMD_SET_MESSAGE_INTERVAL = 511
MAV_RESULT_ACCEPTED = 0
MAV_RESULT_NAMES = {
    0: "ACCEPTED",
    1: "TEMPORARILY_REJECTED",
    2: "DENIED",
    3: "UNSUPPORTED",
    4: "FAILED",
    5: "IN_PROGRESS",
    6: "CANCELLED",
}
MSG_ID_ODOMETRY = 331
MAV_LANDED_STATE_ON_GROUND = 1
MAV_LANDED_STATE_TAKEOFF = 3
APM_GUIDED, APM_LAND, APM_LOITER = 4, 9, 5
TIMESYNC_PERIOD_S = 0.5  # TIMESYNC requests while streaming


class ExitCode(enum.IntEnum):
    """Process exit codes of ``offboard`` (docs/offboard.md)."""

    OK = 0
    INTERNAL_ERROR = 1
    USAGE = 2  # bad command line or config file
    NO_VEHICLE = 3  # no autopilot heartbeat on the port
    COMMAND_FAILED = 4  # a command was rejected or never acknowledged
    LEFT_OFFBOARD = 5  # the vehicle left OFFBOARD / disarmed on its own (failsafe, pilot)
    LINK_LOST = 6  # the vehicle stopped talking
    DIVERGED = 7  # tracking error above session.divergence_error_m
    NOT_SETTLED = 8  # did not settle at the reference start in time
    VEHICLE_START_FAILED = 9  # the bundled vehicle did not start
    VEHICLE_RESTARTED = 10  # the vehicle's clock went back: it restarted mid-session
    INTERRUPTED = 130  # SIGINT (Ctrl-C); safe state reached
    TERMINATED = 143  # SIGTERM; safe state reached


class Phase(enum.Enum):
    WAIT_HEARTBEAT = "wait_heartbeat"
    CONFIGURE = "configure"
    WAIT_STATE = "wait_state"
    PRESTREAM = "prestream"
    ARM = "arm"
    SWITCH = "switch"
    CLIMB = "climb"  # ArduCopter: NAV_TAKEOFF, flown by the autopilot
    TAKEOFF = "takeoff"
    SETTLE = "settle"
    FLY = "fly"
    SAFE = "safe"
    LANDING = "landing"
    DISARM = "disarm"
    DONE = "done"


STREAMING_PHASES = {
    Phase.PRESTREAM,
    Phase.ARM,
    Phase.SWITCH,
    Phase.CLIMB,
    Phase.TAKEOFF,
    Phase.SETTLE,
    Phase.FLY,
    Phase.SAFE,
    Phase.LANDING,
    Phase.DISARM,
}
CONTROLLED_PHASES = {Phase.CLIMB, Phase.TAKEOFF, Phase.SETTLE, Phase.FLY}


@dataclass
class _Command:
    name: str
    command: int
    params: tuple[float, ...]
    required: bool = True  # False: a refusal is logged, not a failure
    sent_at_s: float = -math.inf
    attempts: int = 0
    result: int | None = None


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


@dataclass
class SessionEvents:
    """Human-readable log of what happened (the app prints and logs it)."""

    lines: list[tuple[float, str]] = field(default_factory=list)

    def add(self, t: float, text: str) -> None:
        self.lines.append((t, text))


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
        """``hover_thrust_fallback``: without the vehicle's hover thrust parameter,
        go on with the nominal vehicle's m g / thrust_max (right only if the nominal
        thrust_max is the vehicle's: the bundled vehicle, or a level that does not
        use the hover thrust); False: stop before arming, exit 4 (docs/offboard.md)."""
        self.spec = spec
        self.mav = mav
        self.output_level: str | None = None  # set by the application: checked per autopilot
        self.reference_spec = reference
        self.trajectory = make_trajectory(reference)
        self.ref_start = self.trajectory.sample(0.0)
        self.duration_s = duration_s
        self.period_s = period_s
        self.odometry_rate_hz = odometry_rate_hz
        self.target = target
        self.lockstep = lockstep
        self.hover_thrust_fallback = hover_thrust_fallback
        self.phase = Phase.WAIT_HEARTBEAT
        self.exit_code: ExitCode | None = None
        self.exit_reason = ""
        self.events = SessionEvents()
        self.timesync = TimesyncEstimator()
        self.hover_thrust_norm: float | None = None
        self.heartbeat: Heartbeat | None = None
        self.autopilot = "unknown"
        self.landed_state: int | None = None
        self.was_offboard = False
        self.last_rx_s: float | None = None
        self.start_s: float | None = None
        self.latest: StateSample | None = None
        self._outbox: list = []
        self._cmd: _Command | None = None
        self._queue: list[_Command] = []
        self._phase_tick_t: float | None = None  # control time the phase began
        self._phase_wall_t: float | None = None
        self._hold_ref: RefSample | None = None
        self._transfer = None
        self._transfer_s = 0.0
        self._transfer_t0 = 0.0
        self._settled_since: float | None = None
        self._fly_k0: int | None = None
        self._reset_pending = False
        self._param_sent_at = -math.inf
        self._param_attempts = 0
        self._timesync_sent_at = -math.inf
        self._timesync_pending: set[int] = set()
        self._guid_options: int | None = None  # ArduCopter GUID_OPTIONS as last read
        self._guid_sent_at = -math.inf
        self._guid_attempts = 0
        self._climb_alt_m: float | None = None
        self._stop_code: ExitCode | None = None
        self._stop_reason = ""
        self._ctrl_t = 0.0
        self._behind = 0  # consecutive states far behind the newest (restart detection)
        self.stats = {
            "commands_sent": 0,
            "commands_retried": 0,
            "state_samples": 0,
            "states_old": 0,  # duplicate or reordered (ignored)
            "states_behind": 0,  # more than restart_backstep_s behind the newest
            "states_ahead": 0,  # implausibly far ahead of the newest (dropped)
        }

    # ------------------------------------------------------------ properties
    @property
    def done(self) -> bool:
        return self.phase is Phase.DONE

    @property
    def streaming(self) -> bool:
        return self.phase in STREAMING_PHASES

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

    # ------------------------------------------------------------ inputs
    def on_message(self, msg, now_s: float) -> None:
        if msg.get_srcSystem() != self.target[0]:
            return
        self.last_rx_s = now_s
        kind = msg.get_type()
        if kind == "HEARTBEAT":
            if msg.get_srcComponent() == self.target[1]:
                self._on_heartbeat(msg, now_s)
        elif kind == "COMMAND_ACK":
            c = self._cmd
            if c is not None and msg.command == c.command and c.result is None:
                if msg.result != 5:  # IN_PROGRESS: keep waiting
                    c.result = msg.result
        elif kind == "PARAM_VALUE":
            pid = msg.param_id
            pid = pid.decode() if isinstance(pid, bytes) else pid
            pid = pid.rstrip("\x00")
            if pid == self.hover_thrust_param:
                v = float(msg.param_value)
                if math.isfinite(v) and 0.0 < v < 1.0:
                    self.hover_thrust_norm = v
            elif pid == "GUID_OPTIONS" and math.isfinite(msg.param_value):
                self._guid_options = int(round(msg.param_value))  # ArduPilot: C cast
        elif kind == "TIMESYNC":
            if msg.ts1 in self._timesync_pending:  # the answer to one of ours
                self._timesync_pending.discard(msg.ts1)
                self.timesync.on_response(msg.tc1, msg.ts1, int(now_s * 1e9))
            elif msg.tc1 == 0:  # a request from the vehicle: answer it (PX4 does)
                self._send(self.mav.timesync_encode(int(now_s * 1e9), msg.ts1))
        elif kind == "EXTENDED_SYS_STATE":
            self.landed_state = msg.landed_state
        elif kind == "STATUSTEXT":
            text = msg.text.decode() if isinstance(msg.text, bytes) else msg.text
            self.events.add(now_s, f"vehicle says: {text.rstrip(chr(0))}")

    def accept_state_time(self, time_usec: int, now_s: float) -> bool:
        """Is a decoded state with this vehicle time new? Older or equal times are
        ignored (duplicates, reordering), and so are times more than
        link_timeout_s + 2.5 s ahead; ``restart_confirm_states`` in a row more
        than ``restart_backstep_s`` behind the newest mean the vehicle restarted
        (its boot clock began again): the session stops safely, exit 10. A single
        stray old frame never stops it; a newer state resets the count."""
        latest = self.latest
        if latest is None:
            return True
        if time_usec > latest.time_usec:
            # a jump ahead by more than the link could have been silent (we would
            # have stopped) is no state of this vehicle's clock: a corrupted or
            # forged frame, dropped so that it cannot hide the genuine stream
            if time_usec - latest.time_usec > (self.spec.link_timeout_s + 2.5) * 1e6:
                self.stats["states_ahead"] += 1
                return False
            self._behind = 0
            return True
        if latest.time_usec - time_usec <= self.spec.restart_backstep_s * 1e6:
            self.stats["states_old"] += 1
            return False
        self.stats["states_behind"] += 1
        self._behind += 1
        if self._behind == self.spec.restart_confirm_states and self.phase is not Phase.DONE:
            reason = (
                f"the vehicle restarted: its clock went back from "
                f"{latest.time_usec * 1e-6:.3f} s to {time_usec * 1e-6:.3f} s"
            )
            self.last_rx_s = now_s
            if self.phase in (Phase.WAIT_HEARTBEAT, Phase.CONFIGURE, Phase.WAIT_STATE):
                self.exit_code, self.exit_reason = ExitCode.VEHICLE_RESTARTED, reason
                self.events.add(now_s, f"FAILED: {reason}")
                self._set_phase(Phase.DONE, now_s)
            elif self.phase in (Phase.SAFE, Phase.LANDING, Phase.DISARM):
                self.events.add(now_s, f"{reason} (already ending the flight)")
            else:
                self._finish(ExitCode.VEHICLE_RESTARTED, reason, now_s)
        return False

    def on_state(self, sample: StateSample, now_s: float) -> None:
        self.latest = sample
        self.last_rx_s = now_s
        self.stats["state_samples"] += 1

    def request_stop(self, code: ExitCode, reason: str, now_s: float) -> None:
        """Ctrl-C, SIGTERM or an application failure: end in the safe state."""
        if self._stop_code is None:
            self._stop_code, self._stop_reason = code, reason
            self.events.add(now_s, f"stop requested: {reason}")

    # ------------------------------------------------------------ outputs
    def poll(self, now_s: float) -> list:
        """Advance on the wall clock; returns the messages to send now."""
        if self.start_s is None:
            self.start_s = now_s
        self._poll(now_s)
        out, self._outbox = self._outbox, []
        return out

    def on_tick(self, k: int, now_s: float) -> TickPlan:
        """Plan control tick ``k`` (control time k * period_s)."""
        t = k * self.period_s
        self._ctrl_t = t
        ph = self.phase
        if self._phase_tick_t is None:
            self._phase_tick_t = t
        st = self.latest.state if self.latest is not None else None
        if self._hold_ref is None and st is not None:
            self._hold_ref = _hold(st.pos_enu, st.euler_rad[2])
        reset = False
        if ph is Phase.FLY:
            if self._fly_k0 is None:
                self._fly_k0 = k
                self._reset_pending = True
            t_s = (k - self._fly_k0) * self.period_s
            if t_s >= self.duration_s - 1e-9:
                self._finish(ExitCode.OK, "scenario complete", now_s)
                return self._hold_plan()
            ref = self.trajectory.sample(t_s)
            if st is not None:
                err = math.dist(st.pos_enu, ref.pos_enu)
                if not math.isfinite(err) or err > self.spec.divergence_error_m:
                    self._finish(
                        ExitCode.DIVERGED,
                        f"tracking error {err:.2f} m > {self.spec.divergence_error_m} m",
                        now_s,
                    )
                    return self._hold_plan()
            reset, self._reset_pending = self._reset_pending, False
            return TickPlan(True, ref, reset, ph, t_s)
        if self.profile.autopilot_takeoff and ph in (Phase.SWITCH, Phase.ARM, Phase.CLIMB):
            # ArduCopter: GUIDED is entered on the ground and the autopilot climbs;
            # a SET_ATTITUDE_TARGET now would take GUIDED over (and, with thrust,
            # lift off): nothing is sent
            if ph is Phase.CLIMB and st is not None and self._climb_alt_m is not None:
                if (
                    abs(st.pos_enu[2] - self._climb_alt_m) < 0.2
                    and abs(st.vel_enu[2]) < 0.2
                    and self.landed_state != MAV_LANDED_STATE_TAKEOFF
                ):
                    self.events.add(now_s, f"climbed to {st.pos_enu[2]:.2f} m: transfer starts")
                    self._set_phase(Phase.TAKEOFF, now_s)
                elif t - self._phase_tick_t > self.spec.settle_timeout_s:
                    self._finish(
                        ExitCode.NOT_SETTLED,
                        f"GUIDED takeoff not complete within {self.spec.settle_timeout_s} s",
                        now_s,
                    )
            ref = self._hold_ref or self.ref_start
            return TickPlan(False, ref, False, ph, None, send=False)
        if ph in (Phase.SWITCH, Phase.TAKEOFF):
            # The transfer starts when the switch is requested: the vehicle may
            # enter OFFBOARD before its heartbeat tells us, and must then find
            # a meaningful setpoint (not an idle one).
            if self._transfer is None:
                self._start_transfer(st, now_s)
                self._transfer_t0 = t
                self._reset_pending = True
            tt = t - self._transfer_t0
            if ph is Phase.TAKEOFF and tt >= self._transfer_s:
                self._set_phase(Phase.SETTLE, now_s)
                self._settled_since = None
            reset, self._reset_pending = self._reset_pending, False
            return TickPlan(True, self._transfer.sample(tt), reset, ph, None)
        if ph is Phase.SETTLE:
            ref = self.ref_start
            if t - self._phase_tick_t > self.spec.settle_timeout_s:
                self._finish(
                    ExitCode.NOT_SETTLED,
                    f"not settled within {self.spec.settle_timeout_s} s at the start",
                    now_s,
                )
                return TickPlan(True, ref, False, ph, None)
            if st is not None:
                pos_ok = math.dist(st.pos_enu, ref.pos_enu) <= self.spec.settle_pos_tol_m
                vel_ok = math.hypot(*st.vel_enu) <= self.spec.settle_vel_tol_m_s
                if pos_ok and vel_ok:
                    if self._settled_since is None:
                        self._settled_since = t
                    if t - self._settled_since >= self.spec.settle_time_s:
                        self.events.add(now_s, "settled at the reference start: flight t = 0")
                        self._set_phase(Phase.FLY, now_s)
                else:
                    self._settled_since = None
            return TickPlan(True, ref, False, ph, None)
        prestream = 0.0 if self.profile.switch_before_arm else self.spec.prestream_s
        if ph is Phase.PRESTREAM and t - self._phase_tick_t >= prestream:
            self._begin_arming(now_s)
        if ph in (Phase.PRESTREAM, Phase.ARM):
            # hold where the vehicle is: the setpoint is valid if it is applied
            return TickPlan(True, self._hold_ref or self.ref_start, False, ph, None)
        return self._hold_plan()

    def safe_mode_command(self):
        """The COMMAND_LONG that puts the vehicle in the end action's mode."""
        p = self._safe_mode_params()
        p = (*p, *([math.nan] * (7 - len(p))))
        return self.mav.command_long_encode(
            self.target[0], self.target[1], MAV_CMD_DO_SET_MODE, 0, *p
        )

    # ------------------------------------------------------------ internals
    def _hold_plan(self) -> TickPlan:
        ref = self._hold_ref or self.ref_start
        return TickPlan(False, ref, False, self.phase, None)

    def _send(self, msg) -> None:
        self._outbox.append(msg)

    def _set_phase(self, phase: Phase, now_s: float) -> None:
        self.events.add(now_s, f"phase {self.phase.value} -> {phase.value}")
        self.phase = phase
        self._phase_tick_t = None
        self._phase_wall_t = now_s

    def _on_heartbeat(self, msg, now_s: float) -> None:
        hb = decode_heartbeat(msg)
        if hb is None:
            return
        first = self.heartbeat is None
        self.heartbeat = hb
        if first:
            self.autopilot = hb.autopilot
            self.events.add(
                now_s,
                f"autopilot heartbeat: {hb.autopilot}, mode {hb.mode_name}, "
                f"{'armed' if hb.armed else 'disarmed'}",
            )
            if self.output_level and self.output_level not in self.profile.output_levels:
                self._fail(
                    ExitCode.USAGE,
                    f"{hb.autopilot} takes no '{self.output_level}' setpoints "
                    f"(output levels: {', '.join(self.profile.output_levels)})",
                    now_s,
                )
        if hb.in_offboard and hb.armed:
            self.was_offboard = True
        if self.phase in CONTROLLED_PHASES and self.was_offboard and self._stop_code is None:
            if not hb.armed:
                self._fail(ExitCode.LEFT_OFFBOARD, "the vehicle disarmed on its own", now_s)
            elif not hb.in_offboard:
                self._fail(
                    ExitCode.LEFT_OFFBOARD,
                    f"the vehicle left OFFBOARD on its own (now {hb.mode_name}; failsafe or pilot)",
                    now_s,
                )

    def _fail(self, code: ExitCode, reason: str, now_s: float) -> None:
        """The vehicle took over: record and stop (do not fight its failsafe). A
        failure while already ending for another failure keeps the first cause."""
        self.events.add(now_s, f"FAILED: {reason}")
        if self.exit_code is None or self.exit_code is ExitCode.OK:
            self.exit_code, self.exit_reason = code, reason
        self._cmd = None
        self._queue = []
        self._set_phase(Phase.DONE, now_s)

    def _finish(self, code: ExitCode, reason: str, now_s: float) -> None:
        """End of the flight (normal or not): go to the safe state, keep the code."""
        if self.exit_code is None:
            self.exit_code, self.exit_reason = code, reason
        self.events.add(now_s, f"end of flight: {reason}")
        armed = self.heartbeat is not None and self.heartbeat.armed
        if not armed and self.phase not in CONTROLLED_PHASES:
            self._cmd = None
            self._queue = []
            self._set_phase(Phase.DONE, now_s)
            return
        if self.phase in (Phase.PRESTREAM, Phase.ARM) and not self.was_offboard:
            # armed on the ground, never flew: disarm only
            self._cmd, self._queue = None, []
            self._set_phase(Phase.DISARM, now_s)
            self._command("disarm", MAV_CMD_COMPONENT_ARM_DISARM, (0.0,))
            return
        self._cmd, self._queue = None, []
        self._set_phase(Phase.SAFE, now_s)
        self._command(self.spec.end_action, MAV_CMD_DO_SET_MODE, self._safe_mode_params())

    def _safe_mode_params(self) -> tuple[float, ...]:
        land = self.spec.end_action == "land"
        if self.autopilot == "ardupilot":
            return (
                float(MAV_MODE_FLAG_CUSTOM_MODE_ENABLED),
                float(APM_LAND if land else APM_LOITER),
            )
        cm = PX4_LAND if land else PX4_HOLD
        return (
            float(MAV_MODE_FLAG_CUSTOM_MODE_ENABLED),
            float((cm >> 16) & 0xFF),
            float((cm >> 24) & 0xFF),
        )

    def _offboard_mode_params(self) -> tuple[float, ...]:
        if self.autopilot == "ardupilot":
            return (float(MAV_MODE_FLAG_CUSTOM_MODE_ENABLED), float(APM_GUIDED))
        return (float(MAV_MODE_FLAG_CUSTOM_MODE_ENABLED), float((PX4_OFFBOARD >> 16) & 0xFF), 0.0)

    def _command(
        self, name: str, command: int, params: tuple[float, ...], required: bool = True
    ) -> None:
        self._queue.append(_Command(name, command, params, required))

    def _guid_options_set(self, now_s: float) -> bool:
        """ArduCopter: GUID_OPTIONS bit 3 on, so that SET_ATTITUDE_TARGET's thrust is
        thrust (else ArduCopter reads it as a climb rate). Reads it, sets it with
        the bit added, until a PARAM_VALUE shows the bit; fails after
        ``command_attempts`` tries (exit 4)."""
        opts = self._guid_options
        bit = ap.GUID_OPTIONS_THRUST_AS_THRUST
        if opts is not None and opts & bit:
            return True
        sp = self.spec
        if now_s - self._guid_sent_at < sp.param_timeout_s:
            return False
        if self._guid_attempts >= 2 * sp.command_attempts:
            reason = "GUID_OPTIONS bit 3 (thrust as thrust) could not be set"
            self.events.add(now_s, f"command failed: {reason}")
            self.exit_code, self.exit_reason = ExitCode.COMMAND_FAILED, reason
            self._set_phase(Phase.DONE, now_s)
            return False
        if opts is None:
            msg = self.mav.param_request_read_encode(
                self.target[0], self.target[1], b"GUID_OPTIONS", -1
            )
        else:
            msg = self.mav.param_set_encode(
                self.target[0], self.target[1], b"GUID_OPTIONS", float(opts | bit), 6
            )
            self.events.add(now_s, f"GUID_OPTIONS {opts} -> {opts | bit} (thrust as thrust)")
        self._send(msg)
        self._guid_sent_at = now_s
        self._guid_attempts += 1
        return False

    def _pump_commands(self, now_s: float) -> bool | None:
        """Drive the command queue: True when all done and accepted, False on
        failure (sets the failure), None while in progress."""
        sp = self.spec
        while True:
            if self._cmd is None:
                if not self._queue:
                    return True
                self._cmd = self._queue.pop(0)
            c = self._cmd
            if c.result is not None or (not c.required and c.attempts >= sp.command_attempts):
                if not c.required and c.result != MAV_RESULT_ACCEPTED:
                    self.events.add(now_s, f"{c.name}: not accepted ({c.result}); continuing")
                    self._cmd = None
                    continue
                if c.result != MAV_RESULT_ACCEPTED:
                    name = MAV_RESULT_NAMES.get(c.result, str(c.result))
                    self._command_failed(c, f"{c.name}: vehicle answered {name}", now_s)
                    return False
                self.events.add(now_s, f"{c.name}: ACCEPTED")
                self._cmd = None
                continue
            if now_s - c.sent_at_s >= sp.command_timeout_s:
                if c.attempts >= sp.command_attempts and c.required:
                    self._command_failed(
                        c, f"{c.name}: no COMMAND_ACK after {c.attempts} attempts", now_s
                    )
                    return False
                p = [*c.params, *([math.nan] * (7 - len(c.params)))]
                if c.command == MAV_CMD_COMPONENT_ARM_DISARM:
                    p[1] = 0.0
                self._send(
                    self.mav.command_long_encode(
                        self.target[0], self.target[1], c.command, c.attempts, *p
                    )
                )
                self.stats["commands_sent"] += 1
                self.stats["commands_retried"] += c.attempts > 0
                c.attempts += 1
                c.sent_at_s = now_s
            return None

    def _command_failed(self, c: _Command, reason: str, now_s: float) -> None:
        self.events.add(now_s, f"command failed: {reason}")
        self._cmd, self._queue = None, []
        if self.phase in (Phase.SAFE, Phase.DISARM, Phase.LANDING):
            if self.exit_code is None:
                self.exit_code, self.exit_reason = ExitCode.COMMAND_FAILED, reason
            self._set_phase(Phase.DONE, now_s)
            return
        if self.phase is Phase.CONFIGURE:
            self.exit_code, self.exit_reason = ExitCode.COMMAND_FAILED, reason
            self._set_phase(Phase.DONE, now_s)
            return
        self._finish(ExitCode.COMMAND_FAILED, reason, now_s)

    def _begin_arming(self, now_s: float) -> None:
        hb = self.heartbeat
        if self.profile.switch_before_arm:  # ArduCopter: GUIDED, then arm, then climb
            if hb is not None and hb.in_offboard:
                self._after_switch(now_s)
            else:
                self._set_phase(Phase.SWITCH, now_s)
                self._command("switch to GUIDED", MAV_CMD_DO_SET_MODE, self._offboard_mode_params())
            return
        if hb is not None and hb.armed:
            self._set_phase(Phase.SWITCH, now_s)
            self._command("switch to OFFBOARD", MAV_CMD_DO_SET_MODE, self._offboard_mode_params())
        else:
            self._set_phase(Phase.ARM, now_s)
            self._command("arm", MAV_CMD_COMPONENT_ARM_DISARM, (1.0,))

    def _after_switch(self, now_s: float) -> None:
        """ArduCopter in GUIDED: arm (unless armed), then the climb."""
        hb = self.heartbeat
        if hb is not None and hb.armed:
            self._begin_climb(now_s)
        else:
            self._set_phase(Phase.ARM, now_s)
            self._command("arm", MAV_CMD_COMPONENT_ARM_DISARM, (1.0,))

    def _begin_climb(self, now_s: float) -> None:
        """MAV_CMD_NAV_TAKEOFF in GUIDED: p7 = the reference start's height above home
        (the ENU origin is home), p3 = 0 (the autopilot navigates)."""
        self._climb_alt_m = self.ref_start.pos_enu[2]
        self._set_phase(Phase.CLIMB, now_s)
        nan = math.nan
        self._command(
            "GUIDED takeoff", MAV_CMD_NAV_TAKEOFF, (nan, nan, 0.0, nan, nan, nan, self._climb_alt_m)
        )

    def _start_transfer(self, st, now_s: float) -> None:
        start = st.pos_enu if st is not None else self.ref_start.pos_enu
        end = self.ref_start.pos_enu
        dist = math.dist(start, end)
        self._transfer_s = max(self.spec.takeoff_min_duration_s, dist / self.spec.takeoff_speed_m_s)
        yaw = self.ref_start.yaw_rad
        self._transfer = make_trajectory(
            ReferenceSpec(
                kind="point_to_point",
                point_to_point=PointToPointSpec(
                    start_enu_m=tuple(start),
                    end_enu_m=tuple(end),
                    start_time_s=0.0,
                    duration_s=self._transfer_s,
                    yaw_rad=yaw,
                ),
            )
        )
        self.events.add(
            now_s,
            f"transfer to the reference start {tuple(round(v, 3) for v in end)} "
            f"({dist:.2f} m in {self._transfer_s:.1f} s)",
        )

    def _poll(self, now_s: float) -> None:
        sp = self.spec
        ph = self.phase
        if ph is Phase.DONE:
            return
        # link loss (after the first heartbeat)
        link_timeout = sp.link_timeout_s + (1.5 if self.lockstep else 0.0)
        if (
            self.heartbeat is not None
            and self.last_rx_s is not None
            and now_s - self.last_rx_s > link_timeout
        ):
            was = self.phase.value
            if self.was_offboard or (self.heartbeat.armed and self.streaming):
                # best effort, once: if only the downlink is lost, the vehicle holds
                # now instead of flying the last setpoint until its own failsafe
                self._send(self.safe_mode_command())
            self._fail(
                ExitCode.LINK_LOST,
                f"the vehicle stopped talking: nothing received for "
                f"{now_s - self.last_rx_s:.1f} s (phase {was})",
                now_s,
            )
            return
        if self._stop_code is not None and self.exit_code is None:
            if ph in (Phase.WAIT_HEARTBEAT, Phase.CONFIGURE, Phase.WAIT_STATE):
                self.exit_code, self.exit_reason = self._stop_code, self._stop_reason
                self._cmd, self._queue = None, []
                self._set_phase(Phase.DONE, now_s)
                return
            self._finish(self._stop_code, self._stop_reason, now_s)
            ph = self.phase
        if ph is Phase.WAIT_HEARTBEAT:
            if self.heartbeat is not None:
                self._set_phase(Phase.CONFIGURE, now_s)
                prof = self.profile
                interval = ap.state_interval_us(prof.name, self.odometry_rate_hz)
                for msg_id in prof.state_msg_ids:
                    name = "ODOMETRY" if msg_id == MSG_ID_ODOMETRY else str(msg_id)
                    self._command(
                        f"SET_MESSAGE_INTERVAL {name}",
                        MAV_CMD_SET_MESSAGE_INTERVAL,
                        (float(msg_id), interval),
                        required=msg_id in prof.required_state_ids,
                    )
                if prof.name == "ardupilot":  # its streams are off by default
                    self._command(
                        "SET_MESSAGE_INTERVAL EXTENDED_SYS_STATE",
                        MAV_CMD_SET_MESSAGE_INTERVAL,
                        (float(ap.MSG_EXTENDED_SYS_STATE), 2e5),
                        required=False,
                    )
                for msg_id in sp.streams_off_ids:
                    if msg_id in prof.state_msg_ids:
                        continue
                    self._command(
                        f"SET_MESSAGE_INTERVAL {msg_id} off",
                        MAV_CMD_SET_MESSAGE_INTERVAL,
                        (float(msg_id), -1.0),
                        required=False,
                    )
            elif now_s - self.start_s > sp.heartbeat_timeout_s:
                self.exit_code = ExitCode.NO_VEHICLE
                self.exit_reason = "no autopilot heartbeat"
                self._set_phase(Phase.DONE, now_s)
            return
        if ph is Phase.CONFIGURE:
            r = self._pump_commands(now_s)
            if r is None or r is False:
                return
            if self.profile.name == "ardupilot" and not self._guid_options_set(now_s):
                return
            # hover thrust parameter
            if self.hover_thrust_norm is None:
                if now_s - self._param_sent_at < sp.param_timeout_s:
                    return  # waiting for the answer (the last attempt's too)
                if self._param_attempts < sp.command_attempts:
                    pid = self.hover_thrust_param.encode()
                    self._send(
                        self.mav.param_request_read_encode(self.target[0], self.target[1], pid, -1)
                    )
                    self._param_sent_at = now_s
                    self._param_attempts += 1
                    return
                if not self.hover_thrust_fallback:
                    reason = (
                        f"no {self.hover_thrust_param} from the vehicle after "
                        f"{self._param_attempts} requests: the thrust scale of the setpoints "
                        "is unknown (the nominal m g / thrust_max is right only for a "
                        "vehicle built from the nominal vehicle file)"
                    )
                    self.events.add(now_s, f"FAILED: {reason}")
                    self.exit_code, self.exit_reason = ExitCode.COMMAND_FAILED, reason
                    self._set_phase(Phase.DONE, now_s)
                    return
                if not getattr(self, "_param_warned", False):
                    self._param_warned = True
                    self.events.add(
                        now_s,
                        f"WARNING: no {self.hover_thrust_param} from the vehicle: "
                        "using the nominal vehicle's m g / thrust_max",
                    )
            # TIMESYNC round trips
            if self.timesync.samples < sp.timesync_samples:
                if now_s - self._timesync_sent_at >= 0.02:
                    ts1 = int(now_s * 1e9)
                    self._timesync_pending.add(ts1)
                    self._send(self.mav.timesync_encode(0, ts1))
                    self._timesync_sent_at = now_s
                if now_s - self._phase_wall_t < 2.0:
                    return
                self.events.add(now_s, "WARNING: TIMESYNC unanswered; state ages unknown")
            self._set_phase(Phase.WAIT_STATE, now_s)
            return
        if ph is Phase.WAIT_STATE:
            if self.latest is not None:
                hb = self.heartbeat
                if hb is not None and hb.armed and hb.in_offboard:
                    self.was_offboard = True
                    self.events.add(now_s, "vehicle already armed in OFFBOARD: flight t = 0 now")
                    self._set_phase(Phase.FLY, now_s)
                else:
                    self._set_phase(Phase.PRESTREAM, now_s)
            elif now_s - self._phase_wall_t > sp.heartbeat_timeout_s:
                self.exit_code = ExitCode.NO_VEHICLE
                self.exit_reason = "heartbeat but no ODOMETRY state stream"
                self._set_phase(Phase.DONE, now_s)
            return
        if self.streaming and now_s - self._timesync_sent_at >= TIMESYNC_PERIOD_S:
            # keep refining offset and round trip (the estimator keeps the best
            # of its window), as PX4's own timesync does
            ts1 = int(now_s * 1e9)
            self._timesync_pending.add(ts1)
            if len(self._timesync_pending) > 50:
                self._timesync_pending = {ts1}
            self._send(self.mav.timesync_encode(0, ts1))
            self._timesync_sent_at = now_s
        if ph is Phase.CLIMB:
            self._pump_commands(now_s)  # the takeoff command; on_tick sees the climb
            return
        if ph in (Phase.ARM, Phase.SWITCH, Phase.SAFE, Phase.DISARM):
            r = self._pump_commands(now_s)
            if r is not True:
                return
            hb = self.heartbeat
            if self.profile.switch_before_arm and ph in (Phase.ARM, Phase.SWITCH):
                if ph is Phase.SWITCH and hb is not None and hb.in_offboard:
                    self._after_switch(now_s)
                elif ph is Phase.ARM and hb is not None and hb.armed:
                    self._begin_climb(now_s)
                elif now_s - self._phase_wall_t > max(3.0, sp.heartbeat_timeout_s):
                    what = "GUIDED accepted but not shown" if ph is Phase.SWITCH else "never armed"
                    self._finish(ExitCode.COMMAND_FAILED, what, now_s)
                return
            if ph is Phase.ARM:
                if hb is not None and hb.armed:
                    self._set_phase(Phase.SWITCH, now_s)
                    self._command(
                        "switch to OFFBOARD", MAV_CMD_DO_SET_MODE, self._offboard_mode_params()
                    )
                elif now_s - self._phase_wall_t > sp.heartbeat_timeout_s:
                    self._finish(ExitCode.COMMAND_FAILED, "arm accepted but never armed", now_s)
            elif ph is Phase.SWITCH:
                if hb is not None and hb.in_offboard and hb.armed:
                    self.was_offboard = True
                    self._set_phase(Phase.TAKEOFF, now_s)
                elif now_s - self._phase_wall_t > 3.0:
                    self._finish(
                        ExitCode.COMMAND_FAILED, "OFFBOARD accepted but not shown in 3 s", now_s
                    )
            elif ph is Phase.SAFE:
                self._set_phase(Phase.LANDING if sp.end_action == "land" else Phase.DONE, now_s)
            elif ph is Phase.DISARM:
                self._set_phase(Phase.DONE, now_s)
            return
        if ph is Phase.LANDING:
            hb = self.heartbeat
            on_ground = self.landed_state == MAV_LANDED_STATE_ON_GROUND
            if hb is not None and not hb.armed:
                self.events.add(now_s, "landed and disarmed by the vehicle")
                self._set_phase(Phase.DONE, now_s)
            elif on_ground:
                self._set_phase(Phase.DISARM, now_s)
                self._command("disarm", MAV_CMD_COMPONENT_ARM_DISARM, (0.0,))
            elif self._phase_tick_t is not None and self._ctrl_t - self._phase_tick_t > (
                sp.land_timeout_s
            ):
                self.events.add(now_s, f"WARNING: not landed after {sp.land_timeout_s} s")
                self._set_phase(Phase.DONE, now_s)
            return


def _hold(pos_enu, yaw_rad: float) -> RefSample:
    return make_trajectory(
        ReferenceSpec(kind="hover", hover=HoverSpec(position_enu_m=tuple(pos_enu), yaw_rad=yaw_rad))
    ).sample(0.0)


__all__ = ["ExitCode", "Phase", "Session", "TickPlan", "mode_name"]
