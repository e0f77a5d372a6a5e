"""CiA 402 cyclic synchronous torque (CST, mode 10): PDOs, scaling and the per-tick codec.

Hand-written, pure, stdlib only: this is the per-tick path (RPDO1 + SYNC out, TPDO1 + TPDO2 in,
plus the CiA 301 services in :mod:`drives.cia301`), with precompiled :mod:`struct` layouts and
no threads. python-canopen's PDO machinery allocates per message and runs on its own threads,
which a 1 kHz loop cannot afford. python-canopen *is* used, outside this module, for what runs
once: the object dictionary the emulator serves and SDO transfers at start-up
(:mod:`drives.cia402_od`, the only module of :mod:`drives` that imports ``canopen``). The
start-up SDO sequence itself is data (:mod:`drives.cia402_startup`), so the daemon can run it
with any SDO client; the power state machine is :mod:`drives.cia402_state`.

PDO map (our design; research/peers.md §3.4), all little-endian, transmission type 1 (every SYNC):

=====  ==========  ==========================================================
PDO    COB-ID      payload
=====  ==========  ==========================================================
RPDO1  0x200+node  controlword u16 (0x6040) | target torque i16 (0x6071), 4 bytes
TPDO1  0x180+node  statusword u16 (0x6041) | torque actual i16 (0x6077), 4 bytes
TPDO2  0x280+node  position actual i32 (0x6064) | velocity actual i32 (0x606C), 8 bytes
=====  ==========  ==========================================================

A tick on the bus: RPDO1 for every drive, then SYNC; the drives apply the setpoints and send
their TPDOs on that SYNC. Torques are in ‰ of the motor rated torque (0x6076); positions and
velocities in encoder counts (:class:`Cia402Scaling`). Decoders require the exact mapped length
(CiA 301 lets a receiver ignore extra bytes; a mismatch here means a mapping error).
"""

from __future__ import annotations

import enum
import math
import struct
from collections.abc import Callable, Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from types import MappingProxyType
from typing import Final

from drives import _config
from drives._checks import check_int
from drives._fast import slot_twin
from drives.canopen_ids import (
    MAX_NODE_ID,
    NMT_ID,
    SYNC_ID,
    CobFunction,
    classify,
    cob_id,
    require_function,
    require_length,
)
from drives.cia301 import (
    SYNC_FRAME,
    NmtState,
    decode_emcy,
    decode_heartbeat,
    decode_nmt,
    decode_sync,
)
from drives.cia402_state import (
    STATE_BITS_MASK,
    Cia402Command,
    Cia402State,
    StatusBits,
    decode_statusword,
)
from drives.cia402_state import statusword_for as _statusword_for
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
from drives.frame import CanFrame, _is_plain_standard_id, _unchecked_frame

__all__ = [
    "PROTOCOL",
    "AbortConnectionOption",
    "Cia402Codec",
    "Cia402Drive",
    "Cia402Motion",
    "Cia402Scaling",
    "Cia402Setpoint",
    "Cia402Status",
    "ObjectIndex",
    "OperationMode",
    "Rpdo1",
    "Tpdo1",
    "Tpdo2",
    "cia402_drive_from_dict",
    "cia402_presets_from_dict",
    "cia402_scaling_from_dict",
    "codec_from_dict",
    "decode_rpdo1",
    "decode_tpdo1",
    "decode_tpdo2",
    "encode_rpdo1",
    "encode_tpdo1",
    "encode_tpdo2",
]

PROTOCOL: Final = "cia402"
_I16: Final = (-0x8000, 0x7FFF)
_I32: Final = (-0x8000_0000, 0x7FFF_FFFF)
_U16_MAX: Final = 0xFFFF

_WORD_I16: Final = struct.Struct("<Hh")
"""RPDO1 and TPDO1: a u16 word and an i16 torque."""
_TPDO2: Final = struct.Struct("<ii")


class ObjectIndex(enum.IntEnum):
    """Object dictionary indices of the CST drive (:mod:`drives.cia402_startup`, EDS file)."""

    DEVICE_TYPE = 0x1000
    ERROR_REGISTER = 0x1001
    COMMUNICATION_CYCLE_PERIOD = 0x1006
    CONSUMER_HEARTBEAT_TIME = 0x1016
    PRODUCER_HEARTBEAT_TIME = 0x1017
    IDENTITY = 0x1018
    RPDO1_COMMUNICATION = 0x1400
    RPDO1_MAPPING = 0x1600
    TPDO1_COMMUNICATION = 0x1800
    TPDO2_COMMUNICATION = 0x1801
    TPDO1_MAPPING = 0x1A00
    TPDO2_MAPPING = 0x1A01
    ABORT_CONNECTION_OPTION_CODE = 0x6007
    CONTROLWORD = 0x6040
    STATUSWORD = 0x6041
    QUICK_STOP_OPTION_CODE = 0x605A
    MODES_OF_OPERATION = 0x6060
    MODES_OF_OPERATION_DISPLAY = 0x6061
    POSITION_ACTUAL_VALUE = 0x6064
    VELOCITY_ACTUAL_VALUE = 0x606C
    TARGET_TORQUE = 0x6071
    MAX_TORQUE = 0x6072
    MOTOR_RATED_TORQUE = 0x6076
    """UNSIGNED32, in mN·m (CiA 402); :class:`Cia402Scaling` takes it in N·m."""
    TORQUE_ACTUAL_VALUE = 0x6077


class OperationMode(enum.IntEnum):
    """Modes of operation, 0x6060 / 0x6061 (INTEGER8)."""

    PROFILE_POSITION = 1
    VELOCITY = 2
    PROFILE_VELOCITY = 3
    PROFILE_TORQUE = 4
    HOMING = 6
    INTERPOLATED_POSITION = 7
    CYCLIC_SYNCHRONOUS_POSITION = 8
    CYCLIC_SYNCHRONOUS_VELOCITY = 9
    CYCLIC_SYNCHRONOUS_TORQUE = 10


class AbortConnectionOption(enum.IntEnum):
    """0x6007 abort connection option code: the drive's reaction to losing the master."""

    NO_ACTION = 0
    FAULT = 1
    """Go to FAULT (fault reaction per 0x605E); re-arming needs an explicit fault reset."""
    DISABLE_VOLTAGE = 2
    QUICK_STOP = 3


