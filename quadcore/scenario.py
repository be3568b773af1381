"""Scenario schema (configs/scenario/*.yaml): the reference to fly, the
disturbances the vehicle feels, the start condition and the loop rates.

It is pure data shared by both processes: ``offboard`` builds the reference
from it (offboard/reference), ``sim_bridge`` the disturbances
(sim_bridge/disturbances.py) and the initial state. All positions are world
ENU (z up), as in the paper.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from quadcore.config import ConfigError, load_config, spec

DISTURBANCE_KINDS = ("constant", "step", "sine", "gauss_markov")
REFERENCE_KINDS = ("helix", "hover", "point_to_point")


@dataclass(frozen=True)
class HelixSpec:
    """Eq 55: x = x_c + R cos(w t), y = y_c + R sin(w t), z = min-jerk quintic, psi = yaw."""

    radius_m: float = spec(min=0.0)
    angular_rate_rad_s: float = spec(min=-10.0, max=10.0)
    center_enu_m: tuple[float, ...] = spec(length=2)
    z_start_m: float = spec()
    z_end_m: float = spec()
    climb_time_s: float = spec(min=0.0, min_exclusive=True)
    yaw_rad: float = spec(min=-3.1416, max=3.1416)


@dataclass(frozen=True)
class HoverSpec:
    position_enu_m: tuple[float, ...] = spec(length=3)
    yaw_rad: float = spec(min=-3.1416, max=3.1416)


@dataclass(frozen=True)
class PointToPointSpec:
    """A straight leg start -> end along a min-jerk (quintic) time law."""

    start_enu_m: tuple[float, ...] = spec(length=3)
    end_enu_m: tuple[float, ...] = spec(length=3)
    start_time_s: float = spec(min=0.0)
    duration_s: float = spec(min=0.0, min_exclusive=True)
    yaw_rad: float = spec(min=-3.1416, max=3.1416)


@dataclass(frozen=True)
class ReferenceSpec:
    kind: str = spec(choices=REFERENCE_KINDS)
    helix: HelixSpec | None = spec(default=None)
    hover: HoverSpec | None = spec(default=None)
    point_to_point: PointToPointSpec | None = spec(default=None)

    def validate(self) -> str | None:
        if getattr(self, self.kind) is None:
            return f"kind is '{self.kind}' but the '{self.kind}' section is missing"
        return None


@dataclass(frozen=True)
class DisturbanceSpec:
    """One disturbance profile; the disturbances of a scenario add up.

    ``accel_m_s2`` is added to the world-ENU acceleration (eq 1's F_d),
    ``torque_N_m`` to the body-FLU moments. Profiles, for t in [start_s, end_s):
    constant/step: the vectors themselves; sine: vector * sin(2 pi f (t - start) + phase);
    gauss_markov: first-order Gauss-Markov noise with the vectors as standard
    deviations and ``correlation_time_s``, from the scenario's seeded generator.
    """

    kind: str = spec(choices=DISTURBANCE_KINDS)
    accel_m_s2: tuple[float, ...] = spec(length=3, default=(0.0, 0.0, 0.0))
    torque_N_m: tuple[float, ...] = spec(length=3, default=(0.0, 0.0, 0.0))
    start_s: float = spec(min=0.0, default=0.0)
    end_s: float | None = spec(min=0.0, default=None)
    frequency_hz: float = spec(min=0.0, default=0.0)
    phase_rad: float = spec(default=0.0)
    correlation_time_s: float = spec(min=0.0, min_exclusive=True, default=1.0)

    def validate(self) -> str | None:
        if self.end_s is not None and self.end_s <= self.start_s:
            return "end_s must be after start_s"
        if self.kind == "sine" and self.frequency_hz <= 0.0:
            return "a sine disturbance needs frequency_hz > 0"
        return None


@dataclass(frozen=True)
class StartSpec:
    """``hover``: airborne at the reference's start, level, rotors at hover speed
    (the paper's start); ``landed``: at rest on the ground below it, rotors stopped."""

    condition: str = spec(choices=("hover", "landed"))


@dataclass(frozen=True)
class ScenarioSpec:
    duration_s: float = spec(min=0.0, min_exclusive=True)
    physics_rate_hz: float = spec(min=100.0, max=20000.0)
    control_rate_hz: float = spec(min=1.0, max=2000.0)
    seed: int = spec(min=0)
    start: StartSpec = spec()
    reference: ReferenceSpec = spec()
    disturbances: tuple[DisturbanceSpec, ...] = spec(default=())

    def validate(self) -> str | None:
        if self.control_rate_hz > self.physics_rate_hz:
            return "control_rate_hz must not exceed physics_rate_hz"
        return None


def load_scenario(path: str) -> ScenarioSpec:
    return load_config(path, ScenarioSpec)


@dataclass(frozen=True)
class ControlPeriod:
    """A control period integrated in whole physics steps."""

    physics_steps: int  # physics steps per control period
    period_s: float  # physics_steps x (1 / physics rate): the float every loop uses


def control_period(
    physics_rate_hz: float,
    control_rate_hz: float,
    control_key: str = "control_rate_hz",
    source: str | None = None,
) -> ControlPeriod:
    """The one rule for a loop that integrates the plant a control period at a time
    (the in-process loop, lockstep on both sides of the wire, a simulator backend's
    step): the control rate must divide the physics rate into a whole number of
    physics steps. Otherwise the two sides would disagree about time (a 300 Hz
    controller against 1 kHz physics stepped 3 ms per 3.333 ms period), so it is a
    :class:`ConfigError` naming both keys (``source``: the scenario file that holds
    physics_rate_hz) and the nearest rates that work."""
    ratio = physics_rate_hz / control_rate_hz
    n = round(ratio)
    if n < 1 or abs(ratio - n) > 1e-9:
        lo, hi = max(1, math.floor(ratio)), max(1, math.ceil(ratio))
        near = sorted({physics_rate_hz / lo, physics_rate_hz / hi}, reverse=True)
        raise ConfigError(
            f"key '{control_key}' ({control_rate_hz:g} Hz) must divide key 'physics_rate_hz'"
            f"{f' of {source}' if source else ''} ({physics_rate_hz:g} Hz) into whole "
            f"physics steps (ratio {ratio:.4g}); the "
            f"nearest rates that do: {' or '.join(f'{r:.12g} Hz' for r in near)}"
        )
    return ControlPeriod(n, n * (1.0 / physics_rate_hz))
