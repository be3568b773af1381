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
import math
import types
import typing
from collections.abc import Mapping
from pathlib import Path
from typing import Any, TypeVar

import yaml

T = TypeVar("T")


REPO_ROOT = Path(__file__).resolve().parent.parent


def resolve_path(path: str | Path) -> Path:
    """A config path as given if it exists (or is absolute), else relative to the
    repository, so the shipped defaults work from any working directory."""
    p = Path(path)
    if p.is_absolute() or p.exists():
        return p
    return REPO_ROOT / p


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


def field_range(schema: type, name: str) -> tuple[float | None, float | None]:
    """The (min, max) the :func:`spec` of ``schema.name`` declares: the one place a
    range is written, for the tables and checks that must agree with the config (a
    PX4 parameter that sets the same value, a command-line type)."""
    meta = next(f for f in dataclasses.fields(schema) if f.name == name).metadata
    return meta["min"], meta["max"]


def load_yaml(path: str | Path) -> Any:
    """Parse a YAML file; syntax errors become ConfigError naming the file."""
    path = Path(path)
    try:
        text = path.read_text()
    except OSError as exc:
        raise ConfigError(f"{path}: cannot read config file ({exc.strerror})") from exc
    try:
        return yaml.safe_load(text)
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
        (item_tp, _ellipsis) = typing.get_args(tp)
        if not isinstance(value, list):
            raise ConfigError(f"{source}: key '{key}' must be a list, got {type(value).__name__}")
        if meta.get("length") is not None and len(value) != meta["length"]:
            raise ConfigError(f"{source}: key '{key}' must have {meta['length']} entries")
        return tuple(_convert(v, item_tp, meta, source, f"{key}[{i}]") for i, v in enumerate(value))
    if tp is bool:
        if not isinstance(value, bool):
            raise ConfigError(f"{source}: key '{key}' must be true or false, got {value!r}")
        return value
    if tp in (float, int):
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
    if tp is str:
        if not isinstance(value, str):
            raise ConfigError(f"{source}: key '{key}' must be a string, got {value!r}")
        choices = meta.get("choices")
        if choices and value not in choices:
            raise ConfigError(
                f"{source}: key '{key}' must be one of {', '.join(choices)}, got {value!r}"
            )
        return value
    raise TypeError(f"unsupported config field type {tp!r} for {key}")  # schema bug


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
