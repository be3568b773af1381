"""The offboard session's phases, the table of legal transitions, and how a session
ends (pure data; docs/offboard.md "Session sequence" is generated from it).

:class:`offboard.link.session.Session` changes phase in one method, which checks
:data:`TRANSITIONS` and logs the event; it ends through one path that records an
:class:`Outcome` (an :class:`EndReason` and its text) and takes the exit route of
:func:`exit_route`. The fuzzer (tools/fuzz_offboard.py) and the tests check recorded
transitions against the same table.
"""

from __future__ import annotations

import enum
from dataclasses import dataclass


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
    CONTROLLER_FAULT = 11  # the controller raised or returned a non-finite output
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


P = Phase
# phase -> the phases it may change to (every phase may end at DONE)
TRANSITIONS: dict[Phase, frozenset[Phase]] = {
    P.WAIT_HEARTBEAT: frozenset({P.CONFIGURE, P.DONE}),
    P.CONFIGURE: frozenset({P.WAIT_STATE, P.DONE}),
    P.WAIT_STATE: frozenset({P.PRESTREAM, P.FLY, P.DONE}),  # FLY: already armed in OFFBOARD
    # PX4 arms, then switches (SWITCH at once if armed); ArduCopter switches to GUIDED,
    # arms, then climbs by itself (CLIMB at once if in GUIDED and armed)
    P.PRESTREAM: frozenset({P.ARM, P.SWITCH, P.CLIMB, P.SAFE, P.DISARM, P.DONE}),
    P.ARM: frozenset({P.SWITCH, P.CLIMB, P.SAFE, P.DISARM, P.DONE}),
    P.SWITCH: frozenset({P.TAKEOFF, P.ARM, P.CLIMB, P.SAFE, P.DONE}),
    P.CLIMB: frozenset({P.TAKEOFF, P.SAFE, P.DONE}),
    P.TAKEOFF: frozenset({P.SETTLE, P.SAFE, P.DONE}),
    P.SETTLE: frozenset({P.FLY, P.SAFE, P.DONE}),
    P.FLY: frozenset({P.SAFE, P.DONE}),
    P.SAFE: frozenset({P.LANDING, P.DONE}),
    P.LANDING: frozenset({P.DISARM, P.DONE}),
    P.DISARM: frozenset({P.DONE}),
    P.DONE: frozenset(),
}
# setpoints are streamed (one per control tick)
STREAMING_PHASES = frozenset(
    {P.PRESTREAM, P.ARM, P.SWITCH, P.CLIMB, P.TAKEOFF, P.SETTLE, P.FLY, P.SAFE, P.LANDING,
     P.DISARM}
)  # fmt: skip
# airborne under offboard's mode (CLIMB: the autopilot flies its own takeoff in it)
CONTROLLED_PHASES = frozenset({P.CLIMB, P.TAKEOFF, P.SETTLE, P.FLY})
PRE_VEHICLE_PHASES = frozenset({P.WAIT_HEARTBEAT, P.CONFIGURE, P.WAIT_STATE})  # nothing sent
ENDING_PHASES = frozenset({P.SAFE, P.LANDING, P.DISARM})  # the safe state is under way


class IllegalTransitionError(RuntimeError):
    """A phase change the table does not allow: a bug in the session."""


def check_transition(old: Phase, new: Phase) -> None:
    if new not in TRANSITIONS[old]:
        raise IllegalTransitionError(f"phase {old.value} -> {new.value} is not in the table")


class EndReason(enum.Enum):
    """Why a session ended; each maps to one :class:`ExitCode` (:data:`EXIT_CODES`)."""

    SCENARIO_COMPLETE = "scenario_complete"
    NO_HEARTBEAT = "no_heartbeat"
    NO_STATE_STREAM = "no_state_stream"  # heartbeats, but no ODOMETRY
    COMMAND_REJECTED = "command_rejected"
    COMMAND_UNANSWERED = "command_unanswered"
    NOT_ARMED = "not_armed"  # arm accepted, never shown armed
    MODE_NOT_SHOWN = "mode_not_shown"  # OFFBOARD accepted, never shown
    LEFT_OFFBOARD = "left_offboard"  # another mode shown in a controlled phase
    DISARMED_BY_VEHICLE = "disarmed_by_vehicle"
    LINK_SILENT = "link_silent"  # nothing received for link_timeout_s
    STATE_STREAM_STOPPED = "state_stream_stopped"  # no fresh state for stale_abort_s
    DIVERGED = "diverged"
    NOT_SETTLED = "not_settled"
    VEHICLE_RESTARTED = "vehicle_restarted"
    VEHICLE_START_FAILED = "vehicle_start_failed"
    SIGINT = "sigint"
    SIGTERM = "sigterm"
    INTERRUPTED_TWICE = "interrupted_twice"
    INTERNAL_ERROR = "internal_error"
    OUTPUT_LEVEL_UNSUPPORTED = "output_level_unsupported"  # the autopilot has no such input
    GUID_OPTIONS_NOT_SET = "guid_options_not_set"  # ArduCopter: thrust not as thrust
    HOVER_THRUST_UNKNOWN = "hover_thrust_unknown"  # no hover thrust and no fallback
    CONTROLLER_FAULT = "controller_fault"  # the controller raised or returned NaN


