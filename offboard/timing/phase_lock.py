"""Phase-locked ticks (pure): keep the fixed control rate, place the tick grid just
after the expected arrival of the state each tick will use.

The vehicle streams its state on its own clock (PX4: ODOMETRY from its estimator's
loop; the bundled vehicle: at its physics deadlines), so in real time a state waits
up to a period for offboard's next tick. Each tick :meth:`PhaseLock.update` looks at
the recent state arrivals (local times each state was ready: received and decoded,
so a tick placed after one does not start late for the decoding) against the
*current* grid:

- arrival phase phi_i = (next deadline - arrival_i) mod T: how long before a
  deadline state i arrived (state arrivals are T-periodic, so every arrival of the
  window measures the same phase whatever the grid did meanwhile);
- margin = ``margin_min_s`` + the part of the late-side arrival jitter (p50 - p10 of
  phi: how much later than the typical state a late one arrives) that the hold
  (below) does not cover, so that a slightly late state still makes its tick;
- phase error = p50(phi) - margin, wrapped into [-T/2, T/2) (> 0: the deadlines come
  later than needed and the state ages meanwhile; < 0: the state comes just after
  them, and the grid moves later, the short way round);
- slew = -clamp(GAIN x error, +-max per tick): the grid moves earlier (or later) by at
  most ``slew_max_s_per_s`` x T per tick and never so far that two ticks come closer
  than ``min_gap_fraction`` x T (no burst; the rate is unchanged over time).

While locked, a tick whose state has not come by its deadline may wait for it up to
:attr:`PhaseLock.hold_max_s` (the app's hold: (1 - ``min_gap_fraction``) x T minus
one slew cap, so that even then no two ticks come closer than the gap): a state a
little late then still makes its own tick instead of the next one, a period later.

It locks only while the state stream allows it; otherwise the grid free-runs (no
slew) and :attr:`PhaseLock.reason` says why (after a fall-back it locks again only
after ``RELOCK_TICKS`` good ticks in a row, so a marginal stream does not make it
hunt):

- fewer than ``MIN_ARRIVALS`` arrivals measured;
- the state period (median of the vehicle's ``time_usec`` steps) differs from the
  control period by more than ``RATE_TOLERANCE`` (e.g. 100 Hz ODOMETRY, 250 Hz ticks:
  no phase to lock to);
- the stream stalled (no state for ``STALL_PERIODS`` periods);
- the arrivals jitter: the spread p90 - p10 of phi exceeds ``JITTER_MAX_FRACTION`` x T
  (an impaired link: locking would only chase noise).
"""

from __future__ import annotations

from collections.abc import Sequence

from quadcore.stats import percentile

MIN_ARRIVALS = 16  # arrivals measured before the first lock
RATE_TOLERANCE = 0.01  # state period vs control period, relative
STALL_PERIODS = 5.0  # no state for this many periods: free-running
JITTER_MAX_FRACTION = 0.25  # arrival spread p90 - p10 beyond this x T: free-running
GAIN = 0.25  # of the phase error corrected per tick (before the slew bound)
RELOCK_TICKS = 50  # after a fall-back, this many good ticks in a row before locking again


