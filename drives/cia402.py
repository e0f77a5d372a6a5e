"""CiA 402 cyclic synchronous torque (CST, mode 10): the PDO map, scaling and per-tick codec.

Hand-written, pure, stdlib only: this is the per-tick path (RPDO1 + SYNC out, TPDO1 + TPDO2 in),
compiled once per drive (COB-IDs, scale factors, :mod:`struct` layouts), with no threads.
python-canopen's PDO machinery allocates per message and runs on its own threads, which a 1 kHz
loop cannot afford; it serves only what runs once (:mod:`drives.cia402_od`).

PDO map (our design), all little-endian, transmission type 1 (every SYNC):

=====  ==========  ==========================================================
PDO    COB-ID      payload
=====  ==========  ==========================================================
RPDO1  0x200+node  controlword u16 (0x6040) | target torque i16 (0x6071), 4 bytes
TPDO1  0x180+node  statusword u16 (0x6041) | torque actual i16 (0x6077), 4 bytes
TPDO2  0x280+node  position actual i32 (0x6064) | velocity actual i32 (0x606C), 8 bytes
TPDO3  0x380+node  winding temperature i16 (0x2100, 0.1 °C), 2 bytes, every n-th SYNC
=====  ==========  ==========================================================

0x2100 is this project's manufacturer-specific object (the emulated drive's EDS,
``drives/data/cia402_cst.eds``): CiA 402 defines no motor-temperature object. A real drive
names its own (a vendor object, often in 0x2000-0x5FFF, in its own units): map that one, or
leave TPDO3 unmapped (``drives.cia402.temperature_pdo_syncs: 0``) and the drive's own thermal
protection is the only one.

A tick on the bus: RPDO1 for every drive, then SYNC; the drives apply the setpoints and send
their TPDOs on that SYNC. Torques are in ‰ of the motor rated torque (0x6076); positions and
velocities in encoder counts (:class:`Cia402Scaling`). Decoders require the exact mapped length
(CiA 301 lets a receiver ignore extra bytes; a mismatch here means a mapping error).
"""

from __future__ import annotations

import enum
import math
import struct
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Final, NamedTuple

from drives import _config
from drives._checks import check_int
from drives.canopen_ids import MAX_NODE_ID, NMT_ID, SYNC_ID, CobFunction, classify, cob_id
from drives.cia301 import (
    SYNC_FRAME,
    NmtState,
    decode_emcy,
    decode_heartbeat,
    decode_nmt,
    decode_sync,
    emcy_name,
)
from drives.cia402_state import (
    STATE_BITS_MASK,
    Cia402Command,
    Cia402State,
    StatusBits,
    decode_statusword,
    statusword_for,
)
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
from drives.frame import CanFrame

__all__ = [
    "PROTOCOL",
    "STATUS_FLAGS",
    "TEMPERATURE_RESOLUTION_C",
    "AbortConnectionOption",
    "Cia402Codec",
    "Cia402Drive",
    "Cia402Scaling",
    "Cia402Setpoint",
    "Cia402Status",
    "ObjectIndex",
    "OperationMode",
    "cia402_presets_from_dict",
    "cia402_scaling_from_dict",
]

PROTOCOL: Final = "cia402"
_I16: Final = (-0x8000, 0x7FFF)
_I32: Final = (-0x8000_0000, 0x7FFF_FFFF)
_U16: Final = (0, 0xFFFF)

_WORD_I16: Final = struct.Struct("<Hh")
"""RPDO1 and TPDO1: a u16 word and an i16 torque."""
_I32_I32: Final = struct.Struct("<ii")
"""TPDO2: position and velocity."""
_TEMPERATURE: Final = struct.Struct("<h")
"""TPDO3: winding temperature, 0.1 °C."""
TEMPERATURE_RESOLUTION_C: Final = 0.1
"""0x2100's unit, °C."""


