"""Configs that cannot switch safety off: the safety settings held to the drives and to physics.

Each section validates its own values when it is read (:mod:`exohil.config`); this module
checks them *across* sections, against what the drives can carry (the codec's ranges,
:class:`~exohil.drive_setup.DriveRanges`) and against bounds beyond which a check can never
trip. ``exohil check`` and ``exohil run`` call :func:`check_safety` through the composition
root (:func:`exohil.app.check_config`), so they agree.

The rules, in the order they are checked (the first broken one is the error):

=================================  ========================================================
rule                               why
=================================  ========================================================
hard limits inside the position    a reading saturates at the field's ends, so a limit at or
range                              beyond them never trips
velocity limit below the velocity  the same for the velocity reading
range
torque limit within the command    a larger limit is clamped (or refused) by the codec
torque range
safe-stop damping within the Kd    the MIT Kd field is 12 bits over the preset's range: more
field                              is clamped or refused at the moment of a fault
slew ≤ torque limit × rate         a faster slew limit never binds: full torque in one tick
feedback checks ≤ 0.1 rad hidden   at the velocity limit, a joint moves no more than 0.1 rad
motion                             before stale, stuck or jumping feedback trips (0.1 rad:
                                   the hidden-motion target of ``docs/safety.md``)
plausibility bounds                position-vs-velocity mismatch ≤ 0.05 rad, velocity
                                   tolerance ≤ 0.05 rad/s, torque mismatch ≤ ¼ of the
                                   smallest torque limit for ≤ 100 ms, healthy time before
                                   a reset ≥ 0.1 s: looser, a lying encoder or a drive
                                   that ignores its commands goes unseen
overrun streak ≤ 100 ms            a loop late for longer than any drive watchdog allowed
stall bound below the drive        ``max_stall_s`` ≥ the drives' watchdog would let a
watchdog                           stalled loop resume torque the drives had dropped (the
                                   supervisor faults above the watchdog anyway)
divergence thresholds below what   d̂ beyond 10× the value at which ANTSMC's switching term
the controller can reach           alone saturates the torque limit, ‖S‖ beyond its largest
                                   value inside the limits: neither check could trip
tracking bound ≤ 0.5 rad, ≤ 2 s    a looser bound lets a joint sit far off its path, as
                                   the paper's printed gains do, without a fault
drive watchdog set, ≤ 100 ms       the drives' own last line when the daemon stops
safe-stop hold gains sampled well  Kd·dt/J ≤ 0.5 and Kp·dt²/J ≤ 0.05 per joint (J: the
inside their stability region      nominal arm's smallest inertia about that joint): a
                                   hold that oscillates or goes unstable at the control
                                   rate, with a tick of latency, is no stop
thermal limit below the motor's    ``safety.thermal.limit_c`` at or above the drive's own
own trip                           trip (``max_winding_c``) lets the drive cut its torque
                                   before the daemon's safe stop (not relaxable)
=================================  ========================================================

A deliberate relaxation is a name in ``safety.overrides`` (:data:`OVERRIDES`): only the
judgement bounds can be relaxed; a limit the drive cannot even represent cannot.
"""

import math
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass
from types import MappingProxyType
from typing import Final

from drives.motor_thermal import MotorThermal
from exohil.arm_model import compile_arm, mass_matrix
from exohil.config import ExohilConfig
from exohil.drive_setup import DriveRanges, DriveWatchdog
from exohil.errors import ConfigError

MAX_DRIVE_WATCHDOG_S: Final = 0.1
"""Longest drive-side command watchdog accepted, s: the drive stops applying torque this long
after the daemon stops sending. CiA 402 drives take it as the RPDO event timer (CiA 301
0x1400:05, UNSIGNED16 ms) written at start-up; MIT drives (T-Motor AK series) only in the
vendor's configuration tool. In 100 ms an unbraked elbow starting from rest falls
½·(m g l / J)·t² ≈ 0.11 rad (config/human_arm.yaml's forearm: m g l / J ≈ 21 rad/s²), about the
hidden-motion bound below."""

