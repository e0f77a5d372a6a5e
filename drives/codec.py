"""What the daemon and the emulator need from any drive codec, and the types they exchange.

The common surface is deliberately small and covers the *operational cycle* only:

* daemon: :meth:`DriveCodec.encode_torques` (one tick's frames, in send order) and
  :meth:`DriveCodec.decode_feedback` (one frame → :class:`FeedbackPart`), folded per joint by
  :func:`collect_feedback` into :class:`JointFeedback`;
* emulator: :meth:`DriveCodec.decode_command` and :meth:`DriveCodec.encode_feedback`.

Bringing a drive into its torque-accepting state is protocol specific and honestly not generic
(MIT: one "enter motor mode" frame; CiA 402: NMT, SDO configuration and a controlword state
machine driven by the statusword), so it stays in each protocol's native API
(:mod:`drives.mit`, :mod:`drives.cia402`, :mod:`drives.cia402_state`).

Joints are addressed by index (0-based, in the order of the codec's ``drive_ids``). Clamps are
never silent: every encoder reports the fields it saturated, so the caller can count them per
joint and field.
"""

from __future__ import annotations

import enum
from collections.abc import Iterable, Sequence
from dataclasses import dataclass
from typing import Final, NamedTuple, Protocol, runtime_checkable

from drives.errors import DecodeError
from drives.frame import CanFrame

__all__ = [
    "NO_CLAMPS",
    "NO_FLAGS",
    "NO_JOINT_CLAMPS",
    "DriveCodec",
    "Encoded",
    "EncodedBatch",
    "FeedbackBatch",
    "FeedbackFlag",
    "FeedbackPart",
    "JointCommand",
    "JointFeedback",
    "OutOfRange",
    "collect_feedback",
    "merge_feedback",
]

NO_CLAMPS: Final[frozenset[str]] = frozenset()
"""Shared empty clamp set: encoders return it when nothing was clamped (no allocation)."""
NO_JOINT_CLAMPS: Final[frozenset[tuple[int, str]]] = frozenset()
"""Shared empty per-joint clamp set."""


class OutOfRange(enum.Enum):
    """What an encoder does with a finite value outside the representable or configured range.

    NaN and ±Inf always raise :class:`~drives.errors.EncodeError`, whatever the policy.
    """

    CLAMP = "clamp"
    """Saturate at the bound and report the field name in the result's ``clamped`` set."""
    RAISE = "raise"
    """Raise :class:`~drives.errors.EncodeError` naming the field."""


@dataclass(frozen=True, slots=True)
class Encoded:
    """One encoded frame and the fields that were clamped to produce it.

    Attributes:
        frame: The frame to send.
        clamped: Names of the fields that were saturated (empty: nothing was clamped).
    """

    frame: CanFrame
    clamped: frozenset[str] = NO_CLAMPS


@dataclass(frozen=True, slots=True)
class EncodedBatch:
    """Frames to send together, in order, and the clamps made while encoding them.

    Attributes:
        frames: Frames in send order.
        clamped: ``(joint, field)`` pairs that were saturated (empty: nothing was clamped).
    """

    frames: tuple[CanFrame, ...]
    clamped: frozenset[tuple[int, str]] = NO_JOINT_CLAMPS


class FeedbackFlag(enum.IntFlag):
    """Drive status bits common to all protocols (which ones a protocol reports is documented)."""

    FAULT = 0x01
    """The drive reports a fault (MIT error code ≠ 0; CiA 402 FAULT / FAULT_REACTION_ACTIVE)."""
    NOT_ENABLED = 0x02
    """The drive reports it is not applying commanded torque (CiA 402 state ≠ OPERATION_ENABLED).

    MIT replies cannot tell whether the drive is in motor mode; the MIT codec never reports it."""
    WARNING = 0x04
    """The drive reports a warning (CiA 402 statusword bit 7)."""
    EMERGENCY = 0x08
    """The last CiA 301 EMCY frame carried a non-zero error code (cleared by EMCY 0x0000)."""
    NMT_NOT_OPERATIONAL = 0x10
    """The last CiA 301 heartbeat reported a state other than OPERATIONAL (incl. boot-up)."""


NO_FLAGS: Final = FeedbackFlag(0)