class PhaseLock:
    def __init__(
        self,
        period_s: float,
        margin_min_s: float,
        slew_max_s_per_s: float,
        min_gap_fraction: float,
    ) -> None:
        if not 0.0 < min_gap_fraction <= 1.0:
            raise ValueError("min_gap_fraction must be in (0, 1]")
        self.period_s = period_s
        self.margin_min_s = margin_min_s
        # per tick: the documented slew rate, and never two ticks closer than the gap
        self.slew_max_per_tick_s = min(slew_max_s_per_s * period_s,
                                       (1.0 - min_gap_fraction) * period_s)  # fmt: skip
        # a tick whose state is late may wait for it this long past its deadline: the
        # next deadline (slewed at most one cap earlier) stays min_gap_fraction x T away
        self.hold_max_s = max(0.0, (1.0 - min_gap_fraction) * period_s - self.slew_max_per_tick_s)
        self.locked = False
        self.reason = "measuring the state arrivals"
        self.phase_error_s = float("nan")  # of the last update (nan: not measured)
        self.slew_s = 0.0  # of the last update (the grid's shift; < 0: earlier)
        self.margin_s = margin_min_s
        self.spread_s = float("nan")
        self.slew_total_s = 0.0
        self.changes: list[str] = []  # lock / free-running transitions, to report
        self._good = 0  # consecutive ticks the stream allowed a lock

    def update(
        self, arrivals: Sequence[tuple[float, int]], next_deadline_s: float, now_s: float
    ) -> float:
        """The grid shift for this tick (add it to every later deadline); ``arrivals``
        are (local receive time, vehicle time_usec) of the recent states, oldest first."""
        why = self._why_not(arrivals, now_s)
        if why is None:
            self._measure(arrivals, next_deadline_s)
            if self.spread_s > JITTER_MAX_FRACTION * self.period_s:
                why = (f"state arrivals jitter (spread {self.spread_s * 1e3:.2f} ms > "
                       f"{JITTER_MAX_FRACTION:g} of the period)")  # fmt: skip
        self._good = 0 if why is not None else self._good + 1
        if why is None and self.changes and not self.locked and self._good < RELOCK_TICKS:
            why = self.reason  # after a fall-back: not yet (hysteresis)
        if why is not None:
            self._set(False, why)
            self.slew_s = 0.0
            return 0.0
        if not self.locked:  # (the margin in the text is the one at locking)
            self._set(True, f"locked, margin {self.margin_s * 1e3:.3f} ms")
        cap = self.slew_max_per_tick_s
        self.slew_s = -max(-cap, min(cap, GAIN * self.phase_error_s))
        self.slew_total_s += self.slew_s
        return self.slew_s

    def _why_not(self, arrivals: Sequence[tuple[float, int]], now_s: float) -> str | None:
        T = self.period_s
        if len(arrivals) < MIN_ARRIVALS:
            return "measuring the state arrivals" if not self.changes else "state stream restarting"
        if now_s - arrivals[-1][0] > STALL_PERIODS * T:
            return (
                f"state stream stalled ({(now_s - arrivals[-1][0]) * 1e3:.1f} ms without a state)"
            )
        arr = list(arrivals)
        steps = sorted(b[1] - a[1] for a, b in zip(arr, arr[1:], strict=False))
        state_period_s = steps[len(steps) // 2] * 1e-6
        if abs(state_period_s - T) > RATE_TOLERANCE * T:
            return (f"state period {state_period_s * 1e3:.3f} ms differs from the control "
                    f"period {T * 1e3:.3f} ms")  # fmt: skip
        return None

    def _measure(self, arrivals: Sequence[tuple[float, int]], next_deadline_s: float) -> None:
        T, h = self.period_s, 0.5 * self.period_s
        # phi of the newest arrival, then each one's unwrapped around it (phases near 0
        # and near T are neighbours): phi_i = phi_last + ((a_last - a_i) wrapped)
        a_last = arrivals[-1][0]
        ref = (next_deadline_s - a_last) % T
        phi = [ref + (a_last - a + h) % T - h for a, _ in arrivals]
        phi.sort()
        p10, p50, p90 = percentile(phi, 10), percentile(phi, 50), percentile(phi, 90)
        self.spread_s = p90 - p10
        # a late state is one with a small phi: how far below the median the late tail is;
        # the hold waits up to hold_max_s for it, the margin covers the rest
        self.margin_s = self.margin_min_s + max(0.0, (p50 - p10) - self.hold_max_s)
        # the grid moves the short way round: a state that comes just after a deadline
        # (phi near T) is caught by moving the grid a little later, not a period earlier
        self.phase_error_s = (p50 - self.margin_s + h) % T - h

    def _set(self, locked: bool, reason: str) -> None:
        kind = reason.split(" (")[0]  # a new kind of reason, not a new figure in it
        if locked != self.locked or (not locked and kind != self.reason.split(" (")[0]):
            prefix = "phase lock: " if locked else "phase lock off, free-running: "
            self.changes.append(prefix + reason)
        self.locked, self.reason = locked, reason

    def statistics(self) -> dict:
        return {
            "locked": self.locked,
            "reason": self.reason,
            "margin_ms": self.margin_s * 1e3,
            "arrival_spread_ms": self.spread_s * 1e3,
            "phase_error_ms": self.phase_error_s * 1e3,
            "slew_max_per_tick_us": self.slew_max_per_tick_s * 1e6,
            "hold_max_us": self.hold_max_s * 1e6,
            "slew_total_ms": self.slew_total_s * 1e3,
            "changes": len(self.changes),
        }
