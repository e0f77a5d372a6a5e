"""An emulated MIT-protocol drive (T-Motor AK / CubeMars "MIT mode") for one joint.

Behaves as the reference firmware does: it replies to every command and special frame with
its current state; commands only move the motor in motor mode (entered with ``FC``, left with
``FD``); ``FE`` sets the current position as zero and the drive then does not communicate for
``zero_silence_s`` (about 1 s on real drives); a drive fault disables torque and, on 8-byte
firmware, is reported in the error byte. The drive-side law is the MIT impedance law on the
drive's own measurement; with the command watchdog expired the torque is zero.
"""

from drives.errors import DecodeError, EncodeError
from drives.frame import CanFrame
from drives.mit import MitCodec, MitCommand, MitError, MitReply, MitSpecial
from sim_bus.config import EmulatorParams
from sim_bus.faults import DriveFault
from sim_bus.hardware import DriveHardware

_MIT_ERRORS = {
    DriveFault.NONE: MitError.NONE,
    DriveFault.OVER_TEMPERATURE: MitError.OVER_TEMPERATURE,
    DriveFault.OVER_CURRENT: MitError.OVER_CURRENT,
    DriveFault.UNDER_VOLTAGE: MitError.UNDER_VOLTAGE,
}


class MitEmulatedDrive:
    """One joint's MIT drive (mutable state, no I/O; time is an argument)."""

    def __init__(
        self,
        hw: DriveHardware,
        codec: MitCodec,
        zero_silence_s: float = 1.0,
        boot_time_s: float = 0.05,
    ) -> None:
        self.hw = hw
        self.codec = codec
        self.zero_silence_s = zero_silence_s
        self.boot_time_s = boot_time_s
        self.driver_id = codec.drive_ids[hw.joint]
        self.motor_mode = False
        self.command = MitCommand()
        self.zero_offset_rad = 0.0

    @classmethod
    def from_params(
        cls, hw: DriveHardware, codec: MitCodec, params: EmulatorParams
    ) -> "MitEmulatedDrive":
        """The drive as the ``emulator:`` section describes it (MIT firmware, boot time)."""
        return cls(hw, codec, params.mit.zero_silence_s, params.boot_time_s)

    def accepts(self, frame: CanFrame) -> bool:
        """True for frames addressed to this drive."""
        return frame.arbitration_id == self.driver_id and not frame.is_extended_id

    def on_frame(self, t_s: float, frame: CanFrame) -> list[CanFrame]:
        """Handle one received frame; return the reply frames."""
        try:
            request = self.codec.decode_request(frame)
        except DecodeError:
            self.hw.malformed_rx += 1
            return []
        payload = request.payload
        if payload is MitSpecial.ENTER_MOTOR_MODE:
            self.motor_mode = self.hw.fault is DriveFault.NONE
            self.command = MitCommand()
            self.hw.command_received(t_s)
        elif payload is MitSpecial.EXIT_MOTOR_MODE:
            self.motor_mode = False
            self.command = MitCommand()
            self.hw.actuator.reset()  # the bridge is disabled: no torque from the next instant
        elif payload is MitSpecial.SET_ZERO:
            self.zero_offset_rad = self.hw.sensor.position_rad
            reply = self._reply()
            self.hw.silent_until_s = t_s + self.zero_silence_s
            return reply
        elif isinstance(payload, MitCommand):
            self.command = payload
            self.hw.command_received(t_s)
        return self._reply()

    def _reply(self) -> list[CanFrame]:
        hw = self.hw
        position, velocity = hw.measured()
        drive = self.codec.drives[hw.joint]
        error = _MIT_ERRORS[hw.fault] if drive.reply_bytes == 8 else None
        reply = MitReply(
            driver_id=self.driver_id,
            position_rad=position - self.zero_offset_rad,
            velocity_rad_s=velocity,
            torque_nm=hw.actuator.applied_nm,
            temperature_c=hw.temperature_c() if drive.reply_bytes >= 7 else None,
            error=error,
        )
        try:
            return [self.codec.encode_reply(reply).frame]
        except EncodeError:
            return []

    def periodic(self, t_s: float) -> list[CanFrame]:
        """MIT drives send nothing unsolicited."""
        return []

    def torque_demand(self, t_s: float) -> float:
        """Torque the drive's current loop is asked for at ``t_s``, N·m."""
        hw = self.hw
        if not self.motor_mode or hw.fault is not DriveFault.NONE or hw.watchdog_expired(t_s):
            return 0.0
        c = self.command
        position, velocity = hw.measured()
        return (
            c.torque_nm
            + c.kp_nm_per_rad * (c.position_rad - (position - self.zero_offset_rad))
            + c.kd_nm_s_per_rad * (c.velocity_rad_s - velocity)
        )

    def power_stage_on(self) -> bool:
        """In motor mode and not faulted."""
        return self.motor_mode and self.hw.fault is DriveFault.NONE

    def on_fault(self, t_s: float, fault: DriveFault) -> list[CanFrame]:
        """Enter (or clear) a drive fault: a fault drops out of motor mode."""
        self.hw.fault = fault
        if fault is not DriveFault.NONE:
            self.motor_mode = False
            self.hw.actuator.reset()
        return []

    def reboot(self, t_s: float) -> list[CanFrame]:
        """Power-cycle: back to the initial state after ``boot_time_s`` of silence."""
        self.hw.reset()
        self.motor_mode = False
        self.command = MitCommand()
        self.zero_offset_rad = 0.0
        self.hw.silent_until_s = t_s + self.boot_time_s
        return []
