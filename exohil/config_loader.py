"""Build frozen dataclasses from ``yaml.safe_load`` output, with errors naming the dotted key.

Why hand-written: the whole job is ~100 lines over the stdlib ``dataclasses``/``typing``
introspection; pulling in pydantic would add a compiled dependency to a lab PC's daemon for
less control over the error text (we want exactly ``dotted.key: what is wrong``).

Supported field types: ``bool``, ``int``, ``float``, ``str``, ``Literal[...]``, ``X | None``,
fixed-length ``tuple[float, float]`` / ``tuple[float, float, float]``, variable
``tuple[X, ...]``, nested dataclasses and ``Mapping[str, object]`` (a section kept as written,
a mapping or empty, which another package validates). Dataclasses validate their own values
in ``__post_init__`` by raising :class:`ConfigError` with the field name; this module prefixes
it with the path.
"""

import dataclasses
import math
import re
import reprlib
import types
import typing
from collections.abc import Mapping
from typing import Any, TypeVar

from exohil.errors import ConfigError

T = TypeVar("T")

INT64_MAX = (1 << 63) - 1
"""Largest integer a config accepts (any count, id or seed fits in 64 bits; larger ones
overflow float arithmetic)."""

_IDENTIFIER = re.compile(r"[A-Za-z_][A-Za-z0-9_]*\Z")
_REPR = reprlib.Repr()
_REPR.maxstring = _REPR.maxother = _REPR.maxlong = 40
_REPR.maxlist = _REPR.maxtuple = _REPR.maxdict = _REPR.maxset = 4
_REPR.maxlevel = 2


def show(value: object) -> str:
    """A short one-line repr of a config value for an error message (long values elided)."""
    return _REPR.repr(value)


def show_path(path: object) -> str:
    """A file name for an error message: as it is, or its repr if it holds a line break or
    another unprintable character (so the message stays one line)."""
    text = str(path)
    return text if text.isprintable() else repr(text)


def build(cls: type[T], data: object, path: str = "") -> T:
    """Build dataclass ``cls`` from a mapping, checking keys and types recursively.

    Args:
        cls: A dataclass type whose fields carry type annotations.
        data: The mapping read from YAML (``None`` means "all defaults").
        path: Dotted path of ``data`` within the whole file, for error messages.

    Raises:
        ConfigError: unknown key, missing required key, wrong type, NaN/Inf, an integer beyond
            64 bits, or a value rejected by the dataclass's own validation (or overflowing
            it); ``key`` is the dotted path.
    """
    if data is None:
        data = {}
    if not isinstance(data, Mapping):
        raise ConfigError(path, f"expected a mapping, got {type(data).__name__}")
    hints = typing.get_type_hints(cls)
    fields = {f.name: f for f in dataclasses.fields(cls) if f.init}  # type: ignore[arg-type]
    unknown = sorted((k for k in data if k not in fields), key=str)
    renamed: Mapping[str, str] = getattr(cls, "RENAMED_KEYS", {})
    for name in unknown:
        if name in renamed:
            raise ConfigError(
                _join(path, name),
                f"no longer read: use {_join(path, renamed[name])} (elapsed time, s) instead",
            )
    if unknown:
        known = ", ".join(sorted(fields))
        raise ConfigError(_join(path, unknown[0]), f"unknown key (known keys: {known})")
    kwargs: dict[str, Any] = {}
    for name, field in fields.items():
        key = _join(path, name)
        if name in data:
            kwargs[name] = _convert(hints[name], data[name], key)
        elif field.default is dataclasses.MISSING and field.default_factory is dataclasses.MISSING:
            raise ConfigError(key, "required key is missing")
    try:
        return cls(**kwargs)
    except ConfigError as exc:
        raise exc.under(path) if path else exc from None
    except ArithmeticError as exc:  # a validation computing with absurd (finite) values
        raise ConfigError(path, f"values too large to compute with ({exc})") from exc


def _join(path: str, name: object) -> str:
    """``path.name``; a name that is no identifier (YAML allows any key) as ``path[repr]``."""
    if isinstance(name, str) and _IDENTIFIER.match(name):
        return f"{path}.{name}" if path else name
    return f"{path}[{show(name)}]"


def _convert(tp: Any, value: object, key: str) -> Any:
    origin = typing.get_origin(tp)
    args = typing.get_args(tp)
    if origin in (typing.Union, types.UnionType):
        if value is None and type(None) in args:
            return None
        (inner,) = [a for a in args if a is not type(None)]
        return _convert(inner, value, key)
    if origin is typing.Literal:
        if value not in args:
            choices = ", ".join(repr(a) for a in args)
            raise ConfigError(key, f"must be one of {choices}, got {show(value)}")
        return value
    if origin is Mapping:
        if value is None:
            return {}
        if not isinstance(value, Mapping):
            raise ConfigError(key, f"expected a mapping, got {type(value).__name__}")
        return dict(value)
    if origin is tuple:
        if not isinstance(value, list | tuple):
            raise ConfigError(key, f"expected a list, got {type(value).__name__}")
        if len(args) == 2 and args[1] is Ellipsis:
            return tuple(_convert(args[0], v, f"{key}[{i}]") for i, v in enumerate(value))
        if len(value) != len(args):
            raise ConfigError(key, f"expected a list of {len(args)} values, got {len(value)}")
        return tuple(
            _convert(a, v, f"{key}[{i}]") for i, (a, v) in enumerate(zip(args, value, strict=True))
        )
    if dataclasses.is_dataclass(tp) and isinstance(tp, type):
        return build(tp, value, key)
    if tp is bool:
        if not isinstance(value, bool):
            raise ConfigError(key, f"expected true/false, got {show(value)}")
        return value
    if tp is int:
        if isinstance(value, bool) or not isinstance(value, int):
            raise ConfigError(key, f"expected an integer, got {show(value)}")
        if abs(value) > INT64_MAX:
            raise ConfigError(key, f"must fit in 64 bits, got {show(value)}")
        return value
    if tp is float:
        if isinstance(value, bool) or not isinstance(value, int | float):
            raise ConfigError(key, f"expected a number, got {show(value)}")
        try:
            number = float(value)
        except OverflowError:
            raise ConfigError(key, f"must be finite, got {show(value)}") from None
        if not math.isfinite(number):
            raise ConfigError(key, f"must be finite, got {show(value)}")
        return number
    if tp is str:
        if not isinstance(value, str):
            raise ConfigError(key, f"expected a string, got {show(value)}")
        return value
    raise TypeError(f"config_loader: unsupported field type {tp!r} at {key}")


def check_positive(name: str, value: float) -> None:
    """Raise ConfigError(name) unless ``value > 0``."""
    if not value > 0:
        raise ConfigError(name, f"must be > 0, got {value!r}")


def check_non_negative(name: str, value: float) -> None:
    """Raise ConfigError(name) unless ``value >= 0``."""
    if not value >= 0:
        raise ConfigError(name, f"must be >= 0, got {value!r}")


def check_all_positive(name: str, values: tuple[float, ...]) -> None:
    """Raise ConfigError(name[i]) for the first element that is not ``> 0``."""
    for i, v in enumerate(values):
        check_positive(f"{name}[{i}]", v)


def check_all_non_negative(name: str, values: tuple[float, ...]) -> None:
    """Raise ConfigError(name[i]) for the first element that is not ``>= 0``."""
    for i, v in enumerate(values):
        check_non_negative(f"{name}[{i}]", v)
