"""Live gain changes: the ranges a config declares, the operator's request, the new gains.

A controller's section may list the gains an operator may change while the daemon runs
(``exohil ctl set KEY VALUE``), each with its range::

    controllers:
      antsmc:
        beta: [0.5, 0.5]
        live:
          - {key: beta, low: 0.2, high: 2.0}
          - {key: sigma, low: 1.0, high: 200.0}

``KEY`` is a field of that section: ``beta`` sets every element of a list, ``beta[1]`` one
element (0-based, as ``exohil check`` names list elements). The daemon core applies a
:class:`SetGain` at the start of a tick, before that tick's controller step, and refuses a key
the section does not list as live, a value outside its range, or one the section's own
validation rejects. Pure: no I/O.
"""

import dataclasses
import math
import re
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any, TypeVar

from exohil.errors import ConfigError, ExohilError

P = TypeVar("P")

_KEY = re.compile(r"([a-z_][a-z0-9_]*)(?:\[(\d+)\])?\Z")


class GainRefusedError(ExohilError):
    """A live gain change the declared ranges or the controller's validation refuse."""


@dataclass(frozen=True, slots=True)
class LiveRange:
    """One gain that may change while the daemon runs, and its range (the gain's own unit).

    Attributes:
        key: A numeric field of the controller's section (a number or a list of numbers).
        low: Smallest value ``exohil ctl set`` accepts (every element of a list).
        high: Largest value it accepts.
    """

    key: str
    low: float
    high: float

    def __post_init__(self) -> None:
        if not _KEY.match(self.key) or "[" in self.key:
            raise ConfigError("key", f"must be a field name, got {self.key!r}")
        if not self.low <= self.high:
            raise ConfigError("high", f"must be >= low ({self.low}), got {self.high}")


@dataclass(frozen=True, slots=True)
class SetGain:
    """The operator's request to set one gain of the running controller (``exohil ctl set``).

    Attributes:
        key: ``NAME`` (every element of a list) or ``NAME[i]`` (element i, 0-based).
        value: The new value, in the gain's unit.
    """

    key: str
    value: float


def _parse(key: str) -> tuple[str, int | None]:
    match = _KEY.match(key)
    if match is None:
        raise GainRefusedError(f"{key!r}: expected NAME or NAME[i]")
    index = match.group(2)
    return match.group(1), None if index is None else int(index)


def _numeric(value: object) -> bool:
    if isinstance(value, bool):
        return False
    if isinstance(value, float):
        return True
    return isinstance(value, tuple) and bool(value) and all(isinstance(v, float) for v in value)


def check_live(params: object, live: Sequence[LiveRange]) -> None:
    """Load-time check of a section's ``live`` list: each key a numeric field of ``params``
    whose configured value lies inside its range, no key twice.

    Raises:
        ConfigError: ``live[i].key`` / ``live[i].low`` naming the problem.
    """
    seen: set[str] = set()
    fields = {f.name for f in dataclasses.fields(params)}  # type: ignore[arg-type]
    for i, item in enumerate(live):
        where = f"live[{i}]"
        if item.key in seen:
            raise ConfigError(f"{where}.key", f"{item.key!r} is listed twice")
        seen.add(item.key)
        value = getattr(params, item.key, None) if item.key in fields else None
        if item.key == "live" or not _numeric(value):
            numeric = sorted(
                f for f in fields if f != "live" and _numeric(getattr(params, f, None))
            )
            raise ConfigError(
                f"{where}.key",
                f"{item.key!r} is not a numeric gain of this section (one of: "
                + ", ".join(numeric)
                + ")",
            )
        values = value if isinstance(value, tuple) else (value,)
        for v in values:
            if not item.low <= v <= item.high:
                raise ConfigError(
                    f"{where}.low",
                    f"the configured {item.key} = {_show(value)} lies outside "
                    f"[{item.low:g}, {item.high:g}]",
                )


def _show(value: object) -> str:
    if isinstance(value, tuple):
        return "[" + ", ".join(f"{v:g}" for v in value) + "]"
    return f"{value:g}" if isinstance(value, float) else repr(value)


def set_gain(params: P, live: Sequence[LiveRange], request: SetGain) -> tuple[P, str]:
    """``params`` with the requested gain changed, and what changed (``key: old → new``).

    Raises:
        GainRefusedError: the key is not declared live, the index or value is out of range, or the
            section's validation rejects the result (its message says why).
    """
    name, index = _parse(request.key)
    ranges = {r.key: r for r in live}
    if name not in ranges:
        declared = ", ".join(sorted(ranges)) or "none"
        raise GainRefusedError(f"{request.key}: not a live gain (declared live: {declared})")
    bound = ranges[name]
    value = request.value
    if not math.isfinite(value) or not bound.low <= value <= bound.high:
        raise GainRefusedError(
            f"{request.key} = {value!r} is outside its range [{bound.low:g}, {bound.high:g}]"
        )
    old: Any = getattr(params, name)
    if isinstance(old, tuple):
        if index is not None and not 0 <= index < len(old):
            raise GainRefusedError(f"{request.key}: index out of range (0..{len(old) - 1})")
        new: Any = tuple(value if index is None or i == index else v for i, v in enumerate(old))
    elif index is not None:
        raise GainRefusedError(f"{request.key}: {name} is a single number, not a list")
    else:
        new = value
    try:
        changed = dataclasses.replace(params, **{name: new})  # type: ignore[type-var]
    except ConfigError as exc:
        raise GainRefusedError(f"{request.key} = {value:g} refused: {exc}") from exc
    return changed, f"{name}: {_show(old)} → {_show(new)}"