MAX_HIDDEN_MOTION_RAD: Final = 0.1
"""Most motion a feedback check lets through unseen at the joint's velocity limit, rad (the
hidden-motion target of docs/safety.md: a fault that hides motion is caught before the joint is
0.1 rad away from what the daemon believes)."""

MAX_FEEDBACK_MISMATCH_RAD: Final = 0.05
"""Largest ``safety.feedback_mismatch_rad``: the position-vs-velocity check lets through this
much plus one tick's step (below the jump check's bound) before it trips, within 0.1 rad."""

MAX_VELOCITY_TOLERANCE_RAD_S: Final = 0.05
"""Largest ``safety.feedback_velocity_tolerance_rad_s``: a creep slower than it is never seen
(0.05 rad/s builds 0.1 rad in 2 s); the AK presets' velocity LSB needs 12.2 mrad/s."""

MAX_TORQUE_MISMATCH_FRACTION: Final = 0.25
"""Largest ``safety.torque_mismatch_nm`` as a fraction of the smallest ``torque_max_nm``: a
drive ignoring commands smaller than it is never seen."""

MIN_FEEDBACK_HEALTHY_S: Final = 0.1
"""Shortest ``safety.feedback_healthy_s``: less proves nothing about a drive's feedback."""

MAX_OVERRUN_S: Final = MAX_DRIVE_WATCHDOG_S
"""Longest streak of late ticks before a fault, s: no longer than the longest drive watchdog."""

MAX_TRACKING_ERROR_RAD: Final = 0.5
"""Largest tracking-error bound accepted, rad: the paper's printed-gain failure sits 1.1 rad off
its reference, pressed against the soft limit; a bound above half a radian would let a joint sit
a third of an elbow's range of motion off its path without a fault."""

MAX_TRACKING_TIME_S: Final = 2.0
"""Longest time over the tracking-error bound before a fault, s: at the shipped 0.5 s the paper
arm's worst normal transient (the approach) never comes near; four times that still ends a lost
tracking within a couple of seconds."""

MAX_HOLD_KD_DT_PER_J: Final = 0.5
"""Largest Kd·dt/J of the safe-stop hold (``safety.safe_stop``): the damping term's share of
the joint's velocity it removes in one tick. Near 1 and above, the sampled PD with a tick of
latency rings or diverges."""

MAX_HOLD_KP_DT2_PER_J: Final = 0.05
"""Largest Kp·dt²/J of the safe-stop hold: (ωn·dt)² with ωn the hold's natural frequency, so
ωn·dt ≤ 0.22 (at 1 kHz, ωn ≤ 220 rad/s): a hold sampled at least ~28 times per period."""

D_HAT_SATURATION_FACTOR: Final = 10.0
"""d̂ may reach this multiple of the value at which ANTSMC's switching term alone reaches the
torque limit, (α1/α2)·τ_max (eq. 30): beyond, adaptation cannot change the command."""

OVERRIDES: Final[Mapping[str, str]] = MappingProxyType(
    {
        "drive_watchdog_above_100ms": "a drive watchdog longer than 100 ms (it must still be set)",
        "no_drive_watchdog": (
            "no drive watchdog: the in-process emulator's emulator.drive.command_timeout_s null,"
            " or a real MIT drive's drives.mit.command_timeout_s not declared"
        ),
        "slow_feedback_checks": (
            "stale_feedback_s, stuck_encoder_ticks, jump_margin, stuck_error_growth_rad,"
            " stuck_stop_distance_rad or model_acceleration_error_rad_s2 letting a"
            " joint at its velocity limit move more than 0.1 rad unseen; plausibility bounds"
            " (feedback_mismatch_rad, feedback_velocity_tolerance_rad_s, torque_mismatch_nm,"
            " torque_mismatch_s, feedback_healthy_s) beyond theirs"
        ),
        "long_overrun_streak": "an overrun streak longer than 100 ms",
        "stall_beyond_drive_watchdog": (
            "safety.max_stall_s at or above the drive watchdog (a stall longer than the"
            " watchdog is still a fault)"
        ),
        "unbounded_torque_slew": "a torque slew limit above the torque limit per tick",
        "loose_divergence_thresholds": "d_hat_max or surface_max above what the controller reaches",
        "loose_tracking_check": "tracking_error_rad above 0.5 rad or tracking_error_s above 2 s",
        "stiff_hold_gains": "safe-stop hold gains beyond Kd·dt/J 0.5 or Kp·dt²/J 0.05",
    }
)
"""Every relaxation ``safety.overrides`` may name, with what it allows."""


