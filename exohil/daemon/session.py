"""Per-protocol frames the daemon sends in each mode (no I/O: frames in, frames out).

MIT (T-Motor AK / CubeMars): the drive answers every frame it receives, so the daemon polls
with zero-torque commands when disabled (a drive out of motor mode does not move); enabling is
"enter motor mode", disabling "exit motor mode"; safe stop is zero torque with drive-side
damping Kd. MIT replies cannot tell whether a drive is in motor mode (``drive_enabled`` is
None), and MIT has no protocol message to configure the drive-side command timeout: set it
with the vendor's setup tool (the emulator models it as ``emulator.drive.command_timeout_s``).
"""

from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Protocol

from drives.canopen_ids import CobFunction, cob_id
from drives.cia402 import Cia402Codec
from drives.cia402_state import Cia402Command, Cia402State, next_controlword
from drives.codec import DriveCodec, EncodedBatch, FeedbackFlag, JointFeedback
from drives.errors import DecodeError
from drives.frame import CanFrame
from drives.mit import MitCodec, MitCommand, MitSpecial, safe_stop_command


class DriveSession(Protocol):
    """The frames one protocol needs in each mode of the daemon."""

    @property
    def codec(self) -> DriveCodec:
        """The protocol codec (decoding feedback)."""
        ...

    @property
    def replies_per_tick(self) -> int:
        """Frames a healthy bus returns per tick (the drain stops early once all arrived)."""
        ...

    def observe(self, frames: Sequence[CanFrame]) -> None:
        """See the tick's received frames (protocols that track drive state do)."""
        ...

    def begin_fault_reset(self) -> None:
        """An operator reset: clear drive-side latched faults where the protocol can."""
        ...

    def poll(self) -> tuple[CanFrame, ...]:
        """Frames that make disabled drives report their state without moving."""
        ...

    def enable(self) -> tuple[CanFrame, ...]:
        """Frames that bring the drives into their torque-accepting state."""
        ...

    def torque(self, torque_nm: tuple[float, float]) -> EncodedBatch:
        """One tick's torque commands (clamps reported)."""
        ...

    def safe(self) -> tuple[CanFrame, ...]:
        """Safe-stop frames: zero torque, damped where the protocol allows."""
        ...

    def disable(self) -> tuple[CanFrame, ...]:
        """Frames that take the drives out of their torque-accepting state."""
        ...

    def drive_enabled(self, joint: int, feedback: JointFeedback) -> bool | None:
        """Whether a drive reports applying torque (None: the protocol cannot tell)."""
        ...


@dataclass(frozen=True, slots=True)
class MitSession:
    """MIT-protocol frames for every mode."""

    mit: MitCodec
    damping_nm_s_per_rad: float

    @property
    def codec(self) -> DriveCodec:
        """The MIT codec."""
        return self.mit

    @property
    def replies_per_tick(self) -> int:
        """One reply per command frame: one per drive."""
        return len(self.mit.drives)

    def observe(self, frames: Sequence[CanFrame]) -> None:
        """MIT drives carry no state to track."""

    def begin_fault_reset(self) -> None:
        """MIT drives have no latched fault to reset (they report the condition)."""

    def _each(self, command: MitCommand) -> tuple[CanFrame, ...]:
        return tuple(self.mit.encode_command(j, command).frame for j in range(len(self.mit.drives)))

    def poll(self) -> tuple[CanFrame, ...]:
        """A passive command (all zero) per drive: the reply carries the state."""
        return self._each(MitCommand())

    def enable(self) -> tuple[CanFrame, ...]:
        """Enter motor mode on every drive."""
        n = len(self.mit.drives)
        return tuple(self.mit.encode_special(j, MitSpecial.ENTER_MOTOR_MODE) for j in range(n))

    def torque(self, torque_nm: tuple[float, float]) -> EncodedBatch:
        """Pure torque commands (Kp = Kd = 0)."""
        return self.mit.encode_torques(torque_nm)

    def safe(self) -> tuple[CanFrame, ...]:
        """Zero torque with Kd damping on every drive."""
        return self._each(safe_stop_command(self.damping_nm_s_per_rad))

    def disable(self) -> tuple[CanFrame, ...]:
        """Exit motor mode on every drive."""
        n = len(self.mit.drives)
        return tuple(self.mit.encode_special(j, MitSpecial.EXIT_MOTOR_MODE) for j in range(n))

    def drive_enabled(self, joint: int, feedback: JointFeedback) -> bool | None:
        """MIT replies do not say whether the drive is in motor mode."""
        return None


