"""MIT mini-cheetah protocol, as spoken by T-Motor AK-series and CubeMars drives in "MIT mode".

Classic CAN 2.0A, 1 Mbit/s. Sources: bgkatz/motorcontrol ``Core/Src/can.c`` (``pack_reply``,
``unpack_cmd``) and ``Core/Src/math_ops.c``; CubeMars "AK Series Actuator Driver Manual" V1.0.8
§5.3 pp. 48–49; neurobionics/TMotorCANControl ``mit_can.py``.

Wire layout (all fields unsigned, most significant bits first):

* Special frames, ``ID = driver id``, DLC 8: ``FF FF FF FF FF FF FF FC`` enter motor mode,
  ``… FD`` exit motor mode, ``… FE`` set the current position as zero (the drive then stays silent
  for about 1 s).
* Command, ``ID = driver id``, DLC 8: position 16 bit, velocity 12, Kp 12, Kd 12, torque 12::

      b0 p[15:8]  b1 p[7:0]  b2 v[11:4]  b3 v[3:0]<<4 | kp[11:8]  b4 kp[7:0]
      b5 kd[11:4]  b6 kd[3:0]<<4 | t[11:8]  b7 t[7:0]

* Reply, DLC 6, 7 or 8 depending on the firmware (:attr:`MitDrive.reply_bytes`)::

      b0 driver id  b1 p[15:8]  b2 p[7:0]  b3 v[11:4]  b4 v[3:0]<<4 | t[11:8]  b5 t[7:0]
      b6 temperature, °C (7 and 8 bytes)  b7 error code, :class:`MitError` (8 bytes)

  A reply is identified by the driver id in ``b0``; its arbitration id is the master id
  (Katz firmware ``CAN_MASTER``, default 0) or, with ``reply_id=None``, the driver id itself.

Scaling (reference ``math_ops.c``): ``u = (x − x_min)·(2^bits − 1)/(x_max − x_min)`` after
clamping ``x`` to ``[x_min, x_max]``; ``x = u·(x_max − x_min)/(2^bits − 1) + x_min``. The
reference firmware truncates with a C cast; this codec rounds with :func:`round`. The half-LSB
pitfall: with a symmetric range ``x = 0`` maps to ``(2^bits − 1)/2 = k + ½``, which no integer
represents; truncation sends ``k``, i.e. −½ LSB (−4.4 mN·m at ±18 N·m, 12 bits), rounding sends
``k + 1`` (Python rounds the exact tie to even, and ``k + 1 = 2^(bits−1)`` is even), i.e. +½ LSB.
Either way zero is not exactly representable; rounding bounds the error of every value to ½ LSB
where truncation allows a full LSB. Replies encoded by truncating firmware read up to one LSB
low; the decoder cannot know and does not correct for it.

Ranges are firmware dependent and not discoverable on the bus, so they are configuration
(:class:`MitRanges`, presets in ``config/motors/mit.yaml``), never constants here. Command and
reply torque ranges are separate because the Katz firmware's reply range includes a current-sense
buffer. Every command range must contain 0: the passive command (all zero) is what the daemon
sends while a drive is disabled, and a pure torque command is it with the torque bits set
(:class:`MitCodec` encodes those other fields once, per drive). Pure: no I/O, no clock, no
logging.
"""

from __future__ import annotations

import enum
import math
import struct
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Final

from drives import _config
from drives.codec import (
    NO_CLAMPS,
    NO_FLAGS,
    NO_JOINT_CLAMPS,
    Encoded,
    EncodedBatch,
    FeedbackFlag,
    FeedbackPart,
    JointCommand,
    JointFeedback,
    OutOfRange,
)
from drives.errors import DecodeError, DriveConfigError, EncodeError
from drives.frame import MAX_STANDARD_ID, CanFrame

__all__ = [
    "COMMAND_LENGTH",
    "KD_BITS",
    "KP_BITS",
    "POSITION_BITS",
    "PROTOCOL",
    "REPLY_LENGTHS",
    "TORQUE_BITS",
    "VELOCITY_BITS",
    "MitCodec",
    "MitCommand",
    "MitDrive",
    "MitError",
    "MitPreset",
    "MitRanges",
    "MitReply",
    "MitRequest",
    "MitSpecial",
    "ValueRange",
    "mit_presets_from_dict",
    "mit_ranges_from_dict",
    "recognise_special",
    "safe_stop_command",
]

