"""Which received state times are new (pure): duplicates and reordered states are
ignored, implausible jumps ahead dropped, and a vehicle whose clock went back is
recognised as restarted (docs/offboard.md "Vehicle restart").
"""

from __future__ import annotations

import enum


class StateTime(enum.Enum):
    NEW = "new"  # newer than the newest: use it
    OLD = "old"  # a duplicate or reordered (at most backstep behind): ignored
    AHEAD = "ahead"  # too far ahead to be this vehicle's clock: dropped
    BEHIND = "behind"  # far behind: a stray old frame, or a restart not yet confirmed
    RESTARTED = "restarted"  # confirm_states BEHIND in a row: the vehicle restarted


class StateTimeFilter:
    """Verdicts on state times [us] against the newest accepted one. A time more than
    ``ahead_limit_s`` ahead is no state of this vehicle's clock (the link would have
    been silent that long: offboard would have stopped); ``confirm_states`` in a row
    more than ``backstep_s`` behind mean its boot clock began again (one stray old
    frame never does; a new state resets the count)."""

    def __init__(self, ahead_limit_s: float, backstep_s: float, confirm_states: int) -> None:
        self.ahead_limit_us = ahead_limit_s * 1e6
        self.backstep_us = backstep_s * 1e6
        self.confirm_states = confirm_states
        self._behind = 0
        self.stats = {"states_old": 0, "states_behind": 0, "states_ahead": 0}

    def judge(self, time_usec: int, newest_usec: int | None) -> StateTime:
        if newest_usec is None:
            return StateTime.NEW
        if time_usec > newest_usec:
            if time_usec - newest_usec > self.ahead_limit_us:
                self.stats["states_ahead"] += 1
                return StateTime.AHEAD
            self._behind = 0
            return StateTime.NEW
        if newest_usec - time_usec <= self.backstep_us:
            self.stats["states_old"] += 1
            return StateTime.OLD
        self.stats["states_behind"] += 1
        self._behind += 1
        return StateTime.RESTARTED if self._behind == self.confirm_states else StateTime.BEHIND