# -- PDOs (raw wire units) ---------------------------------------------------------------------


@dataclass(frozen=True, slots=True)
class Rpdo1:
    """RPDO1 in wire units.

    Attributes:
        node_id: Addressed node.
        controlword: 0x6040.
        target_torque_permille: 0x6071, ‰ of the motor rated torque.
    """

    node_id: int
    controlword: int
    target_torque_permille: int


@dataclass(frozen=True, slots=True)
class Tpdo1:
    """TPDO1 in wire units.

    Attributes:
        node_id: Producing node.
        statusword: 0x6041.
        torque_actual_permille: 0x6077, ‰ of the motor rated torque.
    """

    node_id: int
    statusword: int
    torque_actual_permille: int


@dataclass(frozen=True, slots=True)
class Tpdo2:
    """TPDO2 in wire units.

    Attributes:
        node_id: Producing node.
        position_counts: 0x6064, encoder counts.
        velocity_counts_s: 0x606C, velocity units (counts/s unless configured otherwise).
    """

    node_id: int
    position_counts: int
    velocity_counts_s: int


def encode_rpdo1(node_id: int, controlword: int, target_torque_permille: int) -> CanFrame:
    """Return RPDO1 ``<Hh``: controlword, target torque (‰).

    Raises:
        EncodeError: Node id, controlword (u16) or torque (i16) out of range.
    """
    check_int("controlword", controlword, (0, _U16_MAX))
    check_int("target_torque_permille", target_torque_permille, _I16)
    return CanFrame(
        cob_id(CobFunction.RPDO1, node_id), _WORD_I16.pack(controlword, target_torque_permille)
    )


def decode_rpdo1(frame: CanFrame) -> Rpdo1:
    """Decode RPDO1.

    Raises:
        DecodeError: Not 0x201–0x27F, or not 4 bytes.
    """
    node_id = require_function(frame, CobFunction.RPDO1)
    require_length(frame, _WORD_I16.size, "RPDO1")
    controlword, torque = _WORD_I16.unpack(frame.data)
    return Rpdo1(node_id, controlword, torque)


def encode_tpdo1(node_id: int, statusword: int, torque_actual_permille: int) -> CanFrame:
    """Return TPDO1 ``<Hh``: statusword, torque actual (‰).

    Raises:
        EncodeError: Node id, statusword (u16) or torque (i16) out of range.
    """
    check_int("statusword", statusword, (0, _U16_MAX))
    check_int("torque_actual_permille", torque_actual_permille, _I16)
    return CanFrame(
        cob_id(CobFunction.TPDO1, node_id), _WORD_I16.pack(statusword, torque_actual_permille)
    )


def decode_tpdo1(frame: CanFrame) -> Tpdo1:
    """Decode TPDO1.

    Raises:
        DecodeError: Not 0x181–0x1FF, or not 4 bytes.
    """
    node_id = require_function(frame, CobFunction.TPDO1)
    require_length(frame, _WORD_I16.size, "TPDO1")
    statusword, torque = _WORD_I16.unpack(frame.data)
    return Tpdo1(node_id, statusword, torque)


def encode_tpdo2(node_id: int, position_counts: int, velocity_counts_s: int) -> CanFrame:
    """Return TPDO2 ``<ii``: position actual, velocity actual.

    Raises:
        EncodeError: Node id out of range, or a value beyond i32.
    """
    check_int("position_counts", position_counts, _I32)
    check_int("velocity_counts_s", velocity_counts_s, _I32)
    return CanFrame(
        cob_id(CobFunction.TPDO2, node_id), _TPDO2.pack(position_counts, velocity_counts_s)
    )


def decode_tpdo2(frame: CanFrame) -> Tpdo2:
    """Decode TPDO2.

    Raises:
        DecodeError: Not 0x281–0x2FF, or not 8 bytes.
    """
    node_id = require_function(frame, CobFunction.TPDO2)
    require_length(frame, _TPDO2.size, "TPDO2")
    position, velocity = _TPDO2.unpack(frame.data)
    return Tpdo2(node_id, position, velocity)


# -- scaling -----------------------------------------------------------------------------------