class ObjectIndex(enum.IntEnum):
    """Object dictionary indices of the CST drive (:mod:`drives.cia402_startup`, EDS file)."""

    COMMUNICATION_CYCLE_PERIOD = 0x1006
    CONSUMER_HEARTBEAT_TIME = 0x1016
    PRODUCER_HEARTBEAT_TIME = 0x1017
    RPDO1_COMMUNICATION = 0x1400
    RPDO1_MAPPING = 0x1600
    TPDO1_COMMUNICATION = 0x1800
    TPDO2_COMMUNICATION = 0x1801
    TPDO3_COMMUNICATION = 0x1802
    TPDO1_MAPPING = 0x1A00
    TPDO2_MAPPING = 0x1A01
    TPDO3_MAPPING = 0x1A02
    MOTOR_TEMPERATURE = 0x2100
    """Manufacturer-specific (this project's emulated drive): winding temperature, INTEGER16,
    0.1 °C."""
    ABORT_CONNECTION_OPTION_CODE = 0x6007
    CONTROLWORD = 0x6040
    STATUSWORD = 0x6041
    MODES_OF_OPERATION = 0x6060
    MODES_OF_OPERATION_DISPLAY = 0x6061
    POSITION_ACTUAL_VALUE = 0x6064
    VELOCITY_ACTUAL_VALUE = 0x606C
    TARGET_TORQUE = 0x6071
    MAX_TORQUE = 0x6072
    MOTOR_RATED_TORQUE = 0x6076
    """UNSIGNED32, in mN·m (CiA 402); :class:`Cia402Scaling` takes it in N·m."""
    TORQUE_ACTUAL_VALUE = 0x6077
    HOME_OFFSET = 0x607C
    """INTEGER32, position units (counts): the position the drive reports once homed
    (:mod:`drives.cia402_homing`)."""
    HOMING_METHOD = 0x6098
    """INTEGER8: 37 (35 before CiA 402 v4): the current position is the home position."""
    IDENTITY = 0x1018
    """Sub-indices 1-4: vendor id, product code, revision number, serial number."""


class OperationMode(enum.IntEnum):
    """Modes of operation, 0x6060 / 0x6061 (INTEGER8): the one this codec speaks.

    CiA 402 also defines 1 profile position, 2 velocity, 3 profile velocity, 4 profile torque,
    6 homing, 7 interpolated position, 8 and 9 cyclic synchronous position and velocity.
    """

    HOMING = 6
    CYCLIC_SYNCHRONOUS_TORQUE = 10


class AbortConnectionOption(enum.IntEnum):
    """0x6007 abort connection option code: the drive's reaction to losing the master."""

    NO_ACTION = 0
    FAULT = 1
    """Go to FAULT (fault reaction per 0x605E); re-arming needs an explicit fault reset."""
    DISABLE_VOLTAGE = 2
    QUICK_STOP = 3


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

    def __post_init__(self) -> None:
        for name in ("rated_torque_nm", "gear_ratio"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value > 0.0):
                raise DriveConfigError(name, value, "must be finite and > 0")
        if self.counts_per_rev <= 0:
            raise DriveConfigError("counts_per_rev", self.counts_per_rev, "must be > 0")
        velocity_units = self.velocity_counts_per_rev
        if velocity_units is not None and not (
            math.isfinite(velocity_units) and velocity_units > 0.0
        ):
            raise DriveConfigError(
                "velocity_counts_per_rev", velocity_units, "must be finite and > 0"
            )
        if not 1 <= self.max_torque_permille <= _I16[1]:
            raise DriveConfigError(
                "max_torque_permille", self.max_torque_permille, f"must be in [1, {_I16[1]}]"
            )

    @property
    def torque_resolution_nm(self) -> float:
        """Joint torque of 1 ‰, N·m: ``rated_torque_nm · gear_ratio / 1000``."""
        return self.rated_torque_nm * self.gear_ratio / 1000

    @property
    def position_resolution_rad(self) -> float:
        """Joint angle of one count, rad: ``2π / (counts_per_rev · gear_ratio)``."""
        return math.tau / (self.counts_per_rev * self.gear_ratio)

    @property
    def velocity_resolution_rad_s(self) -> float:
        """Joint velocity of one velocity unit, rad/s: ``2π / (units per rev · gear_ratio)``."""
        units = self.velocity_counts_per_rev
        return math.tau / ((self.counts_per_rev if units is None else units) * self.gear_ratio)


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


