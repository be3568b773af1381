"""Controller classes for the plug-in tests (``--controller tests.plugin_fixtures:X``):
one that faults mid-flight, one that breaks the protocol, one with a single level."""

from __future__ import annotations

import math
from dataclasses import dataclass

from offboard.controllers import load_params
from offboard.controllers.common import ControlOutput
from offboard.controllers.se3 import SE3Controller
from quadcore.config import spec


@dataclass(frozen=True)
class FaultParams:
    after_steps: int = spec(default=100, min=0)
    how: str = spec(default="nan", choices=("nan", "raise"))


class FaultAfter:
    """SE(3) that, after ``after_steps`` steps, returns NaN everywhere or raises."""

    name = "fault_after"
    output_levels = ("motors", "thrust_torque", "rates", "attitude")
    Params = FaultParams
    default_config = None

    def __init__(self, vehicle, params: FaultParams) -> None:
        self.p = params
        self.inner = SE3Controller(vehicle, load_params(SE3Controller, None))
        self.steps = 0

    def reset(self) -> None:
        self.inner.reset()

    def prepare(self, dt: float) -> None:
        self.inner.prepare(dt)

    def diag_columns(self) -> list[str]:
        return self.inner.diag_columns()

    def step(self, x, ref, dt):
        self.steps += 1
        if self.steps <= self.p.after_steps:
            return self.inner.step(x, ref, dt)
        if self.p.how == "raise":
            raise RuntimeError("deliberate failure of the test controller")
        n = math.nan
        return ControlOutput((n,) * 4, (n,) * 3, (n,) * 3, (n,) * 4, False, False, {})


class RatesOnly(FaultAfter):
    """Declares the rates level only."""

    name = "rates_only"
    output_levels = ("rates",)


class NoStep:
    """Breaks the protocol: no step()."""

    name = "no_step"
    output_levels = ("motors",)
    Params = FaultParams
    default_config = None

    def __init__(self, vehicle, params) -> None:
        pass

    def reset(self) -> None:
        pass

    def prepare(self, dt: float) -> None:
        pass

    def diag_columns(self) -> list[str]:
        return []


class BadLevels(FaultAfter):
    name = "bad_levels"
    output_levels = ("motors", "warp_drive")
