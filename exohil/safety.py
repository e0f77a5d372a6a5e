"""The safety supervisor: a pure function with the last word on torque, every tick.

``supervise(params, state, tick) -> (decision, state)``. The checks are a table
(:data:`CHECKS`): each names its fault kind, the function that detects it and the documented
reaction. Every trip's reaction is the same — **safe stop**: zero torque (with drive damping
where the protocol allows it), then disable, keep reading and reporting, latched until an
explicit reset (the daemon's mode table carries that out). Besides the trips, the supervisor
shapes torque every tick: soft position limits push torque back toward the safe side, torque
is clamped per joint (counted) and slew-rate limited against the time between command frames
as the drive sees them (``TickInput.command_interval_s``), not per tick.

Detection targets at 1 kHz are in ``docs/safety.md`` (the fault-injection tests read them from
there).
"""

import enum
import math
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from types import MappingProxyType
from typing import ClassVar, Final, NamedTuple

from exohil import plausibility, reachable, thermal
from exohil.arm_model import ArmCoefficients
from exohil.config_loader import check_all_positive, check_positive
from exohil.errors import ConfigError
from exohil.plausibility import PlausibilityState
from exohil.reachable import ReachState
from exohil.safe_stop import SafeStopParams
from exohil.thermal import ThermalLimits

Pair = tuple[float, float]


class FaultKind(enum.Enum):
    """Why the daemon is in safe stop."""

    NON_FINITE = "non_finite"
    POSITION_HARD_LIMIT = "position_hard_limit"
    VELOCITY_LIMIT = "velocity_limit"
    STALE_FEEDBACK = "stale_feedback"
    DRIVE_FAULT = "drive_fault"
    DRIVE_STATE = "drive_state"
    STUCK_ENCODER = "stuck_encoder"
    POSITION_JUMP = "position_jump"
    LOOP_OVERRUN = "loop_overrun"
    LOOP_STALL = "loop_stall"
    BUS_ERROR = "bus_error"
    MALFORMED_FRAMES = "malformed_frames"
    CONTROLLER_DIVERGENCE = "controller_divergence"
    TRACKING_LOST = "tracking_lost"
    FEEDBACK_IMPLAUSIBLE = "feedback_implausible"
    TORQUE_NOT_APPLIED = "torque_not_applied"
    OPERATOR_ESTOP = "operator_estop"
    MOTOR_OVER_TEMPERATURE = "motor_over_temperature"
    DISCOVERY = "discovery"
    EXCEPTION = "exception"


@dataclass(frozen=True, slots=True)
class JointLimits:
    """Limits of one joint (rad, rad/s, N·m).

    Attributes:
        position_hard_rad: Leaving [min, max] is a fault.
        position_soft_rad: Beyond [min, max] (inside the hard limits) torque pushing further out
            is removed and a spring of ``soft_stiffness_nm_per_rad`` pulls back.
        soft_stiffness_nm_per_rad: Virtual-wall stiffness beyond the soft limits.
        velocity_max_rad_s: |q̇| above this is a fault.
        torque_max_nm: Commanded |τ| is clamped here (counted).
        torque_slew_nm_per_s: Commanded torque changes by at most this per second, measured
            between consecutive command frames as the drive receives them.
    """

    position_hard_rad: Pair = (-3.2, 3.2)
    position_soft_rad: Pair = (-3.0, 3.0)
    soft_stiffness_nm_per_rad: float = 50.0
    velocity_max_rad_s: float = 6.0
    torque_max_nm: float = 60.0
    torque_slew_nm_per_s: float = 20000.0

    def __post_init__(self) -> None:
        hard, soft = self.position_hard_rad, self.position_soft_rad
        if not hard[0] < hard[1]:
            raise ConfigError("position_hard_rad", "min must be < max")
        if not hard[0] <= soft[0] < soft[1] <= hard[1]:
            raise ConfigError("position_soft_rad", "must lie inside position_hard_rad, min < max")
        check_positive("soft_stiffness_nm_per_rad", self.soft_stiffness_nm_per_rad)
        check_positive("velocity_max_rad_s", self.velocity_max_rad_s)
        check_positive("torque_max_nm", self.torque_max_nm)
        check_positive("torque_slew_nm_per_s", self.torque_slew_nm_per_s)


#: Keys the ``safety:`` section no longer reads, each with the key that replaced it (a config
#: still using one is refused with a one-line error naming the new key).
RENAMED_SAFETY_KEYS: Final[Mapping[str, str]] = MappingProxyType(
    {
        "stale_ticks": "stale_feedback_s",
        "overrun_streak": "overrun_streak_s",
        "malformed_window_ticks": "malformed_window_s",
    }
)