STATUS_FLAGS: Final = FeedbackFlag.FAULT | FeedbackFlag.NOT_ENABLED | FeedbackFlag.WARNING
"""The feedback flags a TPDO1 reports (its ``flags_known``)."""


class Cia402Status(NamedTuple):
    """A decoded TPDO1 (daemon side): the drive's state and what it means as feedback.

    A named tuple, like :class:`~drives.codec.FeedbackPart`: one is built per received TPDO1.

    Attributes:
        joint: Joint index.
        statusword: 0x6041.
        state: The state the statusword reports.
        torque_nm: Actual joint torque, N·m.
        flags: FAULT (FAULT, FAULT_REACTION_ACTIVE), NOT_ENABLED (any state but
            OPERATION_ENABLED) and WARNING (statusword bit 7).
    """

    joint: int
    statusword: int
    state: Cia402State
    torque_nm: float
    flags: FeedbackFlag = NO_FLAGS

    @property
    def part(self) -> FeedbackPart:
        """This TPDO1 as feedback: what :meth:`Cia402Codec.decode_feedback` returns for it."""
        return FeedbackPart(
            self.joint, torque_nm=self.torque_nm, flags=self.flags, flags_known=STATUS_FLAGS
        )


def _status_flags(state: Cia402State, warning: bool) -> FeedbackFlag:
    """Feedback flags of a TPDO1 reporting ``state`` (and the warning bit)."""
    flags = NO_FLAGS
    if state in (Cia402State.FAULT, Cia402State.FAULT_REACTION_ACTIVE):
        flags |= FeedbackFlag.FAULT
    if not state.applies_torque:
        flags |= FeedbackFlag.NOT_ENABLED
    if warning:
        flags |= FeedbackFlag.WARNING
    return flags


_STATUS_MASK: Final = STATE_BITS_MASK | int(StatusBits.WARNING)
"""The statusword bits that decide state and feedback flags."""


def _status_table() -> dict[int, tuple[Cia402State, FeedbackFlag]]:
    """(state, feedback flags) of every valid ``statusword & _STATUS_MASK``."""
    table = {}
    for bits in range(_STATUS_MASK + 1):
        if bits & ~_STATUS_MASK:
            continue
        try:
            state = decode_statusword(bits)
        except DecodeError:
            continue
        table[bits] = (state, _status_flags(state, bool(bits & StatusBits.WARNING)))
    return table


_STATUS_BY_BITS: Final = _status_table()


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
    return statusword_for(state, bits)


_FEEDBACK_STATUSWORD: Final = {
    int(flags): _feedback_statusword(flags)
    for flags in (FeedbackFlag(bits) for bits in range(int(STATUS_FLAGS) + 1))
    if not flags & ~STATUS_FLAGS
}
"""Statusword the emulator reports for each combination of FAULT, NOT_ENABLED, WARNING."""
_FEEDBACK_FUNCTIONS: Final = (
    CobFunction.TPDO1,
    CobFunction.TPDO2,
    CobFunction.TPDO3,
    CobFunction.EMCY,
    CobFunction.HEARTBEAT,
)


class _Scale:
    """One signed wire value of one drive, compiled once: ``raw = round(x / resolution)``."""

    __slots__ = ("high", "low", "name", "resolution")

    def __init__(self, resolution: float, bounds: tuple[int, int], name: str) -> None:
        self.resolution = resolution
        self.low, self.high = bounds
        self.name = name

    def encode(self, value: float, policy: OutOfRange, clamped: list[str]) -> int:
        """Return the wire value of ``value``; out of bounds it raises (RAISE) or is clamped.

        Raises:
            EncodeError: ``value`` is NaN or infinite, or out of bounds under RAISE.
        """
        if not math.isfinite(value):
            raise EncodeError(self.name, value, "must be finite")
        raw = round(value / self.resolution)
        if self.low <= raw <= self.high:
            return raw
        if policy is OutOfRange.RAISE:
            raise EncodeError(
                self.name, value, f"wire value {raw} outside [{self.low}, {self.high}]"
            )
        clamped.append(self.name)
        return self.low if raw < self.low else self.high

    def decode(self, raw: int) -> float:
        """Return the SI value of the wire value ``raw``."""
        return raw * self.resolution


