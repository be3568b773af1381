"""Strict YAML -> frozen dataclass loading.

Every configuration file of the project is loaded through :func:`load_config`.
A schema is a frozen dataclass whose fields carry their constraints in
``field(metadata=...)`` (see :func:`spec`). Loading rejects, with an error that
names the file and the dotted key:

- an unknown key, a missing key (fields without a default),
- a wrong type (``bool`` is never accepted as a number, an ``int`` is accepted
  where a ``float`` is expected),
- a value outside its documented range or choices, and non-finite numbers.

Supported field types: ``float``, ``int``, ``bool``, ``str``, ``X | None``,
nested schema dataclasses, ``tuple[Schema, ...]`` (a YAML list of mappings) and
``tuple[float, ...]`` (a YAML list of numbers).
"""

from __future__ import annotations

import dataclasses
import importlib.resources
import math
import types
import typing
from collections.abc import Mapping
from pathlib import Path
from typing import Any, TypeVar

import yaml

T = TypeVar("T")


SHIPPED_PACKAGE = "quadcore.configs"  # configs/ inside an installed wheel (pyproject.toml)
SHIPPED_PREFIX = "configs"  # a relative path starting here may name a shipped config
_PACKAGES_ROOT = Path(__file__).resolve().parent.parent


def shipped_configs_dir() -> Path:
    """The folder of the configs the project ships (the repository's ``configs/``).

    In a source checkout (tests, ``python -m`` from the repository, the editable
    install) it is the checkout's own ``configs/`` beside these packages, so each
    worktree reads its own files; in an installed wheel it is the package data
    ``quadcore.configs`` (pyproject.toml maps ``configs/`` there), found with
    importlib.resources. A checkout is recognised by its pyproject.toml."""
    if (_PACKAGES_ROOT / "pyproject.toml").is_file() and (_PACKAGES_ROOT / "configs").is_dir():
        return _PACKAGES_ROOT / "configs"
    try:
        root = importlib.resources.files(SHIPPED_PACKAGE)
    except ModuleNotFoundError as exc:
        raise ConfigError(
            f"the shipped configs ({SHIPPED_PACKAGE}) are not installed: reinstall the package"
        ) from exc
    if not isinstance(root, Path):  # e.g. a zipped install: the vehicle child needs real files
        raise ConfigError(f"the shipped configs are not plain files on disk ({root})")
    return root


def shipped_config(name: str | Path) -> Path:
    """A shipped config by its path under ``configs/``, e.g. ``vehicle/px4_quad_x.yaml``."""
    return shipped_configs_dir() / name


def resolve_path(path: str | Path) -> Path:
    """The absolute path a config path (from the command line or a config file) names.

    1. An absolute path, or a relative one that exists from the current working
       directory, is the user's own file (so a copy edited in ``./configs/`` wins).
    2. Otherwise a relative path under ``configs/`` (``configs/vehicle/px4_quad_x.yaml``)
       names the shipped config of that name (:func:`shipped_configs_dir`): this is
       how the defaults, which are written that way, work from any folder.
    3. Anything else stays the user's path relative to the working directory, so
       reading it fails with an error that names it.

    The result is absolute: it means the same file to a child process with
    another working directory (the bundled vehicle)."""
    p = Path(path)
    if p.is_absolute() or p.exists():
        return p.absolute()
    if len(p.parts) > 1 and p.parts[0] == SHIPPED_PREFIX:
        return shipped_config(Path(*p.parts[1:]))
    return p.absolute()


class ConfigError(ValueError):
    """A configuration file is malformed; the message names file and key."""


def spec(
    *,
    min: float | None = None,
    max: float | None = None,
    min_exclusive: bool = False,
    choices: tuple[str, ...] | None = None,
    length: int | None = None,
    doc: str = "",
    default: Any = dataclasses.MISSING,
) -> Any:
    """A dataclass field with range/choice constraints for :func:`load_config`."""
    meta = {
        "min": min,
        "max": max,
        "min_exclusive": min_exclusive,
        "choices": choices,
        "length": length,
        "doc": doc,
    }
    if default is dataclasses.MISSING:
        return dataclasses.field(metadata=meta)
    return dataclasses.field(default=default, metadata=meta)


# ranges more than one schema uses, declared once: spec(**PORT, doc=...)
PORT = {"min": 1, "max": 65535}  # a UDP or TCP port
PORT_OR_ZERO = {"min": 0, "max": 65535}  # 0: pick a free one, or off
MAVLINK_ID = {"min": 1, "max": 255}  # a MAVLink system or component id


def must_be_below(obj: object, lo: str, hi: str) -> str | None:
    """The cross-key check ``lo < hi`` of a schema's ``validate()``: None, or the
    message (the loader adds file and section)."""
    return None if getattr(obj, lo) < getattr(obj, hi) else f"{lo} must be below {hi}"


def field_range(schema: type, name: str) -> tuple[float | None, float | None]:
    """The (min, max) the :func:`spec` of ``schema.name`` declares: the one place a
    range is written, for the tables and checks that must agree with the config (a
    PX4 parameter that sets the same value, a command-line type)."""
    meta = next(f for f in dataclasses.fields(schema) if f.name == name).metadata
    return meta["min"], meta["max"]


# libyaml's parser when PyYAML has it (a tenth of the pure-Python parser's time: every
# process start reads 3-4 files), with the same safe constructor: the same objects
SAFE_LOADER = getattr(yaml, "CSafeLoader", yaml.SafeLoader)


