"""Seeded link impairment: latency, jitter, loss on one direction of the link.

Pure: times are passed in (wall-clock seconds in real time, simulated seconds
in lockstep, so lockstep runs stay deterministic). Each item is lost with
``loss_prob``, else delivered at t + latency + U(0, jitter); delivery keeps
the send order (no reordering: a later item never overtakes an earlier one).
Timed outages (``spec.outages``) are windows of vehicle time in which the shell
drops everything in this direction (:meth:`Impairment.in_outage`).
"""

from __future__ import annotations

import random
from collections import deque
from typing import Generic, TypeVar

from sim_bridge.config import DirectionImpairment

T = TypeVar("T")


class Impairment(Generic[T]):
    def __init__(self, spec: DirectionImpairment, rng: random.Random) -> None:
        self.spec = spec
        self.rng = rng
        self.queue: deque[tuple[float, T]] = deque()
        self.sent = 0
        self.lost = 0
        self.outage_lost = 0
        self.outages = tuple((o.start_s, o.start_s + o.duration_s) for o in spec.outages)
        self._last_due = float("-inf")

    def in_outage(self, t_vehicle: float) -> bool:
        """True inside an outage window (the caller drops and counts in outage_lost)."""
        return any(a <= t_vehicle < b for a, b in self.outages)

    @property
    def passthrough(self) -> bool:
        s = self.spec
        return s.latency_s == 0.0 and s.jitter_s == 0.0 and s.loss_prob == 0.0

    def push(self, t: float, item: T) -> bool:
        """Queue ``item`` sent at ``t``; False if the link lost it."""
        s = self.spec
        self.sent += 1
        if s.loss_prob > 0.0 and self.rng.random() < s.loss_prob:
            self.lost += 1
            return False
        due = t + s.latency_s + (self.rng.uniform(0.0, s.jitter_s) if s.jitter_s > 0 else 0.0)
        due = max(due, self._last_due)
        self._last_due = due
        self.queue.append((due, item))
        return True

    def pop_due(self, t: float) -> list[T]:
        out = []
        q = self.queue
        while q and q[0][0] <= t:
            out.append(q.popleft()[1])
        return out

    def next_due(self) -> float | None:
        return self.queue[0][0] if self.queue else None