class _Cia402Plan:
    """One drive's COB-IDs and scales, compiled once by :class:`Cia402Codec`."""

    __slots__ = (
        "command_torque",
        "joint",
        "position",
        "rpdo1_id",
        "temperature",
        "torque",
        "tpdo1_id",
        "tpdo2_id",
        "tpdo3_id",
        "velocity",
    )

    def __init__(self, joint: int, drive: Cia402Drive) -> None:
        scaling = drive.scaling
        limit = scaling.max_torque_permille
        self.joint = joint
        self.rpdo1_id = cob_id(CobFunction.RPDO1, drive.node_id)
        self.tpdo1_id = cob_id(CobFunction.TPDO1, drive.node_id)
        self.tpdo2_id = cob_id(CobFunction.TPDO2, drive.node_id)
        self.tpdo3_id = cob_id(CobFunction.TPDO3, drive.node_id)
        self.temperature = _Scale(TEMPERATURE_RESOLUTION_C, _I16, "temperature_c")
        self.command_torque = _Scale(scaling.torque_resolution_nm, (-limit, limit), "torque_nm")
        self.torque = _Scale(scaling.torque_resolution_nm, _I16, "torque_nm")
        self.position = _Scale(scaling.position_resolution_rad, _I32, "position_rad")
        self.velocity = _Scale(scaling.velocity_resolution_rad_s, _I32, "velocity_rad_s")