@dataclass(frozen=True, slots=True)
class AppliedOverride:
    """One relaxation a config used.

    Attributes:
        name: The override (a key of :data:`OVERRIDES`).
        key: The dotted key whose value needed it.
        detail: The value against its bound.
    """

    name: str
    key: str
    detail: str

    def __str__(self) -> str:
        return f"safety override {self.name}: {self.key}: {self.detail}"


@dataclass(frozen=True, slots=True)
class SafetyVerdict:
    """What :func:`check_safety` found in a valid config.

    Attributes:
        applied: Relaxations the config used (``exohil run`` logs each at WARNING).
        unused: Names listed in ``safety.overrides`` that nothing needed.
    """

    applied: tuple[AppliedOverride, ...]
    unused: tuple[str, ...]


class _Rules:
    """Collects relaxable findings; a hard one, or a relaxable one not overridden, raises."""

    def __init__(self, overrides: Sequence[str]) -> None:
        for i, name in enumerate(overrides):
            if name not in OVERRIDES:
                known = ", ".join(OVERRIDES)
                raise ConfigError(
                    f"safety.overrides[{i}]", f"unknown override {name!r} (known: {known})"
                )
        self.listed = tuple(overrides)
        self.applied: list[AppliedOverride] = []

    def relax(self, override: str, key: str, detail: str) -> None:
        if override not in self.listed:
            raise ConfigError(
                key, f"{detail} (to relax this deliberately: safety.overrides: [{override}])"
            )
        self.applied.append(AppliedOverride(override, key, detail))

    def verdict(self) -> SafetyVerdict:
        used = {a.name for a in self.applied}
        return SafetyVerdict(tuple(self.applied), tuple(n for n in self.listed if n not in used))


#: One judgement rule: (the key under ``safety.``, whether the config breaks it, the detail).
_Rule = tuple[str, bool, str]


def _relax_broken(rules: _Rules, override: str, rows: Iterable[_Rule]) -> None:
    """Each broken row's key, relaxed by ``override`` (or refused without it)."""
    for name, broken, detail in rows:
        if broken:
            rules.relax(override, f"safety.{name}", detail)


def _check_joint_ranges(cfg: ExohilConfig, ranges: Sequence[DriveRanges], rules: _Rules) -> None:
    rate_hz = cfg.daemon.rate_hz
    for j, (lim, r) in enumerate(zip(cfg.safety.joints, ranges, strict=True)):
        key = f"safety.joints[{j}]"
        lo, hi = lim.position_hard_rad
        if not r.position_rad[0] < lo or not hi < r.position_rad[1]:
            raise ConfigError(
                f"{key}.position_hard_rad",
                f"[{lo:g}, {hi:g}] rad must lie inside the drive's position range "
                f"({r.position_rad[0]:g}, {r.position_rad[1]:g}) rad ({r.source}): readings "
                "saturate there, so a limit at or beyond it never trips",
            )
        if not lim.velocity_max_rad_s < r.velocity_rad_s:
            raise ConfigError(
                f"{key}.velocity_max_rad_s",
                f"{lim.velocity_max_rad_s:g} rad/s must be below the drive's velocity range "
                f"±{r.velocity_rad_s:g} rad/s ({r.source}): readings saturate there",
            )
        if not lim.torque_max_nm <= r.torque_nm:
            raise ConfigError(
                f"{key}.torque_max_nm",
                f"{lim.torque_max_nm:g} N·m exceeds the drive's command torque range "
                f"±{r.torque_nm:g} N·m ({r.source})",
            )
        damping = cfg.safety.fault_damping_nm_s_per_rad
        kd = r.damping_nm_s_per_rad
        if kd is not None and not kd[0] <= damping <= kd[1]:
            raise ConfigError(
                "safety.fault_damping_nm_s_per_rad",
                f"{damping:g} N·m·s/rad is outside the drive's Kd field [{kd[0]:g}, {kd[1]:g}] "
                f"({r.source}): the safe-stop frame could not carry it",
            )
        slew_bound = lim.torque_max_nm * rate_hz
        if lim.torque_slew_nm_per_s > slew_bound:
            rules.relax(
                "unbounded_torque_slew",
                f"{key}.torque_slew_nm_per_s",
                f"{lim.torque_slew_nm_per_s:g} N·m/s is above torque_max_nm × daemon.rate_hz = "
                f"{slew_bound:g} N·m/s, a slew limit that never binds",
            )


