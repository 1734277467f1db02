"""Strict YAML-to-dataclass loading: unknown or mistyped keys are errors that name the key and file.

Every component owns a frozen dataclass with defaults and units; this module only turns a nested
mapping into those dataclasses. It imports nothing heavy, so the adapter can use it too.
"""

from __future__ import annotations

import dataclasses
import pathlib
import types
import typing
from typing import Any, TypeVar

import yaml

T = TypeVar("T")


class ConfigError(ValueError):
    """A configuration file or mapping does not match its dataclass."""


def load_yaml(cls: type[T], path: str | pathlib.Path) -> T:
    """Load ``path`` into dataclass ``cls``; raise ConfigError naming the key and file on mismatch."""
    return from_mapping(cls, read_yaml_mapping(path), source=str(path))


def read_yaml_mapping(path: str | pathlib.Path, kind: str = "config file",
                      known_keys: frozenset[str] | None = None) -> dict[str, Any]:
    """The top-level mapping of a YAML file, or ConfigError naming the file and what is wrong.

    With ``known_keys``, a top-level key outside them is an error that lists the valid ones.
    """
    path = pathlib.Path(path)
    if not path.is_file():
        raise ConfigError(f"{path}: {kind} not found")
    try:
        data = yaml.safe_load(path.read_text()) or {}
    except yaml.YAMLError as error:
        raise ConfigError(f"{path}: not valid YAML: {error}") from error
    if not isinstance(data, dict):
        raise ConfigError(f"{path}: a {kind} must hold a mapping of keys, got {type(data).__name__}")
    unknown = sorted(set(data) - known_keys) if known_keys is not None else []
    if unknown:
        raise ConfigError(f"{path}: unknown key '{unknown[0]}'; valid keys are: {', '.join(sorted(known_keys))}")
    return data


def from_mapping(cls: type[T], raw: Any, source: str = "<mapping>", prefix: str = "") -> T:
    """Build dataclass ``cls`` from a nested mapping, checking every key and type."""
    if not isinstance(raw, dict):
        raise ConfigError(f"{source}: '{prefix or cls.__name__}' must be a mapping, got {type(raw).__name__}")
    hints = typing.get_type_hints(cls)
    fields = {field.name: field for field in dataclasses.fields(cls)}
    unknown = sorted(set(raw) - set(fields))
    if unknown:
        where = f"{prefix}." if prefix else ""
        raise ConfigError(
            f"{source}: unknown key '{where}{unknown[0]}' for {cls.__name__}; "
            f"valid keys are: {', '.join(sorted(fields))}"
        )
    values = {
        name: _convert(hints[name], value, source, f"{prefix}.{name}" if prefix else name)
        for name, value in raw.items()
    }
    return cls(**values)


def _convert(hint: Any, value: Any, source: str, key: str) -> Any:
    """Convert one value to the annotated type or raise ConfigError."""
    origin = typing.get_origin(hint)
    if dataclasses.is_dataclass(hint):
        return from_mapping(hint, value, source, key)
    if origin in (typing.Union, types.UnionType):
        options = typing.get_args(hint)
        if value is None and type(None) in options:
            return None
        errors = []
        for option in options:
            if option is type(None):
                continue
            try:
                return _convert(option, value, source, key)
            except ConfigError as error:
                errors.append(str(error))
        raise ConfigError(errors[0] if errors else f"{source}: '{key}' has no valid type")
    if origin is tuple:
        return _convert_tuple(hint, value, source, key)
    if origin is list:
        (item,) = typing.get_args(hint)
        if not isinstance(value, list):
            raise ConfigError(f"{source}: '{key}' must be a list, got {value!r}")
        return [_convert(item, entry, source, f"{key}[{i}]") for i, entry in enumerate(value)]
    if origin is typing.Literal:
        if value not in typing.get_args(hint):
            raise ConfigError(f"{source}: '{key}' must be one of {typing.get_args(hint)}, got {value!r}")
        return value
    return _convert_scalar(hint, value, source, key)


def _convert_tuple(hint: Any, value: Any, source: str, key: str) -> tuple:
    """Convert a YAML list to a fixed-length or variadic tuple."""
    args = typing.get_args(hint)
    if not isinstance(value, (list, tuple)):
        raise ConfigError(f"{source}: '{key}' must be a list, got {value!r}")
    if len(args) == 2 and args[1] is Ellipsis:
        return tuple(_convert(args[0], v, source, f"{key}[{i}]") for i, v in enumerate(value))
    if len(value) != len(args):
        raise ConfigError(f"{source}: '{key}' must have {len(args)} entries, got {len(value)}")
    return tuple(_convert(a, v, source, f"{key}[{i}]") for i, (a, v) in enumerate(zip(args, value)))


def _convert_scalar(hint: Any, value: Any, source: str, key: str) -> Any:
    """Check a bool, int, float or str value; ints are accepted where floats are expected."""
    if hint is bool:
        ok = isinstance(value, bool)
    elif hint is int:
        ok = isinstance(value, int) and not isinstance(value, bool)
    elif hint is float:
        ok = isinstance(value, (int, float)) and not isinstance(value, bool)
        value = float(value) if ok else value
    elif hint is str:
        ok = isinstance(value, str)
    else:
        ok = isinstance(value, hint)
    if not ok:
        raise ConfigError(f"{source}: '{key}' must be {getattr(hint, '__name__', hint)}, got {value!r}")
    return value