R = EndReason
EXIT_CODES: dict[EndReason, ExitCode] = {
    R.SCENARIO_COMPLETE: ExitCode.OK,
    R.NO_HEARTBEAT: ExitCode.NO_VEHICLE,
    R.NO_STATE_STREAM: ExitCode.NO_VEHICLE,
    R.COMMAND_REJECTED: ExitCode.COMMAND_FAILED,
    R.COMMAND_UNANSWERED: ExitCode.COMMAND_FAILED,
    R.NOT_ARMED: ExitCode.COMMAND_FAILED,
    R.MODE_NOT_SHOWN: ExitCode.COMMAND_FAILED,
    R.LEFT_OFFBOARD: ExitCode.LEFT_OFFBOARD,
    R.DISARMED_BY_VEHICLE: ExitCode.LEFT_OFFBOARD,
    R.LINK_SILENT: ExitCode.LINK_LOST,
    R.STATE_STREAM_STOPPED: ExitCode.LINK_LOST,
    R.DIVERGED: ExitCode.DIVERGED,
    R.NOT_SETTLED: ExitCode.NOT_SETTLED,
    R.VEHICLE_RESTARTED: ExitCode.VEHICLE_RESTARTED,
    R.VEHICLE_START_FAILED: ExitCode.VEHICLE_START_FAILED,
    R.SIGINT: ExitCode.INTERRUPTED,
    R.SIGTERM: ExitCode.TERMINATED,
    R.INTERRUPTED_TWICE: ExitCode.INTERRUPTED,
    R.INTERNAL_ERROR: ExitCode.INTERNAL_ERROR,
    R.OUTPUT_LEVEL_UNSUPPORTED: ExitCode.USAGE,
    R.GUID_OPTIONS_NOT_SET: ExitCode.COMMAND_FAILED,
    R.HOVER_THRUST_UNKNOWN: ExitCode.COMMAND_FAILED,
    R.CONTROLLER_FAULT: ExitCode.CONTROLLER_FAULT,
}
# the vehicle took over (it left OFFBOARD, disarmed, went silent): offboard stops at
# once without fighting it (no safe-mode sequence), and reports it even after a
# completed flight
TAKEOVERS = frozenset({R.LEFT_OFFBOARD, R.DISARMED_BY_VEHICLE, R.LINK_SILENT})
NOT_FAILURES = frozenset({R.SCENARIO_COMPLETE, R.SIGINT, R.SIGTERM, R.INTERRUPTED_TWICE})


@dataclass(frozen=True)
class Outcome:
    """How a session ended: the reason (typed) and the text for the operator."""

    reason: EndReason
    detail: str

    @property
    def code(self) -> ExitCode:
        return EXIT_CODES[self.reason]

    def replaces(self, earlier: Outcome | None) -> bool:
        """The first cause is kept, except that a vehicle takeover replaces a completed
        flight and an internal error replaces anything."""
        if earlier is None:
            return True
        if self.reason is R.INTERNAL_ERROR:
            return True
        return self.reason in TAKEOVERS and earlier.reason is R.SCENARIO_COMPLETE


def exit_route(phase: Phase, reason: EndReason, armed: bool, was_offboard: bool) -> Phase:
    """The phase a session ending in ``phase`` for ``reason`` goes to: DONE at once when
    nothing was commanded yet, the safe state is already under way, or the vehicle took
    over; DONE too when it is disarmed outside a controlled phase; DISARM when it was
    only armed on the ground; else SAFE (Hold or Land)."""
    if reason in TAKEOVERS or phase in PRE_VEHICLE_PHASES or phase in ENDING_PHASES:
        return P.DONE
    if not armed and phase not in CONTROLLED_PHASES:
        return P.DONE
    if phase in (P.PRESTREAM, P.ARM) and not was_offboard:
        return P.DISARM
    return P.SAFE


__all__ = [
    "CONTROLLED_PHASES",
    "ENDING_PHASES",
    "EXIT_CODES",
    "PRE_VEHICLE_PHASES",
    "STREAMING_PHASES",
    "TAKEOVERS",
    "TRANSITIONS",
    "EndReason",
    "ExitCode",
    "IllegalTransitionError",
    "Outcome",
    "Phase",
    "check_transition",
    "exit_route",
]
