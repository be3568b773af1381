"""Disturbance profiles of a scenario, evaluated on the physics clock.

``Disturbances.sample(t)`` returns the 6-vector the plant adds:
(a_x, a_y, a_z) [m/s^2] world ENU and (tau_x, tau_y, tau_z) [N m] body FLU.
Profiles add up. The Gauss-Markov profile draws from the injected generator,
so a run is reproducible for a given seed; call ``sample`` at non-decreasing
times (the physics loop does).
"""

from __future__ import annotations

import math
import random
from collections.abc import Sequence

from quadcore.scenario import DisturbanceSpec


class Disturbances:
    def __init__(self, specs: Sequence[DisturbanceSpec], rng: random.Random) -> None:
        self.specs = tuple(specs)
        self._rng = rng
        self._gm_state = [[0.0] * 6 for _ in self.specs]
        self._t_last = 0.0

    def sample(self, t: float) -> tuple[float, ...]:
        dt = max(t - self._t_last, 0.0)
        self._t_last = t
        out = [0.0] * 6
        for spec, gm in zip(self.specs, self._gm_state, strict=True):
            vec = (*spec.accel_m_s2, *spec.torque_N_m)
            active = t >= spec.start_s and (spec.end_s is None or t < spec.end_s)
            if spec.kind == "gauss_markov":
                # x_k+1 = a x_k + sigma sqrt(1 - a^2) n_k: stationary std = sigma
                a = math.exp(-dt / spec.correlation_time_s)
                k = math.sqrt(max(1.0 - a * a, 0.0))
                for i in range(6):
                    if vec[i]:
                        gm[i] = a * gm[i] + vec[i] * k * self._rng.gauss(0.0, 1.0)
                if active:
                    out = [o + g for o, g in zip(out, gm, strict=True)]
                continue
            if not active:
                continue
            if spec.kind == "sine":
                f = math.sin(
                    2.0 * math.pi * spec.frequency_hz * (t - spec.start_s) + spec.phase_rad
                )
            else:  # constant, step
                f = 1.0
            out = [o + f * v for o, v in zip(out, vec, strict=True)]
        return tuple(out)