@dataclass(frozen=True, slots=True)
class SafetyParams:
    """The ``safety:`` config section.

    Attributes:
        joints: Limits of the shoulder and the elbow.
        overrides: Named, deliberate relaxations of the config rules (``exohil.limits_check``
            documents each; ``exohil run`` logs every one it applies at WARNING).
        stale_feedback_s: No fresh feedback from a drive for longer than this (s, elapsed on
            the tick clock: the tick's time minus the time of its last fresh sample, skipped
            periods and stalls included) is a fault.
        overrun_streak_s: The loop late for this long in a row (s: from the deadline of the
            first late tick of a streak to the end of the current tick's period) is a fault.
        max_stall_s: A tick that starts later than this after its deadline (s: the time the
            loop did not run, the periods it skipped included) is a loop stall (fault). Keep
            it below the drive watchdog (``exohil.limits_check``); a stall longer than the
            drive watchdog is a fault whatever this says.
        malformed_per_window: More malformed/undecodable frames than this within
            ``malformed_window_s`` is a fault.
        malformed_window_s: Window of the malformed-frame count, s.
        bus_errors_allowed: Error frames / send failures tolerated within one tick before a
            fault (0: any bus error is a fault; once the bus is clean a reset is accepted).
        stuck_encoder_ticks: A reported position frozen (exactly unchanged) for at least this
            many fresh ticks, while the drives apply torque commands, is a stuck encoder once
            the nominal model says the joint must have moved more than
            ``stuck_stop_distance_rad`` since the reading last changed (:mod:`exohil.reachable`:
            the reachable displacement under the torque on the bus, the model's acceleration
            ± ``model_acceleration_error_rad_s2``, from the velocity before the freeze ±
            ``feedback_velocity_tolerance_rad_s``). It does not look at the reference: an arm
            holding still, or waiting for a reference that comes towards it, reads still
            because the torque holds it. A frozen reading is also a stuck encoder once frozen
            this long while the tracking error |q − q_d| grew by more than
            ``stuck_error_growth_rad`` since the freeze (the reference moves away from it: the
            second line, for an arm whose model is too uncertain to show a slow freeze).
        stuck_error_growth_rad: See ``stuck_encoder_ticks`` (friction makes a real arm stick
            for tens of ms while the torque builds up: 20 mrad by default).
        model_acceleration_error_rad_s2: B per joint: the largest |q̈_true − q̈_model| the check
            allows (the nominal model of eq. 42-44 at the believed state, for the torque on the
            bus): unmodelled friction, the parameter mismatch, disturbances. Size it above the
            worst of normal running on the arm (docs/safety.md). With a zero model acceleration
            the check is v0² > 2·b·d: a moving arm cannot stop dead within a few counts. With
            structured terms (the next three keys, all 0 by default) the allowance is
            ``min(B_j, b0_j + model_mass_error·|(M⁻¹τ)_j| + Σ_k |(M⁻¹)_jk|·T_k)``
            (:func:`exohil.reachable.allowance`): small while the torque on the bus is.
        model_mass_error: ε: the structured allowance's share of |M⁻¹τ| (a mass mismatch acts
            through the torque: a true arm whose M, C and G are the nominal ones × (1 + δ)
            accelerates by δ/(1 + δ)·M⁻¹τ less than the model; ε ≥ |δ|/(1 − |δ|)), 0 ≤ ε < 1.
        model_torque_error_nm: T per joint, N·m: friction and disturbance torques the model
            lacks, allowed through |M⁻¹| (structured allowance).
        model_acceleration_margin_rad_s2: b0 per joint, rad/s²: the structured allowance's
            constant part (what ε and T do not cover).
        stuck_stop_distance_rad: d: a frozen reading is impossible once the joint must have
            moved more than this (a few position LSBs: the reading's own rounding).
        jump_margin: A position change per tick above ``velocity_max · dt · jump_margin`` is an
            implausible jump (fault).
        d_hat_max: Any adaptive estimate above this is controller divergence.
        surface_max: ‖S‖ above this is controller divergence.
        fault_damping_nm_s_per_rad: Drive-side damping in safe stop (protocols that allow it).
        tracking_error_rad: While armed with a controller that tracks the reference, a joint
            whose |q_d − q| stays above this for longer than ``tracking_error_s`` has lost
            tracking (fault): the arm is blocked, pressed into a soft limit, or the controller
            cannot follow (e.g. the paper's printed ANTSMC gains). Size it above the worst
            |e| of normal running on the scenario (docs/safety.md).
        tracking_error_s: See ``tracking_error_rad`` (elapsed time on the tick clock, s).
        safe_stop: What the drives do after a fault, per fault class (``exohil.safe_stop``).
        feedback_mismatch_rad: A joint whose position has moved more than this (beyond
            ``feedback_velocity_tolerance_rad_s`` per second) unlike what its reported velocity
            integrates to, over any stretch of fresh samples, reports implausible feedback
            (fault; :mod:`exohil.plausibility`). Size it above the position reading's LSB and
            the velocity estimate's lag (docs/safety.md).
        feedback_velocity_tolerance_rad_s: The velocity reading's error the position check
            allows for: at least half the velocity field's LSB (12.2 mrad/s for the AK presets;
            a creep slower than this is indistinguishable from quantisation).
        torque_mismatch_nm: While armed, a drive whose reported torque stays further than this
            from the torques commanded in the last two ticks for longer than
            ``torque_mismatch_s`` does not apply its command (fault: MIT out of motor mode,
            a drive that lost power or saturates).
        torque_mismatch_s: See ``torque_mismatch_nm`` (s).
        feedback_healthy_s: After a feedback-class fault (stuck encoder, position jump,
            implausible feedback, torque not applied) a reset is accepted only once that joint's
            feedback has been fresh and passed every feedback check for this long (or the
            operator acknowledges it).
        thermal: Torque derating above a warning winding temperature, fault at a limit
            (:mod:`exohil.thermal`; the drives' reported temperature).
    """

    RENAMED_KEYS: ClassVar[Mapping[str, str]] = RENAMED_SAFETY_KEYS

    joints: tuple[JointLimits, JointLimits] = (JointLimits(), JointLimits())
    overrides: tuple[str, ...] = ()
    stale_feedback_s: float = 0.005
    overrun_streak_s: float = 0.003
    max_stall_s: float = 0.015
    malformed_per_window: int = 5
    malformed_window_s: float = 0.1
    bus_errors_allowed: int = 0
    stuck_encoder_ticks: int = 10
    stuck_error_growth_rad: float = 0.02
    model_acceleration_error_rad_s2: Pair = (50.0, 50.0)
    model_mass_error: float = 0.0
    model_torque_error_nm: Pair = (0.0, 0.0)
    model_acceleration_margin_rad_s2: Pair = (0.0, 0.0)
    stuck_stop_distance_rad: float = 0.002
    jump_margin: float = 3.0
    d_hat_max: float = 1000.0
    surface_max: float = 10.0
    fault_damping_nm_s_per_rad: float = 1.0
    tracking_error_rad: float = 0.1
    tracking_error_s: float = 0.5
    safe_stop: SafeStopParams = field(default_factory=SafeStopParams)
    feedback_mismatch_rad: float = 0.01
    feedback_velocity_tolerance_rad_s: float = 0.02
    torque_mismatch_nm: float = 2.0
    torque_mismatch_s: float = 0.02
    feedback_healthy_s: float = 0.5
    thermal: ThermalLimits = field(default_factory=ThermalLimits)

    def __post_init__(self) -> None:
        if self.stuck_encoder_ticks < 1:
            raise ConfigError("stuck_encoder_ticks", "must be >= 1")
        for name in ("stale_feedback_s", "overrun_streak_s", "max_stall_s", "malformed_window_s"):
            check_positive(name, getattr(self, name))
        for name in ("malformed_per_window", "bus_errors_allowed"):
            if getattr(self, name) < 0:
                raise ConfigError(name, "must be >= 0")
        check_positive("stuck_error_growth_rad", self.stuck_error_growth_rad)
        check_positive("jump_margin", self.jump_margin)
        check_all_positive("model_acceleration_error_rad_s2", self.model_acceleration_error_rad_s2)
        if not 0.0 <= self.model_mass_error < 1.0:
            raise ConfigError("model_mass_error", "must be >= 0 and < 1")
        for name in ("model_torque_error_nm", "model_acceleration_margin_rad_s2"):
            for j, value in enumerate(getattr(self, name)):
                if not (math.isfinite(value) and value >= 0.0):
                    raise ConfigError(f"{name}[{j}]", f"must be finite and >= 0, got {value!r}")
        check_positive("stuck_stop_distance_rad", self.stuck_stop_distance_rad)
        check_positive("d_hat_max", self.d_hat_max)
        check_positive("surface_max", self.surface_max)
        check_positive("tracking_error_rad", self.tracking_error_rad)
        check_positive("tracking_error_s", self.tracking_error_s)
        check_positive("feedback_mismatch_rad", self.feedback_mismatch_rad)
        check_positive("feedback_velocity_tolerance_rad_s", self.feedback_velocity_tolerance_rad_s)
        check_positive("torque_mismatch_nm", self.torque_mismatch_nm)
        check_positive("torque_mismatch_s", self.torque_mismatch_s)
        check_positive("feedback_healthy_s", self.feedback_healthy_s)
        if not self.fault_damping_nm_s_per_rad >= 0:
            raise ConfigError("fault_damping_nm_s_per_rad", "must be >= 0")


