"""The drive protocols, one row each: everything the composition root builds per protocol.

========  ======================  ==============  ======================  ==================
protocol  codec (``drives:``)     daemon session  emulated drive          start-up
========  ======================  ==============  ======================  ==================
mit       ``build_mit_codec``     MitSession      MitEmulatedDrive        none
cia402    ``build_cia402_codec``  Cia402Session   Cia402EmulatedDrive     SDO configuration
========  ======================  ==============  ======================  ==================

Each row also says which arbitration ids the daemon and the emulator listen to (their bus
filters): the drives' feedback and command ids, and for CiA 402 the SDO responses (daemon) and
requests (emulator) of the start-up and the master's heartbeat (emulator). The daemon
(``exohil run``), the emulator (``exohil emulate``) and replay look a protocol up here and
nowhere else; adding one is a row here, a session (:mod:`exohil.daemon.session`) and an
emulated drive (:mod:`sim_bus`), plus its ``drives:`` config section.

Part of the composition root: it builds concrete objects and may import :mod:`sim_bus`.
"""

import threading
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from pathlib import Path
from types import MappingProxyType
from typing import Any, Final, Generic, TypeVar

import can

from drives.canopen_ids import CobFunction, cob_id
from drives.cia402 import Cia402Codec
from drives.codec import DriveCodec
from drives.mit import MitCodec
from drives.motor_thermal import MotorThermal
from exohil.calibration import Calibration, JointCalibration, joint_interval
from exohil.calibration_file import NONE_RESOLVED, ResolvedCalibration, resolve_calibration
from exohil.config import ExohilConfig
from exohil.daemon.identity import check_identities
from exohil.daemon.session import Cia402Session, DriveSession, MitSession
from exohil.daemon.startup import configure_cia402
from exohil.drive_setup import (
    DriveRanges,
    DrivesParams,
    DriveWatchdog,
    build_cia402_codec,
    build_mit_codec,
    cia402_drive_ranges,
    cia402_drive_watchdog,
    cia402_motor_names,
    mit_drive_ranges,
    mit_drive_watchdog,
    mit_motor_names,
    motor_thermal,
)
from exohil.errors import ConfigError
from exohil.safety import SafetyParams
from sim_bus.cia402_drive import Cia402EmulatedDrive
from sim_bus.config import EmulatorParams, parse_emulator
from sim_bus.emulator import EmulatedDrive, PlantEmulator
from sim_bus.factory import build_emulator
from sim_bus.hardware import DriveHardware
from sim_bus.mit_drive import MitEmulatedDrive

C = TypeVar("C", bound=DriveCodec)

WhileConfiguring = Callable[[threading.Event], object]
"""Run in a thread during a start-up (the in-process emulator in real time), then stopped."""


@dataclass(frozen=True, slots=True)
class DriveProtocol(Generic[C]):
    """One protocol's row.

    Attributes:
        name: ``drives.protocol`` in the config.
        build_codec: The codec from the ``drives:`` section (relative files beside the config).
        build_session: The daemon's session around the codec (safety: safe-stop damping; the
            ``drives:`` section: CiA 402's master heartbeat; the calibration it applies both
            ways).
        build_emulated_drive: One joint's emulated drive (:func:`sim_bus.factory.build_emulator`).
        start_up: Run once on the daemon's bus before the loop (report lines), or None.
        daemon_ids: Arbitration ids the daemon listens to.
        emulator_ids: Arbitration ids the emulator listens to.
        drive_ranges: Each joint's ranges from the codec (``exohil check`` holds the safety
            limits to them: :mod:`exohil.limits_check`).
        drive_watchdog: The drives' own command watchdog as the ``drives:`` section sets it.
        motor_names: Each joint's motor name (its entry in ``config/motors/thermal.yaml``).
    """

    name: str
    build_codec: Callable[[DrivesParams, Path], C]
    build_session: Callable[[C, SafetyParams, DrivesParams, Calibration], DriveSession]
    build_emulated_drive: Callable[[DriveHardware, C, EmulatorParams], EmulatedDrive]
    start_up: Callable[[can.BusABC, C, DrivesParams, WhileConfiguring | None], list[str]] | None
    daemon_ids: Callable[[C], frozenset[int]]
    emulator_ids: Callable[[C, DrivesParams], frozenset[int]]
    drive_ranges: Callable[[C, DrivesParams], tuple[DriveRanges, ...]]
    drive_watchdog: Callable[[DrivesParams], DriveWatchdog]
    motor_names: Callable[[DrivesParams], tuple[str, ...]]


