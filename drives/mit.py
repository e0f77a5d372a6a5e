"""MIT mini-cheetah protocol, as spoken by T-Motor AK-series and CubeMars drives in "MIT mode".

Classic CAN 2.0A, 1 Mbit/s. Sources: bgkatz/motorcontrol ``Core/Src/can.c`` (``pack_reply``,
``unpack_cmd``) and ``Core/Src/math_ops.c``; CubeMars "AK Series Actuator Driver Manual" V1.0.8
§5.3 pp. 48–49; neurobionics/TMotorCANControl ``mit_can.py`` (research/peers.md §2.6, §3.1).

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
buffer. Pure: no I/O, no clock, no logging.
"""

from __future__ import annotations

import enum
import math
import struct
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from types import MappingProxyType
from typing import Final

from drives import _config
from drives._fast import slot_twin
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
    _encoded,
    _encoded_batch,
    _feedback_part,
    _joint_command,
    out_of_range_from_config,
)
from drives.errors import DecodeError, DriveConfigError, EncodeError
from drives.frame import MAX_STANDARD_ID, CanFrame, _is_plain_standard_id, _unchecked_frame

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
    "codec_from_dict",
    "encode_special",
    "float_to_uint",
    "mit_drive_from_dict",
    "mit_preset_from_dict",
    "mit_presets_from_dict",
    "mit_ranges_from_dict",
    "recognise_special",
    "safe_stop_command",
    "torque_command",
    "uint_to_float",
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
_TEMPERATURE_BYTE_MAX: Final = 0xFF
_SPECIAL_PREFIX: Final = b"\xff" * 7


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
    """A motor preset from ``config/motors/mit.yaml``.

    Attributes:
        model: Preset name (``"AK80-9"``).
        ranges: Field ranges.
        reply_bytes: Reply DLC the firmware sends (6, 7 or 8).
        source: Where the ranges come from.
        notes: Free text (firmware caveats).
    """

    model: str
    ranges: MitRanges
    reply_bytes: int
    source: str
    notes: str = ""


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


_SPECIAL_VALUES: Final = frozenset(int(s) for s in MitSpecial)
_FAULT_BIT: Final = int(FeedbackFlag.FAULT)
_TEMPERATURE_RANGE: Final = ValueRange(0.0, float(_TEMPERATURE_BYTE_MAX))
"""Byte 6 read as whole °C with no offset (TMotorCANControl, opensourceleg; unverified)."""


def torque_command(torque_nm: float) -> MitCommand:
    """Return a pure torque command: Kp = Kd = 0 and feed-forward ``torque_nm`` (N·m)."""
    return MitCommand(torque_nm=torque_nm)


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


def float_to_uint(
    value: float, value_range: ValueRange, bits: int, *, field: str
) -> tuple[int, bool]:
    """Quantise ``value`` into a ``bits``-wide unsigned field spanning ``value_range``.

    Values outside the range are clamped to its bounds first; the flag says so.

    Args:
        value: Value in the range's unit.
        value_range: Range the field spans.
        bits: Field width.
        field: Field name for errors.

    Returns:
        ``(round((value − min)·(2^bits − 1)/span), clamped)``.

    Raises:
        EncodeError: ``value`` is NaN or infinite.
    """
    if not math.isfinite(value):
        raise EncodeError(field, value, "must be finite")
    low, high = value_range.minimum, value_range.maximum
    clamped = False
    if value < low:
        value, clamped = low, True
    elif value > high:
        value, clamped = high, True
    full_scale = (1 << bits) - 1
    return min(round((value - low) * full_scale / (high - low)), full_scale), clamped


def uint_to_float(raw: int, value_range: ValueRange, bits: int) -> float:
    """Return the value of a ``bits``-wide unsigned field spanning ``value_range``.

    ``raw`` must be in ``[0, 2^bits − 1]`` (the decoder masks it out of the frame).
    """
    return raw * value_range.span / ((1 << bits) - 1) + value_range.minimum


def encode_special(driver_id: int, special: MitSpecial) -> CanFrame:
    """Return the special frame ``FF ×7, special`` addressed to ``driver_id``."""
    return CanFrame(driver_id, _SPECIAL_PREFIX + bytes((special,)))