class TickInput(NamedTuple):
    """Everything the supervisor looks at in one tick.

    Attributes:
        tick: Tick index.
        dt_s: Control period.
        position_rad, velocity_rad_s: Freshest feedback per joint.
        feedback_age_s: Time since each drive's last fresh feedback (s on the tick clock; 0:
            this tick).
        drive_fault_codes: Protocol fault code per joint (0: none).
        drive_enabled: Whether each drive reports it applies torque (None: cannot tell).
        expect_enabled: Whether the mode expects the drives to apply torque.
        reference_position_rad: q_d per joint, or None when not armed.
        torque_request_nm: The controller's torque (zero when not armed).
        surface: Sliding surface S (zeros for controllers without one).
        d_hat: Adaptive estimates, or None.
        overrun_s: How long the loop has been late in a row (s: from the deadline of the
            first late tick of the streak to the end of this tick's period; 0: on time).
        malformed_frames: Malformed/undecodable frames received this tick.
        bus_errors: Error frames + send failures in this tick.
        t_s: Time of the tick (s, the loop's clock): the tracking-lost check measures elapsed
            time on it.
        tracking: The controller follows ``reference_position_rad`` (ARMED with a controller
            that tracks a reference): the tracking-lost check applies.
        command_interval_s: Time from the previous command frame on the bus to the earliest
            moment the torque decided now can reach it (s); the slew limit allows
            ``torque_slew_nm_per_s · command_interval_s``. None: one control period.
        torque_reported_nm: The torque each drive reports (MIT replies, CiA 402 0x6077), N·m;
            None: not reported (the torque-not-applied check rests).
        stall_s: How late this tick started after its deadline (s, the periods the loop
            skipped included: the time it did not run).
        drive_watchdog_s: The drives' own command watchdog (s; None: unknown or off): a stall
            longer than it is a fault whatever ``max_stall_s`` says.
        arm: The controller's nominal arm (eq. 42-44), for the stuck-encoder check's model
            (None: its acceleration is taken as zero, and the check is v0² > 2·b·d). It is
            the controller's model, compiled once from the ``arm:`` section by the composition
            root, not a ``safety:`` setting: it comes with the tick's inputs (the same object
            every tick) so that :class:`SafetyParams` stays the config section and the check
            can never use a model other than the controller's. The supervisor evaluates it
            itself (at the believed state, for every torque between the last two commands,
            which only it remembers) rather than taking a precomputed q̈ from the core.
        drive_faults: Each non-zero drive fault code described by the protocol's codec
            (``error 1 (over-temperature)``), for the trip's detail; empty: the code alone.
        temperature_c: Each drive's reported winding temperature, °C (None: not reported):
            derating and the over-temperature fault (:mod:`exohil.thermal`).
    """

    tick: int
    dt_s: float
    position_rad: Pair
    velocity_rad_s: Pair
    feedback_age_s: Pair
    drive_fault_codes: tuple[int, int]
    drive_enabled: tuple[bool | None, bool | None]
    expect_enabled: bool
    reference_position_rad: Pair | None
    torque_request_nm: Pair
    surface: Pair
    d_hat: tuple[float, float, float] | None
    overrun_s: float
    malformed_frames: int
    bus_errors: int
    t_s: float = 0.0
    tracking: bool = False
    command_interval_s: float | None = None
    torque_reported_nm: tuple[float | None, float | None] = (None, None)
    stall_s: float = 0.0
    drive_watchdog_s: float | None = None
    arm: ArmCoefficients | None = None
    drive_faults: tuple[str, str] = ("", "")
    temperature_c: tuple[float | None, float | None] = (None, None)


