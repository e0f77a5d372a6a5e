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

import yaml

from drives.cia402 import Cia402Codec, Cia402Drive, cia402_presets_from_dict
from drives.codec import OutOfRange
from drives.errors import DriveConfigError
from drives.mit import MitCodec, MitDrive, mit_presets_from_dict
from exohil.errors import ConfigError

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
    """

    joints: tuple[MitJoint, MitJoint] = (MitJoint(1, "AK10-9-v1.1"), MitJoint(2, "AK10-9-v1.1"))
    reply_id: int | None = 0
    on_out_of_range: Literal["clamp", "raise"] = "clamp"
    presets_file: str = "motors/mit.yaml"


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

    def __post_init__(self) -> None:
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
    """The ``drives:`` section: which protocol the two drives speak, and its settings."""

    protocol: Literal["mit", "cia402"] = "mit"
    mit: MitBusParams = field(default_factory=MitBusParams)
    cia402: Cia402BusParams = field(default_factory=Cia402BusParams)


def _load_yaml(path: Path, key: str) -> object:
    try:
        return yaml.safe_load(path.read_text(encoding="utf-8"))
    except OSError as exc:
        raise ConfigError(key, f"cannot read {path}: {exc.strerror}") from exc
    except yaml.YAMLError as exc:
        raise ConfigError(key, f"{path}: invalid YAML: {exc}") from exc


def _presets_path(name: str, config_dir: Path) -> Path:
    """``name`` if absolute, else beside the config file, else in the shipped ``config/``."""
    candidate = config_dir / name
    if candidate.is_file() or Path(name).is_absolute():
        return candidate
    shipped = Path(__file__).resolve().parent.parent / "config" / name
    return shipped if shipped.is_file() else candidate


def _presets(
    name: str, config_dir: Path, section: str, parse: Callable[[object], dict[str, T]]
) -> tuple[Path, dict[str, T]]:
    """Read and parse a presets file; errors name ``drives.<section>.presets_file``."""
    path = _presets_path(name, config_dir)
    key = f"drives.{section}.presets_file"
    try:
        return path, parse(_load_yaml(path, key))
    except DriveConfigError as exc:
        raise ConfigError(key, f"{path}: {exc}") from exc


def _unknown(
    key: str, what: str, name: str, path: Path, presets: Mapping[str, object]
) -> ConfigError:
    known = ", ".join(sorted(presets))
    return ConfigError(key, f"unknown {what} {name!r} (presets in {path}: {known})")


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
    try:
        return Cia402Codec(drives, out_of_range=OutOfRange(params.on_out_of_range))
    except DriveConfigError as exc:
        key = exc.field.replace("drives[", "joints[")
        raise ConfigError(f"drives.cia402.{key}", exc.reason) from exc
