"""Fixed-rate tick scheduler on absolute deadlines (pure logic).

Deadline k is ``t0 + k * period``. After tick k the next tick is the first
deadline not yet passed *by more than one period*: if tick k ran so long that
deadline k+2 has passed too, ticks k+1.. are skipped (counted as overruns)
and the loop resumes at the latest passed deadline - it never runs a burst of
catch-up ticks. The scheduler does not sleep: the caller waits until
:meth:`TickScheduler.deadline_s` on its (injected) clock.

:meth:`shift` moves the grid by a small amount (the phase lock's bounded slew,
offboard/timing/phase_lock.py); the rate stays the period's.
"""

from __future__ import annotations

import math


class TickScheduler:
    def __init__(self, period_s: float, t0_s: float) -> None:
        if not period_s > 0.0:
            raise ValueError("period_s must be > 0")
        self.period_s = period_s
        self.t0_s = t0_s
        self.k = -1  # last tick index planned
        self.overruns = 0  # ticks skipped because the loop was late
        self.overrun_events = 0

    def deadline_s(self, k: int) -> float:
        return self.t0_s + k * self.period_s

    def next_tick(self, now_s: float) -> tuple[int, float]:
        """Index and deadline of the next tick to run, given the time now."""
        k = self.k + 1
        # latest deadline already passed
        passed = math.floor((now_s - self.t0_s) / self.period_s)
        if passed > k:
            self.overruns += passed - k
            self.overrun_events += 1
            k = passed
        self.k = k
        return k, self.deadline_s(k)

    def shift(self, dt_s: float) -> None:
        """Move every later deadline by ``dt_s`` (the phase lock's slew; the caller
        bounds it so that no two ticks come closer than it allows)."""
        self.t0_s += dt_s

    def statistics(self) -> dict[str, float]:
        return {
            "period_s": self.period_s,
            "ticks_planned": self.k + 1,
            "overruns": self.overruns,
            "overrun_events": self.overrun_events,
        }