@dataclass(frozen=True, slots=True)
class Trip:
    """One detected fault: kind, joint (1-based, None for the whole system) and evidence."""

    kind: FaultKind
    joint: int | None
    detail: str


class SupervisorState(NamedTuple):
    """What the supervisor remembers between ticks.

    Attributes:
        last_torque_nm: Torque commanded in the previous tick (slew limit).
        last_position_rad: Previous finite position (the jump check).
        malformed_events: (tick time s, count) of recent ticks with malformed frames (usually
            empty).
        fresh_tick: Tick index of each joint's last fresh sample (a fresh sample may have moved
            as far as the time elapsed since then allows: stale ticks and ticks the loop
            skipped, at most ``stale_feedback_s`` + one period).
        clamp_count: Clamped joint-ticks so far.
        soft_limit_count: Soft-limited joint-ticks so far.
        tracking_lost_since_s: Per joint, the tick time since which |q_d − q| has stayed above
            ``tracking_error_rad`` while tracking (None: within it, or not tracking).
        plausibility: The feedback plausibility checks' state (:mod:`exohil.plausibility`).
        reach: The stuck-encoder check's state: reachable intervals and the error-growth
            baseline (:mod:`exohil.reachable`).
    """

    last_torque_nm: Pair = (0.0, 0.0)
    last_position_rad: Pair | None = None
    malformed_events: tuple[tuple[float, int], ...] = ()
    fresh_tick: tuple[int, int] = (0, 0)
    clamp_count: int = 0
    soft_limit_count: int = 0
    tracking_lost_since_s: tuple[float | None, float | None] = (None, None)
    plausibility: PlausibilityState = PlausibilityState()
    reach: ReachState = ReachState()


class Decision(NamedTuple):
    """The supervisor's verdict for one tick.

    Attributes:
        torque_nm: Torque to command (already shaped and clamped; zero if anything tripped).
        trips: Faults detected this tick (empty: healthy).
        clamped: Joints (1-based) whose torque was clamped or slew-limited this tick.
        soft_limited: Joints whose torque was shaped by a soft position limit this tick.
        torque_scale: Per joint, the fraction of ``torque_max_nm`` the thermal derating left
            (1: cool or not reported; a derated joint's clamp is counted in ``clamped``).
    """

    torque_nm: Pair
    trips: tuple[Trip, ...] = ()
    clamped: tuple[int, ...] = ()
    soft_limited: tuple[int, ...] = ()
    torque_scale: Pair = (1.0, 1.0)


