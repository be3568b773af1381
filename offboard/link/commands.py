"""The session's commands: COMMAND_LONG to the target, one at a time, each retried
until its COMMAND_ACK (pure: messages and timestamps in, messages out), and the
DO_SET_MODE parameters of the modes offboard asks for, per autopilot.

Each command is sent with NaN for the unused parameters (COMPONENT_ARM_DISARM's
param2 is 0: no force) and its attempt number as ``confirmation``, and resent every
``timeout_s`` until an ACK for its command id arrives, ``attempts`` times in all.
IN_PROGRESS (MAV_RESULT 5) is waited for. A required command must be ACCEPTED; a
refusal or silence is a :class:`CommandFailure`. An optional one (``required=False``)
that is refused or unanswered is logged and skipped.
"""

from __future__ import annotations

import enum
import math
from collections.abc import Callable
from dataclasses import dataclass

from offboard.link.phases import EndReason
from offboard.link.telemetry import (
    MAV_MODE_FLAG_CUSTOM_MODE_ENABLED,
    PX4_HOLD,
    PX4_LAND,
    PX4_OFFBOARD,
)

MAV_CMD_DO_SET_MODE = 176
MAV_CMD_COMPONENT_ARM_DISARM = 400
MAV_CMD_SET_MESSAGE_INTERVAL = 511
MAV_RESULT_ACCEPTED = 0
MAV_RESULT_IN_PROGRESS = 5
MAV_RESULT_NAMES = {
    0: "ACCEPTED",
    1: "TEMPORARILY_REJECTED",
    2: "DENIED",
    3: "UNSUPPORTED",
    4: "FAILED",
    5: "IN_PROGRESS",
    6: "CANCELLED",
}
APM_GUIDED, APM_LAND, APM_LOITER = 4, 9, 5  # ArduCopter custom modes


def safe_mode_params(autopilot: str, end_action: str) -> tuple[float, ...]:
    """DO_SET_MODE params of the end action's mode: AUTO.LAND / AUTO.LOITER (Hold) on
    PX4 (base CUSTOM_MODE_ENABLED, main 4, sub 6 / 3), LAND / LOITER on ArduPilot."""
    land = end_action == "land"
    if autopilot == "ardupilot":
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


def offboard_mode_params(autopilot: str) -> tuple[float, ...]:
    """DO_SET_MODE params of OFFBOARD (PX4 main 6) or GUIDED (ArduPilot 4)."""
    if autopilot == "ardupilot":
        return (float(MAV_MODE_FLAG_CUSTOM_MODE_ENABLED), float(APM_GUIDED))
    return (float(MAV_MODE_FLAG_CUSTOM_MODE_ENABLED), float((PX4_OFFBOARD >> 16) & 0xFF), 0.0)


def command_long(mav, target: tuple[int, int], command: int, params: tuple[float, ...],
                 confirmation: int = 0):  # noqa: ANN001, ANN201 (pymavlink MAVLink and message)  # fmt: skip
    """COMMAND_LONG ``command`` to ``target`` with NaN for the unused parameters."""
    p = [*params, *([math.nan] * (7 - len(params)))]
    if command == MAV_CMD_COMPONENT_ARM_DISARM:
        p[1] = 0.0  # param2: no force (21196 would force)
    return mav.command_long_encode(target[0], target[1], command, confirmation, *p)


@dataclass
class Command:
    name: str
    command: int
    params: tuple[float, ...]
    required: bool = True  # False: a refusal is logged, not a failure
    sent_at_s: float = -math.inf
    attempts: int = 0
    result: int | None = None


@dataclass(frozen=True)
class CommandFailure:
    reason: EndReason  # COMMAND_REJECTED or COMMAND_UNANSWERED
    detail: str


class Pump(enum.Enum):
    BUSY = "busy"  # a command is waiting for its ACK
    DONE = "done"  # the queue is empty, every required command ACCEPTED
    FAILED = "failed"  # see CommandQueue.failure


class CommandQueue:
    """The commands of a phase, in order (module docstring). ``send`` takes a message
    to send, ``event`` a line for the session's log."""

    def __init__(
        self,
        mav,  # noqa: ANN001 (pymavlink MAVLink)
        target: tuple[int, int],
        timeout_s: float,
        attempts: int,
        send: Callable[[object], None],
        event: Callable[[float, str], None],
    ) -> None:
        self.mav, self.target = mav, target
        self.timeout_s, self.attempts = timeout_s, attempts
        self._send, self._event = send, event
        self._current: Command | None = None
        self._queue: list[Command] = []
        self.failure: CommandFailure | None = None
        self.stats = {"commands_sent": 0, "commands_retried": 0}

    def add(
        self, name: str, command: int, params: tuple[float, ...], required: bool = True
    ) -> None:
        self._queue.append(Command(name, command, params, required))

    def clear(self) -> None:
        self._current, self._queue = None, []

    def on_ack(self, command: int, result: int) -> None:
        c = self._current
        if c is not None and command == c.command and c.result is None:
            if result != MAV_RESULT_IN_PROGRESS:  # IN_PROGRESS: keep waiting
                c.result = result

    def pump(self, now_s: float) -> Pump:
        """Advance: send what is due; DONE, BUSY or FAILED (then :attr:`failure`)."""
        while True:
            if self._current is None:
                if not self._queue:
                    return Pump.DONE
                self._current = self._queue.pop(0)
            c = self._current
            answered = c.result is not None or (not c.required and c.attempts >= self.attempts)
            if not answered:
                return self._resend_due(c, now_s)
            if c.result == MAV_RESULT_ACCEPTED:
                self._event(now_s, f"{c.name}: ACCEPTED")
            elif not c.required:
                self._event(now_s, f"{c.name}: not accepted ({c.result}); continuing")
            else:
                name = MAV_RESULT_NAMES.get(c.result, str(c.result))
                return self._fail(EndReason.COMMAND_REJECTED, f"{c.name}: vehicle answered {name}",
                                  now_s)  # fmt: skip
            self._current = None

    def _resend_due(self, c: Command, now_s: float) -> Pump:
        if now_s - c.sent_at_s < self.timeout_s:
            return Pump.BUSY
        if c.attempts >= self.attempts and c.required:
            detail = f"{c.name}: no COMMAND_ACK after {c.attempts} attempts"
            return self._fail(EndReason.COMMAND_UNANSWERED, detail, now_s)
        self._send(command_long(self.mav, self.target, c.command, c.params, c.attempts))
        self.stats["commands_sent"] += 1
        self.stats["commands_retried"] += c.attempts > 0
        c.attempts += 1
        c.sent_at_s = now_s
        return Pump.BUSY

    def _fail(self, reason: EndReason, detail: str, now_s: float) -> Pump:
        self._event(now_s, f"command failed: {detail}")
        self.clear()
        self.failure = CommandFailure(reason, detail)
        return Pump.FAILED


__all__ = [
    "MAV_CMD_COMPONENT_ARM_DISARM",
    "MAV_CMD_DO_SET_MODE",
    "MAV_CMD_SET_MESSAGE_INTERVAL",
    "CommandFailure",
    "CommandQueue",
    "Pump",
    "command_long",
    "offboard_mode_params",
    "safe_mode_params",
]
