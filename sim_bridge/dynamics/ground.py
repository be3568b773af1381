"""Ground contact around the plant: a flat rigid ground at z_enu = 0.

The plant (plant.py) knows no ground; :class:`GroundedPlant` wraps its step.
After each free-flight step, a vehicle at or below the ground is put back on
it: z = 0, no downward speed, no horizontal sliding (friction), level
attitude with the current yaw kept, no body rates. It lifts off as soon as
the thrust exceeds the weight (the free step then ends above the ground).
"""

from __future__ import annotations

import math
from collections.abc import Sequence

from sim_bridge.dynamics.plant import ZERO_DIST, QuadrotorPlant

GROUND_Z_M = 0.0


class GroundedPlant:
    """Pure: ``step(x, w_cmd, dt, dist) -> (x_next, on_ground)``."""

    def __init__(self, plant: QuadrotorPlant) -> None:
        self.plant = plant

    def landed_state(self, x: Sequence[float], yaw_rad: float = 0.0) -> list[float]:
        """At rest on the ground below ``x``'s position, level, rotors stopped."""
        q = (math.cos(0.5 * yaw_rad), 0.0, 0.0, math.sin(0.5 * yaw_rad))
        w0 = self.plant.params.rotor_speed_min_rad_s
        return [x[0], x[1], GROUND_Z_M, 0.0, 0.0, 0.0, *q, 0.0, 0.0, 0.0, w0, w0, w0, w0]

    def step(
        self,
        x: Sequence[float],
        w_cmd: Sequence[float],
        dt: float,
        dist: Sequence[float] = ZERO_DIST,
    ) -> tuple[list[float], bool]:
        out = self.plant.step(x, w_cmd, dt, dist)
        if out[2] > GROUND_Z_M:
            return out, False
        qw, qx, qy, qz = out[6], out[7], out[8], out[9]
        yaw = math.atan2(2.0 * (qw * qz + qx * qy), 1.0 - 2.0 * (qy * qy + qz * qz))
        out[2] = GROUND_Z_M
        out[3] = out[4] = 0.0
        out[5] = max(out[5], 0.0)
        out[6], out[7], out[8], out[9] = math.cos(0.5 * yaw), 0.0, 0.0, math.sin(0.5 * yaw)
        out[10] = out[11] = out[12] = 0.0
        return out, out[5] <= 0.0