Check = Callable[[SafetyParams, SupervisorState, TickInput], list[Trip]]
_NO_TRIPS: list[Trip] = []  # returned (never mutated) when a check finds nothing
#: Tolerance of the elapsed-time comparisons, s: tick times are sums of float periods, so a
#: bound of exactly k periods must not trip on rounding (far below any period).
TIME_TOLERANCE_S: Final = 1e-9


def stall_limit_s(p: SafetyParams, drive_watchdog_s: float | None) -> float:
    """The longest tolerated loop stall, s: ``max_stall_s``, and never more than the drives'
    own command watchdog (beyond it they have stopped applying torque)."""
    if drive_watchdog_s is None:
        return p.max_stall_s
    return min(p.max_stall_s, drive_watchdog_s)


def is_stall(p: SafetyParams, stall_s: float, drive_watchdog_s: float | None) -> bool:
    """A tick that started ``stall_s`` late is a loop stall (fault)."""
    return stall_s > stall_limit_s(p, drive_watchdog_s) + TIME_TOLERANCE_S


def _finite(*values: float) -> bool:
    return all(math.isfinite(v) for v in values)


def check_non_finite(p: SafetyParams, s: SupervisorState, t: TickInput) -> list[Trip]:
    """NaN/Inf anywhere in feedback, controller output or controller state."""
    q0, q1 = t.position_rad
    w0, w1 = t.velocity_rad_s
    r0, r1 = t.torque_request_nm
    s0, s1 = t.surface
    d = 0.0 if t.d_hat is None else t.d_hat[0] + t.d_hat[1] + t.d_hat[2]
    # x - x is 0 for every finite x and NaN for NaN and ±Inf: one test for the common case.
    total = q0 - q0 + q1 - q1 + w0 - w0 + w1 - w1 + r0 - r0 + r1 - r1 + s0 - s0 + s1 - s1 + d - d
    if total == 0.0:
        return _NO_TRIPS
    trips = []
    for j in range(2):
        if not _finite(t.position_rad[j], t.velocity_rad_s[j]):
            trips.append(Trip(FaultKind.NON_FINITE, j + 1, "non-finite feedback"))
        if not _finite(t.torque_request_nm[j], t.surface[j]):
            trips.append(Trip(FaultKind.NON_FINITE, j + 1, "non-finite controller output"))
    if t.d_hat is not None and not _finite(*t.d_hat):
        trips.append(Trip(FaultKind.NON_FINITE, None, f"non-finite adaptive state {t.d_hat}"))
    return trips


def check_position(p: SafetyParams, s: SupervisorState, t: TickInput) -> list[Trip]:
    """Position outside the hard limits."""
    trips = []
    for j, lim in enumerate(p.joints):
        q = t.position_rad[j]
        lo, hi = lim.position_hard_rad
        if math.isfinite(q) and not lo <= q <= hi:
            trips.append(
                Trip(FaultKind.POSITION_HARD_LIMIT, j + 1, f"q = {q:.4f} rad outside [{lo}, {hi}]")
            )
    return trips


def check_velocity(p: SafetyParams, s: SupervisorState, t: TickInput) -> list[Trip]:
    """|q̇| above the velocity limit."""
    trips = []
    for j, lim in enumerate(p.joints):
        w = t.velocity_rad_s[j]
        if math.isfinite(w) and abs(w) > lim.velocity_max_rad_s:
            trips.append(
                Trip(
                    FaultKind.VELOCITY_LIMIT,
                    j + 1,
                    f"|q̇| = {abs(w):.3f} > {lim.velocity_max_rad_s} rad/s",
                )
            )
    return trips


def check_stale(p: SafetyParams, s: SupervisorState, t: TickInput) -> list[Trip]:
    """No fresh feedback from a drive for longer than ``stale_feedback_s`` (elapsed time)."""
    bound = p.stale_feedback_s + TIME_TOLERANCE_S
    a0, a1 = t.feedback_age_s
    if a0 <= bound and a1 <= bound:
        return _NO_TRIPS
    return [
        Trip(
            FaultKind.STALE_FEEDBACK,
            j + 1,
            f"no fresh feedback for {age * 1000:.3g} ms (limit {p.stale_feedback_s * 1000:g} ms)",
        )
        for j, age in enumerate(t.feedback_age_s)
        if age > bound
    ]


def check_drive(p: SafetyParams, s: SupervisorState, t: TickInput) -> list[Trip]:
    """Drive-reported fault, or a drive not applying torque while it should."""
    trips = []
    for j in range(2):
        if t.drive_fault_codes[j] != 0:
            what = t.drive_faults[j] or f"code {t.drive_fault_codes[j]}"
            trips.append(Trip(FaultKind.DRIVE_FAULT, j + 1, f"drive fault {what}"))
        if t.expect_enabled and t.drive_enabled[j] is False:
            trips.append(Trip(FaultKind.DRIVE_STATE, j + 1, "drive left its torque-enabled state"))
    return trips


