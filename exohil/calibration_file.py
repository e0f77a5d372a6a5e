"""The calibration file beside the config: read, checked against the drives, written.

``exohil zero`` and ``exohil monitor --sign-check`` write it (``exohil init`` a starter one);
the ``drives.calibration`` config section names it. Each joint's entry carries the drive it
was made on (its identity: protocol, bus id, motor model or scaling preset, and for CiA 402
the identity object 0x1018 when ``exohil zero`` could read it), when it was zeroed and when
its sign was checked. The rules, each an error naming ``drives.calibration.file``:

====================================  ==================================================
refused                               why
====================================  ==================================================
a named file that cannot be read      a config that expects a calibration never runs
                                      without it
an entry made on another drive        an offset or a sign from another drive (another id,
(protocol, id, model / preset)        motor or joint order) is a wrong calibration
with ``required: true``: no file, or  the hardware templates: a person is in the arm, and
a joint never zeroed or never         a wrong sign under torque control is positive
sign-checked                          feedback on them
====================================  ==================================================

Without a file (``file: null``) drive units are joint units (the emulated configs).
"""

import dataclasses
import datetime
from dataclasses import dataclass, field
from pathlib import Path

import yaml

from exohil.calibration import Calibration, JointCalibration
from exohil.config_loader import build, show_path
from exohil.errors import ConfigError
from exohil.yaml_source import read_yaml

Pair = tuple[float, float]
FILE_KEY = "drives.calibration.file"


@dataclass(frozen=True, slots=True)
class CalibrationParams:
    """The ``drives.calibration`` config section.

    Attributes:
        file: The calibration file, relative to the config file's folder (None: no
            calibration: drive units are joint units).
        required: Refuse to check or run unless the file exists and every joint in it was
            zeroed and sign-checked (set in the hardware templates).
        zero_pose_rad: The joint angles of the pose ``exohil zero`` expects the arm in (the
            human arm hanging: (-pi/2, 0)); None: ``exohil zero`` needs ``--at``.
    """

    file: str | None = None
    required: bool = False
    zero_pose_rad: Pair | None = None


@dataclass(frozen=True, slots=True)
class DriveIdentity:
    """What identifies the drive a calibration entry was made on.

    Attributes:
        protocol: ``mit`` or ``cia402``.
        drive_id: MIT driver id or CANopen node id.
        model: MIT motor model or CiA 402 scaling preset (config names).
        serial: CiA 402 identity object 0x1018 (vendor, product, revision, serial number, in
            hex) as the drive reported it; None: not read (MIT has no such object).
    """

    protocol: str
    drive_id: int
    model: str
    serial: str | None = None

    def describe(self) -> str:
        """``mit drive 1 (AK10-9-v1.1)``, for messages."""
        serial = "" if self.serial is None else f", 0x1018 {self.serial}"
        return f"{self.protocol} drive {self.drive_id} ({self.model}{serial})"

    def same_drive(self, other: "DriveIdentity") -> bool:
        """Same protocol, id and model; and the same 0x1018 where both know it."""
        if (self.protocol, self.drive_id, self.model) != (
            other.protocol,
            other.drive_id,
            other.model,
        ):
            return False
        return self.serial is None or other.serial is None or self.serial == other.serial


@dataclass(frozen=True, slots=True)
class JointEntry:
    """One joint in the file: the mapping, its drive and its history.

    Attributes:
        drive: The drive it was made on.
        sign: See :class:`~exohil.calibration.JointCalibration`.
        offset_rad: See there.
        gear_ratio: See there.
        zeroed_utc: When ``exohil zero`` set the offset (None: never).
        sign_checked_utc: When ``exohil monitor --sign-check --write`` checked the sign.
        zero_pose_rad: The joint angle the arm was at when zeroed, rad.
        zero_drive_rad: The drive's reading there, rad (drive units): with the pose, a sign
            changed later recomputes the offset instead of invalidating the zero.
    """

    drive: DriveIdentity
    sign: int = 1
    offset_rad: float = 0.0
    gear_ratio: float = 1.0
    zeroed_utc: str | None = None
    sign_checked_utc: str | None = None
    zero_pose_rad: float | None = None
    zero_drive_rad: float | None = None

    def __post_init__(self) -> None:
        self.mapping()  # validates sign, offset and ratio with their key names

    def mapping(self) -> JointCalibration:
        """The joint's drive-to-joint mapping."""
        return JointCalibration(self.sign, self.offset_rad, self.gear_ratio)


