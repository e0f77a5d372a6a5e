"""What a real drive adds between the command and the joint, and between the joint and the reply.

Pure and deterministic (time steps and the random generator are passed in):

* encoder quantisation to ``encoder_counts_per_rev`` and the drive's own velocity estimate, a
  first-order low-pass of the joint velocity at ``velocity_filter_hz`` (the bandwidth of the
  drive's PLL/observer: real drives estimate velocity at tens of kHz, so differentiating
  counts at the emulator's physics rate would invent quantisation noise they do not have);
* optional Gaussian sensor noise on the reported position and velocity;
* a first-order current (torque) loop lag with time constant ``current_loop_time_constant_s``
  and saturation at ``torque_limit_nm`` (saturations are counted);
* the drive-side command watchdog real firmware has: no command for ``command_timeout_s`` →
  torque to zero until the next command (default on);
* the winding temperature (:class:`drives.motor_thermal.MotorThermal`, the motor's entry in
  ``config/motors/thermal.yaml``): I²R heating by the applied torque, first-order cooling to
  ``ambient_temperature_c``, and the drive's own over-temperature trip at ``max_winding_c``.
"""

import math
import random
from dataclasses import dataclass

from drives.motor_thermal import MotorThermal
from exohil.config_loader import check_non_negative, check_positive
from exohil.errors import ConfigError


@dataclass(frozen=True, slots=True)
class DrivePhysicsParams:
    """Realism of one emulated drive (the ``emulator.drive`` config section).

    Attributes:
        encoder_counts_per_rev: Encoder resolution at the joint (e.g. 14-bit × 9:1 = 147456).
        velocity_filter_hz: Cut-off of the drive's velocity estimate low-pass.
        position_noise_rad: Standard deviation of reported-position noise (0: none).
        velocity_noise_rad_s: Standard deviation of reported-velocity noise (0: none).
        torque_limit_nm: The drive saturates applied torque at ± this.
        current_loop_time_constant_s: First-order lag of the torque loop (0: instantaneous).
        command_timeout_s: Drive-side watchdog: torque → 0 when no command arrived within this
            time; None disables it (not recommended).
        holding_brake: The joint has a holding brake, engaged whenever the drive's power stage
            is off (MIT: outside motor mode; CiA 402: any state but Operation enabled; and in a
            drive fault) and released while it applies torque. Modelled as ideal: engaging
            stops the joint at once and holds it against any load. Without one, an undriven
            arm swings freely under gravity (the emulator has no end stops).
        ambient_temperature_c: The motors cool towards this, °C.
        initial_temperature_c: Winding temperature at power-on, °C (None: ambient; a warm
            start for tests and demos of the thermal limits).
    """

    encoder_counts_per_rev: int = 147456
    velocity_filter_hz: float = 300.0
    position_noise_rad: float = 0.0
    velocity_noise_rad_s: float = 0.0
    torque_limit_nm: float = 50.0
    current_loop_time_constant_s: float = 0.0003
    command_timeout_s: float | None = 0.02
    holding_brake: bool = False
    ambient_temperature_c: float = 25.0
    initial_temperature_c: float | None = None

    def __post_init__(self) -> None:
        for name in ("ambient_temperature_c", "initial_temperature_c"):
            value = getattr(self, name)
            if value is not None and not -40.0 <= value <= 200.0:
                raise ConfigError(name, f"must be in [-40, 200] °C, got {value}")
        if self.encoder_counts_per_rev < 4:
            raise ConfigError("encoder_counts_per_rev", "must be >= 4")
        check_positive("velocity_filter_hz", self.velocity_filter_hz)
        check_non_negative("position_noise_rad", self.position_noise_rad)
        check_non_negative("velocity_noise_rad_s", self.velocity_noise_rad_s)
        check_positive("torque_limit_nm", self.torque_limit_nm)
        check_non_negative("current_loop_time_constant_s", self.current_loop_time_constant_s)
        if self.command_timeout_s is not None:
            check_positive("command_timeout_s", self.command_timeout_s)


