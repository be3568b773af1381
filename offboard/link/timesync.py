"""offboard's side of the TIMESYNC protocol (pure): its requests, the answers to
them (into :class:`offboard.timing.latency.TimesyncEstimator`), and its answers to
the vehicle's own requests (tc1 = 0), as PX4 expects of a companion computer.

A request carries ts1 = our clock [ns]; an answer echoes it with the vehicle's clock
in tc1. Only answers to requests still pending are used (at most ``pending_max``
are remembered: a vehicle that never answers cannot grow the set).
"""

from __future__ import annotations

import math

from offboard.timing.latency import TimesyncEstimator


class TimesyncClient:
    def __init__(self, mav, pending_max: int) -> None:  # noqa: ANN001 (pymavlink MAVLink)
        self.mav = mav
        self.pending_max = pending_max
        self.estimator = TimesyncEstimator()
        self.last_sent_s = -math.inf
        self._pending: set[int] = set()

    def due(self, now_s: float, period_s: float) -> bool:
        return now_s - self.last_sent_s >= period_s

    @property
    def waiting(self) -> bool:
        """A request of ours is still unanswered."""
        return bool(self._pending)

    def request(self, now_s: float):  # noqa: ANN201 (a pymavlink message)
        """A TIMESYNC request stamped ``now_s`` (remembered as pending)."""
        ts1 = int(now_s * 1e9)
        self._pending.add(ts1)
        if len(self._pending) > self.pending_max:
            self._pending = {ts1}
        self.last_sent_s = now_s
        return self.mav.timesync_encode(0, ts1)

    def on_timesync(self, tc1: int, ts1: int, now_s: float):  # noqa: ANN201
        """A received TIMESYNC: the answer to one of ours feeds the estimator; a request
        of the vehicle's returns our answer to send; anything else is ignored."""
        if ts1 in self._pending:
            self._pending.discard(ts1)
            self.estimator.on_response(tc1, ts1, int(now_s * 1e9))
            return None
        if tc1 == 0:
            return self.mav.timesync_encode(int(now_s * 1e9), ts1)
        return None