PROTOCOL: Final = "mit"
POSITION_BITS: Final = 16
VELOCITY_BITS: Final = 12
KP_BITS: Final = 12
KD_BITS: Final = 12
TORQUE_BITS: Final = 12
COMMAND_LENGTH: Final = 8
"""DLC of command and special frames, bytes."""
REPLY_LENGTHS: Final = (6, 7, 8)
"""Reply DLCs firmwares send: 6 (no temperature, no error), 7 (+ temperature), 8 (+ error)."""
MAX_DRIVER_ID: Final = 0xFF
"""The reply carries the driver id in one byte."""
_SPECIAL_PREFIX: Final = b"\xff" * 7
_SPECIAL_HIGH: Final = (1 << 56) - 1
"""A command word ``w`` may be a special frame only if ``w >> 8`` is this (seven ``FF``)."""

_COMMAND: Final = struct.Struct(">Q")
"""A command or special frame as one big-endian 64-bit word."""
_REPLY_LAYOUTS: Final = {
    6: struct.Struct(">BHHB"),  # id, p, v << 4 | t[11:8], t[7:0]
    7: struct.Struct(">BHHBB"),  # ... temperature
    8: struct.Struct(">BHHBBB"),  # ... temperature, error code
}


class MitError(enum.IntEnum):
    """Error code in byte 7 of an 8-byte reply (CubeMars manual; TMotorCANControl)."""

    NONE = 0
    OVER_TEMPERATURE = 1
    OVER_CURRENT = 2
    OVER_VOLTAGE = 3
    UNDER_VOLTAGE = 4
    ENCODER = 5
    PHASE_UNBALANCE = 6


class MitSpecial(enum.IntEnum):
    """Special frames: seven ``FF`` bytes followed by this value."""

    ENTER_MOTOR_MODE = 0xFC
    EXIT_MOTOR_MODE = 0xFD
    SET_ZERO = 0xFE
    """Set the current position as zero; the drive does not communicate for about 1 s."""


_ERROR_BY_CODE: Final = {int(e): e for e in MitError}
_SPECIAL_BY_CODE: Final = {int(s): s for s in MitSpecial}
_FAULT: Final = FeedbackFlag.FAULT


@dataclass(frozen=True, slots=True)
class ValueRange:
    """A closed interval ``[minimum, maximum]`` that a wire field spans.

    Raises:
        DriveConfigError: A bound is not finite or ``minimum >= maximum``.
    """

    minimum: float
    maximum: float

    def __post_init__(self) -> None:
        if not (math.isfinite(self.minimum) and math.isfinite(self.maximum)):
            raise DriveConfigError("range", (self.minimum, self.maximum), "bounds must be finite")
        if not self.minimum < self.maximum:
            raise DriveConfigError("range", (self.minimum, self.maximum), "min must be < max")

    @property
    def span(self) -> float:
        """``maximum − minimum``."""
        return self.maximum - self.minimum

    def resolution(self, bits: int) -> float:
        """Return one LSB of a ``bits``-wide field over this range, in the range's unit."""
        return self.span / ((1 << bits) - 1)


@dataclass(frozen=True, slots=True)
class MitRanges:
    """Field ranges of one motor model and firmware (from config, never hard-wired).

    Attributes:
        position_rad: Position range, rad (command and reply).
        velocity_rad_s: Velocity range, rad/s (command and reply).
        kp_nm_per_rad: Stiffness range, N·m/rad.
        kd_nm_s_per_rad: Damping range, N·m·s/rad.
        command_torque_nm: Feed-forward torque range of commands, N·m.
        reply_torque_nm: Torque range of replies, N·m (may include a current-sense buffer).
    """

    position_rad: ValueRange
    velocity_rad_s: ValueRange
    kp_nm_per_rad: ValueRange
    kd_nm_s_per_rad: ValueRange
    command_torque_nm: ValueRange
    reply_torque_nm: ValueRange


@dataclass(frozen=True, slots=True)
class MitPreset:
    """A motor preset from ``config/motors/mit.yaml`` (its ``source`` and ``notes`` are text).

    Attributes:
        ranges: Field ranges.
        reply_bytes: Reply DLC the firmware sends (6, 7 or 8).
    """

    ranges: MitRanges
    reply_bytes: int


@dataclass(frozen=True, slots=True)
class MitDrive:
    """One joint's drive on the bus.

    Attributes:
        driver_id: CAN id of the drive, 1–255 (the reply echoes it in one byte).
        ranges: Field ranges of its motor model and firmware.
        reply_bytes: Reply DLC its firmware sends (6, 7 or 8).
    """

    driver_id: int
    ranges: MitRanges
    reply_bytes: int = 8