def _check_feedback_bounds(cfg: ExohilConfig, rules: _Rules) -> None:
    s = cfg.safety
    dt_s = 1.0 / cfg.daemon.rate_hz
    v_max = max(lim.velocity_max_rad_s for lim in s.joints)
    bound = MAX_HIDDEN_MOTION_RAD
    unseen = (
        (
            "stale_feedback_s",
            (s.stale_feedback_s + dt_s) * v_max,
            f"{s.stale_feedback_s * 1000:g} ms + a tick",
        ),
        ("stuck_encoder_ticks", s.stuck_encoder_ticks * dt_s * v_max, "ticks frozen"),
        ("jump_margin", s.jump_margin * dt_s * v_max, "a tick's allowed step"),
    )
    for name, motion_rad, what in unseen:
        if motion_rad > bound:
            rules.relax(
                "slow_feedback_checks",
                f"safety.{name}",
                f"lets a joint at {v_max:g} rad/s move {motion_rad:.3g} rad unseen ({what} at "
                f"{cfg.daemon.rate_hz:g} Hz), more than {bound:g} rad",
            )
    if s.stuck_error_growth_rad > bound:
        rules.relax(
            "slow_feedback_checks",
            "safety.stuck_error_growth_rad",
            f"{s.stuck_error_growth_rad:g} rad is more than {bound:g} rad of unseen motion",
        )
    _check_stuck_model(cfg, rules)
    _check_plausibility_bounds(cfg, rules)
    if s.overrun_streak_s > MAX_OVERRUN_S:
        rules.relax(
            "long_overrun_streak",
            "safety.overrun_streak_s",
            f"{s.overrun_streak_s * 1000:g} ms late in a row is more than "
            f"{MAX_OVERRUN_S * 1000:g} ms",
        )


def _check_stuck_model(cfg: ExohilConfig, rules: _Rules) -> None:
    """The stuck check's model rule must catch a joint at its velocity limit whose reading
    freezes, before it moves the hidden-motion bound, even with no help from the model
    (q̈_model = 0): the first t with (v − h)·t − ½·b·t² > d, times v, at most the bound."""
    s = cfg.safety
    bound = MAX_HIDDEN_MOTION_RAD
    d, h = s.stuck_stop_distance_rad, s.feedback_velocity_tolerance_rad_s
    if d > bound:
        rules.relax(
            "slow_feedback_checks",
            "safety.stuck_stop_distance_rad",
            f"{d:g} rad is more than {bound:g} rad of unseen motion",
        )
        return  # every b would hide as much
    for j, (lim, b) in enumerate(zip(s.joints, s.model_acceleration_error_rad_s2, strict=True)):
        v = lim.velocity_max_rad_s - h
        key = f"safety.model_acceleration_error_rad_s2[{j}]"
        if v * v <= 2.0 * b * d:
            rules.relax(
                "slow_feedback_checks",
                key,
                f"{b:g} rad/s² lets a joint at its velocity limit "
                f"({lim.velocity_max_rad_s:g} rad/s) stop dead within {d:g} rad: a reading "
                "frozen at any speed would be plausible",
            )
            continue
        t_s = (v - math.sqrt(v * v - 2.0 * b * d)) / b
        hidden = lim.velocity_max_rad_s * t_s
        if hidden > bound:
            rules.relax(
                "slow_feedback_checks",
                key,
                f"{b:g} rad/s² lets a joint at {lim.velocity_max_rad_s:g} rad/s move "
                f"{hidden:.3g} rad with its reading frozen, more than {bound:g} rad",
            )