def check_encoder(p: SafetyParams, s: SupervisorState, t: TickInput) -> list[Trip]:
    """Implausible position jumps (the stuck encoder: :func:`check_stuck`)."""
    trips: list[Trip] = []
    if s.last_position_rad is None:
        return trips
    for j, lim in enumerate(p.joints):
        step = abs(t.position_rad[j] - s.last_position_rad[j])
        # Time since the last fresh sample (stale ticks and skipped periods), capped where a
        # longer gap is stale feedback anyway: a long stall must not disable the check.
        elapsed = t.tick - s.fresh_tick[j] if t.feedback_age_s[j] == 0.0 else 1
        gap_s = min(max(1, elapsed) * t.dt_s, p.stale_feedback_s + t.dt_s)
        allowed = lim.velocity_max_rad_s * p.jump_margin * gap_s
        if math.isfinite(step) and step > allowed:
            trips.append(
                Trip(FaultKind.POSITION_JUMP, j + 1, f"position jumped {step:.4f} rad in one tick")
            )
    return trips


def check_stall(p: SafetyParams, s: SupervisorState, t: TickInput) -> list[Trip]:
    """The loop did not run for longer than ``max_stall_s`` (or the drive watchdog). First in
    the table: after a long stall the joints' first samples may also jump (they moved while
    unheard), and the stall is the cause."""
    if not is_stall(p, t.stall_s, t.drive_watchdog_s):
        return _NO_TRIPS
    watchdog = t.drive_watchdog_s
    return [
        Trip(
            FaultKind.LOOP_STALL,
            None,
            f"the loop did not run for {t.stall_s * 1000:.1f} ms (max_stall_s "
            f"{p.max_stall_s * 1000:g} ms"
            + ("" if watchdog is None else f", drive watchdog {watchdog * 1000:g} ms")
            + ")",
        )
    ]


def _reach(p: SafetyParams, s: SupervisorState, t: TickInput) -> tuple[ReachState, list[Trip]]:
    """The stuck-encoder check's next state and trips (:mod:`exohil.reachable`)."""
    limits = reachable.Limits(
        p.model_acceleration_error_rad_s2,
        p.feedback_velocity_tolerance_rad_s,
        p.stuck_stop_distance_rad,
        p.stuck_encoder_ticks,
        p.stuck_error_growth_rad,
        p.model_mass_error,
        p.model_torque_error_nm,
        p.model_acceleration_margin_rad_s2,
    )
    age0, age1 = t.feedback_age_s
    state, findings = reachable.check(
        limits,
        s.reach,
        t.arm,
        t.tick,
        t.dt_s,
        (age0 == 0.0, age1 == 0.0),
        t.position_rad,
        t.velocity_rad_s,
        s.last_torque_nm,
        t.reference_position_rad,
    )
    trips = [Trip(FaultKind.STUCK_ENCODER, f.joint, f.detail) for f in findings]
    return state, trips or _NO_TRIPS


def check_stuck(p: SafetyParams, s: SupervisorState, t: TickInput) -> list[Trip]:
    """A reading frozen while the nominal model says the joint must have moved (the torque on
    the bus, the model's acceleration ± b, the velocity before the freeze), or while the
    reference moved away from it."""
    return _reach(p, s, t)[1]


def check_loop(p: SafetyParams, s: SupervisorState, t: TickInput) -> list[Trip]:
    """Overrun streak (elapsed time), bus errors, malformed-frame rate."""
    trips = []
    if t.overrun_s >= p.overrun_streak_s - TIME_TOLERANCE_S:
        trips.append(
            Trip(
                FaultKind.LOOP_OVERRUN,
                None,
                f"late for {t.overrun_s * 1000:.3g} ms in a row (limit "
                f"{p.overrun_streak_s * 1000:g} ms)",
            )
        )
    if t.bus_errors > p.bus_errors_allowed:
        trips.append(
            Trip(
                FaultKind.BUS_ERROR,
                None,
                f"{t.bus_errors} bus errors this tick (error frames, send failures)",
            )
        )
    # The window is elapsed time: events older than ``malformed_window_s`` do not count.
    horizon_s = t.t_s - p.malformed_window_s + TIME_TOLERANCE_S
    recent = t.malformed_frames + sum(n for at, n in s.malformed_events if at > horizon_s)
    if recent > p.malformed_per_window:
        trips.append(
            Trip(
                FaultKind.MALFORMED_FRAMES,
                None,
                f"{recent} malformed frames in {p.malformed_window_s * 1000:g} ms",
            )
        )
    return trips


def check_controller(p: SafetyParams, s: SupervisorState, t: TickInput) -> list[Trip]:
    """Adaptive estimates above their bound, or a sliding surface exploding."""
    trips = []
    if t.d_hat is not None and max(t.d_hat) > p.d_hat_max:
        trips.append(
            Trip(FaultKind.CONTROLLER_DIVERGENCE, None, f"d̂ = {t.d_hat} above {p.d_hat_max}")
        )
    norm_s = math.hypot(*t.surface)
    if math.isfinite(norm_s) and norm_s > p.surface_max:
        trips.append(
            Trip(FaultKind.CONTROLLER_DIVERGENCE, None, f"‖S‖ = {norm_s:.3g} above {p.surface_max}")
        )
    return trips