@dataclass(frozen=True, slots=True)
class MitCommand:
    """An MIT impedance command: ``τ = torque + kp·(position − p) + kd·(velocity − v)``.

    The default instance is the passive command (all zero: no torque, no stiffness, no damping).

    Attributes:
        position_rad: Position target, rad.
        velocity_rad_s: Velocity target, rad/s.
        kp_nm_per_rad: Stiffness, N·m/rad.
        kd_nm_s_per_rad: Damping, N·m·s/rad.
        torque_nm: Feed-forward torque, N·m.
    """

    position_rad: float = 0.0
    velocity_rad_s: float = 0.0
    kp_nm_per_rad: float = 0.0
    kd_nm_s_per_rad: float = 0.0
    torque_nm: float = 0.0


@dataclass(frozen=True, slots=True)
class MitReply:
    """A drive's reply.

    Attributes:
        driver_id: Driver id from byte 0.
        position_rad: Position, rad.
        velocity_rad_s: Velocity, rad/s.
        torque_nm: Torque, N·m.
        temperature_c: Motor temperature, °C, or None for a 6-byte reply.
        error: Error code, or None for a 6- or 7-byte reply.
    """

    driver_id: int
    position_rad: float
    velocity_rad_s: float
    torque_nm: float
    temperature_c: float | None = None
    error: MitError | None = None


@dataclass(frozen=True, slots=True)
class MitRequest:
    """A frame received by the emulator: a command or a special frame for one joint.

    Attributes:
        joint: Joint index.
        payload: The decoded command, or the special frame.
    """

    joint: int
    payload: MitCommand | MitSpecial


def safe_stop_command(kd_nm_s_per_rad: float = 0.0) -> MitCommand:
    """Return zero torque with optional damping towards zero velocity.

    Args:
        kd_nm_s_per_rad: Drive-side damping, N·m·s/rad; 0 gives a passive (free) joint.

    Raises:
        EncodeError: ``kd_nm_s_per_rad`` is negative, NaN or infinite.
    """
    if not math.isfinite(kd_nm_s_per_rad) or kd_nm_s_per_rad < 0.0:
        raise EncodeError("kd_nm_s_per_rad", kd_nm_s_per_rad, "must be finite and >= 0")
    return MitCommand(kd_nm_s_per_rad=kd_nm_s_per_rad)


def recognise_special(data: bytes) -> MitSpecial | None:
    """Return the special frame ``data`` is, or None if it is not one."""
    if len(data) == COMMAND_LENGTH and data[:7] == _SPECIAL_PREFIX:
        return _SPECIAL_BY_CODE.get(data[7])
    return None


class _Field:
    """One unsigned wire field of one drive, compiled once: ``[low, high]`` ↔ ``[0, 2^bits − 1]``.

    The scaling of the reference ``math_ops.c``, rounding instead of truncating (see the
    module docstring): ``u = round((x − low)·full/span)``, ``x = u·span/full + low``.
    """

    __slots__ = ("full", "high", "low", "name", "reason", "span")

    def __init__(self, value_range: ValueRange, bits: int, name: str) -> None:
        self.name = name
        self.low = value_range.minimum
        self.high = value_range.maximum
        self.span = value_range.span
        self.full = (1 << bits) - 1
        self.reason = f"outside [{self.low}, {self.high}]"

    def encode(self, value: float, policy: OutOfRange, clamped: list[str]) -> int:
        """Quantise ``value``; a value out of range raises (RAISE) or is clamped and noted.

        Raises:
            EncodeError: ``value`` is NaN or infinite, or out of range under RAISE.
        """
        if not math.isfinite(value):
            raise EncodeError(self.name, value, "must be finite")
        if not self.low <= value <= self.high:
            if policy is OutOfRange.RAISE:
                raise EncodeError(self.name, value, self.reason)
            clamped.append(self.name)
            value = self.low if value < self.low else self.high
        return min(round((value - self.low) * self.full / self.span), self.full)

    def decode(self, raw: int) -> float:
        """Return the value of ``raw`` (in ``[0, full]``), in the range's unit."""
        return raw * self.span / self.full + self.low


_TEMPERATURE: Final = _Field(ValueRange(0.0, 255.0), 8, "temperature_c")
"""Byte 6 read as whole °C with no offset (TMotorCANControl, opensourceleg; unverified)."""


_PASSIVE_FIELDS: Final = (
    "position_rad",
    "velocity_rad_s",
    "kp_nm_per_rad",
    "kd_nm_s_per_rad",
    "command_torque_nm",
)
"""The command ranges, which must all contain the passive command's zero."""