def _check_tracking(cfg: ExohilConfig, rules: _Rules) -> None:
    s = cfg.safety
    _relax_broken(
        rules,
        "loose_tracking_check",
        [
            (
                "tracking_error_rad",
                s.tracking_error_rad > MAX_TRACKING_ERROR_RAD,
                f"{s.tracking_error_rad:g} rad is above {MAX_TRACKING_ERROR_RAD:g} rad",
            ),
            (
                "tracking_error_s",
                s.tracking_error_s > MAX_TRACKING_TIME_S,
                f"{s.tracking_error_s:g} s is above {MAX_TRACKING_TIME_S:g} s",
            ),
        ],
    )


def _check_safe_stop(cfg: ExohilConfig, rules: _Rules) -> None:
    """The hold's gains against the nominal arm's smallest inertia about each joint."""
    stop = cfg.safety.safe_stop
    dt_s = 1.0 / cfg.daemon.rate_hz
    arm = compile_arm(cfg.arm)
    # M11 is smallest with the elbow straight or folded (cos q2 = ±1); M22 does not vary.
    m11 = min(mass_matrix(arm, q2)[0] for q2 in (0.0, math.pi))
    inertia_kg_m2 = (m11, mass_matrix(arm, 0.0)[2])
    for j, inertia in enumerate(inertia_kg_m2):
        kd_dt, kp_dt2 = stop.hold_kd_nm_s_per_rad[j] * dt_s, stop.hold_kp_nm_per_rad[j] * dt_s**2
        where = f"(J = {inertia:.3g} kg·m², dt = {dt_s:g} s)"
        _relax_broken(
            rules,
            "stiff_hold_gains",
            [
                (
                    f"safe_stop.hold_kd_nm_s_per_rad[{j}]",
                    kd_dt > MAX_HOLD_KD_DT_PER_J * inertia,
                    f"Kd·dt/J = {kd_dt / inertia:.3g} above {MAX_HOLD_KD_DT_PER_J:g} {where}",
                ),
                (
                    f"safe_stop.hold_kp_nm_per_rad[{j}]",
                    kp_dt2 > MAX_HOLD_KP_DT2_PER_J * inertia,
                    f"Kp·dt²/J = {kp_dt2 / inertia:.3g} above {MAX_HOLD_KP_DT2_PER_J:g} {where}",
                ),
            ],
        )


