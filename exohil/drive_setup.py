"""The ``drives:`` config section and the codecs it builds (composition-root helpers).

Which builder a protocol uses is a row of the protocol table (:mod:`exohil.protocols`).

MIT motor presets (field ranges per motor model and firmware) live in
``config/motors/mit.yaml``, CiA 402 scaling presets (rated torque, encoder, gear) in
``config/motors/cia402.yaml``; a joint names its preset and the codec gets its values.
Errors from the ``drives`` package's own validation are re-raised as
:class:`~exohil.errors.ConfigError` with the dotted key.
"""

from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Literal, TypeVar

from drives.cia402 import Cia402Codec, Cia402Drive, cia402_presets_from_dict
from drives.codec import OutOfRange
from drives.errors import DriveConfigError
from drives.mit import MitCodec, MitDrive, mit_presets_from_dict
from drives.motor_thermal import MotorThermal, thermal_presets_from_dict
from exohil.calibration_file import CalibrationParams, DriveIdentity
from exohil.config_loader import check_positive, show_path
from exohil.config_lookup import shipped_config_dir
from exohil.errors import ConfigError
from exohil.yaml_source import read_yaml

T = TypeVar("T")


@dataclass(frozen=True, slots=True)
class MitJoint:
    """One joint's MIT drive: its CAN id and its motor model (a preset name)."""

    driver_id: int
    model: str


@dataclass(frozen=True, slots=True)
class MitBusParams:
    """The ``drives.mit`` section.

    Attributes:
        joints: Shoulder and elbow drives.
        reply_id: Arbitration id the drives reply on (the "master" id; None: their own id).
        on_out_of_range: ``clamp`` (counted) or ``raise`` for finite out-of-range commands.
        presets_file: Motor presets: an absolute path, or relative to the config file's
            folder, or else to the shipped ``config/`` folder.
        command_timeout_s: The drives' own command watchdog (no command for this long → the
            drive stops applying torque), as set in each drive with the vendor's tool: the MIT
            protocol can neither set nor read it, so the config declares it (None: not
            declared). Required on a real bus (:mod:`exohil.limits_check`).
    """

    joints: tuple[MitJoint, MitJoint] = (MitJoint(1, "AK10-9-v1.1"), MitJoint(2, "AK10-9-v1.1"))
    reply_id: int | None = 0
    on_out_of_range: Literal["clamp", "raise"] = "clamp"
    presets_file: str = "motors/mit.yaml"
    command_timeout_s: float | None = None

    def __post_init__(self) -> None:
        if self.command_timeout_s is not None:
            check_positive("command_timeout_s", self.command_timeout_s)


@dataclass(frozen=True, slots=True)
class Cia402Joint:
    """One joint's CiA 402 drive: its node id and its scaling preset name."""

    node_id: int
    preset: str