class _MitPlan:
    """One drive's fields, ids and reply layout, compiled once by :class:`MitCodec`."""

    __slots__ = (
        "driver_id",
        "joint",
        "kd",
        "kp",
        "position",
        "reply_bytes",
        "reply_id",
        "reply_layout",
        "reply_torque",
        "torque",
        "torque_only_word",
        "velocity",
    )

    def __init__(self, joint: int, drive: MitDrive, reply_id: int | None) -> None:
        r = drive.ranges
        self.joint = joint
        self.driver_id = drive.driver_id
        self.position = _Field(r.position_rad, POSITION_BITS, "position_rad")
        self.velocity = _Field(r.velocity_rad_s, VELOCITY_BITS, "velocity_rad_s")
        self.kp = _Field(r.kp_nm_per_rad, KP_BITS, "kp_nm_per_rad")
        self.kd = _Field(r.kd_nm_s_per_rad, KD_BITS, "kd_nm_s_per_rad")
        self.torque = _Field(r.command_torque_nm, TORQUE_BITS, "torque_nm")
        self.reply_torque = _Field(r.reply_torque_nm, TORQUE_BITS, "torque_nm")
        self.reply_bytes = drive.reply_bytes
        self.reply_layout = _REPLY_LAYOUTS[drive.reply_bytes]
        self.reply_id = drive.driver_id if reply_id is None else reply_id
        unused: list[str] = []  # zero is in every range (MitCodec checks it): nothing clamps
        self.torque_only_word = (
            self.position.encode(0.0, OutOfRange.RAISE, unused) << 48
            | self.velocity.encode(0.0, OutOfRange.RAISE, unused) << 36
            | self.kp.encode(0.0, OutOfRange.RAISE, unused) << 24
            | self.kd.encode(0.0, OutOfRange.RAISE, unused) << 12
        )
        """The command word of ``MitCommand(torque_nm=τ)`` without the torque bits."""