@dataclass(frozen=True, slots=True)
class Cia402Scaling:
    """Conversion between joint SI units and one drive's wire units.

    The gearbox is taken as ideal: joint angle = motor angle / ``gear_ratio`` and joint torque
    = motor torque × ``gear_ratio``.

    Attributes:
        rated_torque_nm: Motor rated torque, N·m (0x6076 holds it in mN·m:
            ``rated_torque_nm = value / 1000``).
        counts_per_rev: Position actual (0x6064) counts per motor revolution.
        gear_ratio: Motor revolutions per joint revolution (> 0).
        velocity_counts_per_rev: Velocity actual (0x606C) units per motor revolution per
            second: None (default) means ``counts_per_rev`` (counts/s); 60 for a drive that
            reports rpm.
        max_torque_permille: Largest |target torque| sent, ‰ (mirror of 0x6072), 1–32767.

    Raises:
        DriveConfigError: A value is non-finite, non-positive or out of range.
    """

    rated_torque_nm: float
    counts_per_rev: int
    gear_ratio: float = 1.0
    velocity_counts_per_rev: float | None = None
    max_torque_permille: int = _I16[1]
    _nm_per_permille: float = field(init=False, repr=False, compare=False)
    _rad_per_count: float = field(init=False, repr=False, compare=False)
    _rad_s_per_unit: float = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        for name in ("rated_torque_nm", "gear_ratio"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value > 0.0):
                raise DriveConfigError(name, value, "must be finite and > 0")
        if self.counts_per_rev <= 0:
            raise DriveConfigError("counts_per_rev", self.counts_per_rev, "must be > 0")
        velocity_units = self.velocity_counts_per_rev
        if velocity_units is None:
            velocity_units = float(self.counts_per_rev)
        elif not (math.isfinite(velocity_units) and velocity_units > 0.0):
            raise DriveConfigError(
                "velocity_counts_per_rev", velocity_units, "must be finite and > 0"
            )
        if not 1 <= self.max_torque_permille <= _I16[1]:
            raise DriveConfigError(
                "max_torque_permille", self.max_torque_permille, f"must be in [1, {_I16[1]}]"
            )
        object.__setattr__(self, "_nm_per_permille", self.rated_torque_nm * self.gear_ratio / 1000)
        object.__setattr__(
            self, "_rad_per_count", math.tau / (self.counts_per_rev * self.gear_ratio)
        )
        object.__setattr__(self, "_rad_s_per_unit", math.tau / (velocity_units * self.gear_ratio))

    @property
    def torque_resolution_nm(self) -> float:
        """Joint torque of 1 ‰, N·m."""
        return self._nm_per_permille

    @property
    def position_resolution_rad(self) -> float:
        """Joint angle of one count, rad."""
        return self._rad_per_count

    @property
    def velocity_resolution_rad_s(self) -> float:
        """Joint velocity of one velocity unit, rad/s."""
        return self._rad_s_per_unit

    def permille_to_torque_nm(self, permille: int) -> float:
        """Joint torque, N·m, of a torque value in ‰ of the rated torque."""
        return permille * self._nm_per_permille

    def counts_to_position_rad(self, counts: int) -> float:
        """Joint angle, rad, of a position in counts."""
        return counts * self._rad_per_count

    def units_to_velocity_rad_s(self, units: int) -> float:
        """Joint velocity, rad/s, of a velocity in drive units."""
        return units * self._rad_s_per_unit

    def torque_nm_to_permille(self, torque_nm: float) -> float:
        """Unrounded ‰ of the rated torque for a joint torque, N·m."""
        return torque_nm / self._nm_per_permille

    def position_rad_to_counts(self, position_rad: float) -> float:
        """Unrounded counts for a joint angle, rad."""
        return position_rad / self._rad_per_count

    def velocity_rad_s_to_units(self, velocity_rad_s: float) -> float:
        """Unrounded drive velocity units for a joint velocity, rad/s."""
        return velocity_rad_s / self._rad_s_per_unit


def _to_wire(
    value_si: float,
    resolution: float,
    bounds: tuple[int, int],
    field_name: str,
    policy: OutOfRange,
    clamped: list[str],
) -> int:
    """Return ``round(value_si / resolution)`` within ``bounds``; clamps are appended."""
    if not math.isfinite(value_si):
        raise EncodeError(field_name, value_si, "must be finite")
    raw = round(value_si / resolution)
    low, high = bounds
    if low <= raw <= high:
        return raw
    if policy is OutOfRange.RAISE:
        raise EncodeError(field_name, value_si, f"wire value {raw} outside [{low}, {high}]")
    clamped.append(field_name)
    return low if raw < low else high


# -- the codec ---------------------------------------------------------------------------------


@dataclass(frozen=True, slots=True)
class Cia402Drive:
    """One joint's drive on the bus.

    Attributes:
        node_id: CANopen node id, 1–127.
        scaling: Its unit conversion.
    """

    node_id: int
    scaling: Cia402Scaling


@dataclass(frozen=True, slots=True)
class Cia402Setpoint:
    """A decoded RPDO1 (emulator side).

    Attributes:
        joint: Joint index.
        controlword: 0x6040.
        torque_nm: Target joint torque, N·m.
    """

    joint: int
    controlword: int
    torque_nm: float


@dataclass(frozen=True, slots=True)
class Cia402Status:
    """A decoded TPDO1 (daemon side).

    Attributes:
        joint: Joint index.
        statusword: 0x6041.
        state: The state the statusword reports.
        torque_nm: Actual joint torque, N·m.
    """

    joint: int
    statusword: int
    state: Cia402State
    torque_nm: float


@dataclass(frozen=True, slots=True)
class Cia402Motion:
    """A decoded TPDO2 (daemon side).

    Attributes:
        joint: Joint index.
        position_rad: Joint position, rad.
        velocity_rad_s: Joint velocity, rad/s.
    """

    joint: int
    position_rad: float
    velocity_rad_s: float


_STATUS_FLAGS: Final = FeedbackFlag.FAULT | FeedbackFlag.NOT_ENABLED | FeedbackFlag.WARNING
_FAULT_STATES: Final = frozenset((Cia402State.FAULT, Cia402State.FAULT_REACTION_ACTIVE))
_FEEDBACK_FUNCTIONS: Final = (
    CobFunction.TPDO1,
    CobFunction.TPDO2,
    CobFunction.EMCY,
    CobFunction.HEARTBEAT,
)


def _status_feedback(state: Cia402State, warning: bool) -> FeedbackFlag:
    """Feedback flags a TPDO1 reporting ``state`` (and the warning bit) stands for."""
    flags = NO_FLAGS
    if state in _FAULT_STATES:
        flags |= FeedbackFlag.FAULT
    if not state.applies_torque:
        flags |= FeedbackFlag.NOT_ENABLED
    if warning:
        flags |= FeedbackFlag.WARNING
    return flags


_STATUS_FEEDBACK: Final = MappingProxyType(
    {
        (state, warning): _status_feedback(state, warning)
        for state in Cia402State
        for warning in (False, True)
    }
)
"""Feedback flags of every (state, warning bit) a TPDO1 can report (IntFlag ops are slow)."""
_WARNING_BIT: Final = int(StatusBits.WARNING)
_STATUS_FLAG_BITS: Final = int(_STATUS_FLAGS)


def _feedback_statusword(flags: FeedbackFlag) -> int:
    """Statusword an emulated drive reports for the common feedback ``flags``."""
    bits = StatusBits.REMOTE
    if flags & FeedbackFlag.WARNING:
        bits |= StatusBits.WARNING
    if flags & FeedbackFlag.FAULT:
        state = Cia402State.FAULT
    elif flags & FeedbackFlag.NOT_ENABLED:
        state = Cia402State.SWITCH_ON_DISABLED
    else:
        state = Cia402State.OPERATION_ENABLED
        bits |= StatusBits.VOLTAGE_ENABLED
    return _statusword_for(state, bits)


