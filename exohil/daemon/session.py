"""Drive sessions: one protocol's frames in both directions (no I/O: frames in, frames out).

A session owns the daemon's side of one protocol: :meth:`DriveSession.read` decodes a tick's
received frames (each exactly once) and folds them into per-joint feedback;
:meth:`DriveSession.write` turns what the mode asks for (a :class:`DriveAction`) into the
tick's frames. The core never touches the codec.

MIT (T-Motor AK / CubeMars): the drive answers every frame it receives, so the daemon polls
with zero-torque commands when disabled (a drive out of motor mode does not move); enabling is
"enter motor mode", disabling "exit motor mode"; safe stop is zero torque with drive-side
damping Kd, support the torque as feed-forward with the same Kd (Kp = 0). MIT replies cannot
tell whether a drive is in motor mode (``drive_enabled`` is None), and MIT has no protocol
message to configure the drive-side command timeout: set it with the vendor's setup tool (the
emulator models it as ``emulator.drive.command_timeout_s``).

Both sessions are the boundary where drive units become joint units
(:mod:`exohil.calibration`): every feedback read is mapped to the joint (position, velocity,
torque), every torque command and the drive-side damping mapped back to the drive, so the
core, the controller and the supervisor see joints only. With no calibration (identity) the
feedback objects pass through untouched.
"""

import enum
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from types import MappingProxyType
from typing import Final, NamedTuple, Protocol

from drives.canopen_ids import CobFunction, cob_id
from drives.cia301 import NmtState, encode_heartbeat
from drives.cia402 import Cia402Codec
from drives.cia402_state import Cia402Command, Cia402State, next_controlword
from drives.codec import (
    DriveCodec,
    EncodedBatch,
    FeedbackFlag,
    FeedbackPart,
    JointFeedback,
    collect_feedback,
    merge_feedback,
)
from drives.errors import DecodeError
from drives.frame import CanFrame
from drives.mit import MitCodec, MitCommand, MitSpecial, safe_stop_command
from exohil.calibration import NO_CALIBRATION, Calibration, JointCalibration

Pair = tuple[float, float]
_ZERO2: Final[Pair] = (0.0, 0.0)


class DriveAction(enum.Enum):
    """What the daemon's mode asks the drives to do in one tick."""

    POLL = "poll"
    """Report state without moving (disabled drives)."""
    ENABLE = "enable"
    """Step towards the torque-accepting state, at zero torque."""
    TORQUE = "torque"
    """Apply the supervisor's torque (and keep or bring the drives enabled)."""
    SAFE = "safe"
    """Safe stop: zero torque, damped where the protocol allows."""
    SUPPORT = "support"
    """Safe-stop support: the supervisor's torque as feed-forward, damped where the protocol
    allows, the drives kept enabled."""
    DISABLE = "disable"
    """Leave the torque-accepting state."""


class Feedback(NamedTuple):
    """What one tick's received frames said.

    Attributes:
        joints: Freshest feedback per joint (``fresh``: position, velocity and torque all
            arrived this tick).
        undecodable: Frames that did not decode (counted, never raised).
        drive_enabled: Whether each drive reports applying torque (None: cannot tell).
    """

    joints: tuple[JointFeedback, JointFeedback]
    undecodable: int
    drive_enabled: tuple[bool | None, bool | None]


_CANNOT_TELL: Final[tuple[bool | None, bool | None]] = (None, None)


def joint_feedback(fb: JointFeedback, cal: JointCalibration) -> JointFeedback:
    """A drive's feedback in joint units (:mod:`exohil.calibration`); ``fb`` itself when the
    mapping is the identity.

    Real-time: one JointFeedback at most.
    """
    if cal.is_identity:
        return fb
    return JointFeedback(
        cal.joint_position_rad(fb.position_rad),
        cal.joint_velocity_rad_s(fb.velocity_rad_s),
        cal.joint_torque_nm(fb.torque_nm),
        fb.flags,
        fb.fault_code,
        fb.temperature_c,
        fb.fresh,
    )