@dataclass(frozen=True, slots=True)
class Cia402BusParams:
    """The ``drives.cia402`` section.

    Attributes:
        joints: Shoulder and elbow drives.
        on_out_of_range: ``clamp`` (counted) or ``raise`` for finite out-of-range torques.
        presets_file: Scaling presets (as ``drives.mit.presets_file``).
        heartbeat_producer_ms: Drive heartbeat period written at start-up (0x1017).
        rpdo_timeout_ms: Drive-side command watchdog written at start-up: the RPDO1 event
            timer (0x1400:05); no RPDO for this long → the drive faults (EMCY 0x8250) and
            stops applying torque. Keep it ≤ 20 ms.
        sdo_timeout_s: Timeout of each start-up SDO transfer.
        master_node_id: The daemon's own node id on the bus: its heartbeat is COB-ID
            0x700 + this (CiA 301), and it must differ from every drive's.
        master_heartbeat_ms: The daemon's heartbeat period, ms, produced by the control loop
            itself (a stalled or killed loop falls silent); 0 = no heartbeat.
        heartbeat_consumer_ms: Written into each drive's consumer heartbeat time 0x1016:01 at
            start-up: no master heartbeat for this long → the drive's 0x6007 reaction (FAULT,
            EMCY 0x8130). CiA 301: larger than the producer's period; 0 = not written.
        temperature_pdo_syncs: Map TPDO3, the winding temperature (0x2100: the emulated
            drive's manufacturer object, 0.1 °C), sent on every n-th SYNC (1-240; 0: not
            mapped, no temperature reported). A real drive has its own object, or none.
    """

    joints: tuple[Cia402Joint, Cia402Joint] = (
        Cia402Joint(1, "emulated-cst"),
        Cia402Joint(2, "emulated-cst"),
    )
    on_out_of_range: Literal["clamp", "raise"] = "clamp"
    presets_file: str = "motors/cia402.yaml"
    heartbeat_producer_ms: int = 100
    rpdo_timeout_ms: int = 20
    sdo_timeout_s: float = 0.5
    master_node_id: int = 127
    master_heartbeat_ms: int = 50
    heartbeat_consumer_ms: int = 150
    temperature_pdo_syncs: int = 100

    def __post_init__(self) -> None:
        if not 0 <= self.temperature_pdo_syncs <= 240:
            raise ConfigError("temperature_pdo_syncs", "must be in 0..240 (0: not mapped)")
        if not 1 <= self.master_node_id <= 127:
            raise ConfigError("master_node_id", "must be in 1..127")
        if not 0 <= self.master_heartbeat_ms <= 0xFFFF:
            raise ConfigError("master_heartbeat_ms", "must be in 0..65535 (0: no heartbeat)")
        if not 0 <= self.heartbeat_consumer_ms <= 0xFFFF:
            raise ConfigError("heartbeat_consumer_ms", "must be in 0..65535 (0: not written)")
        if self.heartbeat_consumer_ms and not (
            0 < self.master_heartbeat_ms < self.heartbeat_consumer_ms
        ):
            raise ConfigError(
                "heartbeat_consumer_ms",
                f"{self.heartbeat_consumer_ms} ms needs a master heartbeat that is faster "
                f"(master_heartbeat_ms is {self.master_heartbeat_ms}; CiA 301: the consumer "
                "time exceeds the producer period, e.g. 3 x)",
            )
        if not 0 <= self.heartbeat_producer_ms <= 0xFFFF:
            raise ConfigError("heartbeat_producer_ms", "must be in 0..65535")
        if not 1 <= self.rpdo_timeout_ms <= 0xFFFF:
            raise ConfigError(
                "rpdo_timeout_ms", "must be in 1..65535 (the drive watchdog stays on)"
            )
        if not self.sdo_timeout_s > 0:
            raise ConfigError("sdo_timeout_s", "must be > 0")


@dataclass(frozen=True, slots=True)
class DrivesParams:
    """The ``drives:`` section: which protocol the two drives speak, its settings, and the
    joint calibration.

    Attributes:
        protocol: ``mit`` or ``cia402``.
        mit: The MIT drives.
        cia402: The CiA 402 drives.
        thermal_presets_file: The motors' thermal constants (``config/motors/thermal.yaml``,
            resolved as ``presets_file``), by MIT model or CiA 402 preset name: the emulated
            drives' winding model and the bound of ``safety.thermal.limit_c``.
        calibration: The joint calibration (:mod:`exohil.calibration_file`).
    """

    protocol: Literal["mit", "cia402"] = "mit"
    mit: MitBusParams = field(default_factory=MitBusParams)
    cia402: Cia402BusParams = field(default_factory=Cia402BusParams)
    thermal_presets_file: str = "motors/thermal.yaml"
    calibration: CalibrationParams = field(default_factory=CalibrationParams)

    def identities(self) -> tuple[DriveIdentity, DriveIdentity]:
        """The configured drives as a calibration file names them (0x1018 not known here)."""
        if self.protocol == "cia402":
            c0, c1 = self.cia402.joints
            return (
                DriveIdentity("cia402", c0.node_id, c0.preset),
                DriveIdentity("cia402", c1.node_id, c1.preset),
            )
        m0, m1 = self.mit.joints
        return DriveIdentity("mit", m0.driver_id, m0.model), DriveIdentity(
            "mit", m1.driver_id, m1.model
        )


