"""Build the emulator the config describes (called by the composition root and tests)."""

import random

from drives.cia402 import Cia402Codec
from drives.codec import DriveCodec
from drives.mit import MitCodec
from exohil.arm_model import ArmParams
from exohil.errors import ConfigError
from exohil.plant import PlantParams, PlantState, compile_plant
from sim_bus.cia402_drive import Cia402EmulatedDrive
from sim_bus.config import EmulatorParams
from sim_bus.emulator import EmulatedDrive, PlantEmulator
from sim_bus.hardware import DriveHardware
from sim_bus.mit_drive import MitEmulatedDrive


def build_emulator(
    codec: DriveCodec,
    params: EmulatorParams,
    nominal_arm: ArmParams,
    plant: PlantParams,
    initial_position_rad: tuple[float, float],
    initial_velocity_rad_s: tuple[float, float] = (0.0, 0.0),
) -> PlantEmulator:
    """An emulator whose drives speak ``codec``'s protocol, around the *true* plant.

    Raises:
        ConfigError: the codec's protocol has no emulated drive.
    """
    rng = random.Random(params.seed)
    hardware = [
        DriveHardware(joint, params.drive, initial_position_rad[joint], rng) for joint in range(2)
    ]
    drives: list[EmulatedDrive]
    if isinstance(codec, MitCodec):
        drives = [
            MitEmulatedDrive(hw, codec, params.mit.zero_silence_s, params.mit.boot_time_s)
            for hw in hardware
        ]
    elif isinstance(codec, Cia402Codec):
        drives = [Cia402EmulatedDrive(hw, codec, params.mit.boot_time_s) for hw in hardware]
    else:
        raise ConfigError("drives.protocol", f"no emulated drive for protocol {codec.protocol!r}")
    return PlantEmulator(
        compile_plant(nominal_arm, plant),
        PlantState(*initial_position_rad, *initial_velocity_rad_s),
        drives,
        rng,
        params.faults,
        params.physics_rate_hz,
        babble_ids=sorted(codec.feedback_ids),
    )