def recognise_special(data: bytes) -> MitSpecial | None:
    """Return the special frame ``data`` is, or None if it is not one."""
    if len(data) == COMMAND_LENGTH and data[:7] == _SPECIAL_PREFIX and data[7] in _SPECIAL_VALUES:
        return MitSpecial(data[7])
    return None


def _quantise(
    value: float,
    value_range: ValueRange,
    bits: int,
    field: str,
    policy: OutOfRange,
    clamped: list[str],
) -> int:
    """:func:`float_to_uint` under ``policy``: a clamp raises or is appended to ``clamped``."""
    raw, was_clamped = float_to_uint(value, value_range, bits, field=field)
    if was_clamped:
        if policy is OutOfRange.RAISE:
            raise EncodeError(
                field, value, f"outside [{value_range.minimum}, {value_range.maximum}]"
            )
        clamped.append(field)
    return raw


# -- the per-tick path -------------------------------------------------------------------------
#
# MitCodec precomputes, per drive, everything that depends on configuration only: each field's
# range as (low, high, 2^bits − 1, high − low, field name, clamp reason), the frame constructor
# and, for encode_torques, the fixed bits of a pure torque command. The arithmetic is exactly
# float_to_uint / uint_to_float's (same operations in the same order), so every frame, value,
# clamp set and error is the one the plain functions give; tests/drives/test_drives_fast_paths.py
# checks it against a straightforward reference.

_Field = tuple[float, float, int, float, str, str]
"""A field's (low, high, full scale, span, field name, reason of a clamp under RAISE)."""
_MakeFrame = Callable[[int, bytes], CanFrame]

_U64: Final = struct.Struct(">Q")
"""A command or special frame as one big-endian word."""
_REPLY_LAYOUTS: Final = MappingProxyType(
    {6: struct.Struct(">BHHB"), 7: struct.Struct(">BHHBB"), 8: struct.Struct(">BHHBBB")}
)
"""Replies by length: id, p, v[11:0]<<4 | t[11:8], t[7:0] (, temperature (, error))."""
_SPECIAL_HIGH: Final = (1 << 56) - 1
"""A command word ``w`` is a special frame iff ``w >> 8`` is this (and the low byte a special)."""
_SPECIAL_BY_VALUE: Final = MappingProxyType({int(s): s for s in MitSpecial})
_ERROR_BY_BYTE: Final = tuple({int(e): e for e in MitError}.get(code) for code in range(256))
"""``MitError(b)`` for every byte value, None where no error code has it."""
_FAULT: Final = FeedbackFlag.FAULT
_RAISE: Final = OutOfRange.RAISE
_isfinite: Final = math.isfinite


def _field(value_range: ValueRange, bits: int, field: str) -> _Field:
    low, high = value_range.minimum, value_range.maximum
    return (low, high, (1 << bits) - 1, high - low, field, f"outside [{low}, {high}]")


_TEMPERATURE_FIELD: Final = _field(_TEMPERATURE_RANGE, 8, "temperature_c")


def _quantise_field(value: float, spec: _Field, raise_: bool, clamped: list[str]) -> int:
    """:func:`_quantise` with a precomputed field (identical results and errors)."""
    low, high, full, span, field, reason = spec
    if not _isfinite(value):
        raise EncodeError(field, value, "must be finite")
    if low <= value <= high:
        raw: int = round((value - low) * full / span)
        return raw if raw < full else full
    if raise_:
        raise EncodeError(field, value, reason)
    clamped.append(field)
    raw = round(((low if value < low else high) - low) * full / span)
    return raw if raw < full else full


def _frame_maker(arbitration_id: object) -> _MakeFrame:
    """The unchecked constructor for an id the validating one accepts, else the validating one."""
    return _unchecked_frame if _is_plain_standard_id(arbitration_id) else CanFrame


_MitCommandSlots: Final = slot_twin(MitCommand)
_MitReplySlots: Final = slot_twin(MitReply)
_MitRequestSlots: Final = slot_twin(MitRequest)