class MitCodec:
    """Both directions of the MIT protocol for a set of drives, one per joint.

    Immutable after construction, which compiles one plan per drive (field scales, ids,
    reply layout). The daemon uses :meth:`encode_special`, :meth:`encode_command` and
    :meth:`decode_reply`; the emulator uses :meth:`decode_request` and :meth:`encode_reply`;
    the :class:`~drives.codec.DriveCodec` methods wrap them.

    Args:
        drives: One drive per joint, in joint order.
        reply_id: Arbitration id of replies (the master id, default 0), or None when the
            firmware replies on its own driver id.
        out_of_range: What encoders do with finite out-of-range values.

    Raises:
        DriveConfigError: No drives, duplicate or invalid driver id, reply length not 6/7/8,
            ``reply_id`` invalid or equal to a driver id.
    """

    __slots__ = (
        "_drive_ids",
        "_drives",
        "_feedback_ids",
        "_plans",
        "_plans_by_id",
        "_policy",
        "_reply_id",
    )

    def __init__(
        self,
        drives: Sequence[MitDrive],
        *,
        reply_id: int | None = 0,
        out_of_range: OutOfRange = OutOfRange.CLAMP,
    ) -> None:
        if not drives:
            raise DriveConfigError("drives", drives, "at least one drive is required")
        plans: dict[int, _MitPlan] = {}
        for joint, drive in enumerate(drives):
            where = f"drives[{joint}]"
            driver_id = drive.driver_id
            if isinstance(driver_id, bool) or not isinstance(driver_id, int):
                raise DriveConfigError(f"{where}.driver_id", driver_id, "must be an integer")
            if not 1 <= driver_id <= MAX_DRIVER_ID:
                raise DriveConfigError(
                    f"{where}.driver_id", driver_id, f"must be in [1, {MAX_DRIVER_ID}]"
                )
            if driver_id in plans:
                raise DriveConfigError(f"{where}.driver_id", driver_id, "duplicate")
            if drive.reply_bytes not in REPLY_LENGTHS:
                raise DriveConfigError(
                    f"{where}.reply_bytes", drive.reply_bytes, "must be 6, 7 or 8"
                )
            for name in _PASSIVE_FIELDS:
                bounds: ValueRange = getattr(drive.ranges, name)
                if not bounds.minimum <= 0.0 <= bounds.maximum:
                    reason = "must contain 0 (the passive command, sent while disabled)"
                    raise DriveConfigError(f"{where}.ranges.{name}", bounds, reason)
            plans[driver_id] = _MitPlan(joint, drive, reply_id)
        if reply_id is not None and (not 0 <= reply_id <= MAX_STANDARD_ID or reply_id in plans):
            raise DriveConfigError(
                "reply_id", reply_id, "must be an 11-bit id that is no driver id, or None"
            )
        self._drives = tuple(drives)
        self._plans = tuple(plans.values())
        self._plans_by_id = plans
        self._drive_ids = tuple(plans)
        self._reply_id = reply_id
        self._policy = out_of_range
        ids = frozenset(plans)
        self._feedback_ids = ids if reply_id is None else frozenset((reply_id,))

    # -- configuration ---------------------------------------------------------------------

    @property
    def protocol(self) -> str:
        """``"mit"``."""
        return PROTOCOL

    @property
    def drives(self) -> tuple[MitDrive, ...]:
        """The drives, by joint."""
        return self._drives

    @property
    def drive_ids(self) -> tuple[int, ...]:
        """Driver id of each joint."""
        return self._drive_ids

    @property
    def reply_id(self) -> int | None:
        """Arbitration id of replies, or None when replies use the driver id."""
        return self._reply_id

    @property
    def feedback_ids(self) -> frozenset[int]:
        """Arbitration ids of replies: ``{reply_id}``, or the driver ids."""
        return self._feedback_ids

    @property
    def command_ids(self) -> frozenset[int]:
        """Arbitration ids of commands and special frames: the driver ids."""
        return frozenset(self._plans_by_id)

    def joint_of(self, driver_id: int) -> int:
        """Return the joint index of ``driver_id``.

        Raises:
            DecodeError: Unknown driver id (field ``"driver_id"``).
        """
        return self._plan_of(driver_id, DecodeError).joint

    def _plan_of(self, driver_id: int, error: type[DecodeError | EncodeError]) -> _MitPlan:
        plan = self._plans_by_id.get(driver_id)
        if plan is None:
            raise error("driver_id", driver_id, f"not one of {sorted(self._plans_by_id)}")
        return plan

    def _plan(self, joint: int) -> _MitPlan:
        if not 0 <= joint < len(self._plans):
            raise EncodeError("joint", joint, f"must be in [0, {len(self._plans) - 1}]")
        return self._plans[joint]

    # -- daemon side -----------------------------------------------------------------------

    def encode_special(self, joint: int, special: MitSpecial) -> CanFrame:
        """Return the special frame ``FF ×7, special`` for ``joint``'s drive.

        Raises:
            EncodeError: Unknown joint.
        """
        return CanFrame(self._plan(joint).driver_id, _SPECIAL_PREFIX + bytes((special,)))

    def encode_command(self, joint: int, command: MitCommand) -> Encoded:
        """Encode an impedance command for ``joint``.

        Returns:
            The frame and the names of the :class:`MitCommand` fields that were clamped.

        Raises:
            EncodeError: Unknown joint; NaN/Inf; out of range under RAISE; or the fields encode
                to a special frame (all fields at their maximum, torque within 3 LSB of it),
                which the drive would take for enter/exit motor mode or set zero.
        """
        plan = self._plan(joint)
        policy = self._policy
        clamped: list[str] = []
        word = (
            plan.position.encode(command.position_rad, policy, clamped) << 48
            | plan.velocity.encode(command.velocity_rad_s, policy, clamped) << 36
            | plan.kp.encode(command.kp_nm_per_rad, policy, clamped) << 24
            | plan.kd.encode(command.kd_nm_s_per_rad, policy, clamped) << 12
            | plan.torque.encode(command.torque_nm, policy, clamped)
        )
        if word >> 8 == _SPECIAL_HIGH and word & 0xFF in _SPECIAL_BY_CODE:
            raise _special_error(command, word)
        frame = CanFrame(plan.driver_id, _COMMAND.pack(word))
        return Encoded(frame, frozenset(clamped) if clamped else NO_CLAMPS)

    def decode_reply(self, frame: CanFrame) -> MitReply:
        """Decode a drive's reply.

        Raises:
            DecodeError: Extended id; arbitration id not the reply id; unknown driver id in
                byte 0; length not the drive's ``reply_bytes``; unknown error code.
        """
        plan, fields = self._reply_fields(frame)
        position, velocity, torque = _reply_motion(plan, fields)
        length = len(fields)
        return MitReply(
            driver_id=plan.driver_id,
            position_rad=position,
            velocity_rad_s=velocity,
            torque_nm=torque,
            temperature_c=float(fields[4]) if length > 4 else None,
            error=_ERROR_BY_CODE[fields[5]] if length > 5 else None,
        )

    def _reply_fields(self, frame: CanFrame) -> tuple[_MitPlan, tuple[int, ...]]:
        """Check a reply; return its drive's plan and its raw fields (id, p, v|t, t, …)."""
        data = frame.data
        if frame.is_extended_id:
            raise DecodeError("is_extended_id", True, "MIT replies use 11-bit ids")
        if not data:
            raise DecodeError("length", 0, "empty reply")
        driver_id = data[0]
        expected_id = driver_id if self._reply_id is None else self._reply_id
        if frame.arbitration_id != expected_id:
            reason = f"not {self._reply_id}" if self._reply_id is not None else "not byte 0"
            raise DecodeError("arbitration_id", frame.arbitration_id, reason)
        plan = self._plans_by_id.get(driver_id)
        if plan is None:
            raise DecodeError("driver_id", driver_id, f"not one of {sorted(self._plans_by_id)}")
        if len(data) != plan.reply_layout.size:
            reason = f"driver {driver_id} sends {plan.reply_bytes}-byte replies"
            raise DecodeError("length", len(data), reason)
        fields: tuple[int, ...] = plan.reply_layout.unpack(data)
        if len(fields) > 5 and fields[5] not in _ERROR_BY_CODE:
            raise DecodeError("error", fields[5], "unknown MIT error code")
        return plan, fields

    # -- emulator side ---------------------------------------------------------------------

    def decode_request(self, frame: CanFrame) -> MitRequest:
        """Decode a command or special frame received by a drive.

        Raises:
            DecodeError: Extended id, unknown driver id, or length not 8.
        """
        if frame.is_extended_id:
            raise DecodeError("is_extended_id", True, "MIT commands use 11-bit ids")
        plan = self._plans_by_id.get(frame.arbitration_id)
        if plan is None:
            ids = sorted(self._plans_by_id)
            raise DecodeError("arbitration_id", frame.arbitration_id, f"not one of {ids}")
        if len(frame.data) != COMMAND_LENGTH:
            raise DecodeError("length", len(frame.data), "MIT commands are 8 bytes")
        (word,) = _COMMAND.unpack(frame.data)
        if word >> 8 == _SPECIAL_HIGH and word & 0xFF in _SPECIAL_BY_CODE:
            return MitRequest(plan.joint, _SPECIAL_BY_CODE[word & 0xFF])
        command = MitCommand(
            position_rad=plan.position.decode(word >> 48),
            velocity_rad_s=plan.velocity.decode((word >> 36) & 0xFFF),
            kp_nm_per_rad=plan.kp.decode((word >> 24) & 0xFFF),
            kd_nm_s_per_rad=plan.kd.decode((word >> 12) & 0xFFF),
            torque_nm=plan.torque.decode(word & 0xFFF),
        )
        return MitRequest(plan.joint, command)

    def encode_reply(self, reply: MitReply) -> Encoded:
        """Encode a drive's reply in the length its firmware sends.

        A 6-byte reply drops ``temperature_c``; a 7-byte reply drops nothing else but needs
        ``temperature_c``; an 8-byte reply needs ``temperature_c`` and ``error``.

        Returns:
            The frame and the names of the :class:`MitReply` fields that were clamped.

        Raises:
            EncodeError: Unknown driver id; NaN/Inf; out of range under RAISE; a temperature or
                error the reply length needs is None; a non-zero error a 6/7-byte reply
                cannot carry.
        """
        plan = self._plan_of(reply.driver_id, EncodeError)
        policy = self._policy
        clamped: list[str] = []
        p = plan.position.encode(reply.position_rad, policy, clamped)
        v = plan.velocity.encode(reply.velocity_rad_s, policy, clamped)
        t = plan.reply_torque.encode(reply.torque_nm, policy, clamped)
        fields = [plan.driver_id, p, v << 4 | t >> 8, t & 0xFF]
        if plan.reply_bytes >= 7:
            if reply.temperature_c is None:
                raise EncodeError("temperature_c", None, "7- and 8-byte replies carry one")
            fields.append(_TEMPERATURE.encode(reply.temperature_c, policy, clamped))
        if plan.reply_bytes == 8:
            if reply.error is None:
                raise EncodeError("error", None, "8-byte replies carry an error code")
            if reply.error not in _ERROR_BY_CODE:
                raise EncodeError("error", reply.error, "not an MIT error code")
            fields.append(reply.error)
        elif reply.error not in (None, MitError.NONE):
            raise EncodeError("error", reply.error, f"{plan.reply_bytes}-byte replies have none")
        frame = CanFrame(plan.reply_id, plan.reply_layout.pack(*fields))
        return Encoded(frame, frozenset(clamped) if clamped else NO_CLAMPS)

    # -- DriveCodec ------------------------------------------------------------------------

    def encode_torques(self, torques_nm: Sequence[float]) -> EncodedBatch:
        """Encode one pure torque command (Kp = Kd = 0) per joint, in joint order.

        Real-time: one frame per joint, one clamp list, the result.

        Raises:
            EncodeError: Not one torque per joint; NaN/Inf; out of range under RAISE.
        """
        if len(torques_nm) != len(self._plans):
            raise EncodeError("torques_nm", len(torques_nm), f"expected {len(self._plans)}")
        frames = []
        clamps: list[tuple[int, str]] = []
        for plan, torque_nm in zip(self._plans, torques_nm, strict=True):
            clamped: list[str] = []
            word = plan.torque_only_word | plan.torque.encode(torque_nm, self._policy, clamped)
            if word >> 8 == _SPECIAL_HIGH and word & 0xFF in _SPECIAL_BY_CODE:
                raise _special_error(MitCommand(torque_nm=torque_nm), word)
            frames.append(CanFrame(plan.driver_id, _COMMAND.pack(word)))
            if clamped:
                clamps.append((plan.joint, "torque_nm"))
        return EncodedBatch(tuple(frames), frozenset(clamps) if clamps else NO_JOINT_CLAMPS)

    def describe_fault(self, fault_code: int) -> str:
        """An error code (reply byte 7) and its :class:`MitError` name: ``error 1
        (over-temperature)``."""
        error = _ERROR_BY_CODE.get(fault_code)
        name = "unknown" if error is None else error.name.lower().replace("_", "-")
        return f"error {fault_code} ({name})"

    def decode_feedback(self, frame: CanFrame) -> FeedbackPart:
        """Decode a reply; reports FAULT (error ≠ 0) only for 8-byte replies.

        Real-time: one unpack, the result.
        """
        plan, fields = self._reply_fields(frame)
        position, velocity, torque = _reply_motion(plan, fields)
        length = len(fields)
        if length <= 5:
            return FeedbackPart(
                plan.joint,
                position_rad=position,
                velocity_rad_s=velocity,
                torque_nm=torque,
                temperature_c=float(fields[4]) if length > 4 else None,
            )
        return FeedbackPart(
            plan.joint,
            position_rad=position,
            velocity_rad_s=velocity,
            torque_nm=torque,
            temperature_c=float(fields[4]),
            fault_code=fields[5],
            flags=_FAULT if fields[5] else NO_FLAGS,
            flags_known=_FAULT,
        )

    def encode_feedback(self, joint: int, feedback: JointFeedback) -> EncodedBatch:
        """Encode ``feedback`` as ``joint``'s reply.

        ``fault_code`` must be a :class:`MitError` value and the FAULT flag must agree with it;
        no other flag can be carried.

        Raises:
            EncodeError: As :meth:`encode_reply`, or flags/fault code the reply cannot carry.
        """
        plan = self._plan(joint)
        flags = int(feedback.flags)
        if flags & ~_FAULT:
            raise EncodeError("flags", feedback.flags, "MIT replies carry only FAULT")
        if bool(flags & _FAULT) != (feedback.fault_code != 0):
            raise EncodeError("flags", feedback.flags, "FAULT must be set iff fault_code != 0")
        error = _ERROR_BY_CODE.get(feedback.fault_code)
        if error is None:
            raise EncodeError("fault_code", feedback.fault_code, "not an MIT error code")
        reply = MitReply(
            driver_id=plan.driver_id,
            position_rad=feedback.position_rad,
            velocity_rad_s=feedback.velocity_rad_s,
            torque_nm=feedback.torque_nm,
            temperature_c=feedback.temperature_c,
            error=error if plan.reply_bytes == 8 or error else None,
        )
        encoded = self.encode_reply(reply)
        clamps = frozenset((joint, name) for name in encoded.clamped)
        return EncodedBatch((encoded.frame,), clamps or NO_JOINT_CLAMPS)

    def decode_command(self, frame: CanFrame) -> JointCommand | None:
        """Decode a command frame; special frames return None (see :meth:`decode_request`)."""
        request = self.decode_request(frame)
        command = request.payload
        if isinstance(command, MitSpecial):
            return None
        return JointCommand(
            joint=request.joint,
            torque_nm=command.torque_nm,
            position_rad=command.position_rad,
            velocity_rad_s=command.velocity_rad_s,
            kp_nm_per_rad=command.kp_nm_per_rad,
            kd_nm_s_per_rad=command.kd_nm_s_per_rad,
        )