def drive_torques(torque_nm: Pair, cal: Calibration) -> Pair:
    """Joint torques (N·m) as the drives must be commanded: ``τ_drive = s·τ / n`` each."""
    if cal.is_identity:
        return torque_nm
    first, second = cal.joints
    return (first.drive_torque_nm(torque_nm[0]), second.drive_torque_nm(torque_nm[1]))


class DriveSession(Protocol):
    """One protocol's frames in both directions for the daemon's two drives."""

    @property
    def codec(self) -> DriveCodec:
        """The protocol codec (for the shell: ids, tests; the core only reads and writes)."""
        ...

    @property
    def drive_ids(self) -> tuple[int, ...]:
        """The drives' ids on the bus, in joint order (for messages)."""
        ...

    @property
    def calibration(self) -> Calibration:
        """The drive-to-joint mapping the session applies both ways."""
        ...

    @property
    def replies_per_tick(self) -> int:
        """Frames a healthy bus returns per tick (the drain stops early once all arrived)."""
        ...

    def read(self, frames: Sequence[CanFrame]) -> Feedback:
        """Decode the tick's received frames (each once) and fold them per joint.

        Real-time: one decode per frame, the per-joint fold, the result.
        """
        ...

    def write(self, action: DriveAction, torque_nm: Pair = _ZERO2) -> EncodedBatch:
        """The tick's frames for ``action`` (``torque_nm``, N·m, only for TORQUE and SUPPORT;
        clamps reported)."""
        ...

    def begin_fault_reset(self) -> None:
        """An operator reset: clear drive-side latched faults where the protocol can."""
        ...

    def periodic(self, t_s: float) -> tuple[CanFrame, ...]:
        """Frames the master sends on its own schedule, due by ``t_s`` (the tick's time):
        CiA 402, the master heartbeat; MIT, none. Appended to the tick's frames, so a
        stalled or dead loop falls silent.

        Real-time: a comparison; the frame is built once.
        """
        ...


@dataclass
class MitSession:
    """MIT-protocol frames for every action; every frame but the torque command is fixed."""

    mit: MitCodec
    damping_nm_s_per_rad: float
    """Safe-stop and support damping at the joint, N·m·s/rad (each drive gets Kd / n²)."""
    calibration: Calibration = NO_CALIBRATION
    _feedback: tuple[JointFeedback, JointFeedback] = (JointFeedback(), JointFeedback())
    _fixed: Mapping[DriveAction, EncodedBatch] = field(init=False)
    _kd: tuple[float, ...] = field(init=False)

    def __post_init__(self) -> None:
        joints = range(len(self.mit.drives))
        passive = MitCommand()
        self._kd = tuple(
            cal.drive_damping_nm_s_per_rad(self.damping_nm_s_per_rad)
            for cal in self.calibration.joints
        )
        self._fixed = MappingProxyType(
            {
                DriveAction.POLL: EncodedBatch(
                    tuple(self.mit.encode_command(j, passive).frame for j in joints)
                ),
                DriveAction.ENABLE: EncodedBatch(
                    tuple(self.mit.encode_special(j, MitSpecial.ENTER_MOTOR_MODE) for j in joints)
                ),
                DriveAction.SAFE: EncodedBatch(
                    tuple(
                        self.mit.encode_command(j, safe_stop_command(self._kd[j])).frame
                        for j in joints
                    )
                ),
                DriveAction.DISABLE: EncodedBatch(
                    tuple(self.mit.encode_special(j, MitSpecial.EXIT_MOTOR_MODE) for j in joints)
                ),
            }
        )

    @property
    def codec(self) -> DriveCodec:
        """The MIT codec."""
        return self.mit

    @property
    def drive_ids(self) -> tuple[int, ...]:
        """The drives' CAN ids."""
        return self.mit.drive_ids

    @property
    def replies_per_tick(self) -> int:
        """One reply per command frame: one per drive."""
        return len(self.mit.drives)

    def read(self, frames: Sequence[CanFrame]) -> Feedback:
        """Fold the replies per joint (MIT replies do not say whether a drive is enabled);
        in joint units."""
        batch = collect_feedback(self.mit, frames, self._feedback)
        first, second = batch.joints
        self._feedback = (first, second)
        c0, c1 = self.calibration.joints
        joints = (joint_feedback(first, c0), joint_feedback(second, c1))
        return Feedback(joints, len(batch.errors), _CANNOT_TELL)

    def write(self, action: DriveAction, torque_nm: Pair = _ZERO2) -> EncodedBatch:
        """TORQUE: pure torque commands (Kp = Kd = 0). POLL: a passive command (all zero) per
        drive, whose reply carries the state. ENABLE / DISABLE: enter / exit motor mode. SAFE:
        zero torque with Kd damping. SUPPORT: ``torque_nm`` as feed-forward with the same Kd
        (Kp = 0: the drive uses no position, only its velocity for the damping). Torques are
        joint torques, mapped to the drives here."""
        if action is DriveAction.TORQUE:
            return self.mit.encode_torques(drive_torques(torque_nm, self.calibration))
        if action is DriveAction.SUPPORT:
            return self._support(drive_torques(torque_nm, self.calibration))
        return self._fixed[action]

    def _support(self, torque_nm: Pair) -> EncodedBatch:
        """Feed-forward ``torque_nm`` (drive units) with Kd damping per drive (clamps
        reported)."""
        frames = []
        clamps: list[tuple[int, str]] = []
        for j, tau in enumerate(torque_nm):
            command = MitCommand(kd_nm_s_per_rad=self._kd[j], torque_nm=tau)
            encoded = self.mit.encode_command(j, command)
            frames.append(encoded.frame)
            clamps.extend((j, name) for name in encoded.clamped)
        return EncodedBatch(tuple(frames), frozenset(clamps))

    def begin_fault_reset(self) -> None:
        """MIT drives have no latched fault to reset (they report the condition)."""

    def periodic(self, t_s: float) -> tuple[CanFrame, ...]:
        """MIT has no master heartbeat: nothing."""
        return ()


