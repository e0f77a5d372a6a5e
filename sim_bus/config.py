"""The ``emulator:`` config section, validated here by the emulator's own package.

The exohil config keeps this section as written (``ExohilConfig.emulator``); the composition
root hands it to :func:`parse_emulator`, whose errors name the dotted key in the file
(``emulator.drive.encoder_counts_per_rev``) like every other section's.
"""

from collections.abc import Mapping
from dataclasses import dataclass, field

from exohil.config_loader import build, check_non_negative, check_positive
from exohil.errors import ConfigError
from sim_bus.drive_physics import DrivePhysicsParams
from sim_bus.faults import FaultParams
from sim_bus.support import DriveMounting, SupportParams


@dataclass(frozen=True, slots=True)
class MitEmulationParams:
    """MIT firmware behaviour.

    Attributes:
        zero_silence_s: After "set zero" the drive does not communicate for this long (~1 s).
    """

    zero_silence_s: float = 1.0

    def __post_init__(self) -> None:
        check_non_negative("zero_silence_s", self.zero_silence_s)


@dataclass(frozen=True, slots=True)
class EmulatorParams:
    """How the plant emulator behaves.

    Attributes:
        physics_rate_hz: Rate of the emulated drives' loops and of the RK4 physics step.
        seed: Seed of the emulator's random generator (noise, drops, jitter, babble).
        drive: Realism of each drive (encoder, velocity estimate, noise, torque loop, watchdog).
        faults: Faults present from the start.
        boot_time_s: A rebooting drive (either protocol) is silent for this long.
        mit: MIT firmware behaviour.
        mounting: How each drive sits on its joint: sign, its power-on zero, ratio (the
            truth the daemon's ``drives.calibration`` must match; :mod:`sim_bus.support`).
        support: The person holding the arm (wearer or operator; :mod:`sim_bus.support`).
    """

    physics_rate_hz: float = 2000.0
    seed: int = 1
    boot_time_s: float = 0.05
    drive: DrivePhysicsParams = field(default_factory=DrivePhysicsParams)
    faults: FaultParams = field(default_factory=FaultParams)
    mit: MitEmulationParams = field(default_factory=MitEmulationParams)
    mounting: tuple[DriveMounting, DriveMounting] = (DriveMounting(), DriveMounting())
    support: SupportParams = field(default_factory=SupportParams)

    def __post_init__(self) -> None:
        check_positive("physics_rate_hz", self.physics_rate_hz)
        check_non_negative("boot_time_s", self.boot_time_s)
        if self.physics_rate_hz > 50_000:
            raise ConfigError("physics_rate_hz", "must be <= 50000")


def parse_emulator(section: Mapping[str, object]) -> EmulatorParams:
    """Validate the ``emulator:`` section of a config file (as read from YAML).

    Raises:
        ConfigError: an unknown key, a wrong type or an invalid value; ``key`` is the dotted
            path from the file's top (``emulator.faults.link.latency_s``).
    """
    return build(EmulatorParams, section, "emulator")