@dataclass(frozen=True, slots=True)
class CalibrationFile:
    """A whole calibration file.

    Attributes:
        written_utc: When the tool last wrote it (ISO 8601, UTC).
        written_by: Which command wrote it.
        joints: Shoulder and elbow.
    """

    written_utc: str
    written_by: str
    joints: tuple[JointEntry, JointEntry]


@dataclass(frozen=True, slots=True)
class _Document:
    calibration: CalibrationFile


def utc_now() -> str:
    """The current UTC time, ISO 8601 to the second (the file's dates)."""
    now = datetime.datetime.now(datetime.UTC).replace(microsecond=0)
    return now.isoformat().replace("+00:00", "Z")


def calibration_path(params: CalibrationParams, config_dir: Path) -> Path | None:
    """Where the config's calibration file is (None: the config names none)."""
    return None if params.file is None else config_dir / params.file


def read_calibration(path: Path) -> CalibrationFile:
    """Read and validate a calibration file.

    Raises:
        ConfigError: unreadable, invalid YAML, unknown or invalid key (``drives.calibration.file``
            then the path inside the file).
    """
    data = read_yaml(path, FILE_KEY)
    try:
        return build(_Document, data).calibration
    except ConfigError as exc:
        raise ConfigError(FILE_KEY, f"{show_path(path)}: {exc}") from exc


def write_calibration(path: Path, cal: CalibrationFile) -> None:
    """Write ``cal`` to ``path`` (YAML with a header saying what wrote it, when)."""
    body = yaml.safe_dump(
        {"calibration": dataclasses.asdict(cal)}, sort_keys=False, allow_unicode=True
    )
    header = (
        f"# Joint calibration, written by `{cal.written_by}` at {cal.written_utc}.\n"
        "# q = offset_rad + sign * drive_position / gear_ratio (exohil/calibration.py).\n"
        "# `exohil zero` sets offset_rad, `exohil monitor --sign-check --write` sets sign;\n"
        "# gear_ratio is the transmission between the drive and the joint (edit by hand).\n"
    )
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_suffix(path.suffix + ".tmp")
    tmp.write_text(header + body, encoding="utf-8")
    tmp.replace(path)


def fresh_file(identities: tuple[DriveIdentity, DriveIdentity], written_by: str) -> CalibrationFile:
    """A file with no mapping yet (identity), nothing zeroed or checked."""
    first, second = identities
    return CalibrationFile(utc_now(), written_by, (JointEntry(first), JointEntry(second)))


def with_sign(entry: JointEntry, sign: int, checked_utc: str) -> JointEntry:
    """``entry`` with its sign checked (and changed to ``sign``): the offset recomputed from
    the recorded zero, or the zero cleared (to be done again) when none was recorded."""
    if sign == entry.sign:
        return dataclasses.replace(entry, sign_checked_utc=checked_utc)
    pose, drive = entry.zero_pose_rad, entry.zero_drive_rad
    if entry.zeroed_utc is not None and pose is not None and drive is not None:
        offset = JointCalibration(sign, 0.0, entry.gear_ratio).offset_for(pose, drive)
        return dataclasses.replace(
            entry, sign=sign, offset_rad=offset, sign_checked_utc=checked_utc
        )
    return dataclasses.replace(entry, sign=sign, zeroed_utc=None, sign_checked_utc=checked_utc)


