"""Fixed-rate tick scheduler on absolute deadlines (pure logic).

Deadline k is ``t0 + k * period``. After tick k the next tick is the first
deadline not yet passed *by more than one period*: if tick k ran so long that
deadline k+2 has passed too, ticks k+1.. are skipped (counted as overruns)
and the loop resumes at the latest passed deadline - it never runs a burst of
catch-up ticks. The scheduler does not sleep: the caller waits until
:meth:`TickScheduler.deadline_s` on its (injected) clock.

:meth:`align` shifts the grid so that deadlines fall ``margin`` after a
reference instant (e.g. the arrival phase of the vehicle's state stream), at
most once per call and only forwards in time, never closer than half a
period to the previous tick.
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

    def align(self, ref_s: float, margin_s: float, now_s: float) -> None:
        """Re-phase the grid: deadlines at ref_s + margin_s + n * period, the next
        one after ``now_s``; tick indices keep counting from the current one."""
        phase = ref_s + margin_s
        T = self.period_s
        # first grid point at least half a period ahead: a re-phase never makes
        # two ticks closer than T / 2 (no burst)
        n = math.ceil((now_s + T / 2.0 - phase) / T)
        next_deadline = phase + n * T
        # keep k + 1 as the index of that deadline
        self.t0_s = next_deadline - (self.k + 1) * self.period_s

    def statistics(self) -> dict[str, float]:
        return {
            "period_s": self.period_s,
            "ticks_planned": self.k + 1,
            "overruns": self.overruns,
            "overrun_events": self.overrun_events,
        }