_FEEDBACK_STATUSWORD: Final = MappingProxyType(
    {
        bits: _feedback_statusword(FeedbackFlag(bits))
        for bits in range(_STATUS_FLAG_BITS + 1)
        if not bits & ~_STATUS_FLAG_BITS
    }
)
"""Statusword the emulator reports for each combination of FAULT, NOT_ENABLED, WARNING."""


# -- the per-tick path -------------------------------------------------------------------------
#
# Cia402Codec precomputes, per drive, the COB-IDs, the frame constructor and the scale factors;
# the arithmetic is Cia402Scaling's and _to_wire's (same operations), so every frame, value,
# clamp set and error is the one of the plain functions; tests/drives/test_drives_fast_paths.py
# checks it against a straightforward reference.

_MakeFrame = Callable[[int, bytes], CanFrame]
_STATUS_BITS_MASK: Final = STATE_BITS_MASK | _WARNING_BIT
"""Statusword bits that decide the feedback flags: the state bits and the warning bit."""


def _status_entry(bits: int) -> tuple[Cia402State, FeedbackFlag] | None:
    try:
        state = decode_statusword(bits)
    except DecodeError:
        return None
    return state, _STATUS_FEEDBACK[(state, bool(bits & _WARNING_BIT))]


_STATUS_BY_BITS: Final = tuple(_status_entry(bits) for bits in range(_STATUS_BITS_MASK + 1))
"""(state, feedback flags) by ``statusword & _STATUS_BITS_MASK``; None: no state matches."""
_STATUS_FLAG_BITS_BY_BITS: Final = tuple(
    -1 if entry is None else int(entry[1]) for entry in _STATUS_BY_BITS
)
"""``int`` of the feedback flags in :data:`_STATUS_BY_BITS`; −1: no state matches."""
_ENABLE_OPERATION: Final = Cia402Command.ENABLE_OPERATION
_RAISE: Final = OutOfRange.RAISE
_isfinite: Final = math.isfinite
_TPDO1_FUNCTION: Final = CobFunction.TPDO1
_TPDO2_FUNCTION: Final = CobFunction.TPDO2
_RPDO1_FUNCTION: Final = CobFunction.RPDO1


def _frame_maker(arbitration_id: object) -> _MakeFrame:
    """The unchecked constructor for an id the validating one accepts, else the validating one."""
    return _unchecked_frame if _is_plain_standard_id(arbitration_id) else CanFrame


_Cia402StatusSlots: Final = slot_twin(Cia402Status)
_Cia402MotionSlots: Final = slot_twin(Cia402Motion)
_Cia402SetpointSlots: Final = slot_twin(Cia402Setpoint)


def _cia402_status(
    joint: int, statusword: int, state: Cia402State, torque_nm: float
) -> Cia402Status:
    obj = _Cia402StatusSlots()
    obj.joint = joint
    obj.statusword = statusword
    obj.state = state
    obj.torque_nm = torque_nm
    obj.__class__ = Cia402Status
    result: Cia402Status = obj
    return result


def _cia402_motion(joint: int, position_rad: float, velocity_rad_s: float) -> Cia402Motion:
    obj = _Cia402MotionSlots()
    obj.joint = joint
    obj.position_rad = position_rad
    obj.velocity_rad_s = velocity_rad_s
    obj.__class__ = Cia402Motion
    result: Cia402Motion = obj
    return result


def _cia402_setpoint(joint: int, controlword: int, torque_nm: float) -> Cia402Setpoint:
    obj = _Cia402SetpointSlots()
    obj.joint = joint
    obj.controlword = controlword
    obj.torque_nm = torque_nm
    obj.__class__ = Cia402Setpoint
    result: Cia402Setpoint = obj
    return result


class _Cia402Plan:
    """What the per-tick path needs about one drive, computed once by :class:`Cia402Codec`."""

    __slots__ = (
        "max_permille",
        "nm_per_permille",
        "rad_per_count",
        "rad_s_per_unit",
        "rpdo1_frame",
        "rpdo1_id",
        "tpdo1_frame",
        "tpdo1_id",
        "tpdo2_frame",
        "tpdo2_id",
    )

    def __init__(self, drive: Cia402Drive) -> None:
        self.rpdo1_id = cob_id(CobFunction.RPDO1, drive.node_id)
        self.tpdo1_id = cob_id(CobFunction.TPDO1, drive.node_id)
        self.tpdo2_id = cob_id(CobFunction.TPDO2, drive.node_id)
        self.rpdo1_frame = _frame_maker(self.rpdo1_id)
        self.tpdo1_frame = _frame_maker(self.tpdo1_id)
        self.tpdo2_frame = _frame_maker(self.tpdo2_id)
        scaling = drive.scaling
        self.nm_per_permille = scaling.torque_resolution_nm
        self.rad_per_count = scaling.position_resolution_rad
        self.rad_s_per_unit = scaling.velocity_resolution_rad_s
        self.max_permille = scaling.max_torque_permille


