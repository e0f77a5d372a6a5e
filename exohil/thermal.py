"""Thermal protection from the drives' reported winding temperature: derate, then fault.

Pure (the supervisor calls it every tick with the temperatures the drives reported,
``JointFeedback.temperature_c``). Below ``warning_c`` a joint gets its full torque limit; from
``warning_c`` to ``limit_c`` its torque limit falls linearly to zero,

    scale(T) = clamp((limit_c − T) / (limit_c − warning_c), 0, 1),
    |τ| ≤ scale(T) · torque_max_nm,

so a hot motor is given less and less current (I²R heating falls with the square), as
opensourceleg's ``ThermalModel`` derates between its soft and hard limits; at ``limit_c`` the
joint faults (``motor_over_temperature``: safe stop, latched; a reset is refused until the
winding has cooled below ``warning_c``, so a re-armed joint starts with its full torque).
A drive that does not report a temperature (MIT firmware with 6-byte replies; CiA 402 without
the temperature PDO) is not checked: its own firmware's protection is the only one.
"""

import math
from dataclasses import dataclass

from exohil.errors import ConfigError

Temperatures = tuple[float | None, float | None]
_FULL: tuple[float, float] = (1.0, 1.0)
_NONE: list[tuple[int, str]] = []  # returned (never mutated) while no joint is too hot


@dataclass(frozen=True, slots=True)
class ThermalLimits:
    """The ``safety.thermal`` section, °C of the drives' reported winding temperature.

    Attributes:
        warning_c: From here the joint's torque limit is derated linearly.
        limit_c: Here the derated limit reaches zero and the joint faults. Keep it below the
            drive's own trip (``max_winding_c`` in ``config/motors/thermal.yaml``:
            ``exohil check`` holds it there).
    """

    warning_c: float = 70.0
    limit_c: float = 90.0

    def __post_init__(self) -> None:
        for name in ("warning_c", "limit_c"):
            value = getattr(self, name)
            if not (math.isfinite(value) and 0.0 < value <= 200.0):
                raise ConfigError(name, f"must be in (0, 200] °C, got {value}")
        if not self.warning_c < self.limit_c:
            raise ConfigError("warning_c", f"must be below limit_c ({self.limit_c} °C)")


def torque_scale(limits: ThermalLimits, temperature_c: float | None) -> float:
    """The fraction of the torque limit a joint at ``temperature_c`` may use (1: no report;
    0: at or above the limit, or a non-finite report).

    Real-time: a few comparisons.
    """
    if temperature_c is None or temperature_c <= limits.warning_c:
        return 1.0
    if not temperature_c < limits.limit_c:  # NaN included
        return 0.0
    return (limits.limit_c - temperature_c) / (limits.limit_c - limits.warning_c)


def torque_scales(limits: ThermalLimits, temperatures_c: Temperatures) -> tuple[float, float]:
    """:func:`torque_scale` per joint (the common healthy case without allocating)."""
    t0, t1 = temperatures_c
    warn = limits.warning_c
    if (t0 is None or t0 <= warn) and (t1 is None or t1 <= warn):
        return _FULL
    return (torque_scale(limits, t0), torque_scale(limits, t1))


def overheated(limits: ThermalLimits, temperatures_c: Temperatures) -> list[tuple[int, str]]:
    """The joints (1-based) at or above ``limit_c``, each with the evidence.

    Real-time: two comparisons and a shared empty list while every joint is below it.
    """
    t0, t1 = temperatures_c
    limit = limits.limit_c
    if (t0 is None or t0 < limit) and (t1 is None or t1 < limit):
        return _NONE
    found = []
    for j, temperature in enumerate(temperatures_c):
        if temperature is not None and not temperature < limits.limit_c:
            found.append(
                (
                    j + 1,
                    f"winding {temperature:.1f} °C at or above safety.thermal.limit_c "
                    f"{limits.limit_c:g} °C (derated from {limits.warning_c:g} °C)",
                )
            )
    return found
