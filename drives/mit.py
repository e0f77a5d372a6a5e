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
    out_of_range_from_config,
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
        self._drive_ids = tuple(d.driver_id for d in self._drives)
        self._command_ids = frozenset(self._drive_ids)
        self._feedback_ids = self._command_ids if reply_id is None else frozenset((reply_id,))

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
        return encode_special(self._drive(joint).driver_id, special)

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
        ranges = self._drive(joint).ranges
        policy = self._out_of_range
        clamped: list[str] = []
        p = _quantise(
            command.position_rad,
            ranges.position_rad,
            POSITION_BITS,
            "position_rad",
            policy,
            clamped,
        )
        v = _quantise(
            command.velocity_rad_s,
            ranges.velocity_rad_s,
            VELOCITY_BITS,
            "velocity_rad_s",
            policy,
            clamped,
        )
        kp = _quantise(
            command.kp_nm_per_rad, ranges.kp_nm_per_rad, KP_BITS, "kp_nm_per_rad", policy, clamped
        )
        kd = _quantise(
            command.kd_nm_s_per_rad,
            ranges.kd_nm_s_per_rad,
            KD_BITS,
            "kd_nm_s_per_rad",
            policy,
            clamped,
        )
        t = _quantise(
            command.torque_nm, ranges.command_torque_nm, TORQUE_BITS, "torque_nm", policy, clamped
        )
        data = bytes((
            p >> 8, p & 0xFF,
            v >> 4, ((v & 0xF) << 4) | (kp >> 8), kp & 0xFF,
            kd >> 4, ((kd & 0xF) << 4) | (t >> 8), t & 0xFF,
        ))  # fmt: skip
        special = recognise_special(data)
        if special is not None:
            raise EncodeError("command", command, f"encodes to the {special.name} special frame")
        frame = CanFrame(self._drives[joint].driver_id, data)
        return Encoded(frame, frozenset(clamped) if clamped else NO_CLAMPS)

    def decode_reply(self, frame: CanFrame) -> MitReply:
        """Decode a drive's reply.

        Real-time: allocates the result only.

        Raises:
            DecodeError: Extended id; arbitration id not the reply id; unknown driver id in
                byte 0; length not the drive's ``reply_bytes``; unknown error code.
        """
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
        drive = self._drives[self.joint_of(driver_id)]
        if len(data) != drive.reply_bytes:
            raise DecodeError(
                "length", len(data), f"driver {driver_id} sends {drive.reply_bytes}-byte replies"
            )
        ranges = drive.ranges
        temperature: float | None = None
        error: MitError | None = None
        if len(data) >= 7:
            temperature = float(data[6])
        if len(data) == 8:
            try:
                error = MitError(data[7])
            except ValueError:
                raise DecodeError("error", data[7], "unknown MIT error code") from None
        return MitReply(
            driver_id=driver_id,
            position_rad=uint_to_float(
                (data[1] << 8) | data[2], ranges.position_rad, POSITION_BITS
            ),
            velocity_rad_s=uint_to_float(
                (data[3] << 4) | (data[4] >> 4), ranges.velocity_rad_s, VELOCITY_BITS
            ),
            torque_nm=uint_to_float(
                ((data[4] & 0xF) << 8) | data[5], ranges.reply_torque_nm, TORQUE_BITS
            ),
            temperature_c=temperature,
            error=error,
        )

    # -- emulator side ---------------------------------------------------------------------

    def decode_request(self, frame: CanFrame) -> MitRequest:
        """Decode a command or special frame received by a drive.

        Raises:
            DecodeError: Extended id, unknown driver id, or length not 8.
        """
        if frame.is_extended_id:
            raise DecodeError("is_extended_id", True, "MIT commands use 11-bit ids")
        joint = self._by_id.get(frame.arbitration_id)
        if joint is None:
            raise DecodeError(
                "arbitration_id", frame.arbitration_id, f"not one of {sorted(self._by_id)}"
            )
        data = frame.data
        if len(data) != COMMAND_LENGTH:
            raise DecodeError("length", len(data), "MIT commands are 8 bytes")
        special = recognise_special(data)
        if special is not None:
            return MitRequest(joint, special)
        ranges = self._drives[joint].ranges
        command = MitCommand(
            position_rad=uint_to_float(
                (data[0] << 8) | data[1], ranges.position_rad, POSITION_BITS
            ),
            velocity_rad_s=uint_to_float(
                (data[2] << 4) | (data[3] >> 4), ranges.velocity_rad_s, VELOCITY_BITS
            ),
            kp_nm_per_rad=uint_to_float(
                ((data[3] & 0xF) << 8) | data[4], ranges.kp_nm_per_rad, KP_BITS
            ),
            kd_nm_s_per_rad=uint_to_float(
                (data[5] << 4) | (data[6] >> 4), ranges.kd_nm_s_per_rad, KD_BITS
            ),
            torque_nm=uint_to_float(
                ((data[6] & 0xF) << 8) | data[7], ranges.command_torque_nm, TORQUE_BITS
            ),
        )
        return MitRequest(joint, command)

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
        joint = self._by_id.get(reply.driver_id)
        if joint is None:
            raise EncodeError("driver_id", reply.driver_id, f"not one of {sorted(self._by_id)}")
        drive = self._drives[joint]
        ranges = drive.ranges
        policy = self._out_of_range
        clamped: list[str] = []
        p = _quantise(
            reply.position_rad, ranges.position_rad, POSITION_BITS, "position_rad", policy, clamped
        )
        v = _quantise(
            reply.velocity_rad_s,
            ranges.velocity_rad_s,
            VELOCITY_BITS,
            "velocity_rad_s",
            policy,
            clamped,
        )
        t = _quantise(
            reply.torque_nm, ranges.reply_torque_nm, TORQUE_BITS, "torque_nm", policy, clamped
        )
        payload = [drive.driver_id, p >> 8, p & 0xFF, v >> 4, ((v & 0xF) << 4) | (t >> 8), t & 0xFF]
        if drive.reply_bytes >= 7:
            payload.append(self._temperature_byte(reply.temperature_c, clamped))
        if drive.reply_bytes == 8:
            if reply.error is None:
                raise EncodeError("error", None, "8-byte replies carry an error code")
            try:
                payload.append(MitError(reply.error))
            except ValueError:
                raise EncodeError("error", reply.error, "not an MIT error code") from None
        elif reply.error not in (None, MitError.NONE):
            raise EncodeError("error", reply.error, f"{drive.reply_bytes}-byte replies have none")
        frame = CanFrame(
            drive.driver_id if self._reply_id is None else self._reply_id, bytes(payload)
        )
        return Encoded(frame, frozenset(clamped) if clamped else NO_CLAMPS)

    def _temperature_byte(self, temperature_c: float | None, clamped: list[str]) -> int:
        if temperature_c is None:
            raise EncodeError("temperature_c", None, "7- and 8-byte replies carry a temperature")
        return _quantise(
            temperature_c, _TEMPERATURE_RANGE, 8, "temperature_c", self._out_of_range, clamped
        )

    # -- DriveCodec ------------------------------------------------------------------------

    def encode_torques(self, torques_nm: Sequence[float]) -> EncodedBatch:
        """Encode one pure torque command (Kp = Kd = 0) per joint, in joint order.

        Raises:
            EncodeError: Not one torque per joint; NaN/Inf; out of range under RAISE.
        """
        if len(torques_nm) != len(self._drives):
            raise EncodeError("torques_nm", len(torques_nm), f"expected {len(self._drives)}")
        frames: list[CanFrame] = []
        clamps: list[tuple[int, str]] = []
        for joint, torque in enumerate(torques_nm):
            encoded = self.encode_command(joint, MitCommand(torque_nm=torque))
            frames.append(encoded.frame)
            clamps.extend((joint, name) for name in encoded.clamped)
        return EncodedBatch(tuple(frames), frozenset(clamps) if clamps else NO_JOINT_CLAMPS)

    def decode_feedback(self, frame: CanFrame) -> FeedbackPart:
        """Decode a reply; reports FAULT (error ≠ 0) only for 8-byte replies."""
        reply = self.decode_reply(frame)
        error = reply.error
        return FeedbackPart(
            joint=self._by_id[reply.driver_id],
            position_rad=reply.position_rad,
            velocity_rad_s=reply.velocity_rad_s,
            torque_nm=reply.torque_nm,
            temperature_c=reply.temperature_c,
            fault_code=None if error is None else int(error),
            flags=FeedbackFlag.FAULT if error else NO_FLAGS,
            flags_known=NO_FLAGS if error is None else FeedbackFlag.FAULT,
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
        reply = MitReply(
            driver_id=drive.driver_id,
            position_rad=feedback.position_rad,
            velocity_rad_s=feedback.velocity_rad_s,
            torque_nm=feedback.torque_nm,
            temperature_c=feedback.temperature_c,
            error=error if drive.reply_bytes == 8 or error else None,
        )
        encoded = self.encode_reply(reply)
        clamps = frozenset((joint, name) for name in encoded.clamped)
        return EncodedBatch((encoded.frame,), clamps if clamps else NO_JOINT_CLAMPS)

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
