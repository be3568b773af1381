"""Clocks. Only the composition root (offboard/app.py) builds a WallClock;
everything below it gets a clock passed in. (The timer slack is
:func:`quadcore.io.realtime.set_timer_slack`.)
"""

from __future__ import annotations

import time
from typing import Protocol


class Clock(Protocol):
    def now_s(self) -> float: ...
    def sleep_until(self, t_s: float) -> None: ...


class WallClock:
    """CLOCK_MONOTONIC; sleeps on absolute deadlines."""

    def now_s(self) -> float:
        return time.monotonic()

    def sleep_until(self, t_s: float) -> None:
        dt = t_s - time.monotonic()
        if dt > 0.0:
            time.sleep(dt)


class FakeClock:
    """A settable clock for tests: sleeping advances it to the deadline."""

    def __init__(self, t0_s: float = 0.0) -> None:
        self.t = t0_s

    def now_s(self) -> float:
        return self.t

    def sleep_until(self, t_s: float) -> None:
        self.t = max(self.t, t_s)

    def advance(self, dt_s: float) -> None:
        self.t += dt_s
