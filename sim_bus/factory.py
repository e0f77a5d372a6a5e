"""Build the emulator the config describes (called by the composition root and tests).

Which emulated drive speaks which protocol is the caller's choice (the protocol table,
``exohil.protocols``): this module knows no protocol.
"""

import random
from collections.abc import Callable, Sequence
from typing import TypeVar

from drives.codec import DriveCodec
from drives.motor_thermal import MotorThermal
from exohil.arm_model import ArmParams
from exohil.plant import PlantParams, PlantState, compile_plant
from sim_bus.config import EmulatorParams
from sim_bus.emulator import EmulatedDrive, PlantEmulator
from sim_bus.hardware import DriveHardware
from sim_bus.support import PassiveSupport

C = TypeVar("C", bound=DriveCodec)


def build_emulator(
    codec: C,
    make_drive: Callable[[DriveHardware, C, EmulatorParams], EmulatedDrive],
    params: EmulatorParams,
    nominal_arm: ArmParams,
    plant: PlantParams,
    initial_position_rad: tuple[float, float],
    initial_velocity_rad_s: tuple[float, float] = (0.0, 0.0),
    thermal: Sequence[MotorThermal | None] = (),
) -> PlantEmulator:
    """An emulator whose drives (``make_drive``, one per joint) speak ``codec``'s protocol,
    around the *true* plant.

    Args:
        codec: The drives' codec (a babbling node floods its feedback ids).
        make_drive: Builds one joint's emulated drive, e.g.
            :meth:`sim_bus.mit_drive.MitEmulatedDrive.from_params`.
        params: The ``emulator:`` section.
        nominal_arm: The arm (the plant's true parameters derive from it).
        plant: Friction, offsets, disturbance of the true plant.
        initial_position_rad: Initial joint angles.
        initial_velocity_rad_s: Initial joint velocities.
        thermal: Each joint's motor thermal constants (missing or None: no thermal model).
    """
    rng = random.Random(params.seed)
    motors = list(thermal) + [None] * (2 - len(thermal))
    hardware = [
        DriveHardware(
            joint,
            params.drive,
            params.mounting[joint].drive_position_rad(initial_position_rad[joint]),
            rng,
            motors[joint],
        )
        for joint in range(2)
    ]
    return PlantEmulator(
        compile_plant(nominal_arm, plant),
        PlantState(*initial_position_rad, *initial_velocity_rad_s),
        [make_drive(hw, codec, params) for hw in hardware],
        rng,
        params.faults,
        params.physics_rate_hz,
        babble_ids=sorted(codec.feedback_ids),
        mounting=params.mounting,
        support=PassiveSupport(params.support, initial_position_rad),
    )