def check_tracking(p: SafetyParams, s: SupervisorState, t: TickInput) -> list[Trip]:
    """|q_d − q| above ``tracking_error_rad`` for longer than ``tracking_error_s`` (tracking
    controllers, ARMED only)."""
    ref = t.reference_position_rad
    if not t.tracking or ref is None:
        return _NO_TRIPS
    trips = []
    for j in range(2):
        since = s.tracking_lost_since_s[j]
        error = abs(ref[j] - t.position_rad[j])
        if (
            since is not None
            and error > p.tracking_error_rad
            and t.t_s - since > p.tracking_error_s
        ):
            trips.append(
                Trip(
                    FaultKind.TRACKING_LOST,
                    j + 1,
                    f"|q_d − q| = {error:.3f} rad above {p.tracking_error_rad} rad for "
                    f"{t.t_s - since:.3f} s (limit {p.tracking_error_s} s)",
                )
            )
    return trips


def _tracking_since(
    p: SafetyParams, s: SupervisorState, t: TickInput
) -> tuple[float | None, float | None]:
    """The next ``tracking_lost_since_s``: when each joint's |e| went above the bound."""
    ref = t.reference_position_rad
    if not t.tracking or ref is None:
        return (None, None)
    since0, since1 = s.tracking_lost_since_s
    above0 = abs(ref[0] - t.position_rad[0]) > p.tracking_error_rad
    above1 = abs(ref[1] - t.position_rad[1]) > p.tracking_error_rad
    return (
        (t.t_s if since0 is None else since0) if above0 else None,
        (t.t_s if since1 is None else since1) if above1 else None,
    )


_FINDING_KINDS = {
    "motion": FaultKind.FEEDBACK_IMPLAUSIBLE,
    "torque": FaultKind.TORQUE_NOT_APPLIED,
}


def _plausibility(
    p: SafetyParams, s: SupervisorState, t: TickInput
) -> tuple[PlausibilityState, list[Trip]]:
    """The plausibility checks' next state and trips (:mod:`exohil.plausibility`)."""
    limits = plausibility.Limits(
        p.feedback_mismatch_rad,
        p.feedback_velocity_tolerance_rad_s,
        p.torque_mismatch_nm,
        p.torque_mismatch_s,
        p.stale_feedback_s + t.dt_s,
    )
    age0, age1 = t.feedback_age_s
    state, findings = plausibility.check(
        limits,
        s.plausibility,
        t.tick,
        t.dt_s,
        (age0 == 0.0, age1 == 0.0),
        t.position_rad,
        t.velocity_rad_s,
        t.torque_reported_nm,
    )
    if not findings:
        return state, _NO_TRIPS
    return state, [Trip(_FINDING_KINDS[f.check], f.joint, f.detail) for f in findings]


def check_plausibility(p: SafetyParams, s: SupervisorState, t: TickInput) -> list[Trip]:
    """Position against reported velocity, commanded against reported torque, every tick."""
    return _plausibility(p, s, t)[1]


def check_temperature(p: SafetyParams, s: SupervisorState, t: TickInput) -> list[Trip]:
    """A drive's reported winding temperature at or above ``thermal.limit_c``."""
    found = thermal.overheated(p.thermal, t.temperature_c)
    if not found:
        return _NO_TRIPS
    return [Trip(FaultKind.MOTOR_OVER_TEMPERATURE, j, detail) for j, detail in found]


#: Feedback-class faults: after one, a reset needs that joint's feedback shown healthy again
#: for ``feedback_healthy_s`` (or the operator's explicit acknowledgement).
FEEDBACK_FAULTS = frozenset(
    (
        FaultKind.STUCK_ENCODER,
        FaultKind.POSITION_JUMP,
        FaultKind.FEEDBACK_IMPLAUSIBLE,
        FaultKind.TORQUE_NOT_APPLIED,
    )
)

#: The check table: (fault kinds it can raise, check, documented reaction).
CHECKS: tuple[tuple[tuple[FaultKind, ...], Check, str], ...] = (
    (
        (FaultKind.LOOP_STALL,),
        check_stall,
        "safe stop; the frames chosen before the stall are replaced by safe-stop frames",
    ),
    ((FaultKind.NON_FINITE,), check_non_finite, "safe stop, same tick"),
    ((FaultKind.POSITION_HARD_LIMIT,), check_position, "safe stop, same tick"),
    ((FaultKind.VELOCITY_LIMIT,), check_velocity, "safe stop, same tick"),
    ((FaultKind.STALE_FEEDBACK,), check_stale, "safe stop after stale_feedback_s"),
    ((FaultKind.DRIVE_FAULT, FaultKind.DRIVE_STATE), check_drive, "safe stop, same tick"),
    ((FaultKind.POSITION_JUMP,), check_encoder, "safe stop"),
    ((FaultKind.STUCK_ENCODER,), check_stuck, "safe stop"),
    (
        (FaultKind.LOOP_OVERRUN, FaultKind.BUS_ERROR, FaultKind.MALFORMED_FRAMES),
        check_loop,
        "safe stop",
    ),
    ((FaultKind.CONTROLLER_DIVERGENCE,), check_controller, "safe stop, same tick"),
    ((FaultKind.TRACKING_LOST,), check_tracking, "safe stop after tracking_error_s"),
    (
        (FaultKind.FEEDBACK_IMPLAUSIBLE, FaultKind.TORQUE_NOT_APPLIED),
        check_plausibility,
        "safe stop",
    ),
    (
        (FaultKind.MOTOR_OVER_TEMPERATURE,),
        check_temperature,
        "safe stop, same tick; derated from thermal.warning_c before",
    ),
)