class JointSensor:
    """Encoder counts and the drive's velocity estimate for one joint."""

    __slots__ = ("_alpha_per_s", "_counts", "_offset_counts", "_rad_per_count", "_velocity_rad_s")

    def __init__(self, p: DrivePhysicsParams, position_rad: float) -> None:
        self._rad_per_count = 2.0 * math.pi / p.encoder_counts_per_rev
        self._alpha_per_s = 2.0 * math.pi * p.velocity_filter_hz
        self._offset_counts = 0
        self._counts = round(position_rad / self._rad_per_count)
        self._velocity_rad_s = 0.0

    def update(self, position_rad: float, velocity_rad_s: float, dt_s: float) -> None:
        """Sample the true joint angle and velocity after a physics step of ``dt_s``."""
        self._counts = round(position_rad / self._rad_per_count) + self._offset_counts
        blend = 1.0 - math.exp(-self._alpha_per_s * dt_s)
        self._velocity_rad_s += blend * (velocity_rad_s - self._velocity_rad_s)

    @property
    def counts(self) -> int:
        """Encoder count (at the joint)."""
        return self._counts

    @property
    def position_rad(self) -> float:
        """Quantised position."""
        return self._counts * self._rad_per_count

    @property
    def velocity_rad_s(self) -> float:
        """The drive's velocity estimate."""
        return self._velocity_rad_s

    def jump(self, delta_rad: float) -> None:
        """Shift the encoder by ``delta_rad`` for good (fault injection: encoder jump).

        The velocity estimate does not see the step.
        """
        step = round(delta_rad / self._rad_per_count)
        self._offset_counts += step
        self._counts += step


class WindingTemperature:
    """One motor's winding temperature (no model: constant ambient), and its drive's own
    over-temperature trip with 10 K of hysteresis."""

    __slots__ = ("_ambient_c", "_model", "temperature_c", "tripped")

    HYSTERESIS_K = 10.0

    def __init__(self, p: DrivePhysicsParams, model: MotorThermal | None) -> None:
        self._model = model
        self._ambient_c = p.ambient_temperature_c
        initial = p.initial_temperature_c
        self.temperature_c = self._ambient_c if initial is None else initial
        self.tripped = False

    def step(self, applied_nm: float, dt_s: float) -> bool | None:
        """Heat by ``applied_nm`` over ``dt_s``; True when the drive's trip is reached now,
        False when a trip clears now (cooled by the hysteresis), else None."""
        model = self._model
        if model is None:
            return None
        self.temperature_c = model.step_c(self.temperature_c, self._ambient_c, applied_nm, dt_s)
        if not self.tripped and self.temperature_c >= model.max_winding_c:
            self.tripped = True
            return True
        if self.tripped and self.temperature_c < model.max_winding_c - self.HYSTERESIS_K:
            self.tripped = False
            return False
        return None


class TorqueActuator:
    """First-order torque loop with saturation for one joint."""

    __slots__ = ("_limit_nm", "_tau_s", "applied_nm", "saturations")

    def __init__(self, p: DrivePhysicsParams) -> None:
        self._limit_nm = p.torque_limit_nm
        self._tau_s = p.current_loop_time_constant_s
        self.applied_nm = 0.0
        self.saturations = 0

    def step(self, demand_nm: float, dt_s: float) -> float:
        """Advance the torque loop by ``dt_s`` towards ``demand_nm``; return the applied torque."""
        limit = self._limit_nm
        if demand_nm > limit or demand_nm < -limit:
            self.saturations += 1
            demand_nm = math.copysign(limit, demand_nm)
        if self._tau_s > 0.0:
            self.applied_nm += (1.0 - math.exp(-dt_s / self._tau_s)) * (demand_nm - self.applied_nm)
        else:
            self.applied_nm = demand_nm
        return self.applied_nm

    def reset(self) -> None:
        """Zero the torque at once (drive disabled, rebooted or faulted)."""
        self.applied_nm = 0.0


def noisy(value: float, sigma: float, rng: random.Random) -> float:
    """``value`` plus Gaussian noise of standard deviation ``sigma`` (no draw when 0)."""
    return value + rng.gauss(0.0, sigma) if sigma > 0.0 else value
