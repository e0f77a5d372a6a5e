"""Joint calibration: where drive units become joint units, both ways (pure, no I/O).

A drive reports and takes its own units: the position of its output shaft from the drive's
own zero (an AK drive's power-on or stored zero, a CiA 402 drive's home position), in the
direction its firmware counts, before any transmission between the drive and the joint.
The controller, the supervisor and the arm model work in joint units (q1 = -pi/2 with the
arm hanging in the human-arm model). Per joint, with sign ``s`` (+1 or -1), offset ``q0``
(rad) and transmission ratio ``n`` (drive turns per joint turn, > 0):

* position: ``q = q0 + s·p / n``; and back ``p = s·n·(q − q0)``;
* velocity: ``q̇ = s·ṗ / n``;
* torque: ``τ_joint = s·n·τ_drive``; and back ``τ_drive = s·τ_joint / n`` (an ideal
  transmission: power in = power out);
* drive-side damping: ``Kd_drive = Kd_joint / n²`` (``τ_joint = n·Kd_drive·n·q̇``; the sign
  squares away).

The daemon's protocol session (:mod:`exohil.daemon.session`) applies it to every feedback
frame and every command, including the safe-stop damping, and the limits check holds the
safety limits against the drives' ranges converted here (:func:`joint_interval`). A sign that
disagrees with the mechanics turns the controller's torque into positive feedback, which is
why ``exohil check`` shows the calibration and refuses a file whose drive identity does not
match, or, with ``drives.calibration.required``, a joint not zeroed and sign-checked
(:mod:`exohil.calibration_file`).
"""

import math
from dataclasses import dataclass
from typing import Final

from exohil.errors import ConfigError

Pair = tuple[float, float]


@dataclass(frozen=True, slots=True)
class JointCalibration:
    """One joint's drive-to-joint mapping.

    Attributes:
        sign: +1 when the drive counts positive in the joint's positive direction, else -1.
        offset_rad: Joint angle at which the drive reads 0, rad.
        gear_ratio: Drive output turns per joint turn (a belt or cable stage after the
            drive's own gearbox; 1: the drive's output is the joint).
    """

    sign: int = 1
    offset_rad: float = 0.0
    gear_ratio: float = 1.0

    def __post_init__(self) -> None:
        if isinstance(self.sign, bool) or self.sign not in (1, -1):
            raise ConfigError("sign", f"must be 1 or -1, got {self.sign!r}")
        if not math.isfinite(self.offset_rad) or abs(self.offset_rad) > 4.0 * math.pi:
            raise ConfigError("offset_rad", f"must be finite, within ±4π, got {self.offset_rad!r}")
        if not (math.isfinite(self.gear_ratio) and 0.01 <= self.gear_ratio <= 1000.0):
            raise ConfigError("gear_ratio", f"must be in [0.01, 1000], got {self.gear_ratio!r}")

    @property
    def is_identity(self) -> bool:
        """True when drive units are joint units (sign +1, offset 0, ratio 1)."""
        return self.sign == 1 and self.offset_rad == 0.0 and self.gear_ratio == 1.0

    def joint_position_rad(self, drive_rad: float) -> float:
        """``q = q0 + s·p / n``, rad."""
        return self.offset_rad + self.sign * drive_rad / self.gear_ratio

    def drive_position_rad(self, joint_rad: float) -> float:
        """``p = s·n·(q − q0)``, rad at the drive."""
        return self.sign * self.gear_ratio * (joint_rad - self.offset_rad)

    def joint_velocity_rad_s(self, drive_rad_s: float) -> float:
        """``q̇ = s·ṗ / n``, rad/s."""
        return self.sign * drive_rad_s / self.gear_ratio

    def drive_velocity_rad_s(self, joint_rad_s: float) -> float:
        """``ṗ = s·n·q̇``, rad/s at the drive."""
        return self.sign * self.gear_ratio * joint_rad_s

    def joint_torque_nm(self, drive_nm: float) -> float:
        """``τ_joint = s·n·τ_drive``, N·m."""
        return self.sign * self.gear_ratio * drive_nm

    def drive_torque_nm(self, joint_nm: float) -> float:
        """``τ_drive = s·τ_joint / n``, N·m at the drive."""
        return self.sign * joint_nm / self.gear_ratio

    def drive_damping_nm_s_per_rad(self, joint_nm_s_per_rad: float) -> float:
        """``Kd_drive = Kd_joint / n²``, N·m·s/rad at the drive."""
        return joint_nm_s_per_rad / (self.gear_ratio * self.gear_ratio)

    def joint_damping_nm_s_per_rad(self, drive_nm_s_per_rad: float) -> float:
        """``Kd_joint = n²·Kd_drive``, N·m·s/rad."""
        return drive_nm_s_per_rad * self.gear_ratio * self.gear_ratio

    def offset_for(self, joint_rad: float, drive_rad: float) -> float:
        """The offset that makes drive reading ``drive_rad`` read as ``joint_rad`` (zeroing:
        ``q0 = q − s·p / n``), rad."""
        return joint_rad - self.sign * drive_rad / self.gear_ratio


IDENTITY: Final = JointCalibration()
"""Drive units are joint units."""


@dataclass(frozen=True, slots=True)
class Calibration:
    """Both joints' mappings and where they came from.

    Attributes:
        joints: Shoulder and elbow.
        source: What ``exohil check`` names as their origin (a file, or "none").
    """

    joints: tuple[JointCalibration, JointCalibration] = (IDENTITY, IDENTITY)
    source: str = "none (drive units are joint units)"

    @property
    def is_identity(self) -> bool:
        """True when neither joint maps anything."""
        return all(j.is_identity for j in self.joints)


NO_CALIBRATION: Final = Calibration()


def joint_interval(cal: JointCalibration, low_rad: float, high_rad: float) -> Pair:
    """A drive position interval ``[low, high]`` as a joint interval (ordered), rad."""
    a, b = cal.joint_position_rad(low_rad), cal.joint_position_rad(high_rad)
    return (min(a, b), max(a, b))