@dataclass(frozen=True, slots=True)
class JointFeedback:
    """Joint-side feedback of one drive, in SI units.

    Attributes:
        position_rad: Joint position, rad.
        velocity_rad_s: Joint velocity, rad/s.
        torque_nm: Joint torque reported by the drive, N·m.
        flags: Drive status bits.
        fault_code: Protocol-specific fault code, 0 = none (MIT error code; CiA 301 EMCY code).
        temperature_c: Motor temperature, °C, or None when the protocol does not report it.
        fresh: True when position, velocity and torque were all updated by frames received in
            this batch; False when any of them is carried over from an earlier batch.
    """

    position_rad: float = 0.0
    velocity_rad_s: float = 0.0
    torque_nm: float = 0.0
    flags: FeedbackFlag = NO_FLAGS
    fault_code: int = 0
    temperature_c: float | None = None
    fresh: bool = False


class FeedbackPart(NamedTuple):
    """What one received frame says about one joint; ``None`` fields are not in this frame.

    A named tuple, not a frozen dataclass like the other types here: one is built per
    received frame, and a tuple is built in a third of the time (0.5 µs against 1.4 µs).

    Attributes:
        joint: Joint index.
        position_rad: Joint position, rad.
        velocity_rad_s: Joint velocity, rad/s.
        torque_nm: Joint torque, N·m.
        temperature_c: Motor temperature, °C.
        fault_code: Protocol-specific fault code, 0 = none.
        flags: Values of the status bits this frame reports.
        flags_known: Which status bits this frame reports (the others are left unchanged).
    """

    joint: int
    position_rad: float | None = None
    velocity_rad_s: float | None = None
    torque_nm: float | None = None
    temperature_c: float | None = None
    fault_code: int | None = None
    flags: FeedbackFlag = NO_FLAGS
    flags_known: FeedbackFlag = NO_FLAGS


@dataclass(frozen=True, slots=True)
class JointCommand:
    """A decoded command as the drive would execute it (emulator side).

    The drive-side law is ``τ = torque_nm + kp·(position_rad − p) + kd·(velocity_rad_s − v)``
    (MIT impedance mode); CiA 402 cyclic synchronous torque is the special case kp = kd = 0.

    Attributes:
        joint: Joint index.
        torque_nm: Feed-forward joint torque, N·m.
        position_rad: Position target, rad.
        velocity_rad_s: Velocity target, rad/s.
        kp_nm_per_rad: Drive-side stiffness, N·m/rad.
        kd_nm_s_per_rad: Drive-side damping, N·m·s/rad.
    """

    joint: int
    torque_nm: float
    position_rad: float = 0.0
    velocity_rad_s: float = 0.0
    kp_nm_per_rad: float = 0.0
    kd_nm_s_per_rad: float = 0.0


@runtime_checkable
class DriveCodec(Protocol):
    """The per-tick surface of a drive protocol, for the daemon and the emulator.

    Implementations are immutable and pure: no I/O, no clock, no logging; every method may be
    called from any thread.
    """

    @property
    def protocol(self) -> str:
        """Registry name of the protocol (``"mit"``, ``"cia402"``, …)."""
        ...

    @property
    def drive_ids(self) -> tuple[int, ...]:
        """Protocol address of each joint's drive (MIT driver id, CANopen node id), by joint."""
        ...

    @property
    def feedback_ids(self) -> frozenset[int]:
        """Arbitration ids the daemon listens on."""
        ...

    @property
    def command_ids(self) -> frozenset[int]:
        """Arbitration ids the emulator listens on."""
        ...

    def encode_torques(self, torques_nm: Sequence[float]) -> EncodedBatch:
        """Encode one tick's joint torques (one per joint, N·m) into frames in send order.

        Assumes the drives were brought into their torque-accepting state with the native API.

        Raises:
            EncodeError: Wrong number of torques, NaN/Inf, or out of range under RAISE.
        """
        ...

    def decode_feedback(self, frame: CanFrame) -> FeedbackPart:
        """Decode one frame received by the daemon.

        Raises:
            DecodeError: Unknown id, wrong length, invalid field; ``field`` names it.
        """
        ...

    def describe_fault(self, fault_code: int) -> str:
        """A non-zero ``JointFeedback.fault_code`` of this protocol for operators, the code
        and its name (``error 1 (over-temperature)``, ``EMCY 0x4210 (excess temperature
        device)``)."""
        ...

    def encode_feedback(self, joint: int, feedback: JointFeedback) -> EncodedBatch:
        """Encode one joint's feedback into the frames its drive sends (emulator side).

        Raises:
            EncodeError: NaN/Inf, out of range under RAISE, or a safety-relevant field (fault
                code, flags) that this protocol's feedback frames cannot carry.
        """
        ...

    def decode_command(self, frame: CanFrame) -> JointCommand | None:
        """Decode one frame received by the emulator.

        Returns:
            The torque command, or None for a valid frame that carries none (MIT special frames,
            CiA 402 SYNC and NMT); act on those with the native API.

        Raises:
            DecodeError: Unknown id, wrong length, invalid field; ``field`` names it.
        """
        ...