def _special_error(command: MitCommand, word: int) -> EncodeError:
    """The error for a command whose word is a special frame's."""
    special = _SPECIAL_BY_CODE[word & 0xFF]
    return EncodeError("command", command, f"encodes to the {special.name} special frame")


def _reply_motion(plan: _MitPlan, fields: tuple[int, ...]) -> tuple[float, float, float]:
    """Position, velocity and torque of a reply's raw fields ``(id, p, v << 4 | t >> 8, t)``."""
    return (
        plan.position.decode(fields[1]),
        plan.velocity.decode(fields[2] >> 4),
        plan.reply_torque.decode((fields[2] & 0xF) << 8 | fields[3]),
    )


# -- plain-dict configuration ----------------------------------------------------------------

_RANGE_KEYS: Final = frozenset(
    ("position_rad", "velocity_rad_s", "kp_nm_per_rad", "kd_nm_s_per_rad")
)
_TORQUE_KEYS: Final = frozenset(("torque_nm", "command_torque_nm", "reply_torque_nm"))


def _range(mapping: Mapping[str, object], key: str, path: str) -> ValueRange:
    low, high = _config.as_bounds(mapping[key], _config.join(path, key))
    return ValueRange(low, high)


def mit_ranges_from_dict(mapping: object, path: str = "") -> MitRanges:
    """Build :class:`MitRanges` from a plain mapping of ``[min, max]`` pairs.

    Keys: ``position_rad``, ``velocity_rad_s``, ``kp_nm_per_rad``, ``kd_nm_s_per_rad``, and
    either ``torque_nm`` (command and reply) or both ``command_torque_nm`` and
    ``reply_torque_nm``. Kp and Kd minima must be >= 0.

    Args:
        mapping: The mapping, e.g. ``yaml.safe_load(...)["AK80-9"]["ranges"]``.
        path: Dotted path of ``mapping`` for error messages.

    Raises:
        DriveConfigError: Unknown, missing or conflicting key, non-numeric bound, min >= max;
            ``field`` is the dotted key path.
    """
    ranges = _config.as_mapping(mapping, path)
    _config.check_keys(ranges, path, required=_RANGE_KEYS, optional=_TORQUE_KEYS)
    if "torque_nm" in ranges:
        for key in ("command_torque_nm", "reply_torque_nm"):
            if key in ranges:
                raise DriveConfigError(
                    _config.join(path, key),
                    ranges[key],
                    "give torque_nm or command/reply_torque_nm, not both",
                )
        command_torque = reply_torque = _range(ranges, "torque_nm", path)
    else:
        for key in ("command_torque_nm", "reply_torque_nm"):
            if key not in ranges:
                raise DriveConfigError(
                    _config.join(path, key), None, "required key is missing (or give torque_nm)"
                )
        command_torque = _range(ranges, "command_torque_nm", path)
        reply_torque = _range(ranges, "reply_torque_nm", path)
    result = MitRanges(
        position_rad=_range(ranges, "position_rad", path),
        velocity_rad_s=_range(ranges, "velocity_rad_s", path),
        kp_nm_per_rad=_range(ranges, "kp_nm_per_rad", path),
        kd_nm_s_per_rad=_range(ranges, "kd_nm_s_per_rad", path),
        command_torque_nm=command_torque,
        reply_torque_nm=reply_torque,
    )
    for key in ("kp_nm_per_rad", "kd_nm_s_per_rad"):
        gain: ValueRange = getattr(result, key)
        if gain.minimum < 0.0:
            raise DriveConfigError(_config.join(path, key), ranges[key], "gains must be >= 0")
    return result