class Cia402Codec:
    """Both directions of the CST PDO set for a set of drives, one per joint.

    Immutable after construction. Daemon: :meth:`encode_rpdo1`, :meth:`decode_tpdo1`,
    :meth:`decode_tpdo2`. Emulator: :meth:`decode_rpdo1`, :meth:`encode_tpdo1`,
    :meth:`encode_tpdo2`. SYNC, NMT, heartbeat and EMCY are in :mod:`drives.cia301`. The
    :class:`~drives.codec.DriveCodec` methods wrap them.

    Out-of-range policy: a target torque beyond ±``max_torque_permille`` (at most the i16
    range), and in feedback a torque beyond i16 or a position/velocity beyond i32, is clamped
    and reported under CLAMP, or raises :class:`~drives.errors.EncodeError` under RAISE. NaN
    and ±Inf always raise.

    Args:
        drives: One drive per joint, in joint order.
        out_of_range: What encoders do with finite out-of-range values.
        send_sync: Whether :meth:`encode_torques` appends a SYNC (False when another node is
            the SYNC producer).

    Raises:
        DriveConfigError: No drives, or a node id invalid or duplicate.
    """

    __slots__ = (
        "_by_node",
        "_command_ids",
        "_drive_ids",
        "_drives",
        "_feedback_ids",
        "_out_of_range",
        "_plans",
        "_raise",
        "_routes",
        "_send_sync",
    )

    def __init__(
        self,
        drives: Sequence[Cia402Drive],
        *,
        out_of_range: OutOfRange = OutOfRange.CLAMP,
        send_sync: bool = True,
    ) -> None:
        if not drives:
            raise DriveConfigError("drives", drives, "at least one drive is required")
        by_node: dict[int, int] = {}
        for joint, drive in enumerate(drives):
            if not 1 <= drive.node_id <= MAX_NODE_ID:
                raise DriveConfigError(
                    f"drives[{joint}].node_id", drive.node_id, f"must be in [1, {MAX_NODE_ID}]"
                )
            if drive.node_id in by_node:
                raise DriveConfigError(f"drives[{joint}].node_id", drive.node_id, "duplicate")
            by_node[drive.node_id] = joint
        self._drives = tuple(drives)
        self._by_node = by_node
        self._out_of_range = out_of_range
        self._raise = out_of_range is _RAISE
        self._send_sync = send_sync
        self._drive_ids = tuple(d.node_id for d in self._drives)
        routes: dict[int, tuple[CobFunction, int]] = {}
        for joint, node in enumerate(self._drive_ids):
            for function in (*_FEEDBACK_FUNCTIONS, CobFunction.RPDO1):
                routes[cob_id(function, node)] = (function, joint)
        self._routes = routes
        self._feedback_ids = frozenset(
            cob for cob, (function, _) in routes.items() if function in _FEEDBACK_FUNCTIONS
        )
        self._command_ids = frozenset(
            (NMT_ID, SYNC_ID, *(cob for cob, (f, _) in routes.items() if f is CobFunction.RPDO1))
        )
        self._plans = tuple(_Cia402Plan(drive) for drive in self._drives)

    # -- configuration ---------------------------------------------------------------------

    @property
    def protocol(self) -> str:
        """``"cia402"``."""
        return PROTOCOL

    @property
    def drives(self) -> tuple[Cia402Drive, ...]:
        """The drives, by joint."""
        return self._drives

    @property
    def drive_ids(self) -> tuple[int, ...]:
        """Node id of each joint."""
        return self._drive_ids

    @property
    def feedback_ids(self) -> frozenset[int]:
        """TPDO1, TPDO2, EMCY and heartbeat COB-IDs of every drive."""
        return self._feedback_ids

    @property
    def command_ids(self) -> frozenset[int]:
        """NMT, SYNC and the RPDO1 COB-IDs of every drive (SDO is served by canopen)."""
        return self._command_ids

    def joint_of(self, node_id: int) -> int:
        """Return the joint index of ``node_id``.

        Raises:
            DecodeError: Unknown node id (field ``"node_id"``).
        """
        joint = self._by_node.get(node_id)
        if joint is None:
            raise DecodeError("node_id", node_id, f"not one of {sorted(self._by_node)}")
        return joint

    def _drive(self, joint: int) -> Cia402Drive:
        if not 0 <= joint < len(self._drives):
            raise EncodeError("joint", joint, f"must be in [0, {len(self._drives) - 1}]")
        return self._drives[joint]

    def _joint_plan(self, joint: int) -> _Cia402Plan:
        if not 0 <= joint < len(self._drives):
            self._drive(joint)  # raises
        return self._plans[joint]

    def _route(self, frame: CanFrame, function: CobFunction) -> int:
        """Return the joint of ``frame`` if it is ``function`` of one of our nodes.

        Real-time: one dictionary lookup on the expected path.
        """
        route = None if frame.is_extended_id else self._routes.get(frame.arbitration_id)
        if route is not None and route[0] is function:
            return route[1]
        node_id = require_function(frame, function)  # raises for another object
        raise DecodeError("node_id", node_id, f"not one of {sorted(self._by_node)}")

    # -- daemon side -----------------------------------------------------------------------

    def encode_rpdo1(self, joint: int, controlword: int, torque_nm: float) -> Encoded:
        """Encode RPDO1 for ``joint``: controlword and target torque (joint side, N·m).

        Real-time: one frame; no other allocation unless the torque is clamped.

        Returns:
            The frame; ``clamped`` is ``{"torque_nm"}`` if the torque was saturated at
            ±``max_torque_permille``.

        Raises:
            EncodeError: Unknown joint, controlword not u16, torque NaN/Inf or out of range
                under RAISE.
        """
        plan = self._joint_plan(joint)
        limit = plan.max_permille
        clamped: list[str] = []
        permille = _to_wire(
            torque_nm,
            plan.nm_per_permille,
            (-limit, limit),
            "torque_nm",
            self._out_of_range,
            clamped,
        )
        check_int("controlword", controlword, (0, _U16_MAX))
        # |permille| <= limit <= 0x7FFF: the i16 check of encode_rpdo1 cannot fail.
        frame = plan.rpdo1_frame(plan.rpdo1_id, _WORD_I16.pack(controlword, permille))
        return _encoded(frame, frozenset(clamped) if clamped else NO_CLAMPS)

    def decode_tpdo1(self, frame: CanFrame) -> Cia402Status:
        """Decode TPDO1 into statusword, state and joint torque.

        Raises:
            DecodeError: Wrong id or length, unknown node, statusword matching no state.
        """
        joint = self._route(frame, CobFunction.TPDO1)
        require_length(frame, _WORD_I16.size, "TPDO1")
        statusword, permille = _WORD_I16.unpack(frame.data)
        entry = _STATUS_BY_BITS[statusword & _STATUS_BITS_MASK]
        state = decode_statusword(statusword) if entry is None else entry[0]  # None: it raises
        return _cia402_status(
            joint, statusword, state, permille * self._plans[joint].nm_per_permille
        )

    def decode_tpdo2(self, frame: CanFrame) -> Cia402Motion:
        """Decode TPDO2 into joint position and velocity.

        Raises:
            DecodeError: Wrong id or length, unknown node.
        """
        joint = self._route(frame, CobFunction.TPDO2)
        require_length(frame, _TPDO2.size, "TPDO2")
        counts, units = _TPDO2.unpack(frame.data)
        plan = self._plans[joint]
        return _cia402_motion(joint, counts * plan.rad_per_count, units * plan.rad_s_per_unit)

    # -- emulator side ---------------------------------------------------------------------

    def decode_rpdo1(self, frame: CanFrame) -> Cia402Setpoint:
        """Decode RPDO1 into controlword and joint target torque.

        Raises:
            DecodeError: Wrong id or length, unknown node.
        """
        joint = self._route(frame, CobFunction.RPDO1)
        require_length(frame, _WORD_I16.size, "RPDO1")
        controlword, permille = _WORD_I16.unpack(frame.data)
        return _cia402_setpoint(joint, controlword, permille * self._plans[joint].nm_per_permille)

    def encode_tpdo1(self, joint: int, statusword: int, torque_nm: float) -> Encoded:
        """Encode TPDO1 for ``joint``: statusword and actual joint torque, N·m.

        Raises:
            EncodeError: Unknown joint, statusword not u16, torque NaN/Inf or beyond i16 under
                RAISE.
        """
        plan = self._joint_plan(joint)
        clamped: list[str] = []
        permille = _to_wire(
            torque_nm, plan.nm_per_permille, _I16, "torque_nm", self._out_of_range, clamped
        )
        check_int("statusword", statusword, (0, _U16_MAX))
        frame = plan.tpdo1_frame(
            plan.tpdo1_id, _WORD_I16.pack(statusword, permille)
        )  # permille is an i16
        return _encoded(frame, frozenset(clamped) if clamped else NO_CLAMPS)

    def encode_tpdo2(self, joint: int, position_rad: float, velocity_rad_s: float) -> Encoded:
        """Encode TPDO2 for ``joint``: joint position, rad, and velocity, rad/s.

        Raises:
            EncodeError: Unknown joint, NaN/Inf, beyond i32 under RAISE.
        """
        plan = self._joint_plan(joint)
        policy = self._out_of_range
        clamped: list[str] = []
        counts = _to_wire(position_rad, plan.rad_per_count, _I32, "position_rad", policy, clamped)
        units = _to_wire(
            velocity_rad_s, plan.rad_s_per_unit, _I32, "velocity_rad_s", policy, clamped
        )
        frame = plan.tpdo2_frame(plan.tpdo2_id, _TPDO2.pack(counts, units))  # both are i32
        return _encoded(frame, frozenset(clamped) if clamped else NO_CLAMPS)

    # -- DriveCodec ------------------------------------------------------------------------

    def encode_torques(
        self, torques_nm: Sequence[float], controlwords: Sequence[int] | None = None
    ) -> EncodedBatch:
        """Encode one tick: RPDO1 per joint (in joint order), then SYNC if ``send_sync``.

        Args:
            torques_nm: Joint torque per joint, N·m.
            controlwords: Controlword per joint; default ENABLE_OPERATION (0x000F), which holds
                OPERATION_ENABLED. Use :func:`drives.cia402_state.next_controlword` while
                bringing a drive up or down.

        Raises:
            EncodeError: Not one torque (or controlword) per joint; as :meth:`encode_rpdo1`.
        """
        plans = self._plans
        count = len(plans)
        if len(torques_nm) != count:
            raise EncodeError("torques_nm", len(torques_nm), f"expected {count}")
        if controlwords is not None and len(controlwords) != count:
            raise EncodeError("controlwords", len(controlwords), f"expected {count}")
        frames: list[CanFrame] = []
        clamps: list[tuple[int, str]] | None = None
        raise_ = self._raise
        pack = _WORD_I16.pack
        for joint, torque in enumerate(torques_nm):
            word = _ENABLE_OPERATION if controlwords is None else controlwords[joint]
            plan = self._joint_plan(joint) if joint >= count else plans[joint]
            limit = plan.max_permille
            # _to_wire, inline
            if not _isfinite(torque):
                raise EncodeError("torque_nm", torque, "must be finite")
            permille = round(torque / plan.nm_per_permille)
            if not -limit <= permille <= limit:
                if raise_:
                    raise EncodeError(
                        "torque_nm", torque, f"wire value {permille} outside [{-limit}, {limit}]"
                    )
                clamps = [] if clamps is None else clamps
                clamps.append((joint, "torque_nm"))
                permille = -limit if permille < -limit else limit
            if word is not _ENABLE_OPERATION:
                check_int("controlword", word, (0, _U16_MAX))
            # |permille| <= limit <= 0x7FFF: the i16 check of encode_rpdo1 cannot fail.
            frames.append(plan.rpdo1_frame(plan.rpdo1_id, pack(word, permille)))
        if self._send_sync:
            frames.append(SYNC_FRAME)
        return _encoded_batch(tuple(frames), frozenset(clamps) if clamps else NO_JOINT_CLAMPS)

    def decode_feedback(self, frame: CanFrame) -> FeedbackPart:
        """Decode TPDO1, TPDO2, EMCY or heartbeat of one of the drives.

        TPDO1 reports FAULT (FAULT, FAULT_REACTION_ACTIVE), NOT_ENABLED (any state but
        OPERATION_ENABLED) and WARNING (bit 7); EMCY reports EMERGENCY and the error code;
        a heartbeat reports NMT_NOT_OPERATIONAL.

        Real-time: one dictionary lookup, one unpack, the result.

        Raises:
            DecodeError: Another COB-ID, unknown node, wrong length, invalid statusword or NMT
                state.
        """
        route = None if frame.is_extended_id else self._routes.get(frame.arbitration_id)
        if route is None or route[0] is CobFunction.RPDO1:
            cob = classify(frame.arbitration_id, is_extended_id=frame.is_extended_id)
            if cob.function in _FEEDBACK_FUNCTIONS:
                raise DecodeError("node_id", cob.node_id, f"not one of {sorted(self._by_node)}")
            raise DecodeError(
                "arbitration_id", frame.arbitration_id, f"{cob.function.name} is not drive feedback"
            )
        function, joint = route
        if function is _TPDO1_FUNCTION:
            data = frame.data
            if len(data) != 4:
                raise DecodeError("length", len(data), "TPDO1 is 4 bytes")
            statusword, permille = _WORD_I16.unpack(data)
            entry = _STATUS_BY_BITS[statusword & _STATUS_BITS_MASK]
            if entry is None:  # no state matches: decode_statusword raises
                warning = bool(statusword & _WARNING_BIT)
                flags = _STATUS_FEEDBACK[(decode_statusword(statusword), warning)]
            else:
                flags = entry[1]
            torque = permille * self._plans[joint].nm_per_permille
            return _feedback_part(joint, None, None, torque, None, None, flags, _STATUS_FLAGS)
        if function is _TPDO2_FUNCTION:
            data = frame.data
            if len(data) != 8:
                raise DecodeError("length", len(data), "TPDO2 is 8 bytes")
            counts, units = _TPDO2.unpack(data)
            plan = self._plans[joint]
            return _feedback_part(
                joint,
                counts * plan.rad_per_count,
                units * plan.rad_s_per_unit,
                None,
                None,
                None,
                NO_FLAGS,
                NO_FLAGS,
            )
        if function is CobFunction.EMCY:
            emcy = decode_emcy(frame)
            return FeedbackPart(
                joint,
                fault_code=emcy.error_code,
                flags=FeedbackFlag.EMERGENCY if emcy.error_code else NO_FLAGS,
                flags_known=FeedbackFlag.EMERGENCY,
            )
        heartbeat = decode_heartbeat(frame)
        operational = heartbeat.state is NmtState.OPERATIONAL
        return FeedbackPart(
            joint,
            flags=NO_FLAGS if operational else FeedbackFlag.NMT_NOT_OPERATIONAL,
            flags_known=FeedbackFlag.NMT_NOT_OPERATIONAL,
        )

    def _collect_feedback(
        self, frames: Iterable[CanFrame], previous: Sequence[JointFeedback]
    ) -> FeedbackBatch:
        """:func:`~drives.codec.collect_feedback` fused for CiA 402 feedback (registered below).

        TPDO1 (torque; FAULT, NOT_ENABLED, WARNING), TPDO2 (position, velocity), EMCY (fault
        code; EMERGENCY) and heartbeat (NMT_NOT_OPERATIONAL) set disjoint fields and flags, so
        a joint's merge is the last frame of each kind: valid TPDOs are kept raw and converted
        once; EMCY, heartbeat and malformed frames go through :meth:`decode_feedback`.
        """
        count = len(self._plans)
        status: list[tuple[int, int] | None] = [None] * count
        motion: list[tuple[int, int] | None] = [None] * count
        events: list[list[FeedbackPart]] | None = None
        errors: list[DecodeError] | None = None
        routes = self._routes
        for frame in frames:
            route = None if frame.is_extended_id else routes.get(frame.arbitration_id)
            if route is not None:
                function, joint = route
                if function is _TPDO1_FUNCTION:
                    data = frame.data
                    if len(data) == 4:
                        statusword, permille = _WORD_I16.unpack(data)
                        bits = _STATUS_FLAG_BITS_BY_BITS[statusword & _STATUS_BITS_MASK]
                        if bits >= 0:
                            status[joint] = (bits, permille)
                            continue
                elif function is _TPDO2_FUNCTION:
                    data = frame.data
                    if len(data) == 8:
                        motion[joint] = _TPDO2.unpack(data)
                        continue
            try:  # EMCY, heartbeat, or an error
                part = self.decode_feedback(frame)
            except DecodeError as exc:
                if errors is None:
                    errors = []
                errors.append(exc)
                continue
            if events is None:
                events = [[] for _ in range(count)]
            events[part.joint].append(part)
        joints: list[JointFeedback] = []
        for joint, before in enumerate(previous):
            position, velocity = before.position_rad, before.velocity_rad_s
            torque, fault_code = before.torque_nm, before.fault_code
            flags = int(before.flags)
            plan = self._plans[joint]
            updated = False
            raw_status = status[joint]
            if raw_status is not None:
                bits, permille = raw_status
                torque = permille * plan.nm_per_permille
                flags = (flags & ~_STATUS_FLAG_BITS) | bits
            raw_motion = motion[joint]
            if raw_motion is not None:
                position, velocity = (
                    raw_motion[0] * plan.rad_per_count,
                    raw_motion[1] * plan.rad_s_per_unit,
                )
                updated = raw_status is not None
            if events is not None:
                for part in events[joint]:
                    if part.fault_code is not None:
                        fault_code = part.fault_code
                    known = int(part.flags_known)
                    flags = (flags & ~known) | (int(part.flags) & known)
            joints.append(
                _joint_feedback(
                    position,
                    velocity,
                    torque,
                    _flag(flags),
                    fault_code,
                    before.temperature_c,
                    updated,
                )
            )
        return _feedback_batch(tuple(joints), () if errors is None else tuple(errors))

    def encode_feedback(self, joint: int, feedback: JointFeedback) -> EncodedBatch:
        """Encode ``feedback`` as ``joint``'s TPDO1 and TPDO2.

        The statusword reports FAULT if the FAULT flag is set, else SWITCH_ON_DISABLED if
        NOT_ENABLED is set, else OPERATION_ENABLED; WARNING sets bit 7. EMCY and heartbeat are
        events, not per-tick feedback: send them with :func:`drives.cia301.encode_emcy` and
        :func:`drives.cia301.encode_heartbeat`. ``temperature_c`` is not carried and is ignored.

        Raises:
            EncodeError: As :meth:`encode_tpdo1` / :meth:`encode_tpdo2`; EMERGENCY or
                NMT_NOT_OPERATIONAL flags, or a non-zero ``fault_code`` (field names them).
        """
        flags = int(feedback.flags)
        if flags & ~_STATUS_FLAG_BITS:
            raise EncodeError(
                "flags",
                feedback.flags,
                "EMERGENCY/NMT flags are events: use encode_emcy/encode_heartbeat",
            )
        if feedback.fault_code:
            raise EncodeError(
                "fault_code", feedback.fault_code, "EMCY codes are events: use encode_emcy"
            )
        status = self.encode_tpdo1(joint, _FEEDBACK_STATUSWORD[flags], feedback.torque_nm)
        motion = self.encode_tpdo2(joint, feedback.position_rad, feedback.velocity_rad_s)
        if not (status.clamped or motion.clamped):
            return _encoded_batch((status.frame, motion.frame), NO_JOINT_CLAMPS)
        clamps = frozenset((joint, name) for name in status.clamped | motion.clamped)
        return _encoded_batch((status.frame, motion.frame), clamps)

    def decode_command(self, frame: CanFrame) -> JointCommand | None:
        """Decode RPDO1 into a torque command; valid NMT and SYNC frames return None.

        Raises:
            DecodeError: Another COB-ID, unknown node, wrong length, invalid NMT/SYNC.
        """
        if not frame.is_extended_id:
            arbitration_id = frame.arbitration_id
            route = self._routes.get(arbitration_id)
            if route is not None and route[0] is _RPDO1_FUNCTION:
                joint = route[1]
                data = frame.data
                if len(data) != 4:
                    raise DecodeError("length", len(data), "RPDO1 is 4 bytes")
                _, permille = _WORD_I16.unpack(data)
                return _joint_command(
                    joint, permille * self._plans[joint].nm_per_permille, 0.0, 0.0, 0.0, 0.0
                )
            if arbitration_id == SYNC_ID and not frame.data:
                return None  # the empty SYNC
        cob = classify(frame.arbitration_id, is_extended_id=frame.is_extended_id)
        if cob.function is CobFunction.RPDO1:
            setpoint = self.decode_rpdo1(frame)
            return JointCommand(setpoint.joint, setpoint.torque_nm)
        if cob.function is CobFunction.SYNC:
            decode_sync(frame)
            return None
        if cob.function is CobFunction.NMT:
            decode_nmt(frame)
            return None
        raise DecodeError(
            "arbitration_id", frame.arbitration_id, f"{cob.function.name} is not a drive command"
        )