def _sdo_ids(codec: Cia402Codec, function: CobFunction) -> frozenset[int]:
    return frozenset(cob_id(function, node) for node in codec.drive_ids)


def _cia402_start_up(
    bus: can.BusABC,
    codec: Cia402Codec,
    params: DrivesParams,
    while_configuring: WhileConfiguring | None,
) -> list[str]:
    return configure_cia402(bus, codec, params.cia402, while_configuring)


MIT: Final[DriveProtocol[MitCodec]] = DriveProtocol(
    name="mit",
    build_codec=lambda params, config_dir: build_mit_codec(params.mit, config_dir),
    build_session=lambda codec, safety, params, cal: MitSession(
        codec, safety.fault_damping_nm_s_per_rad, cal
    ),
    build_emulated_drive=MitEmulatedDrive.from_params,
    start_up=None,
    daemon_ids=lambda codec: codec.feedback_ids,
    emulator_ids=lambda codec, params: codec.command_ids,
    drive_ranges=mit_drive_ranges,
    drive_watchdog=mit_drive_watchdog,
    motor_names=mit_motor_names,
)

CIA402: Final[DriveProtocol[Cia402Codec]] = DriveProtocol(
    name="cia402",
    build_codec=lambda params, config_dir: build_cia402_codec(params.cia402, config_dir),
    build_session=lambda codec, safety, params, cal: Cia402Session(
        codec,
        cal,
        params.cia402.master_node_id,
        params.cia402.master_heartbeat_ms / 1000.0 if params.cia402.master_heartbeat_ms else None,
    ),
    build_emulated_drive=Cia402EmulatedDrive.from_params,
    start_up=_cia402_start_up,
    daemon_ids=lambda codec: codec.feedback_ids | _sdo_ids(codec, CobFunction.SDO_TX),
    emulator_ids=lambda codec, params: (
        codec.command_ids
        | _sdo_ids(codec, CobFunction.SDO_RX)
        | {cob_id(CobFunction.HEARTBEAT, params.cia402.master_node_id)}
    ),
    drive_ranges=cia402_drive_ranges,
    drive_watchdog=cia402_drive_watchdog,
    motor_names=cia402_motor_names,
)

PROTOCOLS: Final[Mapping[str, DriveProtocol[Any]]] = MappingProxyType(
    {row.name: row for row in (MIT, CIA402)}
)
"""The rows by name."""