def _preset(mapping: object, path: str) -> MitPreset:
    """Build a :class:`MitPreset` from one entry of ``config/motors/mit.yaml``.

    Keys: ``source`` (str), ``ranges`` (see :func:`mit_ranges_from_dict`), optional
    ``reply_bytes`` (6, 7 or 8; default 8) and ``notes`` (str).
    """
    preset = _config.as_mapping(mapping, path)
    _config.check_keys(
        preset,
        path,
        required=frozenset(("source", "ranges")),
        optional=frozenset(("reply_bytes", "notes")),
    )
    result = MitPreset(
        ranges=mit_ranges_from_dict(preset["ranges"], _config.join(path, "ranges")),
        reply_bytes=_config.as_int(
            preset.get("reply_bytes", 8),
            _config.join(path, "reply_bytes"),
            minimum=REPLY_LENGTHS[0],
            maximum=REPLY_LENGTHS[-1],
        ),
    )
    _config.check_text(preset, path)
    return result


def mit_presets_from_dict(document: object) -> dict[str, MitPreset]:
    """Build every preset of a ``config/motors/mit.yaml`` document (model name → preset).

    Raises:
        DriveConfigError: Naming the dotted key path, starting with the model name.
    """
    presets = _config.as_presets(document)
    return {model: _preset(entry, model) for model, entry in presets.items()}