_FUSED_COLLECT[Cia402Codec] = Cia402Codec._collect_feedback


# -- plain-dict configuration ----------------------------------------------------------------

_SCALING_REQUIRED: Final = frozenset(("rated_torque_nm", "counts_per_rev"))
_SCALING_OPTIONAL: Final = frozenset(
    ("gear_ratio", "velocity_counts_per_rev", "max_torque_permille")
)


def cia402_scaling_from_dict(mapping: object, path: str = "") -> Cia402Scaling:
    """Build :class:`Cia402Scaling` from ``{rated_torque_nm, counts_per_rev, gear_ratio?,
    velocity_counts_per_rev?, max_torque_permille?}``.

    Raises:
        DriveConfigError: Naming the dotted key path.
    """
    scaling = _config.as_mapping(mapping, path)
    _config.check_keys(scaling, path, required=_SCALING_REQUIRED, optional=_SCALING_OPTIONAL)

    def key(name: str) -> str:
        return _config.join(path, name)

    velocity = scaling.get("velocity_counts_per_rev")
    return Cia402Scaling(
        rated_torque_nm=_config.as_positive_float(
            scaling["rated_torque_nm"], key("rated_torque_nm")
        ),
        counts_per_rev=_config.as_int(
            scaling["counts_per_rev"], key("counts_per_rev"), minimum=1, maximum=_I32[1]
        ),
        gear_ratio=_config.as_positive_float(scaling.get("gear_ratio", 1.0), key("gear_ratio")),
        velocity_counts_per_rev=None
        if velocity is None
        else _config.as_positive_float(velocity, key("velocity_counts_per_rev")),
        max_torque_permille=_config.as_int(
            scaling.get("max_torque_permille", _I16[1]),
            key("max_torque_permille"),
            minimum=1,
            maximum=_I16[1],
        ),
    )


