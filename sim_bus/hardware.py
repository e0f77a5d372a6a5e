"""The protocol-independent half of one emulated drive: sensor, torque loop, fault state."""

import random

from drives.motor_thermal import MotorThermal
from sim_bus.drive_physics import (
    DrivePhysicsParams,
    JointSensor,
    TorqueActuator,
    WindingTemperature,
    noisy,
)
from sim_bus.faults import DriveFault

#: Motor temperature an injected over-temperature fault reports at least, °C.
OVER_TEMPERATURE_C = 95.0


class DriveHardware:
    """Sensor, actuator and fault state of one joint's drive (mutable, no I/O).

    Attributes:
        joint: Joint index.
        params: Physics parameters.
        sensor: Encoder and velocity estimate.
        actuator: Torque loop.
        winding: Winding temperature (the motor's thermal model, if it has one).
        fault: Active drive fault.
        stuck_encoder: Reported position frozen.
        stuck_velocity_live: While stuck, the velocity is still reported (a drive whose
            velocity comes from another sensor, e.g. the motor-side encoder); otherwise it
            reads 0 with the position.
        silent: Neither receives nor sends.
        silent_until_s: Also silent until this time (zeroing, booting).
        last_command_s: Time of the last torque command (for the watchdog), or None.
        malformed_rx: Frames addressed to this drive that it could not decode.
        creep_steps_left: Encoder creep steps still to come (fault injection: each a shift of
            ``creep_step_rad`` every ``creep_interval_s``, unseen by the velocity estimate).
    """

    def __init__(
        self,
        joint: int,
        params: DrivePhysicsParams,
        position_rad: float,
        rng: random.Random,
        thermal: MotorThermal | None = None,
    ) -> None:
        self.joint = joint
        self.params = params
        self.rng = rng
        self.sensor = JointSensor(params, position_rad)
        self.actuator = TorqueActuator(params)
        self.winding = WindingTemperature(params, thermal)
        self.fault = DriveFault.NONE
        self.stuck_encoder = False
        self.stuck_velocity_live = False
        self.silent = False
        self.silent_until_s = 0.0
        self.last_command_s: float | None = None
        self.malformed_rx = 0
        self.watchdog_trips = 0
        self._stuck_position_rad = 0.0
        self._watchdog_tripped = False
        self.creep_steps_left = 0
        self.creep_step_rad = 0.0
        self.creep_interval_s = 0.0
        self._next_creep_s = 0.0

    def is_silent(self, t_s: float) -> bool:
        """True when the drive neither receives nor sends at ``t_s``."""
        return self.silent or t_s < self.silent_until_s

    def set_stuck(self, stuck: bool, velocity_live: bool = False) -> None:
        """Freeze (or release) the reported position (``velocity_live``: the velocity goes on
        being reported)."""
        self.stuck_encoder = stuck
        self.stuck_velocity_live = velocity_live
        self._stuck_position_rad = self.sensor.position_rad

    def set_creep(self, t_s: float, step_rad: float, interval_s: float, steps: int) -> None:
        """Creep: the encoder shifts by ``step_rad`` every ``interval_s``, ``steps`` times,
        the first at ``t_s + interval_s`` (``steps`` = 0 stops it; the offset built stays)."""
        self.creep_steps_left = steps
        self.creep_step_rad = step_rad
        self.creep_interval_s = interval_s
        self._next_creep_s = t_s + interval_s

    def advance_creep(self, t_s: float) -> None:
        """Apply the creep steps due by ``t_s`` (after the encoder sampled the joint)."""
        while self.creep_steps_left > 0 and t_s >= self._next_creep_s - 1e-12:
            self.sensor.jump(self.creep_step_rad)
            self.creep_steps_left -= 1
            self._next_creep_s += self.creep_interval_s

    def measured(self) -> tuple[float, float]:
        """Position and velocity as the drive reports them (quantised, noisy, maybe stuck)."""
        p = self.params
        if self.stuck_encoder:
            live = self.stuck_velocity_live
            velocity = noisy(self.sensor.velocity_rad_s, p.velocity_noise_rad_s, self.rng)
            return self._stuck_position_rad, velocity if live else 0.0
        return (
            noisy(self.sensor.position_rad, p.position_noise_rad, self.rng),
            noisy(self.sensor.velocity_rad_s, p.velocity_noise_rad_s, self.rng),
        )

    def temperature_c(self) -> float:
        """Reported motor temperature: the winding's, at least 95 °C while an over-temperature
        fault is injected."""
        winding = self.winding.temperature_c
        if self.fault is DriveFault.OVER_TEMPERATURE:
            return max(winding, OVER_TEMPERATURE_C)
        return winding

    def watchdog_expired(self, t_s: float) -> bool:
        """Drive-side command watchdog: no command within ``command_timeout_s``."""
        timeout = self.params.command_timeout_s
        if timeout is None or self.last_command_s is None:
            return False
        expired = t_s - self.last_command_s > timeout
        if expired and not self._watchdog_tripped:
            self.watchdog_trips += 1
        self._watchdog_tripped = expired
        return expired

    def command_received(self, t_s: float) -> None:
        """Note a torque command at ``t_s`` (feeds the watchdog)."""
        self.last_command_s = t_s

    def reset(self) -> None:
        """Back to the power-on state (reboot): torque off, no command, no fault."""
        self.actuator.reset()
        self.fault = DriveFault.NONE
        self.last_command_s = None
        self._watchdog_tripped = False