@dataclass(frozen=True, slots=True)
class ConfiguredDrives(Generic[C]):
    """A protocol's row with the codec the config built: everything else is built from these.

    Attributes:
        protocol: The row.
        codec: The drives' codec.
        params: The ``drives:`` section.
        thermal: Each joint's motor thermal constants (None: not in the thermal presets).
        calibration: The joint calibration the daemon's session applies (the emulator's
            drives know nothing of it: they have their own mounting).
    """

    protocol: DriveProtocol[C]
    codec: C
    params: DrivesParams
    thermal: tuple[MotorThermal | None, ...] = ()
    calibration: ResolvedCalibration = NONE_RESOLVED

    @property
    def daemon_ids(self) -> frozenset[int]:
        """Arbitration ids the daemon's bus filters pass."""
        return self.protocol.daemon_ids(self.codec)

    @property
    def emulator_ids(self) -> frozenset[int]:
        """Arbitration ids the emulator's bus filters pass."""
        return self.protocol.emulator_ids(self.codec, self.params)

    @property
    def drive_ranges(self) -> tuple[DriveRanges, ...]:
        """Each joint's ranges as the codec carries them, in joint units (calibrated)."""
        ranges = self.protocol.drive_ranges(self.codec, self.params)
        return tuple(
            _joint_ranges(r, cal)
            for r, cal in zip(ranges, self.calibration.calibration.joints, strict=True)
        )

    @property
    def drive_watchdog(self) -> DriveWatchdog:
        """The drives' own command watchdog as the ``drives:`` section sets or declares it."""
        return self.protocol.drive_watchdog(self.params)

    def session(self, safety: SafetyParams) -> DriveSession:
        """A fresh daemon session (sessions hold the drives' state: one per daemon core)."""
        return self.protocol.build_session(
            self.codec, safety, self.params, self.calibration.calibration
        )

    def emulator(self, cfg: ExohilConfig) -> PlantEmulator:
        """The plant emulator with these drives, from the ``emulator:`` section and scenario."""
        sc = cfg.scenario
        return build_emulator(
            self.codec,
            self.protocol.build_emulated_drive,
            parse_emulator(cfg.emulator),
            cfg.arm,
            cfg.plant,
            sc.initial_position_rad,
            sc.initial_velocity_rad_s,
            self.thermal,
        )

    def start_up(self, bus: can.BusABC, while_configuring: WhileConfiguring | None) -> list[str]:
        """The protocol's start-up on the daemon's bus (none: no lines).

        CiA 402: then each drive's identity object is held to its calibration entry
        (:mod:`exohil.daemon.identity`).

        Raises:
            StartupError: a drive could not be configured (names the drive and object), or is
                another unit than the one its calibration was made on.
        """
        step = self.protocol.start_up
        lines = [] if step is None else step(bus, self.codec, self.params, while_configuring)
        cal = self.calibration.file
        if cal is not None and isinstance(self.codec, Cia402Codec):
            timeout_s = self.params.cia402.sdo_timeout_s
            lines += check_identities(bus, self.codec, cal, timeout_s, while_configuring)
        return lines


def _joint_ranges(ranges: DriveRanges, cal: JointCalibration) -> DriveRanges:
    """A drive's ranges at the joint: positions mapped, |velocity| / n, |torque| · n,
    damping · n² (:mod:`exohil.calibration`)."""
    if cal.is_identity:
        return ranges
    n = cal.gear_ratio
    damping = ranges.damping_nm_s_per_rad
    return DriveRanges(
        source=ranges.source,
        position_rad=joint_interval(cal, *ranges.position_rad),
        velocity_rad_s=ranges.velocity_rad_s / n,
        torque_nm=ranges.torque_nm * n,
        damping_nm_s_per_rad=None
        if damping is None
        else (
            cal.joint_damping_nm_s_per_rad(damping[0]),
            cal.joint_damping_nm_s_per_rad(damping[1]),
        ),
    )


def configure_drives(params: DrivesParams, config_dir: Path) -> ConfiguredDrives[Any]:
    """Look ``drives.protocol`` up, build its codec and resolve the calibration.

    Raises:
        ConfigError: unknown protocol, the codec's own errors (presets, ids) with the
            dotted key, or a calibration refused (:mod:`exohil.calibration_file`).
    """
    row = PROTOCOLS.get(params.protocol)
    if row is None:
        known = ", ".join(sorted(PROTOCOLS))
        raise ConfigError("drives.protocol", f"unknown protocol {params.protocol!r} ({known})")
    codec = row.build_codec(params, config_dir)
    thermal = motor_thermal(params, row.motor_names(params), config_dir)
    calibration = resolve_calibration(params.calibration, config_dir, params.identities())
    return ConfiguredDrives(row, codec, params, thermal, calibration)


def build_codec(params: DrivesParams, config_dir: Path) -> DriveCodec:
    """The configured protocol's codec alone (tools and tests)."""
    codec: DriveCodec = configure_drives(params, config_dir).codec
    return codec