def motor_thermal(
    params: DrivesParams, motor_names: tuple[str, ...], config_dir: Path
) -> tuple[MotorThermal | None, ...]:
    """Each joint's thermal constants by its motor's name (None: the file has no entry).

    Raises:
        ConfigError: an unreadable or invalid thermal presets file
            (``drives.thermal_presets_file``).
    """
    path = _presets_path(params.thermal_presets_file, config_dir)
    key = "drives.thermal_presets_file"
    try:
        presets = thermal_presets_from_dict(read_yaml(path, key))
    except DriveConfigError as exc:
        raise ConfigError(key, f"{show_path(path)}: {exc}") from exc
    return tuple(presets.get(name) for name in motor_names)


def mit_motor_names(params: DrivesParams) -> tuple[str, ...]:
    """The MIT joints' motor models."""
    return tuple(joint.model for joint in params.mit.joints)


def cia402_motor_names(params: DrivesParams) -> tuple[str, ...]:
    """The CiA 402 joints' scaling presets (they name the motor too)."""
    return tuple(joint.preset for joint in params.cia402.joints)


def _presets_path(name: str, config_dir: Path) -> Path:
    """``name`` if absolute, else beside the config file, else in the shipped ``config/``."""
    candidate = config_dir / name
    if candidate.is_file() or Path(name).is_absolute():
        return candidate
    shipped = shipped_config_dir() / name
    return shipped if shipped.is_file() else candidate


def _presets(
    name: str, config_dir: Path, section: str, parse: Callable[[object], dict[str, T]]
) -> tuple[Path, dict[str, T]]:
    """Read and parse a presets file; errors name ``drives.<section>.presets_file``."""
    path = _presets_path(name, config_dir)
    key = f"drives.{section}.presets_file"
    try:
        return path, parse(read_yaml(path, key))
    except DriveConfigError as exc:
        raise ConfigError(key, f"{show_path(path)}: {exc}") from exc


def _unknown(
    key: str, what: str, name: str, path: Path, presets: Mapping[str, object]
) -> ConfigError:
    known = ", ".join(sorted(presets))
    return ConfigError(key, f"unknown {what} {name!r} (presets in {show_path(path)}: {known})")


def build_mit_codec(params: MitBusParams, config_dir: Path) -> MitCodec:
    """Resolve the presets and build the MIT codec.

    Raises:
        ConfigError: unknown model, unreadable presets file, or an invalid id/range, with the
            dotted key (``drives.mit.joints[1].model``, ...).
    """
    path, presets = _presets(params.presets_file, config_dir, "mit", mit_presets_from_dict)
    drives = []
    for i, joint in enumerate(params.joints):
        preset = presets.get(joint.model)
        if preset is None:
            raise _unknown(
                f"drives.mit.joints[{i}].model", "motor model", joint.model, path, presets
            )
        drives.append(MitDrive(joint.driver_id, preset.ranges, preset.reply_bytes))
    try:
        return MitCodec(
            drives, reply_id=params.reply_id, out_of_range=OutOfRange(params.on_out_of_range)
        )
    except DriveConfigError as exc:
        key = exc.field.replace("drives[", "joints[")
        raise ConfigError(f"drives.mit.{key}", exc.reason) from exc


def build_cia402_codec(params: Cia402BusParams, config_dir: Path) -> Cia402Codec:
    """Resolve the scaling presets and build the CiA 402 codec.

    Raises:
        ConfigError: unknown preset, unreadable presets file, invalid node id, dotted key.
    """
    path, presets = _presets(params.presets_file, config_dir, "cia402", cia402_presets_from_dict)
    drives = []
    for i, joint in enumerate(params.joints):
        scaling = presets.get(joint.preset)
        if scaling is None:
            key = f"drives.cia402.joints[{i}].preset"
            raise _unknown(key, "scaling preset", joint.preset, path, presets)
        drives.append(Cia402Drive(joint.node_id, scaling))
        if joint.node_id == params.master_node_id:
            raise ConfigError(
                "drives.cia402.master_node_id",
                f"{params.master_node_id} is also joint {i + 1}'s node id: give the daemon "
                "its own (its heartbeat is 0x700 + master_node_id)",
            )
    try:
        return Cia402Codec(drives, out_of_range=OutOfRange(params.on_out_of_range))
    except DriveConfigError as exc:
        key = exc.field.replace("drives[", "joints[")
        raise ConfigError(f"drives.cia402.{key}", exc.reason) from exc