def _shape(
    lim: JointLimits, q: float, tau: float, last: float, interval_s: float, scale: float = 1.0
) -> tuple[float, bool, bool]:
    soft = False
    lo, hi = lim.position_soft_rad
    if q > hi:
        tau = min(tau, 0.0) - lim.soft_stiffness_nm_per_rad * (q - hi)
        soft = True
    elif q < lo:
        tau = max(tau, 0.0) + lim.soft_stiffness_nm_per_rad * (lo - q)
        soft = True
    clamped = False
    step = lim.torque_slew_nm_per_s * interval_s
    if tau > last + step:
        tau, clamped = last + step, True
    elif tau < last - step:
        tau, clamped = last - step, True
    # The torque limit last: it holds even if ``last`` were outside it (with ``last`` inside,
    # the order does not matter: both clamps intersect); thermally derated by ``scale``.
    top = lim.torque_max_nm * scale
    if tau > top or tau < -top:
        tau = math.copysign(top, tau)
        clamped = True
    return tau, clamped, soft


def shape_torque(
    p: SafetyParams, last_torque_nm: Pair, position_rad: Pair, request_nm: Pair, interval_s: float
) -> Pair:
    """The supervisor's torque shaping alone (soft limits, slew over ``interval_s``, torque
    limit), for a safe-stop hold that goes on while a trusted fault still trips."""
    tau0, _, _ = _shape(p.joints[0], position_rad[0], request_nm[0], last_torque_nm[0], interval_s)
    tau1, _, _ = _shape(p.joints[1], position_rad[1], request_nm[1], last_torque_nm[1], interval_s)
    return (tau0, tau1)


def _ticks_ago(age_s: float, dt_s: float) -> int:
    """An age in whole periods (never heard from: 2³⁰)."""
    ago = age_s / dt_s
    return round(ago) if ago < 1 << 30 else 1 << 30


def supervise(
    p: SafetyParams, s: SupervisorState, t: TickInput
) -> tuple[Decision, SupervisorState]:
    """Run every check, then shape the torque; any trip zeroes it.

    Real-time: plain floats; a handful of small tuples per tick.
    """
    trips: list[Trip] = []
    plausible, plausibility_trips = _plausibility(p, s, t)
    reach, stuck_trips = _reach(p, s, t)
    for _, check, _ in CHECKS:
        if check is check_plausibility:
            found = plausibility_trips
        elif check is check_stuck:
            found = stuck_trips
        else:
            found = check(p, s, t)
        if found:
            trips.extend(found)

    torque: list[float] = [0.0, 0.0]
    clamped: list[int] = []
    soft: list[int] = []
    scale = thermal.torque_scales(p.thermal, t.temperature_c)
    if not trips:
        interval_s = t.dt_s if t.command_interval_s is None else max(0.0, t.command_interval_s)
        for j, lim in enumerate(p.joints):
            tau, was_clamped, was_soft = _shape(
                lim,
                t.position_rad[j],
                t.torque_request_nm[j],
                s.last_torque_nm[j],
                interval_s,
                scale[j],
            )
            torque[j] = tau
            if was_clamped:
                clamped.append(j + 1)
            if was_soft:
                soft.append(j + 1)

    last = s.last_position_rad
    events = s.malformed_events
    horizon_s = t.t_s - p.malformed_window_s + TIME_TOLERANCE_S
    if events and events[0][0] <= horizon_s:
        events = tuple(e for e in events if e[0] > horizon_s)
    if t.malformed_frames:
        events = (*events, (t.t_s, t.malformed_frames))
    position = t.position_rad
    age0, age1 = t.feedback_age_s
    if last is None:  # the first tick: the samples date from ``age`` ago
        fresh_tick = (t.tick - _ticks_ago(age0, t.dt_s), t.tick - _ticks_ago(age1, t.dt_s))
    else:
        fresh_tick = (
            t.tick if age0 == 0.0 else s.fresh_tick[0],
            t.tick if age1 == 0.0 else s.fresh_tick[1],
        )
    new_state = SupervisorState(
        (torque[0], torque[1]),
        position if position[0] - position[0] == 0.0 and position[1] - position[1] == 0.0 else last,
        events,
        fresh_tick,
        s.clamp_count + len(clamped),
        s.soft_limit_count + len(soft),
        _tracking_since(p, s, t),
        plausibility.commanded(plausible, (torque[0], torque[1]), t.expect_enabled),
        reachable.commanded(reach, s.last_torque_nm, t.expect_enabled and not trips),
    )
    decision = Decision((torque[0], torque[1]), tuple(trips), tuple(clamped), tuple(soft), scale)
    return decision, new_state
