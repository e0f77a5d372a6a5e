"""Thermal constants of a motor (``config/motors/thermal.yaml``), validated; pure, stdlib only.

A first-order winding model, one thermal resistance and one time constant to ambient
(the single-node simplification of the winding/case model in opensourceleg's ``ThermalModel``):

    P = R · (τ / k_t)²                                  copper loss, W (τ: joint torque, N·m)
    C · dT/dt = P − (T − T_ambient) / R_th,   C = τ_th / R_th

so a constant torque heats the winding towards ``T_ambient + R_th · P`` with time constant
``τ_th``. The emulated drives integrate it (:mod:`sim_bus.drive_physics`); the daemon only
reads the temperature the drive reports.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from drives import _config
from drives.errors import DriveConfigError

__all__ = ["MotorThermal", "motor_thermal_from_dict", "thermal_presets_from_dict"]

_REQUIRED = frozenset(
    (
        "loss_resistance_ohm",
        "torque_constant_nm_per_a",
        "thermal_resistance_k_per_w",
        "thermal_time_constant_s",
        "max_winding_c",
    )
)


@dataclass(frozen=True, slots=True)
class MotorThermal:
    """One motor's thermal constants, joint side.

    Attributes:
        loss_resistance_ohm: R in P = R · I²: the copper-loss resistance seen by the torque
            current (for a three-phase motor in the amplitude-invariant dq frame, 1.5 × the
            phase-to-neutral resistance).
        torque_constant_nm_per_a: Joint torque per ampere of torque current (the motor's k_t
            times the gear ratio).
        thermal_resistance_k_per_w: Winding to ambient, K/W (steady-state rise per watt).
        thermal_time_constant_s: Winding to ambient, s.
        max_winding_c: The drive's own over-temperature trip (its firmware's), °C: the
            supervisor's limit must lie below it.
    """

    loss_resistance_ohm: float
    torque_constant_nm_per_a: float
    thermal_resistance_k_per_w: float
    thermal_time_constant_s: float
    max_winding_c: float

    def __post_init__(self) -> None:
        for name in sorted(_REQUIRED):
            value = getattr(self, name)
            if not (isinstance(value, float) and math.isfinite(value)):
                raise DriveConfigError(name, value, "must be a finite number")
            if name != "max_winding_c" and not value > 0.0:
                raise DriveConfigError(name, value, "must be > 0")

    def copper_loss_w(self, torque_nm: float) -> float:
        """P = R · (τ / k_t)², W."""
        current_a = torque_nm / self.torque_constant_nm_per_a
        return self.loss_resistance_ohm * current_a * current_a

    def step_c(
        self, temperature_c: float, ambient_c: float, torque_nm: float, dt_s: float
    ) -> float:
        """The winding temperature after ``dt_s`` at a constant ``torque_nm`` (the exact
        solution of the first-order model over the step: stable for any step).

        Real-time: a handful of float operations and one ``exp``.
        """
        steady_c = ambient_c + self.thermal_resistance_k_per_w * self.copper_loss_w(torque_nm)
        decay = math.exp(-dt_s / self.thermal_time_constant_s)
        return steady_c + (temperature_c - steady_c) * decay


def motor_thermal_from_dict(mapping: object, path: str = "") -> MotorThermal:
    """Build :class:`MotorThermal` from its keys (all required, numbers).

    Raises:
        DriveConfigError: Naming the dotted key path.
    """
    entry = _config.as_mapping(mapping, path)
    _config.check_keys(entry, path, required=_REQUIRED)
    values = {}
    for name in sorted(_REQUIRED):
        value = entry[name]
        key = _config.join(path, name)
        if isinstance(value, bool) or not isinstance(value, int | float):
            raise DriveConfigError(key, value, "must be a number")
        if not math.isfinite(value) or (name != "max_winding_c" and not value > 0):
            raise DriveConfigError(key, value, "must be finite and > 0")
        values[name] = float(value)
    return MotorThermal(**values)


def thermal_presets_from_dict(document: object) -> dict[str, MotorThermal]:
    """Build every entry of a ``config/motors/thermal.yaml`` document (motor name → constants).

    Entry keys: ``source`` (str), ``thermal`` (see :func:`motor_thermal_from_dict`), optional
    ``notes`` (str). Names are the MIT motor models and CiA 402 presets of the other files.

    Raises:
        DriveConfigError: Naming the dotted key path, starting with the motor name.
    """
    presets = _config.as_presets(document)
    result: dict[str, MotorThermal] = {}
    for name, entry in presets.items():
        preset = _config.as_mapping(entry, name)
        _config.check_keys(
            preset, name, required=frozenset(("source", "thermal")), optional=frozenset(("notes",))
        )
        _config.check_text(preset, name)
        result[name] = motor_thermal_from_dict(preset["thermal"], _config.join(name, "thermal"))
    return result