def load_yaml(path: str | Path) -> Any:
    """Parse a YAML file; syntax errors become ConfigError naming the file."""
    path = Path(path)
    try:
        text = path.read_text()
    except OSError as exc:
        raise ConfigError(f"{path}: cannot read config file ({exc.strerror})") from exc
    try:
        return yaml.load(text, Loader=SAFE_LOADER)
    except yaml.YAMLError as exc:
        raise ConfigError(f"{path}: malformed YAML: {exc}") from exc


def load_config(path: str | Path, schema: type[T], overrides: Mapping[str, Any] | None = None) -> T:
    """Load ``path`` strictly into ``schema``; ``overrides`` replace top-level keys."""
    data = load_yaml(path)
    if overrides:
        if not isinstance(data, dict):
            data = {}
        data = {**data, **overrides}
    return from_mapping(data, schema, source=str(path))


def from_mapping(data: Any, schema: type[T], source: str = "<config>", prefix: str = "") -> T:
    """Build ``schema`` from a parsed mapping, with the same checks as load_config."""
    where = f"{source}: {prefix[:-1]}" if prefix else source
    if not isinstance(data, Mapping):
        raise ConfigError(f"{where}: expected a mapping, got {type(data).__name__}")
    hints = typing.get_type_hints(schema)
    fields = {f.name: f for f in dataclasses.fields(schema)}
    unknown = sorted(set(data) - set(fields))
    if unknown:
        raise ConfigError(
            f"{source}: unknown key '{prefix}{unknown[0]}' (allowed: {', '.join(sorted(fields))})"
        )
    values = {}
    for name, f in fields.items():
        key = prefix + name
        if name not in data:
            if f.default is dataclasses.MISSING and f.default_factory is dataclasses.MISSING:
                raise ConfigError(f"{source}: missing key '{key}'")
            continue
        values[name] = _convert(data[name], hints[name], f.metadata, source, key)
    obj = schema(**values)
    check = getattr(obj, "validate", None)
    if check is not None:
        problem = check()
        if problem:
            raise ConfigError(f"{where}: {problem}")
    return obj


def _convert(value: Any, tp: Any, meta: Mapping[str, Any], source: str, key: str) -> Any:
    origin = typing.get_origin(tp)
    if origin in (typing.Union, types.UnionType):
        args = [a for a in typing.get_args(tp) if a is not type(None)]
        if value is None:
            return None
        return _convert(value, args[0], meta, source, key)
    if dataclasses.is_dataclass(tp):
        return from_mapping(value, tp, source, key + ".")
    if origin is tuple:
        return _convert_tuple(value, tp, meta, source, key)
    if tp is bool:
        if not isinstance(value, bool):
            raise ConfigError(f"{source}: key '{key}' must be true or false, got {value!r}")
        return value
    if tp in (float, int):
        return _convert_number(value, tp, meta, source, key)
    if tp is str:
        return _convert_str(value, meta, source, key)
    raise TypeError(f"unsupported config field type {tp!r} for {key}")  # schema bug


def _convert_tuple(value: Any, tp: Any, meta: Mapping[str, Any], source: str, key: str) -> tuple:
    (item_tp, _ellipsis) = typing.get_args(tp)
    if not isinstance(value, list):
        raise ConfigError(f"{source}: key '{key}' must be a list, got {type(value).__name__}")
    if meta.get("length") is not None and len(value) != meta["length"]:
        raise ConfigError(f"{source}: key '{key}' must have {meta['length']} entries")
    return tuple(_convert(v, item_tp, meta, source, f"{key}[{i}]") for i, v in enumerate(value))


def _convert_number(value: Any, tp: type, meta: Mapping[str, Any], source: str, key: str) -> Any:
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise ConfigError(
            f"{source}: key '{key}' must be a number, got {type(value).__name__} {value!r}"
        )
    if tp is int and not isinstance(value, int):
        raise ConfigError(f"{source}: key '{key}' must be an integer, got {value!r}")
    if not math.isfinite(value):
        raise ConfigError(f"{source}: key '{key}' must be finite, got {value!r}")
    _check_range(float(value), meta, source, key)
    return tp(value)


def _convert_str(value: Any, meta: Mapping[str, Any], source: str, key: str) -> str:
    if not isinstance(value, str):
        raise ConfigError(f"{source}: key '{key}' must be a string, got {value!r}")
    choices = meta.get("choices")
    if choices and value not in choices:
        raise ConfigError(
            f"{source}: key '{key}' must be one of {', '.join(choices)}, got {value!r}"
        )
    return value


def _check_range(value: float, meta: Mapping[str, Any], source: str, key: str) -> None:
    lo, hi = meta.get("min"), meta.get("max")
    if lo is not None:
        if meta.get("min_exclusive") and not value > lo:
            raise ConfigError(f"{source}: key '{key}' must be > {lo}, got {value}")
        if value < lo:
            raise ConfigError(f"{source}: key '{key}' must be >= {lo}, got {value}")
    if hi is not None and value > hi:
        raise ConfigError(f"{source}: key '{key}' must be <= {hi}, got {value}")


def to_dict(obj: Any) -> Any:
    """A config dataclass as plain YAML-able data (for resolved-config dumps)."""
    if dataclasses.is_dataclass(obj):
        return {f.name: to_dict(getattr(obj, f.name)) for f in dataclasses.fields(obj)}
    if isinstance(obj, tuple):
        return [to_dict(v) for v in obj]
    return obj