def update_joint(
    cal: CalibrationFile, joint: int, written_by: str, **changes: object
) -> CalibrationFile:
    """``cal`` with joint ``joint`` (0-based) changed and the header's date and writer new."""
    joints = list(cal.joints)
    joints[joint] = dataclasses.replace(joints[joint], **changes)  # type: ignore[arg-type]
    first, second = joints
    return CalibrationFile(utc_now(), written_by, (first, second))


@dataclass(frozen=True, slots=True)
class ResolvedCalibration:
    """What the config's calibration section resolved to.

    Attributes:
        calibration: The mappings the session applies.
        path: The file (None: none named).
        file: Its contents (None: no file).
        warnings: Lines ``exohil check`` prints on stderr (a named file not there yet).
    """

    calibration: Calibration
    path: Path | None = None
    file: CalibrationFile | None = None
    warnings: tuple[str, ...] = field(default_factory=tuple)


NONE_RESOLVED = ResolvedCalibration(Calibration())
"""No calibration section: drive units are joint units."""


def resolve_calibration(
    params: CalibrationParams,
    config_dir: Path,
    identities: tuple[DriveIdentity, DriveIdentity],
) -> ResolvedCalibration:
    """The calibration the config asks for, checked against the configured drives.

    Raises:
        ConfigError: (``drives.calibration.file``) the rules of this module's table.
    """
    path = calibration_path(params, config_dir)
    if path is None:
        if params.required:
            raise ConfigError(
                FILE_KEY, "required (drives.calibration.required) but no file is named"
            )
        return NONE_RESOLVED
    if not path.exists():
        if params.required:
            raise ConfigError(
                FILE_KEY,
                f"{show_path(path)} does not exist and drives.calibration.required is true: "
                "write it with `exohil monitor --sign-check --write`, then "
                "`exohil zero --joint 1` and `--joint 2`",
            )
        warning = f"{show_path(path)} does not exist yet: drive units are joint units"
        return ResolvedCalibration(Calibration(), path, None, (warning,))
    cal = read_calibration(path)
    for j, (entry, expected) in enumerate(zip(cal.joints, identities, strict=True)):
        if not entry.drive.same_drive(expected):
            raise ConfigError(
                FILE_KEY,
                f"{show_path(path)}: joint {j + 1} was calibrated on {entry.drive.describe()}, "
                f"the config drives it with {expected.describe()}: zero it again "
                f"(`exohil zero --joint {j + 1}`) and check its sign",
            )
        if params.required and (entry.zeroed_utc is None or entry.sign_checked_utc is None):
            missing, commands = [], []
            if entry.sign_checked_utc is None:
                missing.append("sign-checked")
                commands.append("`exohil monitor --sign-check --write`")
            if entry.zeroed_utc is None:
                missing.append("zeroed")
                commands.append(f"`exohil zero --joint {j + 1}`")
            raise ConfigError(
                FILE_KEY,
                f"{show_path(path)}: joint {j + 1} was never {' or '.join(missing)} and "
                f"drives.calibration.required is true: {', then '.join(commands)}",
            )
    first, second = (entry.mapping() for entry in cal.joints)
    source = f"{show_path(path)} (written {cal.written_utc} by {cal.written_by})"
    return ResolvedCalibration(Calibration((first, second), source), path, cal)


def describe_calibration(resolved: ResolvedCalibration) -> list[str]:
    """Lines for ``exohil check``: the source, then per joint the mapping and its history."""
    lines = [f"calibration: {resolved.calibration.source}"]
    entries = resolved.file.joints if resolved.file is not None else (None, None)
    for j, (cal, entry) in enumerate(zip(resolved.calibration.joints, entries, strict=True)):
        line = (
            f"calibration: joint {j + 1}: q = {cal.offset_rad:+.4f} rad "
            f"{'+' if cal.sign > 0 else '-'} drive / {cal.gear_ratio:g}"
        )
        if entry is not None:
            line += (
                f"; {entry.drive.describe()}; zeroed {entry.zeroed_utc or 'never'}, "
                f"sign checked {entry.sign_checked_utc or 'never'}"
            )
        lines.append(line)
    return lines
