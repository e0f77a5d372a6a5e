"""The ``daemon:`` config section."""

from dataclasses import dataclass, field
from typing import Literal

from exohil.config_loader import check_non_negative, check_positive
from exohil.controllers.velocity import VelocityEstimateParams
from exohil.errors import ConfigError


@dataclass(frozen=True, slots=True)
class RealtimeParams:
    """Real-time settings, applied when permitted (the log says which were granted).

    Attributes:
        sched_fifo_priority: SCHED_FIFO priority 1-99 for the loop thread (None: leave as is).
        lock_memory: ``mlockall(MCL_CURRENT | MCL_FUTURE)``.
        cpu_affinity: CPUs to pin the process to (empty: leave as is).
        require: Refuse to run unless every configured setting is granted (the hardware
            templates set it); otherwise a refused setting is a WARNING with its fix.
    """

    sched_fifo_priority: int | None = None
    lock_memory: bool = False
    cpu_affinity: tuple[int, ...] = ()
    require: bool = False

    def __post_init__(self) -> None:
        if self.sched_fifo_priority is not None and not 1 <= self.sched_fifo_priority <= 99:
            raise ConfigError("sched_fifo_priority", "must be in 1..99")
        if any(c < 0 for c in self.cpu_affinity):
            raise ConfigError("cpu_affinity", "CPU numbers must be >= 0")
        if self.require and self.sched_fifo_priority is None and not self.lock_memory:
            raise ConfigError(
                "require", "requires nothing: set sched_fifo_priority and/or lock_memory"
            )


@dataclass(frozen=True, slots=True)
class DaemonParams:
    """How ``exohil run`` runs.

    Attributes:
        rate_hz: Control rate (100 Hz – 2 kHz).
        drain_fraction: Replies are drained until this fraction of the period after the
            tick's deadline (or until every drive answered).
        late_fraction: A tick starting later than this fraction of the period is an overrun.
        discovery_timeout_s: Every drive must answer within this time, else start-up fails
            naming the drive.
        auto_arm: Arm as soon as the drives are discovered and the pre-arm checks pass (for
            the emulator; hardware templates arm with ``exohil ctl arm``).
        approach_s: Every arm and re-arm starts with a minimum-jerk move from the measured
            pose to the reference's start, so q_d never jumps: it lasts at least this long,
            and at least as long as ``approach_velocity_rad_s`` and
            ``approach_acceleration_rad_s2`` need for the farthest joint (0: exactly that
            shortest move; none when the arm already stands at the reference's start).
        approach_velocity_rad_s: The approach's peak speed on any joint stays at or below this
            (a minimum-jerk move over d rad in T s peaks at 1.875 d / T).
        approach_acceleration_rad_s2: The approach's peak acceleration on any joint stays at
            or below this (5.7735 d / T² for a minimum-jerk move).
        rearm_adaptation: What a re-arm does with the controller's state (ANTSMC's adaptive
            gains d̂, eq. 28): ``reset`` starts it again from its initial value
            (``controllers.antsmc.d_hat_initial``), ``keep`` continues from where the previous
            armed period left it. The first arm always starts from the initial value; the
            choice and the value are in the arm's log line.
        stop_ramp_s: A normal stop ramps torque to zero over this time, then disables.
        fault_damping_s: Safe stop holds zero torque with damping this long, then disables.
        control_socket: Unix socket for ``exohil ctl`` (mode 0600); None disables it. A second
            daemon on the same socket is refused (:mod:`exohil.daemon.instance_lock`).
        lock_dir: Where the per-bus lock files live (one daemon per bus; None: ``/run/lock``
            when writable, else the temporary folder). Every daemon on the machine must see
            the same folder.
        in_process_emulator: Run the plant emulator in this process on the same virtual bus,
            advanced in lockstep with the loop (``config/emulated.yaml``).
        spin: How the loop waits for a deadline: ``never`` sleeps to it (the OS wakes the loop
            late by its timer slack and scheduling); ``always`` sleeps to ``spin_s`` before it and
            then spins on the clock (tighter, at the cost of up to ``spin_s`` of CPU per
            period); ``auto`` spins when a core is free at start-up (the 1-minute load average
            plus one at most the CPUs this process may use), else sleeps.
        spin_s: How long before a deadline the loop stops sleeping and spins, s.
        realtime: Optional real-time settings.
        velocity_estimate: What the controller gets as joint velocity: the drive's reading,
            or an estimate (:mod:`exohil.controllers.velocity`; the supervisor checks the
            drive's reading either way).
    """

    rate_hz: float = 1000.0
    drain_fraction: float = 0.6
    late_fraction: float = 0.5
    discovery_timeout_s: float = 0.5
    auto_arm: bool = False
    approach_s: float = 2.0
    approach_velocity_rad_s: float = 0.5
    approach_acceleration_rad_s2: float = 2.0
    rearm_adaptation: Literal["reset", "keep"] = "reset"
    stop_ramp_s: float = 0.2
    fault_damping_s: float = 0.5
    control_socket: str | None = "runs/exohil.sock"
    lock_dir: str | None = None
    in_process_emulator: bool = False
    spin: Literal["auto", "always", "never"] = "auto"
    spin_s: float = 0.0002
    realtime: RealtimeParams = field(default_factory=RealtimeParams)
    velocity_estimate: VelocityEstimateParams = field(default_factory=VelocityEstimateParams)

    def __post_init__(self) -> None:
        if not 100.0 <= self.rate_hz <= 2000.0:
            raise ConfigError("rate_hz", f"must be in [100, 2000], got {self.rate_hz}")
        if not 0.0 < self.drain_fraction < 1.0:
            raise ConfigError("drain_fraction", "must be in (0, 1)")
        if not 0.0 < self.late_fraction <= 1.0:
            raise ConfigError("late_fraction", "must be in (0, 1]")
        check_positive("discovery_timeout_s", self.discovery_timeout_s)
        check_non_negative("approach_s", self.approach_s)
        check_positive("approach_velocity_rad_s", self.approach_velocity_rad_s)
        check_positive("approach_acceleration_rad_s2", self.approach_acceleration_rad_s2)
        check_non_negative("stop_ramp_s", self.stop_ramp_s)
        check_non_negative("fault_damping_s", self.fault_damping_s)
        if not 0.0 < self.spin_s < 1.0 / self.rate_hz:
            raise ConfigError(
                "spin_s",
                f"must be in (0, one period = {1.0 / self.rate_hz:g} s), got {self.spin_s}",
            )
