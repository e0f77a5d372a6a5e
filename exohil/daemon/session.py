"""Per-protocol frames the daemon sends in each mode (pure: frames out, no I/O).

MIT (T-Motor AK / CubeMars): the drive answers every frame it receives, so the daemon polls
with zero-torque commands when disabled (a drive out of motor mode does not move); enabling is
"enter motor mode", disabling "exit motor mode"; safe stop is zero torque with drive-side
damping Kd. MIT replies cannot tell whether a drive is in motor mode (``drive_enabled`` is
None), and MIT has no protocol message to configure the drive-side command timeout: set it
with the vendor's setup tool (the emulator models it as ``emulator.drive.command_timeout_s``).
"""

from dataclasses import dataclass
from typing import Protocol

from drives.codec import DriveCodec, EncodedBatch, JointFeedback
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

    def drive_enabled(self, feedback: JointFeedback) -> bool | None:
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

    def drive_enabled(self, feedback: JointFeedback) -> bool | None:
        """MIT replies do not say whether the drive is in motor mode."""
        return None
