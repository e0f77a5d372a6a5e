"""Validation helpers that turn plain dicts (from ``yaml.safe_load``) into typed values.

Private to :mod:`drives`. Every failure raises :class:`~drives.errors.DriveConfigError` whose
``field`` is the dotted key path (``"drives[1].ranges.position_rad"``), so the caller can prefix
its own path and report exactly which key is wrong.
"""

from __future__ import annotations

import math
from collections.abc import Mapping

from drives.errors import DriveConfigError


def join(path: str, key: str | int) -> str:
    """Return the dotted path of ``key`` below ``path`` (list indices in brackets)."""
    if isinstance(key, int):
        return f"{path}[{key}]"
    return f"{path}.{key}" if path else key


def as_mapping(value: object, path: str) -> Mapping[str, object]:
    """Return ``value`` as a mapping with string keys, or raise naming ``path``."""
    if not isinstance(value, Mapping):
        raise DriveConfigError(path or "<root>", value, "must be a mapping")
    for key in value:
        if not isinstance(key, str):
            raise DriveConfigError(join(path, str(key)), key, "keys must be strings")
    return value


def as_presets(document: object) -> Mapping[str, object]:
    """Return a ``config/motors/*.yaml`` document (preset name → entry); it must not be empty."""
    presets = as_mapping(document, "")
    if not presets:
        raise DriveConfigError("<root>", document, "no presets")
    return presets


def check_text(entry: Mapping[str, object], path: str) -> None:
    """Check a preset entry's ``source`` (required) and ``notes`` (optional) are strings."""
    as_str(entry["source"], join(path, "source"))
    as_str(entry.get("notes", ""), join(path, "notes"))


def check_keys(
    mapping: Mapping[str, object],
    path: str,
    *,
    required: frozenset[str],
    optional: frozenset[str] = frozenset(),
) -> None:
    """Raise on the first unknown or missing key (sorted, so the message is deterministic)."""
    for key in sorted(mapping):
        if key not in required and key not in optional:
            known = ", ".join(sorted(required | optional))
            raise DriveConfigError(join(path, key), mapping[key], f"unknown key; known: {known}")
    for key in sorted(required):
        if key not in mapping:
            raise DriveConfigError(join(path, key), None, "required key is missing")


def as_float(value: object, path: str) -> float:
    """Return a finite number as float; booleans and strings are rejected."""
    if isinstance(value, bool) or not isinstance(value, int | float):
        raise DriveConfigError(path, value, "must be a number")
    result = float(value)
    if not math.isfinite(result):
        raise DriveConfigError(path, value, "must be finite")
    return result


def as_positive_float(value: object, path: str) -> float:
    """Return a finite number > 0 as float."""
    result = as_float(value, path)
    if result <= 0.0:
        raise DriveConfigError(path, value, "must be > 0")
    return result


def as_int(value: object, path: str, *, minimum: int, maximum: int) -> int:
    """Return an integer in ``[minimum, maximum]``; booleans and floats are rejected."""
    if isinstance(value, bool) or not isinstance(value, int):
        raise DriveConfigError(path, value, "must be an integer")
    if not minimum <= value <= maximum:
        raise DriveConfigError(path, value, f"must be in [{minimum}, {maximum}]")
    return value


def as_str(value: object, path: str) -> str:
    """Return a string."""
    if not isinstance(value, str):
        raise DriveConfigError(path, value, "must be a string")
    return value


def as_bounds(value: object, path: str) -> tuple[float, float]:
    """Return ``[min, max]`` as a pair of finite floats with ``min < max``."""
    if not isinstance(value, list | tuple) or len(value) != 2:
        raise DriveConfigError(path, value, "must be a [min, max] pair")
    low = as_float(value[0], f"{path}[0]")
    high = as_float(value[1], f"{path}[1]")
    if not low < high:
        raise DriveConfigError(path, value, "min must be < max")
    return low, high