class Cia402Codec:
    """Both directions of the CST PDO set for a set of drives, one per joint.

    Immutable after construction, which compiles one plan per drive. Daemon:
    :meth:`encode_torques` (RPDO1s, then SYNC), :meth:`decode_tpdo1`, :meth:`decode_feedback`.
    Emulator: :meth:`decode_rpdo1`, :meth:`encode_tpdo1`, :meth:`encode_tpdo2`. NMT, heartbeat
    and EMCY are in :mod:`drives.cia301`.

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

    __slots__ = ("_drive_ids", "_drives", "_plans", "_policy", "_routes", "_send_sync")

    def __init__(
        self,
        drives: Sequence[Cia402Drive],
        *,
        out_of_range: OutOfRange = OutOfRange.CLAMP,
        send_sync: bool = True,
    ) -> None:
        if not drives:
            raise DriveConfigError("drives", drives, "at least one drive is required")
        nodes: set[int] = set()
        for joint, drive in enumerate(drives):
            if not 1 <= drive.node_id <= MAX_NODE_ID:
                raise DriveConfigError(
                    f"drives[{joint}].node_id", drive.node_id, f"must be in [1, {MAX_NODE_ID}]"
                )
            if drive.node_id in nodes:
                raise DriveConfigError(f"drives[{joint}].node_id", drive.node_id, "duplicate")
            nodes.add(drive.node_id)
        self._drives = tuple(drives)
        self._drive_ids = tuple(drive.node_id for drive in drives)
        self._plans = tuple(_Cia402Plan(joint, drive) for joint, drive in enumerate(drives))
        self._policy = out_of_range
        self._send_sync = send_sync
        self._routes = {
            cob_id(function, drive.node_id): (function, joint)
            for joint, drive in enumerate(drives)
            for function in (*_FEEDBACK_FUNCTIONS, CobFunction.RPDO1)
        }
        """COB-ID → (object, joint) of every object of our drives."""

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
        """TPDO1, TPDO2, TPDO3, EMCY and heartbeat COB-IDs of every drive."""
        return frozenset(
            cob for cob, (function, _) in self._routes.items() if function in _FEEDBACK_FUNCTIONS
        )

    @property
    def command_ids(self) -> frozenset[int]:
        """NMT, SYNC and the RPDO1 COB-IDs of every drive (SDO is served by canopen)."""
        return frozenset((NMT_ID, SYNC_ID, *(plan.rpdo1_id for plan in self._plans)))

    def _plan(self, joint: int) -> _Cia402Plan:
        if not 0 <= joint < len(self._plans):
            raise EncodeError("joint", joint, f"must be in [0, {len(self._plans) - 1}]")
        return self._plans[joint]

    def _route(self, frame: CanFrame) -> tuple[CobFunction, int] | None:
        """``(object, joint)`` of a frame of one of our drives, else None."""
        return None if frame.is_extended_id else self._routes.get(frame.arbitration_id)

    def _not_ours(
        self, frame: CanFrame, functions: Sequence[CobFunction], what: str
    ) -> DecodeError:
        """The error for a frame that is none of ``functions`` of our drives."""
        cob = classify(frame.arbitration_id, is_extended_id=frame.is_extended_id)  # may raise
        if cob.function in functions:
            return DecodeError("node_id", cob.node_id, f"not one of {sorted(self.drive_ids)}")
        return DecodeError("arbitration_id", frame.arbitration_id, f"{cob.function.name} is {what}")

    def _joint(self, frame: CanFrame, function: CobFunction) -> int:
        """The joint of ``frame``, checked to be ``function`` of one of our drives.

        Raises:
            DecodeError: Another object (``"arbitration_id"``) or node (``"node_id"``).
        """
        route = self._route(frame)
        if route is None or route[0] is not function:
            raise self._not_ours(frame, (function,), f"not {function.name}")
        return route[1]

    def _status(self, joint: int, data: bytes) -> tuple[int, Cia402State, FeedbackFlag, float]:
        """Statusword, state, feedback flags and joint torque, N·m, of ``joint``'s TPDO1."""
        if len(data) != _WORD_I16.size:
            raise DecodeError("length", len(data), f"TPDO1 is {_WORD_I16.size} bytes")
        statusword, permille = _WORD_I16.unpack(data)
        entry = _STATUS_BY_BITS.get(statusword & _STATUS_MASK)
        if entry is None:
            raise DecodeError("statusword", statusword, "state bits match no CiA 402 state")
        return statusword, entry[0], entry[1], self._plans[joint].torque.decode(permille)

    def _motion(self, joint: int, data: bytes) -> tuple[float, float]:
        """Joint position, rad, and velocity, rad/s, of ``joint``'s TPDO2."""
        if len(data) != _I32_I32.size:
            raise DecodeError("length", len(data), f"TPDO2 is {_I32_I32.size} bytes")
        counts, units = _I32_I32.unpack(data)
        plan = self._plans[joint]
        return plan.position.decode(counts), plan.velocity.decode(units)

    # -- daemon side -----------------------------------------------------------------------

    def _rpdo1(
        self, plan: _Cia402Plan, controlword: int, torque_nm: float, clamped: list[str]
    ) -> CanFrame:
        """RPDO1 of a controlword and a target joint torque, N·m; a clamp goes to ``clamped``."""
        permille = plan.command_torque.encode(torque_nm, self._policy, clamped)
        check_int("controlword", controlword, _U16)
        return CanFrame(plan.rpdo1_id, _WORD_I16.pack(controlword, permille))

    def decode_tpdo1(self, frame: CanFrame) -> Cia402Status:
        """Decode TPDO1 into statusword, state, joint torque and feedback flags.

        Real-time: one dictionary lookup, one unpack, the result.

        Raises:
            DecodeError: Wrong id or length, unknown node, statusword matching no state.
        """
        joint = self._joint(frame, CobFunction.TPDO1)
        statusword, state, flags, torque_nm = self._status(joint, frame.data)
        return Cia402Status(joint, statusword, state, torque_nm, flags)

    # -- emulator side ---------------------------------------------------------------------

    def decode_rpdo1(self, frame: CanFrame) -> Cia402Setpoint:
        """Decode RPDO1 into controlword and joint target torque.

        Raises:
            DecodeError: Wrong id or length, unknown node.
        """
        joint = self._joint(frame, CobFunction.RPDO1)
        if len(frame.data) != _WORD_I16.size:
            raise DecodeError("length", len(frame.data), f"RPDO1 is {_WORD_I16.size} bytes")
        controlword, permille = _WORD_I16.unpack(frame.data)
        return Cia402Setpoint(joint, controlword, self._plans[joint].torque.decode(permille))

    def encode_tpdo1(self, joint: int, statusword: int, torque_nm: float) -> Encoded:
        """Encode TPDO1 for ``joint``: statusword and actual joint torque, N·m.

        Raises:
            EncodeError: Unknown joint, statusword not u16, torque NaN/Inf or beyond i16 under
                RAISE.
        """
        plan = self._plan(joint)
        clamped: list[str] = []
        permille = plan.torque.encode(torque_nm, self._policy, clamped)
        check_int("statusword", statusword, _U16)
        frame = CanFrame(plan.tpdo1_id, _WORD_I16.pack(statusword, permille))
        return Encoded(frame, frozenset(clamped) if clamped else NO_CLAMPS)

    def encode_tpdo2(self, joint: int, position_rad: float, velocity_rad_s: float) -> Encoded:
        """Encode TPDO2 for ``joint``: joint position, rad, and velocity, rad/s.

        Raises:
            EncodeError: Unknown joint, NaN/Inf, beyond i32 under RAISE.
        """
        plan = self._plan(joint)
        clamped: list[str] = []
        counts = plan.position.encode(position_rad, self._policy, clamped)
        units = plan.velocity.encode(velocity_rad_s, self._policy, clamped)
        frame = CanFrame(plan.tpdo2_id, _I32_I32.pack(counts, units))
        return Encoded(frame, frozenset(clamped) if clamped else NO_CLAMPS)

    def encode_tpdo3(self, joint: int, temperature_c: float) -> Encoded:
        """Encode TPDO3 for ``joint``: the winding temperature, °C (0x2100, 0.1 °C).

        Raises:
            EncodeError: Unknown joint, NaN/Inf, beyond i16 under RAISE.
        """
        plan = self._plan(joint)
        clamped: list[str] = []
        raw = plan.temperature.encode(temperature_c, self._policy, clamped)
        frame = CanFrame(plan.tpdo3_id, _TEMPERATURE.pack(raw))
        return Encoded(frame, frozenset(clamped) if clamped else NO_CLAMPS)

    # -- DriveCodec ------------------------------------------------------------------------

    def encode_torques(
        self, torques_nm: Sequence[float], controlwords: Sequence[int] | None = None
    ) -> EncodedBatch:
        """Encode one tick: RPDO1 per joint (in joint order), then SYNC if ``send_sync``.

        Real-time: one frame per joint, one clamp list, the result.

        Args:
            torques_nm: Joint torque per joint, N·m.
            controlwords: Controlword per joint; default ENABLE_OPERATION (0x000F), which holds
                OPERATION_ENABLED. Use :func:`drives.cia402_state.next_controlword` while
                bringing a drive up or down.

        Raises:
            EncodeError: Not one torque (or controlword) per joint; controlword not u16;
                torque NaN/Inf or out of range under RAISE.
        """
        count = len(self._plans)
        if len(torques_nm) != count:
            raise EncodeError("torques_nm", len(torques_nm), f"expected {count}")
        if controlwords is None:
            controlwords = (Cia402Command.ENABLE_OPERATION,) * count
        elif len(controlwords) != count:
            raise EncodeError("controlwords", len(controlwords), f"expected {count}")
        frames = []
        clamps: list[tuple[int, str]] = []
        for plan, word, torque_nm in zip(self._plans, controlwords, torques_nm, strict=True):
            clamped: list[str] = []
            frames.append(self._rpdo1(plan, word, torque_nm, clamped))
            if clamped:
                clamps.append((plan.joint, "torque_nm"))
        if self._send_sync:
            frames.append(SYNC_FRAME)
        return EncodedBatch(tuple(frames), frozenset(clamps) if clamps else NO_JOINT_CLAMPS)

    def describe_fault(self, fault_code: int) -> str:
        """An EMCY error code (the feedback's fault code) and its name: ``EMCY 0x4210 (excess
        temperature device)`` (:func:`drives.cia301.emcy_name`)."""
        return f"EMCY 0x{fault_code:04X} ({emcy_name(fault_code)})"

    def decode_feedback(self, frame: CanFrame) -> FeedbackPart:
        """Decode TPDO1, TPDO2, TPDO3, EMCY or heartbeat of one of the drives.

        TPDO1 reports FAULT, NOT_ENABLED and WARNING (see :class:`Cia402Status`); TPDO3 the
        winding temperature; EMCY reports
        EMERGENCY and the error code; a heartbeat reports NMT_NOT_OPERATIONAL.

        Real-time: one dictionary lookup, one unpack, the result.

        Raises:
            DecodeError: Another COB-ID, unknown node, wrong length, invalid statusword or NMT
                state.
        """
        route = self._route(frame)
        if route is None or route[0] is CobFunction.RPDO1:
            raise self._not_ours(frame, _FEEDBACK_FUNCTIONS, "not drive feedback")
        function, joint = route
        if function is CobFunction.TPDO1:
            _, _, flags, torque_nm = self._status(joint, frame.data)
            return FeedbackPart(joint, torque_nm=torque_nm, flags=flags, flags_known=STATUS_FLAGS)
        if function is CobFunction.TPDO2:
            position_rad, velocity_rad_s = self._motion(joint, frame.data)
            return FeedbackPart(joint, position_rad=position_rad, velocity_rad_s=velocity_rad_s)
        if function is CobFunction.TPDO3:
            if len(frame.data) != _TEMPERATURE.size:
                raise DecodeError("length", len(frame.data), "TPDO3 is 2 bytes")
            (raw,) = _TEMPERATURE.unpack(frame.data)
            return FeedbackPart(joint, temperature_c=self._plans[joint].temperature.decode(raw))
        if function is CobFunction.EMCY:
            code = decode_emcy(frame).error_code
            flags = FeedbackFlag.EMERGENCY if code else NO_FLAGS
            return FeedbackPart(
                joint, fault_code=code, flags=flags, flags_known=FeedbackFlag.EMERGENCY
            )
        operational = decode_heartbeat(frame).state is NmtState.OPERATIONAL
        return FeedbackPart(
            joint,
            flags=NO_FLAGS if operational else FeedbackFlag.NMT_NOT_OPERATIONAL,
            flags_known=FeedbackFlag.NMT_NOT_OPERATIONAL,
        )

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
        statusword = _FEEDBACK_STATUSWORD.get(int(feedback.flags))
        if statusword is None:
            reason = "EMERGENCY/NMT flags are events: use encode_emcy/encode_heartbeat"
            raise EncodeError("flags", feedback.flags, reason)
        if feedback.fault_code:
            reason = "EMCY codes are events: use encode_emcy"
            raise EncodeError("fault_code", feedback.fault_code, reason)
        status = self.encode_tpdo1(joint, statusword, feedback.torque_nm)
        motion = self.encode_tpdo2(joint, feedback.position_rad, feedback.velocity_rad_s)
        clamps = frozenset((joint, name) for name in status.clamped | motion.clamped)
        return EncodedBatch((status.frame, motion.frame), clamps or NO_JOINT_CLAMPS)

    def decode_command(self, frame: CanFrame) -> JointCommand | None:
        """Decode RPDO1 into a torque command; valid NMT and SYNC frames return None.

        Raises:
            DecodeError: Another COB-ID, unknown node, wrong length, invalid NMT/SYNC.
        """
        route = self._route(frame)
        if route is not None and route[0] is CobFunction.RPDO1:
            setpoint = self.decode_rpdo1(frame)
            return JointCommand(setpoint.joint, setpoint.torque_nm)
        if not frame.is_extended_id and frame.arbitration_id == SYNC_ID:
            decode_sync(frame)
            return None
        if not frame.is_extended_id and frame.arbitration_id == NMT_ID:
            decode_nmt(frame)
            return None
        raise self._not_ours(frame, (CobFunction.RPDO1,), "not a drive command")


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
    presets = _config.as_presets(document)
    result: dict[str, Cia402Scaling] = {}
    for name, entry in presets.items():
        preset = _config.as_mapping(entry, name)
        _config.check_keys(
            preset, name, required=frozenset(("source", "scaling")), optional=frozenset(("notes",))
        )
        _config.check_text(preset, name)
        result[name] = cia402_scaling_from_dict(preset["scaling"], _config.join(name, "scaling"))
    return result
