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
from collections.abc import Callable, Iterable, Mapping, Sequence
from dataclasses import dataclass
from types import MappingProxyType
from typing import Any, Final

from drives import _config
from drives._fast import slot_twin
from drives.codec import (
    _FUSED_COLLECT,
    NO_CLAMPS,
    NO_FLAGS,
    NO_JOINT_CLAMPS,
    Encoded,
    EncodedBatch,
    FeedbackBatch,
    FeedbackFlag,
    FeedbackPart,
    JointCommand,
    JointFeedback,
    OutOfRange,
    _encoded,
    _encoded_batch,
    _feedback_batch,
    _feedback_part,
    _flag,
    _joint_command,
    _joint_feedback,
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
# MitCodec precomputes, per drive, everything that depends on configuration only (_MitPlan):
# each field's bounds and span, the frame constructors and, for encode_torques, the bits of a
# pure torque command other than the torque. The arithmetic is float_to_uint's and
# uint_to_float's (the same operations in the same order), so every frame, value, clamp set and
# error is the one of the plain functions; tests/drives/test_drives_fast_paths.py checks it
# against a straightforward reference.

_MakeFrame = Callable[[int, bytes], CanFrame]

_U64: Final = struct.Struct(">Q")
"""A command or special frame as one big-endian word."""
_REPLY_6: Final = struct.Struct(">BHHB")
"""A 6-byte reply: id, p, v[11:0]<<4 | t[11:8], t[7:0]."""
_REPLY_7: Final = struct.Struct(">BHHBB")
"""A 7-byte reply: a 6-byte one, temperature."""
_REPLY_8: Final = struct.Struct(">BHHBBB")
"""An 8-byte reply: a 7-byte one, error code."""
_REPLY_LAYOUTS: Final = MappingProxyType({6: _REPLY_6, 7: _REPLY_7, 8: _REPLY_8})
_SPECIAL_HIGH: Final = (1 << 56) - 1
"""A command word ``w`` is a special frame iff ``w >> 8`` is this (and the low byte a special)."""
_SPECIAL_BY_VALUE: Final = MappingProxyType({int(s): s for s in MitSpecial})
_ERROR_BY_BYTE: Final = tuple({int(e): e for e in MitError}.get(code) for code in range(256))
"""``MitError(b)`` for every byte value, None where no error code has it."""
_FAULT: Final = FeedbackFlag.FAULT
_RAISE: Final = OutOfRange.RAISE
_isfinite: Final = math.isfinite
_P_FULL: Final = (1 << POSITION_BITS) - 1
_V_FULL: Final = (1 << VELOCITY_BITS) - 1
_KP_FULL: Final = (1 << KP_BITS) - 1
_KD_FULL: Final = (1 << KD_BITS) - 1
_T_FULL: Final = (1 << TORQUE_BITS) - 1


class _Field:
    """One wire field for :func:`_quantise_field`: its range, full scale, name, clamp reason."""

    __slots__ = ("full", "high", "low", "name", "reason", "span")

    def __init__(self, value_range: ValueRange, bits: int, name: str) -> None:
        self.low = value_range.minimum
        self.high = value_range.maximum
        self.full = (1 << bits) - 1
        self.span = self.high - self.low
        self.name = name
        self.reason = f"outside [{self.low}, {self.high}]"


_TEMPERATURE_FIELD: Final = _Field(_TEMPERATURE_RANGE, 8, "temperature_c")


def _quantise_field(value: float, spec: _Field, raise_: bool, clamped: list[str]) -> int:
    """:func:`_quantise` with a precomputed field (identical results and errors)."""
    low, high, full = spec.low, spec.high, spec.full
    if not _isfinite(value):
        raise EncodeError(spec.name, value, "must be finite")
    if low <= value <= high:
        raw: int = round((value - low) * full / spec.span)
        return raw if raw < full else full
    if raise_:
        raise EncodeError(spec.name, value, spec.reason)
    clamped.append(spec.name)
    raw = round(((low if value < low else high) - low) * full / spec.span)
    return raw if raw < full else full


def _frame_maker(arbitration_id: object) -> _MakeFrame:
    """The unchecked constructor for an id the validating one accepts, else the validating one."""
    return _unchecked_frame if _is_plain_standard_id(arbitration_id) else CanFrame


class _MitPlan:
    """What the per-tick path needs about one drive, computed once by :class:`MitCodec`.

    ``torque_word`` is the command word of ``MitCommand(torque_nm=τ)`` without the torque bits,
    or None where the zero position, velocity or gains would clamp (or raise) or the word could
    form a special frame: :meth:`MitCodec.encode_torques` then takes the general path.
    """

    __slots__ = (
        "command_frame",
        "drive",
        "driver_id",
        "int_id",
        "joint",
        "kd",
        "kp",
        "position",
        "reply_frame",
        "reply_id",
        "reply_length",
        "reply_position",
        "reply_torque",
        "reply_velocity",
        "torque",
        "torque_word",
        "velocity",
    )

    def __init__(
        self, joint: int, drive: MitDrive, reply_id: int | None, policy: OutOfRange
    ) -> None:
        r = drive.ranges
        self.joint = joint
        self.drive = drive
        self.driver_id = drive.driver_id
        self.int_id = type(drive.driver_id) is int
        self.command_frame = _frame_maker(drive.driver_id)
        self.position = _Field(r.position_rad, POSITION_BITS, "position_rad")
        self.velocity = _Field(r.velocity_rad_s, VELOCITY_BITS, "velocity_rad_s")
        self.kp = _Field(r.kp_nm_per_rad, KP_BITS, "kp_nm_per_rad")
        self.kd = _Field(r.kd_nm_s_per_rad, KD_BITS, "kd_nm_s_per_rad")
        self.torque = _Field(r.command_torque_nm, TORQUE_BITS, "torque_nm")
        self.torque_word = self._torque_word(policy)
        self.reply_length = int(drive.reply_bytes)
        self.reply_id = drive.driver_id if reply_id is None else reply_id
        self.reply_frame = _frame_maker(self.reply_id)
        self.reply_position = self.position
        self.reply_velocity = self.velocity
        self.reply_torque = _Field(r.reply_torque_nm, TORQUE_BITS, "torque_nm")

    def _torque_word(self, policy: OutOfRange) -> int | None:
        ranges = self.drive.ranges
        clamped: list[str] = []
        try:
            p = _quantise(0.0, ranges.position_rad, POSITION_BITS, "position_rad", policy, clamped)
            v = _quantise(
                0.0, ranges.velocity_rad_s, VELOCITY_BITS, "velocity_rad_s", policy, clamped
            )
            kp = _quantise(0.0, ranges.kp_nm_per_rad, KP_BITS, "kp_nm_per_rad", policy, clamped)
            kd = _quantise(0.0, ranges.kd_nm_s_per_rad, KD_BITS, "kd_nm_s_per_rad", policy, clamped)
        except EncodeError:
            return None
        word = (p << 48) | (v << 36) | (kp << 24) | (kd << 12)
        if clamped or word >> 12 == (1 << 52) - 1:  # clamps, or a special frame is possible
            return None
        return word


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


def _reply_values(plan: _MitPlan, fields: tuple[int, ...]) -> tuple[float, float, float]:
    """Position, velocity and torque of a reply's raw fields (as :func:`uint_to_float`)."""
    p, v, t = plan.reply_position, plan.reply_velocity, plan.reply_torque
    return (
        fields[1] * p.span / _P_FULL + p.low,
        (fields[2] >> 4) * v.span / _V_FULL + v.low,
        (((fields[2] & 0xF) << 8) | fields[3]) * t.span / _T_FULL + t.low,
    )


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
        "_drive_ids",
        "_drives",
        "_feedback_ids",
        "_out_of_range",
        "_plans",
        "_plans_by_id",
        "_raise",
        "_reply_id",
        "_special_frames",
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
        self._plans = tuple(
            _MitPlan(joint, drive, reply_id, out_of_range) for joint, drive in enumerate(drives)
        )
        self._plans_by_id = {plan.driver_id: plan for plan in self._plans}
        self._special_frames = tuple(
            {s: encode_special(d.driver_id, s) for s in MitSpecial}
            if _is_plain_standard_id(d.driver_id)
            else {}
            for d in self._drives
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
        plan = self._plans[joint]
        raise_ = self._raise
        clamped: list[str] = []
        word = (
            (_quantise_field(command.position_rad, plan.position, raise_, clamped) << 48)
            | (_quantise_field(command.velocity_rad_s, plan.velocity, raise_, clamped) << 36)
            | (_quantise_field(command.kp_nm_per_rad, plan.kp, raise_, clamped) << 24)
            | (_quantise_field(command.kd_nm_s_per_rad, plan.kd, raise_, clamped) << 12)
            | _quantise_field(command.torque_nm, plan.torque, raise_, clamped)
        )
        if word >> 8 == _SPECIAL_HIGH:
            special = _SPECIAL_BY_VALUE.get(word & 0xFF)
            if special is not None:
                raise EncodeError(
                    "command", command, f"encodes to the {special.name} special frame"
                )
        frame = plan.command_frame(plan.driver_id, _U64.pack(word))
        return _encoded(frame, frozenset(clamped) if clamped else NO_CLAMPS)

    def decode_reply(self, frame: CanFrame) -> MitReply:
        """Decode a drive's reply.

        Real-time: allocates the result only.

        Raises:
            DecodeError: Extended id; arbitration id not the reply id; unknown driver id in
                byte 0; length not the drive's ``reply_bytes``; unknown error code.
        """
        plan, fields = self._reply_fields(frame)
        length = plan.reply_length
        position, velocity, torque = _reply_values(plan, fields)
        return _mit_reply(
            fields[0],
            position,
            velocity,
            torque,
            None if length < 7 else float(fields[4]),
            None if length < 8 else _ERROR_BY_BYTE[fields[5]],
        )

    def _reply_fields(self, frame: CanFrame) -> tuple[_MitPlan, tuple[int, ...]]:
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
        plan = self._plans_by_id.get(driver_id)
        if plan is None:  # as joint_of
            raise DecodeError("driver_id", driver_id, f"not one of {sorted(self._by_id)}")
        length = plan.reply_length
        if len(data) != length:
            raise DecodeError(
                "length",
                len(data),
                f"driver {driver_id} sends {plan.drive.reply_bytes}-byte replies",
            )
        fields: tuple[int, ...] = _REPLY_LAYOUTS[length].unpack(data)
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
        plan = self._plans_by_id.get(frame.arbitration_id)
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
                return _mit_request(plan.joint, special)
        p, v, kp, kd, t = plan.position, plan.velocity, plan.kp, plan.kd, plan.torque
        command = _mit_command(
            (word >> 48) * p.span / _P_FULL + p.low,
            ((word >> 36) & _V_FULL) * v.span / _V_FULL + v.low,
            ((word >> 24) & _KP_FULL) * kp.span / _KP_FULL + kp.low,
            ((word >> 12) & _KD_FULL) * kd.span / _KD_FULL + kd.low,
            (word & _T_FULL) * t.span / _T_FULL + t.low,
        )
        return _mit_request(plan.joint, command)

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
        plan = self._plans_by_id.get(reply.driver_id)
        if plan is None:
            raise EncodeError("driver_id", reply.driver_id, f"not one of {sorted(self._by_id)}")
        raise_ = self._raise
        clamped: list[str] = []
        fp, fv, ft = plan.reply_position, plan.reply_velocity, plan.reply_torque
        x, y, z = reply.position_rad, reply.velocity_rad_s, reply.torque_nm
        if (
            _isfinite(x)
            and fp.low <= x <= fp.high
            and _isfinite(y)
            and fv.low <= y <= fv.high
            and _isfinite(z)
            and ft.low <= z <= ft.high
        ):  # all in range: _quantise_field's arithmetic, inline
            p: int = round((x - fp.low) * _P_FULL / fp.span)
            v: int = round((y - fv.low) * _V_FULL / fv.span)
            t: int = round((z - ft.low) * _T_FULL / ft.span)
            p = p if p < _P_FULL else _P_FULL
            v = v if v < _V_FULL else _V_FULL
            t = t if t < _T_FULL else _T_FULL
        else:
            p = _quantise_field(x, fp, raise_, clamped)
            v = _quantise_field(y, fv, raise_, clamped)
            t = _quantise_field(z, ft, raise_, clamped)
        length = plan.reply_length
        temperature_byte = 0
        if length >= 7:
            temperature = reply.temperature_c
            if temperature is None:
                raise EncodeError(
                    "temperature_c", None, "7- and 8-byte replies carry a temperature"
                )
            if _isfinite(temperature) and 0.0 <= temperature <= _TEMPERATURE_BYTE_MAX:
                raw: int = round((temperature - 0.0) * _TEMPERATURE_BYTE_MAX / 255.0)
                temperature_byte = raw if raw < _TEMPERATURE_BYTE_MAX else _TEMPERATURE_BYTE_MAX
            else:
                temperature_byte = _quantise_field(temperature, _TEMPERATURE_FIELD, raise_, clamped)
        error = reply.error
        if length == 8:
            if error is None:
                raise EncodeError("error", None, "8-byte replies carry an error code")
            if type(error) is not MitError:
                try:
                    error = MitError(error)
                except ValueError:
                    raise EncodeError("error", reply.error, "not an MIT error code") from None
        elif error not in (None, MitError.NONE):
            raise EncodeError("error", error, f"{plan.drive.reply_bytes}-byte replies have none")
        vt = (v << 4) | (t >> 8)
        if not plan.int_id:  # the reference's bytes(list), for its TypeError on a non-int id
            payload: list[Any] = [plan.driver_id, p >> 8, p & 0xFF, vt >> 8, vt & 0xFF, t & 0xFF]
            if length >= 7:
                payload.append(temperature_byte)
            if length == 8:
                payload.append(error)
            data = bytes(payload)
        elif length == 8:
            data = _REPLY_8.pack(plan.driver_id, p, vt, t & 0xFF, temperature_byte, error)
        elif length == 7:
            data = _REPLY_7.pack(plan.driver_id, p, vt, t & 0xFF, temperature_byte)
        else:
            data = _REPLY_6.pack(plan.driver_id, p, vt, t & 0xFF)
        frame = plan.reply_frame(plan.reply_id, data)
        return _encoded(frame, frozenset(clamped) if clamped else NO_CLAMPS)

    # -- DriveCodec ------------------------------------------------------------------------

    def encode_torques(self, torques_nm: Sequence[float]) -> EncodedBatch:
        """Encode one pure torque command (Kp = Kd = 0) per joint, in joint order.

        Raises:
            EncodeError: Not one torque per joint; NaN/Inf; out of range under RAISE.
        """
        plans = self._plans
        count = len(plans)
        if len(torques_nm) != count:
            raise EncodeError("torques_nm", len(torques_nm), f"expected {len(self._drives)}")
        frames: list[CanFrame] = []
        clamps: list[tuple[int, str]] | None = None
        for joint, torque in enumerate(torques_nm):
            plan = plans[joint] if joint < count else None
            word = None if plan is None else plan.torque_word
            if plan is None or word is None:  # the general path
                encoded = self.encode_command(joint, MitCommand(torque_nm=torque))
                frames.append(encoded.frame)
                if encoded.clamped:
                    clamps = [] if clamps is None else clamps
                    clamps.extend((joint, name) for name in encoded.clamped)
                continue
            f = plan.torque  # _quantise_field, inline
            if not _isfinite(torque):
                raise EncodeError("torque_nm", torque, "must be finite")
            if f.low <= torque <= f.high:
                raw: int = round((torque - f.low) * _T_FULL / f.span)
            else:
                if self._raise:
                    raise EncodeError("torque_nm", torque, f.reason)
                clamps = [] if clamps is None else clamps
                clamps.append((joint, "torque_nm"))
                raw = round(((f.low if torque < f.low else f.high) - f.low) * _T_FULL / f.span)
            word |= raw if raw < _T_FULL else _T_FULL
            frames.append(plan.command_frame(plan.driver_id, _U64.pack(word)))
        return _encoded_batch(tuple(frames), frozenset(clamps) if clamps else NO_JOINT_CLAMPS)

    def decode_feedback(self, frame: CanFrame) -> FeedbackPart:
        """Decode a reply; reports FAULT (error ≠ 0) only for 8-byte replies."""
        plan, fields = self._reply_fields(frame)
        position, velocity, torque = _reply_values(plan, fields)
        length = plan.reply_length
        if length < 8:
            temperature = None if length < 7 else float(fields[4])
            return _feedback_part(
                plan.joint, position, velocity, torque, temperature, None, NO_FLAGS, NO_FLAGS
            )
        code = fields[5]
        flags = _FAULT if code else NO_FLAGS
        return _feedback_part(
            plan.joint, position, velocity, torque, float(fields[4]), code, flags, _FAULT
        )

    def _collect_feedback(
        self, frames: Iterable[CanFrame], previous: Sequence[JointFeedback]
    ) -> FeedbackBatch:
        """:func:`~drives.codec.collect_feedback` fused for MIT replies (registered below).

        Every reply carries position, velocity and torque, and a drive's replies all have its
        one length, hence the same fields: the last valid reply of a joint sets everything
        the merge would take from its replies, so only that one is converted.
        """
        last: list[tuple[_MitPlan, tuple[int, ...]] | None] = [None] * len(self._drives)
        errors: list[DecodeError] | None = None
        for frame in frames:
            try:
                plan, fields = self._reply_fields(frame)
            except DecodeError as exc:
                if errors is None:
                    errors = []
                errors.append(exc)
                continue
            last[plan.joint] = (plan, fields)
        joints: list[JointFeedback] = []
        for before, entry in zip(previous, last, strict=False):
            flags = int(before.flags)
            if entry is None:
                joints.append(
                    _joint_feedback(
                        before.position_rad,
                        before.velocity_rad_s,
                        before.torque_nm,
                        _flag(flags),
                        before.fault_code,
                        before.temperature_c,
                        False,
                    )
                )
                continue
            plan, fields = entry
            length = plan.reply_length
            if length == 8:
                fault_code = fields[5]
                flags = (flags & ~_FAULT_BIT) | (_FAULT_BIT if fault_code else 0)
                temperature: float | None = float(fields[4])
            else:
                fault_code = before.fault_code
                temperature = before.temperature_c if length == 6 else float(fields[4])
            position, velocity, torque = _reply_values(plan, fields)
            joints.append(
                _joint_feedback(
                    position, velocity, torque, _flag(flags), fault_code, temperature, True
                )
            )
        return _feedback_batch(tuple(joints), () if errors is None else tuple(errors))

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
        code = feedback.fault_code
        known = _ERROR_BY_BYTE[code] if type(code) is int and 0 <= code <= 0xFF else None
        if known is not None:
            error = known
        else:  # the enum call, for its exact result or error on any other value
            try:
                error = MitError(code)
            except ValueError:
                raise EncodeError("fault_code", code, "not an MIT error code") from None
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


_FUSED_COLLECT[MitCodec] = MitCodec._collect_feedback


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