@dataclass
class Cia402Session:
    """CiA 402 CST frames for every mode; tracks each drive's power state from TPDO1.

    Every tick ends with SYNC, which the drives answer with TPDO1 + TPDO2 (so a healthy bus
    returns 2 frames per drive). Disabled: controlword DISABLE VOLTAGE. Enabling walks the
    state machine one controlword per tick (0x06 → 0x07 → 0x0F) with
    :func:`drives.cia402_state.next_controlword`; until a drive first reports OPERATION
    ENABLED, ``drive_enabled`` is None (no DRIVE_STATE trip while enabling), afterwards a drive
    leaving it is reported. Safe stop: target torque 0 with QUICK STOP (the drive's own
    quick-stop reaction, 0x605A); disable: DISABLE VOLTAGE. A drive in FAULT gets the fault-reset
    edge only after :meth:`begin_fault_reset` (an explicit operator reset). The drive-side
    watchdog (RPDO1 event timer 0x1400:05, heartbeat) is written at start-up.
    """

    cia: Cia402Codec
    _states: list[Cia402State] = field(default_factory=list)
    _previous: list[int] = field(default_factory=list)
    _reached: list[bool] = field(default_factory=list)
    _reset_requested: bool = False

    def __post_init__(self) -> None:
        n = len(self.cia.drives)
        self._states = [Cia402State.SWITCH_ON_DISABLED] * n
        self._previous = [0] * n
        self._reached = [False] * n

    @property
    def codec(self) -> DriveCodec:
        """The CiA 402 codec."""
        return self.cia

    @property
    def replies_per_tick(self) -> int:
        """TPDO1 and TPDO2 per drive."""
        return 2 * len(self.cia.drives)

    def observe(self, frames: Sequence[CanFrame]) -> None:
        """Track each drive's state from its TPDO1."""

        tpdo1 = {cob_id(CobFunction.TPDO1, n): j for j, n in enumerate(self.cia.drive_ids)}
        for frame in frames:
            joint = tpdo1.get(frame.arbitration_id)
            if joint is None:
                continue
            try:
                self._states[joint] = self.cia.decode_tpdo1(frame).state
            except DecodeError:
                continue

    def begin_fault_reset(self) -> None:
        """Send the fault-reset edge to faulted drives from the next tick on."""
        self._reset_requested = True

    def _batch(self, words: list[int], torques: tuple[float, ...]) -> EncodedBatch:
        self._previous = list(words)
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

    def poll(self) -> tuple[CanFrame, ...]:
        """Drives held disabled (SWITCH ON DISABLED); TPDOs come on the SYNC."""

        self._reached = [False] * len(self._reached)
        words = self._walk(Cia402State.SWITCH_ON_DISABLED)
        return self._batch(words, (0.0,) * len(words)).frames

    def enable(self) -> tuple[CanFrame, ...]:
        """First step towards OPERATION ENABLED, at zero torque."""

        self._reached = [False] * len(self._reached)
        words = self._walk(Cia402State.OPERATION_ENABLED)
        return self._batch(words, (0.0,) * len(words)).frames

    def torque(self, torque_nm: tuple[float, float]) -> EncodedBatch:
        """Target torques with the controlword that keeps (or brings) OPERATION ENABLED."""

        return self._batch(self._walk(Cia402State.OPERATION_ENABLED), torque_nm)

    def safe(self) -> tuple[CanFrame, ...]:
        """Zero target torque with QUICK STOP."""

        words = [int(Cia402Command.QUICK_STOP)] * len(self._states)
        return self._batch(words, (0.0,) * len(words)).frames

    def disable(self) -> tuple[CanFrame, ...]:
        """Zero target torque with DISABLE VOLTAGE."""
        words = [0] * len(self._states)
        return self._batch(words, (0.0,) * len(words)).frames

    def drive_enabled(self, joint: int, feedback: JointFeedback) -> bool | None:
        """None until the drive first reached OPERATION ENABLED, then whether it still is (and
        its heartbeat still says OPERATIONAL)."""
        if not self._reached[joint]:
            return None
        return not feedback.flags & (FeedbackFlag.NOT_ENABLED | FeedbackFlag.NMT_NOT_OPERATIONAL)
