"""The ``daemon:`` config section."""

from dataclasses import dataclass, field

from exohil.config_loader import check_non_negative, check_positive
from exohil.errors import ConfigError


@dataclass(frozen=True, slots=True)
class RealtimeParams:
    """Optional real-time settings, applied when permitted (the log says which were granted).

    Attributes:
        sched_fifo_priority: SCHED_FIFO priority 1-99 for the loop thread (None: leave as is).
        lock_memory: ``mlockall(MCL_CURRENT | MCL_FUTURE)``.
        cpu_affinity: CPUs to pin the process to (empty: leave as is).
    """

    sched_fifo_priority: int | None = None
    lock_memory: bool = False
    cpu_affinity: tuple[int, ...] = ()

    def __post_init__(self) -> None:
        if self.sched_fifo_priority is not None and not 1 <= self.sched_fifo_priority <= 99:
            raise ConfigError("sched_fifo_priority", "must be in 1..99")
        if any(c < 0 for c in self.cpu_affinity):
            raise ConfigError("cpu_affinity", "CPU numbers must be >= 0")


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
        approach_s: On arm, a minimum-jerk move from the measured pose to the reference's
            start over this time, so the reference never jumps (0: start the reference at
            once, as the paper's scenario does on purpose).
        stop_ramp_s: A normal stop ramps torque to zero over this time, then disables.
        fault_damping_s: Safe stop holds zero torque with damping this long, then disables.
        control_socket: Unix socket for ``exohil ctl`` (mode 0600); None disables it.
        in_process_emulator: Run the plant emulator in this process on the same virtual bus,
            advanced in lockstep with the loop (``config/emulated.yaml``).
        realtime: Optional real-time settings.
    """

    rate_hz: float = 1000.0
    drain_fraction: float = 0.6
    late_fraction: float = 0.5
    discovery_timeout_s: float = 0.5
    auto_arm: bool = False
    approach_s: float = 2.0
    stop_ramp_s: float = 0.2
    fault_damping_s: float = 0.5
    control_socket: str | None = "runs/exohil.sock"
    in_process_emulator: bool = False
    realtime: RealtimeParams = field(default_factory=RealtimeParams)

    def __post_init__(self) -> None:
        if not 100.0 <= self.rate_hz <= 2000.0:
            raise ConfigError("rate_hz", f"must be in [100, 2000], got {self.rate_hz}")
        if not 0.0 < self.drain_fraction < 1.0:
            raise ConfigError("drain_fraction", "must be in (0, 1)")
        if not 0.0 < self.late_fraction <= 1.0:
            raise ConfigError("late_fraction", "must be in (0, 1]")
        check_positive("discovery_timeout_s", self.discovery_timeout_s)
        check_non_negative("approach_s", self.approach_s)
        check_non_negative("stop_ramp_s", self.stop_ramp_s)
        check_non_negative("fault_damping_s", self.fault_damping_s)
