"""The controller protocol: what every controller offboard flies is (docs/controllers.md).

A controller is a class, built as ``Cls(vehicle, params)`` on the nominal vehicle
(:class:`quadcore.airframe.VehicleParams`) and its parameters (an instance of
``Cls.Params``, loaded strictly from YAML by :func:`quadcore.config.load_config`):

- it receives, once per control period, the state (:class:`VehicleState`: world
  ENU position [m] and velocity [m/s], Z-Y-X Euler angles [rad] of body FLU, body
  rates FLU [rad/s], the signed rotor speed sum [rad/s]), the reference
  (:class:`~offboard.reference.trajectories.RefSample`: position, velocity and
  acceleration ENU, yaw [rad] and yaw rate [rad/s]) and the period dt [s];
- it returns a :class:`ControlOutput`: thrust U1 [N] and body moments U2..U4 [N m
  FLU] (``thrust_torque``), the desired attitude as Z-Y-X Euler angles [rad]
  (``attitude``), the body rates FLU [rad/s] it asks for (``rates``), the rotor
  speeds [rad/s] in airframe order (``motors``: ``Mixer(vehicle).rotor_speeds(U)``
  of quadcore.airframe gives them and whether they saturate), and ``diag``: its
  internal signals, each a 3-vector, under the names of ``diag_columns()``;
- ``output_levels`` names the levels whose fields it fills (U1 is needed by every
  level: the rates and attitude setpoints carry it as collective thrust); a field of
  a level it does not declare may be NaN;
- ``reset()`` clears its internal state (called at the start of each flight phase
  under control); ``prepare(dt)`` precomputes what depends on the period before the
  loop starts (so the first step costs what the others do);
- ``diag_columns()`` names the per-tick log's ``diag_<name>_<i>`` columns.

The tick runner (offboard/tick.py) checks each output on the level flown
(:func:`output_problem`): an exception or a non-finite value ends the flight
(exit 11, CONTROLLER_FAULT) with the hover fallback sent until the vehicle is in
Hold or Land.
"""

from __future__ import annotations

import dataclasses
import math
from typing import ClassVar, Protocol, runtime_checkable

from offboard.controllers.common import ControlOutput, VehicleState
from offboard.reference.trajectories import RefSample
from quadcore.airframe import Mixer, VehicleParams

OUTPUT_LEVELS = ("motors", "thrust_torque", "rates", "attitude")
METHODS = ("reset", "prepare", "step", "diag_columns")


@runtime_checkable
class Controller(Protocol):
    """The interface of a controller class (see the module docstring)."""

    name: ClassVar[str]  # what --controller and the logs call it
    output_levels: ClassVar[tuple[str, ...]]  # the OUTPUT_LEVELS it fills
    Params: ClassVar[type]  # frozen dataclass schema of its YAML (quadcore.config.spec)
    default_config: ClassVar[str | None]  # its YAML when none is given (None: all defaults)

    def __init__(self, vehicle: VehicleParams, params: object) -> None: ...

    def reset(self) -> None: ...

    def prepare(self, dt: float) -> None: ...

    def step(self, x: VehicleState, ref: RefSample, dt: float) -> ControlOutput: ...

    def diag_columns(self) -> list[str]: ...


def protocol_problem(cls: object) -> str | None:
    """Why ``cls`` is not a controller class (None: it is one), checked before flying."""
    if not isinstance(cls, type):
        return f"{cls!r} is not a class"
    missing = [m for m in METHODS if not callable(getattr(cls, m, None))]
    if missing:
        return f"it has no method {', '.join(missing)}"
    name = getattr(cls, "name", None)
    if not isinstance(name, str) or not name:
        return "it has no 'name' (a non-empty str)"
    levels = getattr(cls, "output_levels", None)
    if not isinstance(levels, tuple) or not levels or not set(levels) <= set(OUTPUT_LEVELS):
        return f"'output_levels' must be a non-empty tuple of {OUTPUT_LEVELS}, got {levels!r}"
    params = getattr(cls, "Params", None)
    if not (isinstance(params, type) and dataclasses.is_dataclass(params)):
        return "'Params' must be a dataclass (the schema of its YAML)"
    if not hasattr(cls, "default_config"):
        return "it has no 'default_config' (a YAML path or None)"
    return None


def output_problem(out: object, level: str) -> str | None:
    """Why ``out`` cannot be flown at ``level`` (None: it can)."""
    if not isinstance(out, ControlOutput):
        return f"step() returned {type(out).__name__}, not a ControlOutput"
    try:
        if level == "motors":
            vals = tuple(out.rotor_speeds_rad_s)
        elif level == "thrust_torque":
            vals = tuple(out.U)
        elif level == "rates":
            vals = (out.U[0], *out.rates_cmd_flu)
        else:
            vals = (out.U[0], *out.x1d_rad)
        total = math.fsum(float(v) for v in vals)
    except (TypeError, ValueError, IndexError) as exc:
        return f"step() returned a malformed {level} output ({exc})"
    if not math.isfinite(total):
        return f"step() returned a non-finite {level} output {vals}"
    return None


def hover_output(vehicle: VehicleParams, mixer: Mixer, yaw_rad: float) -> ControlOutput:
    """Level hover at the nominal weight, on every level: what is sent after a
    controller fault until the vehicle is in Hold or Land."""
    U = (vehicle.mass_kg * vehicle.gravity_m_s2, 0.0, 0.0, 0.0)
    w, sat = mixer.rotor_speeds(U)
    return ControlOutput(U, (0.0, 0.0, yaw_rad), (0.0, 0.0, 0.0), w, sat, True, {})


__all__ = [
    "OUTPUT_LEVELS",
    "ControlOutput",
    "Controller",
    "VehicleState",
    "hover_output",
    "output_problem",
    "protocol_problem",
]