def _mit_command(p: float, v: float, kp: float, kd: float, t: float) -> MitCommand:
    obj = _MitCommandSlots()
    obj.position_rad = p
    obj.velocity_rad_s = v
    obj.kp_nm_per_rad = kp
    obj.kd_nm_s_per_rad = kd
    obj.torque_nm = t
    obj.__class__ = MitCommand
    result: MitCommand = obj
    return result


def _mit_reply(
    driver_id: int,
    p: float,
    v: float,
    t: float,
    temperature: float | None,
    error: MitError | None,
) -> MitReply:
    obj = _MitReplySlots()
    obj.driver_id = driver_id
    obj.position_rad = p
    obj.velocity_rad_s = v
    obj.torque_nm = t
    obj.temperature_c = temperature
    obj.error = error
    obj.__class__ = MitReply
    result: MitReply = obj
    return result


def _mit_request(joint: int, payload: MitCommand | MitSpecial) -> MitRequest:
    obj = _MitRequestSlots()
    obj.joint = joint
    obj.payload = payload
    obj.__class__ = MitRequest
    result: MitRequest = obj
    return result


_CommandPlan = tuple[int, _MakeFrame, _Field, _Field, _Field, _Field, _Field]
"""Per joint: driver id, frame constructor, position, velocity, Kp, Kd, torque fields."""
_TorquePlan = tuple[int, _MakeFrame, int, _Field]
"""Per joint: driver id, frame constructor, the word of a zero command without torque bits,
torque field; None for a drive whose zero position/velocity/gains clamp or could form a
special frame (encode_torques then takes encode_command's path)."""
_RequestPlan = tuple[int, float, float, float, float, float, float, float, float, float, float]
"""Per driver id: joint, then (low, span) of position, velocity, Kp, Kd, command torque."""
_ReplyPlan = tuple[
    int, MitDrive, int, int, bool, _MakeFrame, _Field, _Field, _Field, float, float, float, float,
    float, float,
]  # fmt: skip
"""Per driver id: joint, drive, reply length (6/7/8), reply arbitration id, driver id is an
int, frame constructor, position/velocity/torque fields, (low, span) of position, velocity,
reply torque."""


def _torque_plan(drive: MitDrive, policy: OutOfRange) -> _TorquePlan | None:
    ranges = drive.ranges
    clamped: list[str] = []
    try:
        p = _quantise(0.0, ranges.position_rad, POSITION_BITS, "position_rad", policy, clamped)
        v = _quantise(0.0, ranges.velocity_rad_s, VELOCITY_BITS, "velocity_rad_s", policy, clamped)
        kp = _quantise(0.0, ranges.kp_nm_per_rad, KP_BITS, "kp_nm_per_rad", policy, clamped)
        kd = _quantise(0.0, ranges.kd_nm_s_per_rad, KD_BITS, "kd_nm_s_per_rad", policy, clamped)
    except EncodeError:
        return None
    word = (p << 48) | (v << 36) | (kp << 24) | (kd << 12)
    if clamped or word >> 12 == (1 << 52) - 1:
        return None
    torque = _field(ranges.command_torque_nm, TORQUE_BITS, "torque_nm")
    return (drive.driver_id, _frame_maker(drive.driver_id), word, torque)


