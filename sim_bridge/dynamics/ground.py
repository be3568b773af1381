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

from sim_bridge.dynamics.plant import (
    OMEGA,
    POS,
    QUAT,
    VX,
    VY,
    VZ,
    ZERO_DIST,
    QuadrotorPlant,
    Z,
    make_state,
)

GROUND_Z_M = 0.0


class GroundedPlant:
    """Pure: ``step(x, w_cmd, dt, dist) -> (x_next, on_ground)``."""

    def __init__(self, plant: QuadrotorPlant) -> None:
        self.plant = plant

    def landed_state(self, x: Sequence[float], yaw_rad: float = 0.0) -> list[float]:
        """At rest on the ground below ``x``'s position, level, rotors stopped."""
        east, north, _up = x[POS]
        w0 = self.plant.params.rotor_speed_min_rad_s
        return make_state((east, north, GROUND_Z_M), (0.0, 0.0, 0.0), _level(yaw_rad),
                          (0.0, 0.0, 0.0), (w0,) * 4)  # fmt: skip

    def step(
        self,
        x: Sequence[float],
        w_cmd: Sequence[float],
        dt: float,
        dist: Sequence[float] = ZERO_DIST,
    ) -> tuple[list[float], bool]:
        out = self.plant.step(x, w_cmd, dt, dist)
        if out[Z] > GROUND_Z_M:
            return out, False
        qw, qx, qy, qz = out[QUAT]
        yaw = math.atan2(2.0 * (qw * qz + qx * qy), 1.0 - 2.0 * (qy * qy + qz * qz))
        out[Z] = GROUND_Z_M
        out[VX] = out[VY] = 0.0
        out[VZ] = max(out[VZ], 0.0)
        out[QUAT] = _level(yaw)
        out[OMEGA] = (0.0, 0.0, 0.0)
        return out, out[VZ] <= 0.0


def _level(yaw_rad: float) -> tuple[float, float, float, float]:
    """q_enu_flu of a level attitude with this yaw."""
    return (math.cos(0.5 * yaw_rad), 0.0, 0.0, math.sin(0.5 * yaw_rad))