@dataclass
class Cia402Session:
    """CiA 402 CST frames for every action; tracks each drive's power state from TPDO1.

    Every tick ends with SYNC, which the drives answer with TPDO1 + TPDO2 (so a healthy bus
    returns 2 frames per drive). TPDO1 is decoded once (:meth:`Cia402Codec.decode_tpdo1`):
    its state drives the state machine, its torque and flags go into the feedback. POLL:
    controlword DISABLE VOLTAGE. ENABLE and TORQUE walk the state machine one controlword per
    tick (0x06 → 0x07 → 0x0F) with :func:`drives.cia402_state.next_controlword`; until a drive
    first reports OPERATION ENABLED, ``drive_enabled`` is None (no DRIVE_STATE trip while
    enabling), afterwards a drive leaving it is reported. SAFE: target torque 0 with QUICK STOP
    (the drive's own quick-stop reaction, 0x605A); SUPPORT: as TORQUE (CST's RPDO carries no
    damping: the target torque alone, OPERATION ENABLED kept, no quick stop); DISABLE: DISABLE
    VOLTAGE. A drive in FAULT
    gets the fault-reset edge only after :meth:`begin_fault_reset` (an explicit operator
    reset). The drive-side watchdogs (RPDO1 event timer 0x1400:05, the consumer heartbeat time
    0x1016 on this master's heartbeat, which :meth:`periodic` produces) are written at start-up.
    """

    cia: Cia402Codec
    calibration: Calibration = NO_CALIBRATION
    master_node_id: int = 127
    master_heartbeat_s: float | None = None
    _feedback: tuple[JointFeedback, JointFeedback] = (JointFeedback(), JointFeedback())
    _states: list[Cia402State] = field(default_factory=list)
    _previous: list[int] = field(default_factory=list)
    _reached: list[bool] = field(default_factory=list)
    _reset_requested: bool = False
    _tpdo1_ids: frozenset[int] = frozenset()
    _heartbeat: tuple[CanFrame, ...] = ()
    _next_heartbeat_s: float | None = None

    def __post_init__(self) -> None:
        self._heartbeat = (encode_heartbeat(self.master_node_id, NmtState.OPERATIONAL),)
        n = len(self.cia.drives)
        self._states = [Cia402State.SWITCH_ON_DISABLED] * n
        self._previous = [0] * n
        self._reached = [False] * n
        self._tpdo1_ids = frozenset(cob_id(CobFunction.TPDO1, node) for node in self.drive_ids)

    @property
    def codec(self) -> DriveCodec:
        """The CiA 402 codec."""
        return self.cia

    @property
    def drive_ids(self) -> tuple[int, ...]:
        """The drives' node ids."""
        return self.cia.drive_ids

    @property
    def replies_per_tick(self) -> int:
        """TPDO1 and TPDO2 per drive."""
        return 2 * len(self.cia.drives)

    def read(self, frames: Sequence[CanFrame]) -> Feedback:
        """Decode TPDO1 (state, torque, flags), TPDO2, EMCY and heartbeat once each; fold."""
        cia = self.cia
        parts: tuple[list[FeedbackPart], list[FeedbackPart]] = ([], [])
        undecodable = 0
        for frame in frames:
            try:
                if frame.arbitration_id in self._tpdo1_ids and not frame.is_extended_id:
                    status = cia.decode_tpdo1(frame)
                    self._states[status.joint] = status.state
                    part = status.part
                else:
                    part = cia.decode_feedback(frame)
            except DecodeError:
                undecodable += 1
                continue
            parts[part.joint].append(part)
        previous = self._feedback
        first = merge_feedback(previous[0], parts[0])
        second = merge_feedback(previous[1], parts[1])
        self._feedback = (first, second)
        c0, c1 = self.calibration.joints
        joints = (joint_feedback(first, c0), joint_feedback(second, c1))
        return Feedback(joints, undecodable, (self._enabled(0), self._enabled(1)))

    def _enabled(self, joint: int) -> bool | None:
        """None until the drive first reached OPERATION ENABLED, then whether it still is (and
        its heartbeat still says OPERATIONAL)."""
        if not self._reached[joint]:
            return None
        not_enabled = FeedbackFlag.NOT_ENABLED | FeedbackFlag.NMT_NOT_OPERATIONAL
        return not self._feedback[joint].flags & not_enabled

    def write(self, action: DriveAction, torque_nm: Pair = _ZERO2) -> EncodedBatch:
        """RPDO1 per drive (controlword, target torque), then SYNC; ``torque_nm`` are joint
        torques, mapped to the drives here."""
        torques = _ZERO2
        if action is DriveAction.TORQUE or action is DriveAction.SUPPORT:
            words = self._walk(Cia402State.OPERATION_ENABLED)
            torques = drive_torques(torque_nm, self.calibration)
        elif action is DriveAction.POLL or action is DriveAction.ENABLE:
            self._reached = [False] * len(self._reached)
            target = (
                Cia402State.OPERATION_ENABLED
                if action is DriveAction.ENABLE
                else Cia402State.SWITCH_ON_DISABLED
            )
            words = self._walk(target)
        elif action is DriveAction.SAFE:
            words = [int(Cia402Command.QUICK_STOP)] * len(self._states)
        else:
            words = [int(Cia402Command.DISABLE_VOLTAGE)] * len(self._states)
        self._previous = words
        return self.cia.encode_torques(torques, words)

    def _walk(self, target: Cia402State) -> list[int]:
        words = []
        for j, state in enumerate(self._states):
            words.append(
                next_controlword(
                    state, target, self._previous[j], allow_fault_reset=self._reset_requested
                )
            )
            if state is Cia402State.OPERATION_ENABLED and target is state:
                self._reached[j] = True
        if all(s is not Cia402State.FAULT for s in self._states):
            self._reset_requested = False
        return words

    def begin_fault_reset(self) -> None:
        """Send the fault-reset edge to faulted drives from the next tick on."""
        self._reset_requested = True

    def periodic(self, t_s: float) -> tuple[CanFrame, ...]:
        """The master heartbeat (COB-ID 0x700 + ``master_node_id``, state OPERATIONAL, CiA 301
        §7.2.8.3.2) every ``master_heartbeat_s``: the first one period after the first call,
        then on that grid; a loop that was late or stalled sends one and goes on from now
        (never a burst)."""
        period = self.master_heartbeat_s
        if period is None:
            return ()
        due = self._next_heartbeat_s
        if due is None:
            self._next_heartbeat_s = t_s + period
            return ()
        if t_s < due - 1e-9:
            return ()
        due += period
        self._next_heartbeat_s = due if due > t_s else t_s + period
        return self._heartbeat