@dataclass(frozen=True, slots=True)
class DriveRanges:
    """What one joint's drive carries on the wire, in joint units: the codec's ranges.

    Attributes:
        source: Where they come from (``drives.mit.joints[0].model AK10-9-v1.1``), for messages.
        position_rad: The position reading's range; readings saturate at its ends.
        velocity_rad_s: Largest |velocity| a reading carries.
        torque_nm: Largest |torque| a command carries.
        damping_nm_s_per_rad: The drive-side damping (MIT Kd) field's range; None: commands
            carry no damping (CiA 402 cyclic synchronous torque).
    """

    source: str
    position_rad: tuple[float, float]
    velocity_rad_s: float
    torque_nm: float
    damping_nm_s_per_rad: tuple[float, float] | None


@dataclass(frozen=True, slots=True)
class DriveWatchdog:
    """The drives' own command watchdog, as the ``drives:`` section sets or declares it.

    Attributes:
        key: The dotted key that holds it.
        timeout_s: No command for this long → the drive stops applying torque (None: not set).
        written: True when the daemon writes it into every drive at start-up (CiA 402), so it
            also holds for an emulated drive; False when it is only declared (MIT).
    """

    key: str
    timeout_s: float | None
    written: bool


def _symmetric(low: float, high: float) -> float:
    """Largest magnitude inside [low, high] in both directions."""
    return min(-low, high)


def mit_drive_ranges(codec: MitCodec, params: DrivesParams) -> tuple[DriveRanges, ...]:
    """Each joint's ranges from its MIT preset (``config/motors/mit.yaml``)."""
    ranges = []
    for i, (drive, joint) in enumerate(zip(codec.drives, params.mit.joints, strict=True)):
        r = drive.ranges
        ranges.append(
            DriveRanges(
                source=f"drives.mit.joints[{i}].model {joint.model}",
                position_rad=(r.position_rad.minimum, r.position_rad.maximum),
                velocity_rad_s=_symmetric(r.velocity_rad_s.minimum, r.velocity_rad_s.maximum),
                torque_nm=_symmetric(r.command_torque_nm.minimum, r.command_torque_nm.maximum),
                damping_nm_s_per_rad=(r.kd_nm_s_per_rad.minimum, r.kd_nm_s_per_rad.maximum),
            )
        )
    return tuple(ranges)


_I32_MAX = (1 << 31) - 1
"""0x6064 position actual and 0x606C velocity actual are INTEGER32 (CiA 402)."""


def cia402_drive_ranges(codec: Cia402Codec, params: DrivesParams) -> tuple[DriveRanges, ...]:
    """Each joint's ranges from its CiA 402 scaling preset: INTEGER32 position and velocity
    in drive units, torque up to ``max_torque_permille`` (0x6072) of the rated torque."""
    ranges = []
    for i, (drive, joint) in enumerate(zip(codec.drives, params.cia402.joints, strict=True)):
        sc = drive.scaling
        position = _I32_MAX * sc.position_resolution_rad
        ranges.append(
            DriveRanges(
                source=f"drives.cia402.joints[{i}].preset {joint.preset}",
                position_rad=(-position, position),
                velocity_rad_s=_I32_MAX * sc.velocity_resolution_rad_s,
                torque_nm=sc.max_torque_permille * sc.torque_resolution_nm,
                damping_nm_s_per_rad=None,
            )
        )
    return tuple(ranges)


def mit_drive_watchdog(params: DrivesParams) -> DriveWatchdog:
    """The declared ``drives.mit.command_timeout_s`` (MIT cannot set it on the bus)."""
    return DriveWatchdog("drives.mit.command_timeout_s", params.mit.command_timeout_s, False)


def cia402_drive_watchdog(params: DrivesParams) -> DriveWatchdog:
    """The RPDO1 event timer (0x1400:05) the start-up writes: ``rpdo_timeout_ms``."""
    timeout_s = params.cia402.rpdo_timeout_ms / 1000.0
    return DriveWatchdog("drives.cia402.rpdo_timeout_ms", timeout_s, True)
