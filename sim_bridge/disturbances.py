"""Disturbance profiles of a scenario, evaluated on the physics clock.

``Disturbances.sample(t)`` returns the 6-vector the plant adds:
(a_x, a_y, a_z) [m/s^2] world ENU and (tau_x, tau_y, tau_z) [N m] body FLU.
Profiles add up. The Gauss-Markov profile draws from the injected generator,
so a run is reproducible for a given seed; call ``sample`` at non-decreasing
times (the physics loop does).

``sample`` runs once per physics step, so what does not depend on t is
prepared once in ``__init__``. When every profile is constant or a step (or
there is none), the sum only changes at a profile's start or end: the last
sum is kept with the interval between those times that contains t, and
returned as is while t stays in it.
"""

from __future__ import annotations

import bisect
import math
import random
from collections.abc import Sequence

from quadcore.scenario import DisturbanceSpec

_CONSTANT, _SINE, _GAUSS_MARKOV = 0, 1, 2  # constant and step are the same profile
_KINDS = {"constant": _CONSTANT, "step": _CONSTANT, "sine": _SINE, "gauss_markov": _GAUSS_MARKOV}


class Disturbances:
    def __init__(self, specs: Sequence[DisturbanceSpec], rng: random.Random) -> None:
        self.specs = tuple(specs)
        self._rng = rng
        self._gm_state = [[0.0] * 6 for _ in self.specs]
        self._t_last = 0.0
        # per profile: (kind, start, end or None, 6-vector, its non-zero indices,
        # 2 pi f, phase, correlation time, Gauss-Markov state)
        self._profiles = []
        for spec, gm in zip(self.specs, self._gm_state, strict=True):
            kind = _KINDS[spec.kind]
            vec = (*spec.accel_m_s2, *spec.torque_N_m)
            if kind == _CONSTANT:
                vec = tuple(1.0 * v for v in vec)  # the profile's value: 1.0 x vector
            self._profiles.append(
                (
                    kind,
                    spec.start_s,
                    spec.end_s,
                    vec,
                    tuple(i for i in range(6) if vec[i]),
                    2.0 * math.pi * spec.frequency_hz,
                    spec.phase_rad,
                    spec.correlation_time_s,
                    gm,
                )
            )
        # piecewise constant (no sine, no Gauss-Markov): the start and end times
        # where the sum can change, and the cached sum on [_lo, _hi) (empty here)
        times = [p[1] for p in self._profiles] + [p[2] for p in self._profiles if p[2] is not None]
        piecewise = all(p[0] == _CONSTANT for p in self._profiles)
        self._breaks = sorted(times) if piecewise and all(map(math.isfinite, times)) else None
        self._lo, self._hi = math.inf, -math.inf
        self._out: tuple[float, ...] = (0.0,) * 6

    def sample(self, t: float) -> tuple[float, ...]:
        if self._lo <= t < self._hi:  # piecewise constant, no start or end crossed
            self._t_last = t
            return self._out
        dt = t - self._t_last
        if dt < 0.0:
            dt = 0.0
        self._t_last = t
        o0 = o1 = o2 = o3 = o4 = o5 = 0.0
        for kind, start, end, vec, nonzero, two_pi_f, phase, tau, gm in self._profiles:
            active = t >= start and (end is None or t < end)
            if kind == _GAUSS_MARKOV:
                # x_k+1 = a x_k + sigma sqrt(1 - a^2) n_k: stationary std = sigma
                a = math.exp(-dt / tau)
                k = math.sqrt(max(1.0 - a * a, 0.0))
                gauss = self._rng.gauss
                for i in nonzero:
                    gm[i] = a * gm[i] + vec[i] * k * gauss(0.0, 1.0)
                if active:
                    o0, o1, o2 = o0 + gm[0], o1 + gm[1], o2 + gm[2]
                    o3, o4, o5 = o3 + gm[3], o4 + gm[4], o5 + gm[5]
                continue
            if not active:
                continue
            v0, v1, v2, v3, v4, v5 = vec
            if kind == _SINE:
                f = math.sin(two_pi_f * (t - start) + phase)
                v0, v1, v2, v3, v4, v5 = f * v0, f * v1, f * v2, f * v3, f * v4, f * v5
            o0, o1, o2, o3, o4, o5 = o0 + v0, o1 + v1, o2 + v2, o3 + v3, o4 + v4, o5 + v5
        out = (o0, o1, o2, o3, o4, o5)
        breaks = self._breaks
        if breaks is not None:  # keep the sum for the interval between breaks around t
            i = bisect.bisect_right(breaks, t)
            lo = breaks[i - 1] if i else -math.inf
            hi = breaks[i] if i < len(breaks) else math.inf
            if lo <= t < hi:  # (not for t = inf or nan)
                self._lo, self._hi, self._out = lo, hi, out
        return out