def _check_plausibility_bounds(cfg: ExohilConfig, rules: _Rules) -> None:
    s = cfg.safety
    torque_bound = MAX_TORQUE_MISMATCH_FRACTION * min(lim.torque_max_nm for lim in s.joints)
    loose = (
        (
            "feedback_mismatch_rad",
            s.feedback_mismatch_rad > MAX_FEEDBACK_MISMATCH_RAD,
            f"{s.feedback_mismatch_rad:g} rad is more than {MAX_FEEDBACK_MISMATCH_RAD:g} rad",
        ),
        (
            "feedback_velocity_tolerance_rad_s",
            s.feedback_velocity_tolerance_rad_s > MAX_VELOCITY_TOLERANCE_RAD_S,
            f"{s.feedback_velocity_tolerance_rad_s:g} rad/s is more than "
            f"{MAX_VELOCITY_TOLERANCE_RAD_S:g} rad/s (a slower creep is never seen)",
        ),
        (
            "torque_mismatch_nm",
            s.torque_mismatch_nm > torque_bound,
            f"{s.torque_mismatch_nm:g} N·m is more than {torque_bound:g} N·m "
            f"({MAX_TORQUE_MISMATCH_FRACTION:g} × the smallest torque_max_nm)",
        ),
        (
            "torque_mismatch_s",
            s.torque_mismatch_s > MAX_OVERRUN_S,
            f"{s.torque_mismatch_s:g} s is more than {MAX_OVERRUN_S:g} s",
        ),
        (
            "feedback_healthy_s",
            s.feedback_healthy_s < MIN_FEEDBACK_HEALTHY_S,
            f"{s.feedback_healthy_s:g} s is less than {MIN_FEEDBACK_HEALTHY_S:g} s",
        ),
    )
    _relax_broken(rules, "slow_feedback_checks", loose)


def _surface_bound(cfg: ExohilConfig) -> float | None:
    """Largest ‖S‖ (eq. 15, S = e1 + β sig(e2)^(a/b)) with every joint inside its hard limits
    and below its velocity limit (|e1| ≤ the hard span, |e2| ≤ 2·v_max); None: the scenario's
    controller has no surface."""
    c = cfg.controllers
    surfaces = {
        "antsmc": (c.antsmc.a, c.antsmc.b, c.antsmc.beta),
        "rntsmc": (c.rntsmc.a, c.rntsmc.b, c.rntsmc.beta),
        "mobayen": (c.mobayen.a, c.mobayen.b, c.mobayen.beta),
    }
    surface = surfaces.get(cfg.scenario.controller)
    if surface is None:
        return None
    a, b, betas = surface
    per_joint = [
        (lim.position_hard_rad[1] - lim.position_hard_rad[0])
        + beta * (2.0 * lim.velocity_max_rad_s) ** (a / b)
        for lim, beta in zip(cfg.safety.joints, betas, strict=True)
    ]
    return math.hypot(*per_joint)


def _check_divergence(cfg: ExohilConfig, rules: _Rules) -> None:
    s = cfg.safety
    antsmc = cfg.controllers.antsmc
    tau_max = max(lim.torque_max_nm for lim in s.joints)
    d_hat_bound = D_HAT_SATURATION_FACTOR * antsmc.alpha1 / antsmc.alpha2 * tau_max
    if s.d_hat_max > d_hat_bound:
        rules.relax(
            "loose_divergence_thresholds",
            "safety.d_hat_max",
            f"{s.d_hat_max:g} is above {D_HAT_SATURATION_FACTOR:g} × (α1/α2) × "
            f"torque_max_nm = {d_hat_bound:g}, where the switching term alone saturates",
        )
    surface_bound = _surface_bound(cfg)
    if surface_bound is not None and s.surface_max > surface_bound:
        rules.relax(
            "loose_divergence_thresholds",
            "safety.surface_max",
            f"{s.surface_max:g} is above {surface_bound:.3g}, the largest ‖S‖ of "
            f"{cfg.scenario.controller} inside the position and velocity limits",
        )


def _drives_motors(cfg: ExohilConfig) -> bool:
    """Whether ``exohil run`` with ``cfg`` can apply torque to a motor: the in-process emulator's,
    or any on a bus other than python-can's ``virtual`` (which only reaches this process)."""
    return cfg.daemon.in_process_emulator or cfg.bus.interface != "virtual"


def _check_watchdog(key: str, timeout_s: float | None, rules: _Rules) -> None:
    if timeout_s is None:
        rules.relax(
            "no_drive_watchdog",
            key,
            f"must be set: the drives' own command watchdog, at most "
            f"{MAX_DRIVE_WATCHDOG_S * 1000:g} ms, on a config that drives motors",
        )
    elif timeout_s > MAX_DRIVE_WATCHDOG_S:
        rules.relax(
            "drive_watchdog_above_100ms",
            key,
            f"the drive watchdog {timeout_s * 1000:g} ms is longer than "
            f"{MAX_DRIVE_WATCHDOG_S * 1000:g} ms",
        )