class MitCodec:
    """Both directions of the MIT protocol for a set of drives, one per joint.

    Immutable after construction. The daemon uses :meth:`encode_special`,
    :meth:`encode_command` and :meth:`decode_reply`; the emulator uses :meth:`decode_request`
    and :meth:`encode_reply`; the :class:`~drives.codec.DriveCodec` methods wrap them.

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
        "_by_id",
        "_command_ids",
        "_command_plans",
        "_drive_ids",
        "_drives",
        "_feedback_ids",
        "_out_of_range",
        "_raise",
        "_reply_id",
        "_reply_plans",
        "_request_plans",
        "_special_frames",
        "_torque_plans",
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
        by_id: dict[int, int] = {}
        for joint, drive in enumerate(drives):
            if not 1 <= drive.driver_id <= MAX_DRIVER_ID:
                raise DriveConfigError(
                    f"drives[{joint}].driver_id",
                    drive.driver_id,
                    f"must be in [1, {MAX_DRIVER_ID}]",
                )
            if drive.driver_id in by_id:
                raise DriveConfigError(f"drives[{joint}].driver_id", drive.driver_id, "duplicate")
            if drive.reply_bytes not in REPLY_LENGTHS:
                raise DriveConfigError(
                    f"drives[{joint}].reply_bytes", drive.reply_bytes, "must be 6, 7 or 8"
                )
            by_id[drive.driver_id] = joint
        if reply_id is not None and (not 0 <= reply_id <= MAX_STANDARD_ID or reply_id in by_id):
            raise DriveConfigError(
                "reply_id", reply_id, "must be an 11-bit id that is no driver id, or None"
            )
        self._drives = tuple(drives)
        self._by_id = by_id
        self._reply_id = reply_id
        self._out_of_range = out_of_range
        self._raise = out_of_range is _RAISE
        self._drive_ids = tuple(d.driver_id for d in self._drives)
        self._command_ids = frozenset(self._drive_ids)
        self._feedback_ids = self._command_ids if reply_id is None else frozenset((reply_id,))
        self._command_plans = tuple(self._command_plan(d) for d in self._drives)
        self._torque_plans = tuple(_torque_plan(d, out_of_range) for d in self._drives)
        self._request_plans = {d.driver_id: self._request_plan(j, d) for j, d in enumerate(drives)}
        self._reply_plans = {d.driver_id: self._reply_plan(j, d) for j, d in enumerate(drives)}
        self._special_frames = tuple(
            {s: encode_special(d.driver_id, s) for s in MitSpecial}
            if _is_plain_standard_id(d.driver_id)
            else {}
            for d in self._drives
        )

    @staticmethod
    def _command_plan(drive: MitDrive) -> _CommandPlan:
        r = drive.ranges
        return (
            drive.driver_id,
            _frame_maker(drive.driver_id),
            _field(r.position_rad, POSITION_BITS, "position_rad"),
            _field(r.velocity_rad_s, VELOCITY_BITS, "velocity_rad_s"),
            _field(r.kp_nm_per_rad, KP_BITS, "kp_nm_per_rad"),
            _field(r.kd_nm_s_per_rad, KD_BITS, "kd_nm_s_per_rad"),
            _field(r.command_torque_nm, TORQUE_BITS, "torque_nm"),
        )

    @staticmethod
    def _request_plan(joint: int, drive: MitDrive) -> _RequestPlan:
        r = drive.ranges
        return (
            joint,
            r.position_rad.minimum,
            r.position_rad.span,
            r.velocity_rad_s.minimum,
            r.velocity_rad_s.span,
            r.kp_nm_per_rad.minimum,
            r.kp_nm_per_rad.span,
            r.kd_nm_s_per_rad.minimum,
            r.kd_nm_s_per_rad.span,
            r.command_torque_nm.minimum,
            r.command_torque_nm.span,
        )

    def _reply_plan(self, joint: int, drive: MitDrive) -> _ReplyPlan:
        r = drive.ranges
        arbitration_id = drive.driver_id if self._reply_id is None else self._reply_id
        return (
            joint,
            drive,
            int(drive.reply_bytes),
            arbitration_id,
            type(drive.driver_id) is int,
            _frame_maker(arbitration_id),
            _field(r.position_rad, POSITION_BITS, "position_rad"),
            _field(r.velocity_rad_s, VELOCITY_BITS, "velocity_rad_s"),
            _field(r.reply_torque_nm, TORQUE_BITS, "torque_nm"),
            r.position_rad.minimum,
            r.position_rad.span,
            r.velocity_rad_s.minimum,
            r.velocity_rad_s.span,
            r.reply_torque_nm.minimum,
            r.reply_torque_nm.span,
        )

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
        return self._command_ids

    def joint_of(self, driver_id: int) -> int:
        """Return the joint index of ``driver_id``.

        Raises:
            DecodeError: Unknown driver id (field ``"driver_id"``).
        """
        joint = self._by_id.get(driver_id)
        if joint is None:
            raise DecodeError("driver_id", driver_id, f"not one of {sorted(self._by_id)}")
        return joint

    def _drive(self, joint: int) -> MitDrive:
        if not 0 <= joint < len(self._drives):
            raise EncodeError("joint", joint, f"must be in [0, {len(self._drives) - 1}]")
        return self._drives[joint]

    # -- daemon side -----------------------------------------------------------------------

    def encode_special(self, joint: int, special: MitSpecial) -> CanFrame:
        """Return the special frame for ``joint``'s drive.

        Raises:
            EncodeError: Unknown joint.
        """
        driver_id = self._drive(joint).driver_id
        if type(special) is MitSpecial:
            frame = self._special_frames[joint].get(special)
            if frame is not None:
                return frame
        return encode_special(driver_id, special)

    def encode_command(self, joint: int, command: MitCommand) -> Encoded:
        """Encode an impedance command for ``joint``.

        Real-time: one frame, one small list; no other allocation unless a field is clamped.

        Returns:
            The frame and the names of the :class:`MitCommand` fields that were clamped.

        Raises:
            EncodeError: Unknown joint; NaN/Inf; out of range under RAISE; or the fields encode
                to a special frame (all fields at their maximum, torque within 3 LSB of it),
                which the drive would take for enter/exit motor mode or set zero.
        """
        if not 0 <= joint < len(self._drives):
            self._drive(joint)  # raises
        driver_id, make_frame, fp, fv, fkp, fkd, ft = self._command_plans[joint]
        raise_ = self._raise
        clamped: list[str] = []
        word = (
            (_quantise_field(command.position_rad, fp, raise_, clamped) << 48)
            | (_quantise_field(command.velocity_rad_s, fv, raise_, clamped) << 36)
            | (_quantise_field(command.kp_nm_per_rad, fkp, raise_, clamped) << 24)
            | (_quantise_field(command.kd_nm_s_per_rad, fkd, raise_, clamped) << 12)
            | _quantise_field(command.torque_nm, ft, raise_, clamped)
        )
        if word >> 8 == _SPECIAL_HIGH:
            special = _SPECIAL_BY_VALUE.get(word & 0xFF)
            if special is not None:
                raise EncodeError(
                    "command", command, f"encodes to the {special.name} special frame"
                )
        frame = make_frame(driver_id, _U64.pack(word))
        return _encoded(frame, frozenset(clamped) if clamped else NO_CLAMPS)

    def decode_reply(self, frame: CanFrame) -> MitReply:
        """Decode a drive's reply.

        Real-time: allocates the result only.

        Raises:
            DecodeError: Extended id; arbitration id not the reply id; unknown driver id in
                byte 0; length not the drive's ``reply_bytes``; unknown error code.
        """
        plan, fields = self._reply_fields(frame)
        error = None if plan[2] < 8 else _ERROR_BY_BYTE[fields[5]]
        return _mit_reply(
            fields[0],
            fields[1] * plan[10] / 65535 + plan[9],
            (fields[2] >> 4) * plan[12] / 4095 + plan[11],
            (((fields[2] & 0xF) << 8) | fields[3]) * plan[14] / 4095 + plan[13],
            None if plan[2] < 7 else float(fields[4]),
            error,
        )

    def _reply_fields(self, frame: CanFrame) -> tuple[_ReplyPlan, tuple[int, ...]]:
        """Check a reply as :meth:`decode_reply` does; return its drive's plan and raw fields."""
        data = frame.data
        if frame.is_extended_id:
            raise DecodeError("is_extended_id", True, "MIT replies use 11-bit ids")
        if not data:
            raise DecodeError("length", 0, "empty reply")
        driver_id = data[0]
        if self._reply_id is None:
            if frame.arbitration_id != driver_id:
                raise DecodeError(
                    "arbitration_id", frame.arbitration_id, f"reply of driver {driver_id}"
                )
        elif frame.arbitration_id != self._reply_id:
            raise DecodeError("arbitration_id", frame.arbitration_id, f"not {self._reply_id}")
        plan = self._reply_plans.get(driver_id)
        if plan is None:  # as joint_of
            raise DecodeError("driver_id", driver_id, f"not one of {sorted(self._by_id)}")
        length = plan[2]
        if len(data) != length:
            reply_bytes = plan[1].reply_bytes
            raise DecodeError(
                "length", len(data), f"driver {driver_id} sends {reply_bytes}-byte replies"
            )
        fields = _REPLY_LAYOUTS[length].unpack(data)
        if length == 8 and _ERROR_BY_BYTE[fields[5]] is None:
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
        plan = self._request_plans.get(frame.arbitration_id)
        if plan is None:
            raise DecodeError(
                "arbitration_id", frame.arbitration_id, f"not one of {sorted(self._by_id)}"
            )
        data = frame.data
        if len(data) != COMMAND_LENGTH:
            raise DecodeError("length", len(data), "MIT commands are 8 bytes")
        (word,) = _U64.unpack(data)
        if word >> 8 == _SPECIAL_HIGH:
            special = _SPECIAL_BY_VALUE.get(word & 0xFF)
            if special is not None:
                return _mit_request(plan[0], special)
        joint, pl, ps, vl, vs, kpl, kps, kdl, kds, tl, ts = plan
        command = _mit_command(
            (word >> 48) * ps / 65535 + pl,
            ((word >> 36) & 0xFFF) * vs / 4095 + vl,
            ((word >> 24) & 0xFFF) * kps / 4095 + kpl,
            ((word >> 12) & 0xFFF) * kds / 4095 + kdl,
            (word & 0xFFF) * ts / 4095 + tl,
        )
        return _mit_request(joint, command)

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
        plan = self._reply_plans.get(reply.driver_id)
        if plan is None:
            raise EncodeError("driver_id", reply.driver_id, f"not one of {sorted(self._by_id)}")
        _, drive, length, arbitration_id, int_id, make_frame, fp, fv, ft = plan[:9]
        raise_ = self._raise
        clamped: list[str] = []
        p = _quantise_field(reply.position_rad, fp, raise_, clamped)
        v = _quantise_field(reply.velocity_rad_s, fv, raise_, clamped)
        t = _quantise_field(reply.torque_nm, ft, raise_, clamped)
        driver_id = drive.driver_id
        word = (driver_id << 40) | (p << 24) | (v << 12) | t if int_id else 0
        if length >= 7:
            temperature = reply.temperature_c
            if temperature is None:
                raise EncodeError(
                    "temperature_c", None, "7- and 8-byte replies carry a temperature"
                )
            word = (word << 8) | _quantise_field(temperature, _TEMPERATURE_FIELD, raise_, clamped)
        error = reply.error
        if length == 8:
            if error is None:
                raise EncodeError("error", None, "8-byte replies carry an error code")
            if type(error) is not MitError:
                try:
                    error = MitError(error)
                except ValueError:
                    raise EncodeError("error", reply.error, "not an MIT error code") from None
            word = (word << 8) | error
        elif error not in (None, MitError.NONE):
            raise EncodeError("error", error, f"{drive.reply_bytes}-byte replies have none")
        if int_id:
            data = word.to_bytes(length, "big")
        else:  # the reference path, for its exact TypeError on a driver id that is no int
            head = [driver_id, p >> 8, p & 0xFF, v >> 4, ((v & 0xF) << 4) | (t >> 8), t & 0xFF]
            data = bytes(head + list(word.to_bytes(length - 6, "big") if length > 6 else b""))
        frame = make_frame(arbitration_id, data)
        return _encoded(frame, frozenset(clamped) if clamped else NO_CLAMPS)

    # -- DriveCodec ------------------------------------------------------------------------

    def encode_torques(self, torques_nm: Sequence[float]) -> EncodedBatch:
        """Encode one pure torque command (Kp = Kd = 0) per joint, in joint order.

        Raises:
            EncodeError: Not one torque per joint; NaN/Inf; out of range under RAISE.
        """
        plans = self._torque_plans
        if len(torques_nm) != len(plans):
            raise EncodeError("torques_nm", len(torques_nm), f"expected {len(self._drives)}")
        frames: list[CanFrame] = []
        clamps: list[tuple[int, str]] | None = None
        raise_ = self._raise
        for joint, torque in enumerate(torques_nm):
            plan = plans[joint] if joint < len(plans) else None
            if plan is None:  # a drive without a torque plan: the general path
                encoded = self.encode_command(joint, MitCommand(torque_nm=torque))
                frames.append(encoded.frame)
                if encoded.clamped:
                    clamps = [] if clamps is None else clamps
                    clamps.extend((joint, name) for name in encoded.clamped)
                continue
            driver_id, make_frame, word, (low, high, full, span, _, reason) = plan
            if not _isfinite(torque):
                raise EncodeError("torque_nm", torque, "must be finite")
            if low <= torque <= high:
                raw: int = round((torque - low) * full / span)
            else:
                if raise_:
                    raise EncodeError("torque_nm", torque, reason)
                clamps = [] if clamps is None else clamps
                clamps.append((joint, "torque_nm"))
                raw = round(((low if torque < low else high) - low) * full / span)
            frames.append(make_frame(driver_id, _U64.pack(word | (raw if raw < full else full))))
        return _encoded_batch(tuple(frames), frozenset(clamps) if clamps else NO_JOINT_CLAMPS)

    def decode_feedback(self, frame: CanFrame) -> FeedbackPart:
        """Decode a reply; reports FAULT (error ≠ 0) only for 8-byte replies."""
        plan, fields = self._reply_fields(frame)
        length = plan[2]
        position = fields[1] * plan[10] / 65535 + plan[9]
        velocity = (fields[2] >> 4) * plan[12] / 4095 + plan[11]
        torque = (((fields[2] & 0xF) << 8) | fields[3]) * plan[14] / 4095 + plan[13]
        if length < 8:
            temperature = None if length < 7 else float(fields[4])
            return _feedback_part(
                plan[0], position, velocity, torque, temperature, None, NO_FLAGS, NO_FLAGS
            )
        code = fields[5]
        return _feedback_part(
            plan[0],
            position,
            velocity,
            torque,
            float(fields[4]),
            code,
            _FAULT if code else NO_FLAGS,
            _FAULT,
        )

    def encode_feedback(self, joint: int, feedback: JointFeedback) -> EncodedBatch:
        """Encode ``feedback`` as ``joint``'s reply.

        ``fault_code`` must be a :class:`MitError` value and the FAULT flag must agree with it;
        no other flag can be carried.

        Raises:
            EncodeError: As :meth:`encode_reply`, or flags/fault code the reply cannot carry.
        """
        drive = self._drive(joint)
        flags = int(feedback.flags)  # plain int arithmetic: IntFlag operators are slow
        if flags & ~_FAULT_BIT:
            raise EncodeError("flags", feedback.flags, "MIT replies carry only FAULT")
        if bool(flags & _FAULT_BIT) != (feedback.fault_code != 0):
            raise EncodeError("flags", feedback.flags, "FAULT must be set iff fault_code != 0")
        try:
            error = MitError(feedback.fault_code)
        except ValueError:
            raise EncodeError("fault_code", feedback.fault_code, "not an MIT error code") from None
        reply = _mit_reply(
            drive.driver_id,
            feedback.position_rad,
            feedback.velocity_rad_s,
            feedback.torque_nm,
            feedback.temperature_c,
            error if drive.reply_bytes == 8 or error else None,
        )
        encoded = self.encode_reply(reply)
        if not encoded.clamped:
            return _encoded_batch((encoded.frame,), NO_JOINT_CLAMPS)
        clamps = frozenset((joint, name) for name in encoded.clamped)
        return _encoded_batch((encoded.frame,), clamps)

    def decode_command(self, frame: CanFrame) -> JointCommand | None:
        """Decode a command frame; special frames return None (see :meth:`decode_request`)."""
        request = self.decode_request(frame)
        command = request.payload
        if isinstance(command, MitSpecial):
            return None
        return _joint_command(
            request.joint,
            command.torque_nm,
            command.position_rad,
            command.velocity_rad_s,
            command.kp_nm_per_rad,
            command.kd_nm_s_per_rad,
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


def _reply_bytes(value: object, path: str) -> int:
    return _config.as_int(value, path, minimum=REPLY_LENGTHS[0], maximum=REPLY_LENGTHS[-1])


def mit_preset_from_dict(model: str, mapping: object, path: str = "") -> MitPreset:
    """Build a :class:`MitPreset` from one entry of ``config/motors/mit.yaml``.

    Keys: ``source`` (str), ``ranges`` (see :func:`mit_ranges_from_dict`), optional
    ``reply_bytes`` (6, 7 or 8; default 8) and ``notes`` (str).

    Raises:
        DriveConfigError: Naming the dotted key path.
    """
    preset = _config.as_mapping(mapping, path)
    _config.check_keys(
        preset,
        path,
        required=frozenset(("source", "ranges")),
        optional=frozenset(("reply_bytes", "notes")),
    )
    return MitPreset(
        model=model,
        ranges=mit_ranges_from_dict(preset["ranges"], _config.join(path, "ranges")),
        reply_bytes=_reply_bytes(preset.get("reply_bytes", 8), _config.join(path, "reply_bytes")),
        source=_config.as_str(preset["source"], _config.join(path, "source")),
        notes=_config.as_str(preset.get("notes", ""), _config.join(path, "notes")),
    )


def mit_presets_from_dict(document: object) -> dict[str, MitPreset]:
    """Build every preset of a ``config/motors/mit.yaml`` document (model name → preset).

    Raises:
        DriveConfigError: Naming the dotted key path, starting with the model name.
    """
    presets = _config.as_mapping(document, "")
    if not presets:
        raise DriveConfigError("<root>", document, "no presets")
    return {model: mit_preset_from_dict(model, entry, model) for model, entry in presets.items()}


def mit_drive_from_dict(mapping: object, path: str = "") -> MitDrive:
    """Build a :class:`MitDrive` from ``{driver_id, ranges, reply_bytes?}``.

    Raises:
        DriveConfigError: Naming the dotted key path.
    """
    drive = _config.as_mapping(mapping, path)
    _config.check_keys(
        drive,
        path,
        required=frozenset(("driver_id", "ranges")),
        optional=frozenset(("reply_bytes",)),
    )
    return MitDrive(
        driver_id=_config.as_int(
            drive["driver_id"], _config.join(path, "driver_id"), minimum=1, maximum=MAX_DRIVER_ID
        ),
        ranges=mit_ranges_from_dict(drive["ranges"], _config.join(path, "ranges")),
        reply_bytes=_reply_bytes(drive.get("reply_bytes", 8), _config.join(path, "reply_bytes")),
    )


def codec_from_dict(config: Mapping[str, object]) -> MitCodec:
    """Build a :class:`MitCodec` from a plain mapping (the registry factory for ``"mit"``).

    Keys: ``drives`` (list of :func:`mit_drive_from_dict` mappings, in joint order), optional
    ``reply_id`` (int or null; default 0) and ``on_out_of_range`` (``"clamp"`` default, or
    ``"raise"``). Presets are resolved by the caller: merge ``driver_id`` into a preset's
    ``ranges``/``reply_bytes``.

    Raises:
        DriveConfigError: Naming the dotted key path.
    """
    root = _config.as_mapping(config, "")
    _config.check_keys(
        root,
        "",
        required=frozenset(("drives",)),
        optional=frozenset(("reply_id", "on_out_of_range")),
    )
    entries = _config.as_list(root["drives"], "drives")
    drives = [mit_drive_from_dict(entry, f"drives[{i}]") for i, entry in enumerate(entries)]
    reply_id_value = root.get("reply_id", 0)
    reply_id = (
        None
        if reply_id_value is None
        else _config.as_int(reply_id_value, "reply_id", minimum=0, maximum=MAX_STANDARD_ID)
    )
    policy = out_of_range_from_config(root.get("on_out_of_range", "clamp"), "on_out_of_range")
    return MitCodec(drives, reply_id=reply_id, out_of_range=policy)
