"""Finding controllers by name (docs/controllers.md "Discovery").

``--controller NAME`` resolves, in this order:

1. a built-in (:data:`BUILTINS`: ibs, ibs_cf, se3, px4_cascade);
2. an entry point of the group ``ibs_offboard.controllers`` of an installed
   package (``[project.entry-points."ibs_offboard.controllers"] NAME = "pkg.mod:Class"``);
3. ``pkg.module:Class``, imported directly (the current folder is importable).

Every failure is a :class:`ControllerError` (a ConfigError: exit 2) that says
which of the three was tried and why it failed: an unknown name (with the names
known), an import error (the module and the exception), a missing attribute, or a
class that breaks the protocol (:func:`~offboard.controllers.protocol.protocol_problem`).
"""

from __future__ import annotations

import importlib
import sys
import traceback
from pathlib import Path
from typing import NamedTuple

from offboard.controllers.ibs import IBSController
from offboard.controllers.ibs_cf import IBSCFController
from offboard.controllers.protocol import protocol_problem
from offboard.controllers.px4_cascade import PX4CascadeController
from offboard.controllers.se3 import SE3Controller
from quadcore.airframe import VehicleParams
from quadcore.config import ConfigError, from_mapping, load_config, load_yaml, resolve_path

ENTRY_POINT_GROUP = "ibs_offboard.controllers"
BUILTINS: dict[str, type] = {
    c.name: c for c in (IBSController, IBSCFController, SE3Controller, PX4CascadeController)
}


class ControllerError(ConfigError):
    """A controller could not be found, imported or accepted (exit 2)."""


class Found(NamedTuple):
    """A controller known by name: where it comes from, and its class or the problem."""

    name: str
    source: str  # "built-in", "entry point pkg.mod:Class (dist x.y)"
    cls: type | None
    problem: str | None


def _entry_points() -> dict:
    """name -> importlib.metadata.EntryPoint (imported here: ~0.1 s that a built-in
    controller's start-up does not pay)."""
    import importlib.metadata

    return {ep.name: ep for ep in importlib.metadata.entry_points(group=ENTRY_POINT_GROUP)}


def _checked(cls: object, what: str) -> type:
    problem = protocol_problem(cls)
    if problem is not None:
        raise ControllerError(f"controller {what} breaks the controller protocol: {problem}")
    return cls  # type: ignore[return-value]


def _import_spec(spec: str, what: str) -> object:
    """``pkg.module:Class`` -> the attribute (ControllerError naming what failed)."""
    module_name, _, attr = spec.partition(":")
    if not module_name or not attr:
        raise ControllerError(f"controller {what}: expected 'pkg.module:Class', got {spec!r}")
    if "" not in sys.path and str(Path.cwd()) not in sys.path:  # python -P, console script
        sys.path.append(str(Path.cwd()))
    try:
        module = importlib.import_module(module_name)
    except Exception as exc:  # anything the import runs may raise
        last = traceback.format_exception_only(exc)[-1].strip()
        raise ControllerError(
            f"controller {what}: importing module '{module_name}' failed: {last}"
        ) from exc
    obj = module
    for part in attr.split("."):
        if not hasattr(obj, part):
            raise ControllerError(f"controller {what}: module '{module_name}' has no '{attr}'")
        obj = getattr(obj, part)
    return obj


def find_controller(name: str) -> type:
    """The controller class ``name`` names (module docstring), checked against the
    protocol; ControllerError otherwise."""
    if name in BUILTINS:
        return BUILTINS[name]
    eps = _entry_points()
    if name in eps:
        ep = eps[name]
        return _checked(_import_spec(ep.value, f"'{name}' (entry point {ep.value})"), f"'{name}'")
    if ":" in name:
        return _checked(_import_spec(name, f"'{name}'"), f"'{name}'")
    known = ", ".join([*BUILTINS, *sorted(eps)])
    raise ControllerError(
        f"unknown controller '{name}': not a built-in, not an entry point of "
        f"'{ENTRY_POINT_GROUP}', not 'pkg.module:Class' (known: {known})"
    )


def available_controllers() -> list[Found]:
    """Every built-in and every installed entry point, loaded (a broken one is listed
    with its problem, never raised)."""
    found = [Found(n, "built-in", c, None) for n, c in BUILTINS.items()]
    for name, ep in sorted(_entry_points().items()):
        dist = f" ({ep.dist.name} {ep.dist.version})" if ep.dist else ""
        src = f"entry point {ep.value}{dist}"
        try:
            found.append(Found(name, src, find_controller(name), None))
        except ControllerError as exc:
            found.append(Found(name, src, None, str(exc)))
    return found


def format_controller_list(found: list[Found]) -> str:
    """The table ``offboard --list-controllers`` prints."""
    lines = ["controller      output levels                          source"]
    for f in found:
        levels = ", ".join(f.cls.output_levels) if f.cls is not None else f"BROKEN: {f.problem}"
        lines.append(f"{f.name:15s} {levels:38s} {f.source}")
    return "\n".join(lines)


def load_params(cls: type, path: str | Path | None) -> object:
    """``cls.Params`` from ``path`` (default: ``cls.default_config``; None there: all
    the schema's defaults), loaded strictly (ConfigError naming file and key)."""
    path = path if path is not None else cls.default_config
    if path is None:
        return from_mapping({}, cls.Params, source=f"<{cls.name} defaults>")
    return load_config(resolve_path(path), cls.Params)


def params_path(cls: type, path: str | Path | None) -> Path | None:
    """The YAML :func:`load_params` reads (None: the schema's defaults)."""
    path = path if path is not None else cls.default_config
    return None if path is None else resolve_path(path)


def controller_class_for(params: object) -> type:
    """The class a loaded parameter object belongs to: by its ``kind`` field (the
    built-ins' files carry one), else the built-in whose Params it is."""
    kind = getattr(params, "kind", None)
    if isinstance(kind, str) and kind:
        return find_controller(kind)
    for cls in BUILTINS.values():
        if type(params) is cls.Params:
            return cls
    raise ControllerError(f"no controller for parameters of type {type(params).__name__}")


def make_controller(vehicle: VehicleParams, params: object, cls: type | None = None):
    """The controller (``cls``, default :func:`controller_class_for`) on the nominal
    ``vehicle``."""
    return (cls or controller_class_for(params))(vehicle, params)


def load_controller_params(path: str | Path) -> object:
    """A controller YAML whose ``kind`` names its controller (the built-ins' files),
    loaded with that controller's schema."""
    path = resolve_path(path)
    data = load_yaml(path)
    kind = data.get("kind") if isinstance(data, dict) else None
    if not isinstance(kind, str):
        raise ConfigError(f"{path}: missing key 'kind' (the controller the file is for)")
    try:
        cls = find_controller(kind)
    except ControllerError as exc:
        raise ControllerError(f"{path}: key 'kind': {exc}") from None
    return load_config(path, cls.Params)