def drive_watchdog_s(
    cfg: ExohilConfig, watchdog: DriveWatchdog, emulated_timeout_s: float | None
) -> float | None:
    """The drives' own command watchdog the daemon can count on, s (None: none known).

    Args:
        cfg: The config.
        watchdog: The watchdog as the ``drives:`` section sets or declares it.
        emulated_timeout_s: ``emulator.drive.command_timeout_s`` (what the in-process
            emulator's drives obey where the daemon does not write its own).
    """
    known = [watchdog.timeout_s]
    if cfg.daemon.in_process_emulator and not watchdog.written:
        known.append(emulated_timeout_s)
    values = [t for t in known if t is not None]
    return min(values) if values else None


def _check_stall(cfg: ExohilConfig, watchdog_s: float | None, key: str, rules: _Rules) -> None:
    max_stall_s = cfg.safety.max_stall_s
    if watchdog_s is not None and not max_stall_s < watchdog_s:
        rules.relax(
            "stall_beyond_drive_watchdog",
            "safety.max_stall_s",
            f"{max_stall_s * 1000:g} ms is not below the drive watchdog ({key}) "
            f"{watchdog_s * 1000:g} ms: a stalled loop must fault before the drives drop torque",
        )


def _check_thermal(cfg: ExohilConfig, thermal: Sequence[MotorThermal | None]) -> None:
    """``safety.thermal.limit_c`` below each motor's own trip: the supervisor must act first."""
    limit_c = cfg.safety.thermal.limit_c
    for j, motor in enumerate(thermal):
        if motor is not None and not limit_c < motor.max_winding_c:
            raise ConfigError(
                "safety.thermal.limit_c",
                f"{limit_c:g} °C is not below joint {j + 1}'s motor trip at "
                f"{motor.max_winding_c:g} °C (max_winding_c in drives.thermal_presets_file): "
                "the drive would cut its torque before the daemon's safe stop",
            )


def check_safety(
    cfg: ExohilConfig,
    ranges: Sequence[DriveRanges],
    watchdog: DriveWatchdog,
    emulated_timeout_s: float | None,
    thermal: Sequence[MotorThermal | None] = (),
) -> SafetyVerdict:
    """Hold ``cfg``'s safety settings to the drives' ranges and to the bounds above.

    Args:
        cfg: A config whose sections are each valid.
        ranges: Each joint's drive ranges (the protocol row's ``drive_ranges``).
        watchdog: The drives' watchdog as the ``drives:`` section sets or declares it.
        emulated_timeout_s: ``emulator.drive.command_timeout_s`` (used with the in-process
            emulator, whose drives obey it where the daemon does not write its own).
        thermal: Each joint's motor thermal constants (None: unknown), for the thermal limit.

    Returns:
        The relaxations used and the listed ones nothing needed.

    Raises:
        ConfigError: the first broken rule, its dotted key and its bound in the message.
    """
    rules = _Rules(cfg.safety.overrides)
    _check_joint_ranges(cfg, ranges, rules)
    _check_feedback_bounds(cfg, rules)
    _check_divergence(cfg, rules)
    _check_tracking(cfg, rules)
    _check_safe_stop(cfg, rules)
    _check_thermal(cfg, thermal)
    if _drives_motors(cfg):
        key = watchdog.key
        if cfg.daemon.in_process_emulator and not watchdog.written:
            key = "emulator.drive.command_timeout_s"
            _check_watchdog(key, emulated_timeout_s, rules)
            if watchdog.timeout_s is not None:
                _check_watchdog(watchdog.key, watchdog.timeout_s, rules)
        else:
            _check_watchdog(key, watchdog.timeout_s, rules)
        _check_stall(cfg, drive_watchdog_s(cfg, watchdog, emulated_timeout_s), key, rules)
    return rules.verdict()