def cia402_presets_from_dict(document: object) -> dict[str, Cia402Scaling]:
    """Build every preset of a ``config/motors/cia402.yaml`` document (name → scaling).

    Entry keys: ``source`` (str), ``scaling`` (see :func:`cia402_scaling_from_dict`), optional
    ``notes`` (str).

    Raises:
        DriveConfigError: Naming the dotted key path, starting with the preset name.
    """
    presets = _config.as_mapping(document, "")
    if not presets:
        raise DriveConfigError("<root>", document, "no presets")
    result: dict[str, Cia402Scaling] = {}
    for name, entry in presets.items():
        preset = _config.as_mapping(entry, name)
        _config.check_keys(
            preset, name, required=frozenset(("source", "scaling")), optional=frozenset(("notes",))
        )
        _config.as_str(preset["source"], _config.join(name, "source"))
        _config.as_str(preset.get("notes", ""), _config.join(name, "notes"))
        result[name] = cia402_scaling_from_dict(preset["scaling"], _config.join(name, "scaling"))
    return result


def cia402_drive_from_dict(mapping: object, path: str = "") -> Cia402Drive:
    """Build a :class:`Cia402Drive` from ``{node_id, scaling}``.

    Raises:
        DriveConfigError: Naming the dotted key path.
    """
    drive = _config.as_mapping(mapping, path)
    _config.check_keys(drive, path, required=frozenset(("node_id", "scaling")))
    return Cia402Drive(
        node_id=_config.as_int(
            drive["node_id"], _config.join(path, "node_id"), minimum=1, maximum=MAX_NODE_ID
        ),
        scaling=cia402_scaling_from_dict(drive["scaling"], _config.join(path, "scaling")),
    )


def codec_from_dict(config: Mapping[str, object]) -> Cia402Codec:
    """Build a :class:`Cia402Codec` from a plain mapping (the registry factory for ``"cia402"``).

    Keys: ``drives`` (list of :func:`cia402_drive_from_dict` mappings, in joint order),
    optional ``on_out_of_range`` (``"clamp"`` default, or ``"raise"``) and ``send_sync``
    (default true).

    Raises:
        DriveConfigError: Naming the dotted key path.
    """
    root = _config.as_mapping(config, "")
    _config.check_keys(
        root,
        "",
        required=frozenset(("drives",)),
        optional=frozenset(("on_out_of_range", "send_sync")),
    )
    entries = _config.as_list(root["drives"], "drives")
    drives = [cia402_drive_from_dict(entry, f"drives[{i}]") for i, entry in enumerate(entries)]
    return Cia402Codec(
        drives,
        out_of_range=out_of_range_from_config(
            root.get("on_out_of_range", "clamp"), "on_out_of_range"
        ),
        send_sync=_config.as_bool(root.get("send_sync", True), "send_sync"),
    )