@dataclass(frozen=True, slots=True)
class FeedbackBatch:
    """Result of folding one tick's received frames into per-joint feedback.

    Attributes:
        joints: Updated feedback, one per joint.
        errors: Decode errors of the frames that could not be used, in arrival order.
    """

    joints: tuple[JointFeedback, ...]
    errors: tuple[DecodeError, ...] = ()


def merge_feedback(previous: JointFeedback, parts: Iterable[FeedbackPart]) -> JointFeedback:
    """Fold frame parts (in arrival order) into the previous feedback of the same joint.

    Later parts win; status bits are replaced only where a part reports them (``flags_known``).

    Real-time: no allocation beyond the result (and its flags when they changed).

    Args:
        previous: Feedback of the joint after the previous batch.
        parts: Parts decoded from frames of this batch, for this joint.

    Returns:
        The new feedback; ``fresh`` is True iff position, velocity and torque were all updated.
    """
    position, velocity, torque = previous.position_rad, previous.velocity_rad_s, previous.torque_nm
    fault_code, temperature = previous.fault_code, previous.temperature_c
    flags = int(previous.flags)  # int arithmetic: IntFlag operators build a member per call
    has_position = has_velocity = has_torque = False
    for part in parts:
        if part.position_rad is not None:
            position, has_position = part.position_rad, True
        if part.velocity_rad_s is not None:
            velocity, has_velocity = part.velocity_rad_s, True
        if part.torque_nm is not None:
            torque, has_torque = part.torque_nm, True
        if part.temperature_c is not None:
            temperature = part.temperature_c
        if part.fault_code is not None:
            fault_code = part.fault_code
        known = int(part.flags_known)
        if known:
            flags = (flags & ~known) | (int(part.flags) & known)
    return JointFeedback(  # positional, in field order: a quarter faster than by keyword
        position,
        velocity,
        torque,
        previous.flags if flags == previous.flags else FeedbackFlag(flags),
        fault_code,
        temperature,
        has_position and has_velocity and has_torque,
    )


def collect_feedback(
    codec: DriveCodec, frames: Iterable[CanFrame], previous: Sequence[JointFeedback]
) -> FeedbackBatch:
    """Decode one tick's received frames and fold them into per-joint feedback.

    Each frame is decoded once with ``codec.decode_feedback``; the parts of each joint are
    folded by :func:`merge_feedback`. A malformed frame does not stop the batch: its
    :class:`DecodeError` is returned in ``errors`` for the caller to count and act on.

    Real-time: one part per frame, one list per joint, the results.

    Args:
        codec: The protocol codec.
        frames: Frames received this tick, in arrival order.
        previous: Feedback per joint after the previous tick (``JointFeedback()`` at start).

    Raises:
        DecodeError: ``previous`` does not have one entry per joint (field ``"previous"``).
    """
    joints = len(codec.drive_ids)
    if len(previous) != joints:
        raise DecodeError("previous", len(previous), f"expected {joints} joints")
    parts: list[list[FeedbackPart]] = [[] for _ in previous]
    errors: list[DecodeError] = []
    for frame in frames:
        try:
            part = codec.decode_feedback(frame)
        except DecodeError as exc:
            errors.append(exc)
            continue
        parts[part.joint].append(part)
    return FeedbackBatch(tuple(map(merge_feedback, previous, parts)), tuple(errors))
