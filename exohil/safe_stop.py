"""The safe-stop policy: what the drives do after a fault, chosen per fault class (pure).

``safety.safe_stop.trusted`` picks the stop after faults whose feedback is trusted
(:data:`TRUSTED_FEEDBACK`), ``safety.safe_stop.untrusted`` the stop after every other fault:

- ``damp`` (either): zero torque with drive-side damping (CiA 402: quick stop) for
  ``daemon.fault_damping_s``, then disable. An arm without holding brakes falls.
- ``hold`` (trusted): the drives stay enabled and the daemon holds the last trusted pose with a
  gravity-compensated PD, τ = g(q) + Kp (q_hold − q) − Kd q̇ (g of eq. 44, the nominal model).
- ``support`` (untrusted): the drives stay enabled; each joint whose feedback the faults put in
  doubt (:func:`untrusted_joints`) gets an open-loop constant torque computed from the last
  trusted pose q*, with no feedback of its own and drive-side damping where the protocol has
  it (MIT Kd); a joint the faults do not name is held as in ``hold``, and g is evaluated with
  its measured angle. The constant torque (:func:`support_torque`) is the gravity torque
  g(q*) only where that is a stable equilibrium of the true arm with margin (every link that
  moves hangs below the horizontal over the pose band q* ± the hidden-motion bound, and an
  equilibrium exists for every mass within the mismatch bound); elsewhere it is capped below
  what the link needs at the lightest mass and the worst pose of the band, so the link
  descends to a stable pose below the horizontal instead of being pushed over the top. A
  drive that cannot apply torque (faulted, silent, bus down) ignores it.

Both hold and support go through the supervisor's soft-limit, slew and torque limits, last
``hold_s`` (None: until an operator reset or the daemon exits), then ramp to zero over
``hold_ramp_s`` and disable. A later fault of the damp class turns a hold into support (its
joints join the untrusted ones) or, with ``untrusted: damp``, damps at once (latched);
non-finite feedback of a joint whose feedback is used damps at once.

A fault kind not listed in :data:`TRUSTED_FEEDBACK` is a damp-class fault: a new kind is safe
until someone argues otherwise. The table in docs/safety.md states the classification.
"""

import math
from collections.abc import Iterable
from dataclasses import dataclass
from typing import Final, Literal, NamedTuple

from exohil.arm_model import ArmCoefficients
from exohil.config_loader import (
    check_all_non_negative,
    check_all_positive,
    check_non_negative,
    check_positive,
)
from exohil.errors import ConfigError

Pair = tuple[float, float]
Flags = tuple[bool, bool]
StopPolicy = Literal["damp", "hold", "support"]
TrustedPolicy = Literal["damp", "hold"]
UntrustedPolicy = Literal["damp", "support"]

#: Fault kinds (``FaultKind`` values) after which the feedback is still trusted: a hold is
#: possible. Non-finite values hold only while the feedback itself stays finite (a NaN from the
#: controller); a non-finite reading switches the hold to damp.
TRUSTED_FEEDBACK: Final[frozenset[str]] = frozenset(
    {
        "operator_estop",
        "tracking_lost",
        "velocity_limit",
        "position_hard_limit",
        "controller_divergence",
        "non_finite",
        "loop_overrun",
        "motor_over_temperature",
    }
)

#: Fault kinds that always damp: the daemon's own state is in doubt (an exception in the loop,
#: which then closes), so it computes no torque at all; or the daemon stopped running for
#: longer than ``safety.max_stall_s`` (a loop stall): the drives may have passed their own
#: watchdog meanwhile, and torque resumes only with an operator's re-arm.
ALWAYS_DAMP: Final[frozenset[str]] = frozenset({"exception", "loop_stall"})

NO_JOINTS: Final[Flags] = (False, False)


@dataclass(frozen=True, slots=True)
class SafeStopParams:
    """The ``safety.safe_stop:`` config section.

    Attributes:
        trusted: Policy after faults whose feedback is trusted (:data:`TRUSTED_FEEDBACK`):
            ``hold`` or ``damp``.
        untrusted: Policy after every other fault: ``support`` (open-loop gravity torque of the
            last trusted pose on the joints in doubt, the others held) or ``damp``.
        hold_kp_nm_per_rad: Hold stiffness Kp per joint, N·m/rad (hold; support: the joints
            not in doubt).
        hold_kd_nm_s_per_rad: Hold damping Kd per joint, N·m·s/rad.
        hold_s: How long a hold or support lasts before its ramp-down (s); None: until an
            operator reset or the daemon exits (an arm without holding brakes falls once
            disabled).
        hold_ramp_s: The torque ramps linearly to zero over this long, then the drives
            disable (s; 0: disable at once).
        support_hidden_rad: Bound on how far a joint in doubt may really be from its last
            trusted angle when the support starts, per joint (rad): the pose band the support
            law must be safe over (:func:`support_torque`).
        support_mass_mismatch: Bound m on the true link masses' relative error against the
            nominal arm: true gravity torque = s · g(q), s in [1 − m, 1 + m].
        support_margin_rad: How far below the horizontal (and above the downward vertical
            beyond it) every pose of a link's band must be for constant gravity support (rad).
    """

    trusted: TrustedPolicy = "damp"
    untrusted: UntrustedPolicy = "damp"
    hold_kp_nm_per_rad: Pair = (40.0, 20.0)
    hold_kd_nm_s_per_rad: Pair = (4.0, 2.0)
    hold_s: float | None = None
    hold_ramp_s: float = 1.0
    support_hidden_rad: Pair = (0.1, 0.1)
    support_mass_mismatch: float = 0.15
    support_margin_rad: float = 0.05

    def __post_init__(self) -> None:
        check_all_non_negative("hold_kp_nm_per_rad", self.hold_kp_nm_per_rad)
        check_all_non_negative("hold_kd_nm_s_per_rad", self.hold_kd_nm_s_per_rad)
        if self.hold_s is not None:
            check_positive("hold_s", self.hold_s)
        check_non_negative("hold_ramp_s", self.hold_ramp_s)
        check_all_non_negative("support_hidden_rad", self.support_hidden_rad)
        check_non_negative("support_mass_mismatch", self.support_mass_mismatch)
        check_non_negative("support_margin_rad", self.support_margin_rad)
        if not self.support_mass_mismatch < 1.0:
            raise ConfigError(
                "support_mass_mismatch",
                f"must be < 1 (no weight left to support), got {self.support_mass_mismatch!r}",
            )
        if not self.support_margin_rad < 0.5 * math.pi:
            raise ConfigError(
                "support_margin_rad",
                f"must be < π/2 (no pose is further below the horizontal), "
                f"got {self.support_margin_rad!r}",
            )
        # a hold with no stiffness would let the arm drift off (support holds the joints the
        # faults do not name the same way)
        if self.trusted == "hold" or self.untrusted == "support":
            check_all_positive("hold_kp_nm_per_rad", self.hold_kp_nm_per_rad)


def stop_policy(params: SafeStopParams, kinds: Iterable[str]) -> StopPolicy:
    """The policy for a fault set: ``trusted``'s if every kind is trusted, ``untrusted``'s if
    any is not, ``damp`` if any always damps (:data:`ALWAYS_DAMP`)."""
    names = set(kinds)
    if names & ALWAYS_DAMP:
        return "damp"
    if names <= TRUSTED_FEEDBACK:
        return params.trusted
    return params.untrusted


def untrusted_joints(trips: Iterable[tuple[str, int | None]]) -> Flags:
    """Per joint, whether a fault of ``(kind, joint)`` pairs (joint 1-based, None: the whole
    system) puts its feedback or its drive in doubt: a damp-class kind names its joint, or
    every joint if it names none."""
    first = second = False
    for kind, joint in trips:
        if kind in TRUSTED_FEEDBACK:
            continue
        first = first or joint in (None, 1)
        second = second or joint in (None, 2)
    return (first, second)


def hold_pose(position_rad: Pair, soft_rad: tuple[Pair, Pair]) -> Pair:
    """The pose to hold: the measured one, clamped into each joint's soft limits (rad)."""
    (lo0, hi0), (lo1, hi1) = soft_rad
    return (min(max(position_rad[0], lo0), hi0), min(max(position_rad[1], lo1), hi1))


def support_position(position_rad: Pair, target_rad: Pair, untrusted: Flags) -> Pair:
    """The pose the stop believes (rad): the target of each joint in doubt (its feedback is not
    used), the measurement of the others."""
    return (
        target_rad[0] if untrusted[0] else position_rad[0],
        target_rad[1] if untrusted[1] else position_rad[1],
    )


def hold_scale(params: SafeStopParams, elapsed_s: float) -> float | None:
    """The hold torque's scale ``elapsed_s`` after the hold began: 1 while holding, falling
    linearly to 0 over ``hold_ramp_s``; None once the ramp is over (disable)."""
    if params.hold_s is None or elapsed_s < params.hold_s:
        return 1.0
    into = elapsed_s - params.hold_s
    if params.hold_ramp_s <= 0.0 or into >= params.hold_ramp_s:
        return None
    return 1.0 - into / params.hold_ramp_s


def hold_torque(
    params: SafeStopParams,
    gravity_nm: Pair,
    target_rad: Pair,
    position_rad: Pair,
    velocity_rad_s: Pair,
    untrusted: Flags = NO_JOINTS,
) -> Pair | None:
    """τ = g + Kp (q_hold − q) − Kd q̇ per joint, N·m (eq. 44's G for g, at the believed pose
    :func:`support_position`); a joint in doubt (``untrusted``) gets g alone, its feedback
    unused. None if the feedback used or the result is not finite (the caller damps instead).

    Real-time: plain floats.
    """
    kp0, kp1 = params.hold_kp_nm_per_rad
    kd0, kd1 = params.hold_kd_nm_s_per_rad
    tau0 = gravity_nm[0]
    if not untrusted[0]:
        tau0 += kp0 * (target_rad[0] - position_rad[0]) - kd0 * velocity_rad_s[0]
    tau1 = gravity_nm[1]
    if not untrusted[1]:
        tau1 += kp1 * (target_rad[1] - position_rad[1]) - kd1 * velocity_rad_s[1]
    if not (math.isfinite(tau0) and math.isfinite(tau1)):
        return None
    return (tau0, tau1)


class SupportTorque(NamedTuple):
    """The support law's torque and, per joint, whether it is plain gravity support.

    Attributes:
        torque_nm: Per joint, the torque to apply, N·m: g_j(q*) of eq. 44 on a joint not in
            doubt (its hold adds the PD) and on a joint in doubt where that is stable, the
            capped descent torque (:func:`link_support_nm`) where it is not.
        stable: Per joint, True unless the joint is in doubt and its constant gravity support
            is not a stable equilibrium with margin (then ``torque_nm`` is the capped one).
    """

    torque_nm: Pair
    stable: Flags


def _cos_zero_between(lo_rad: float, hi_rad: float) -> bool:
    """Whether cos vanishes somewhere in [lo, hi] (a vertical pose inside the band)."""
    return math.floor((lo_rad - 0.5 * math.pi) / math.pi) != math.floor(
        (hi_rad - 0.5 * math.pi) / math.pi
    )


#: Bisection steps for the largest torque that lifts no link of the band over the top (2⁻²⁰).
_BISECTIONS: Final = 20


def _lifted_over(tau_nm: float, lightest_nm: float, lowest_rad: float) -> bool:
    """Whether a forward link of gravity amplitude ``lightest_nm`` (cos ψ > 0 side), at rest at
    ``lowest_rad`` under the constant ``tau_nm`` ≥ 0, has the energy to pass its balance point
    above the horizontal, ψ_u = arccos(τ / A): with f(ψ) = sin ψ − (τ / A) ψ (its potential over
    A), iff f(ψ0) ≥ f(ψ_u), undamped."""
    c = tau_nm / lightest_nm
    if c >= 1.0:
        return True
    top = math.acos(c)
    return math.sin(lowest_rad) - c * lowest_rad >= math.sqrt(1.0 - c * c) - c * top


def link_support_nm(
    params: SafeStopParams, gravity_nm: float, stiffness_nm_per_rad: float, band_rad: float
) -> tuple[float, bool]:
    """Constant torque for one link (or rigid chain of links) that turns about one joint in
    doubt, and whether it is plain gravity support.

    The link's nominal gravity torque about the joint is g(x) = A cos ψ with ψ = x + φ its
    angle from the horizontal (eq. 44: the forearm's ``g2 cos(q1 + q2)``; the upper arm's
    ``g1 cos q1``; the straight-or-bent arm turning as one about the shoulder, the sum), so
    from the torque and its slope at the believed pose, g = A cos ψ* and ∂g/∂x = −A sin ψ*:
    A = hypot(g, ∂g/∂x), ψ* = atan2(−∂g/∂x, g). The true arm's gravity torque is s·A cos ψ with
    s in [1 − m, 1 + m] (``support_mass_mismatch``). Under a constant torque τ the link obeys
    J ψ̈ = τ − s A cos ψ − (friction, drive damping); an equilibrium ψ_e (s A cos ψ_e = τ) is
    stable iff the restoring slope s·∂g/∂x = −s A sin ψ_e is positive, i.e. the link hangs below
    the horizontal (ψ_e in (−π, 0)). Constant gravity support τ = g(ψ*) is used iff, with
    h = ``band_rad`` and ε = ``support_margin_rad``,

    1. ψ* − h ≥ −π + ε and ψ* + h ≤ −ε: the slope is restoring, −A sin ψ ≥ A sin ε > 0, at every
       pose the true link may be in (the band ψ* ± h); and
    2. |cos ψ*| ≤ (1 − m) cos ε: the true link has an equilibrium s A cos ψ_e = τ at least ε
       below the horizontal for every s ≥ 1 − m; for s ≥ 1 the true equilibrium ψ_e is at
       least as far below the horizontal as ψ* (a heavier arm sags), for s < 1 nearer to it;
    3. the lightest arm (s = 1 − m, the worst: its balance point above the horizontal,
       ψ_u = arccos(τ / sA), is the lowest), at rest at the lowest pose of the band, has less
       energy than at ψ_u: sin ψ0 − c ψ0 < sin ψ_u − c ψ_u, c = τ / sA (undamped: a stuck
       encoder leaves no damping). A link starting below its equilibrium rises through it and
       would otherwise swing over the top.

    Where condition 1 holds but not 2 or 3 (the band below the horizontal, near it, or wide),
    the torque is capped at what the lightest arm can balance ε below the horizontal,
    |τ| ≤ (1 − m) cos ε · A, and then lowered (bisection) to the largest torque that meets 3,
    with g's sign: a link starting anywhere in the band at rest is never lifted over the top (a
    heavier arm sags further). Where condition 1 fails
    (the band reaches the horizontal or lies above it) the torque is capped below what the
    link needs anywhere in the band at the lightest mass: |τ| = min(|g(ψ*)|, (1 − m)·A·min over
    the band of |cos ψ|), same sign as g(ψ*) (0 if the band reaches a vertical pose). Then at
    every pose of the band and everywhere between it and the horizontal the net torque points
    down: the link descends to the stable equilibrium below the horizontal where
    s A cos ψ_e = |τ|, swinging past it by as much as the damping (drive Kd with a real
    velocity, friction) allows, and never rises above where it started. A link that really is
    beyond the band (hidden motion larger than ``support_hidden_rad``) may still run over the
    top if the capped torque exceeds its need there.

    Args:
        params: ``safety.safe_stop``.
        gravity_nm: g at the believed pose, N·m.
        stiffness_nm_per_rad: ∂g/∂x there, N·m/rad.
        band_rad: Bound on the link angle's distance from the believed one, rad.

    Returns:
        (τ in N·m, True if it is plain gravity support).

    Real-time: plain floats.
    """
    amplitude = math.hypot(gravity_nm, stiffness_nm_per_rad)
    if amplitude == 0.0:
        return 0.0, True
    psi = math.atan2(-stiffness_nm_per_rad, gravity_nm)
    keep = 1.0 - params.support_mass_mismatch
    eps = params.support_margin_rad
    lo, hi = psi - band_rad, psi + band_rad
    if lo >= -math.pi + eps and hi <= -eps:  # condition 1: restoring over the band
        # the lowest pose of the band, seen as a forward link (a backward one mirrored)
        lowest = lo if gravity_nm >= 0.0 else -math.pi - hi
        tau = min(abs(gravity_nm), keep * math.cos(eps) * amplitude)  # condition 2
        if _lifted_over(tau, keep * amplitude, lowest):  # condition 3: bisect down to it
            low_nm, high_nm = 0.0, tau
            for _ in range(_BISECTIONS):
                mid = 0.5 * (low_nm + high_nm)
                low_nm, high_nm = (
                    (low_nm, mid) if _lifted_over(mid, keep * amplitude, lowest) else (mid, high_nm)
                )
            tau = low_nm
        if tau == abs(gravity_nm):
            return gravity_nm, True
        return math.copysign(tau, gravity_nm), False
    need = 0.0 if _cos_zero_between(lo, hi) else min(abs(math.cos(lo)), abs(math.cos(hi)))
    return math.copysign(min(abs(gravity_nm), keep * amplitude * need), gravity_nm), False


def support_torque(
    params: SafeStopParams, arm: ArmCoefficients, believed_rad: Pair, untrusted: Flags
) -> SupportTorque:
    """The gravity part of the support (and hold) torque at the believed pose (rad;
    :func:`support_position`), per joint, N·m.

    A joint not in doubt gets g_j (its hold adds the PD). The joints in doubt are split into
    the links that move with them, each a pendulum for :func:`link_support_nm`; a held joint is
    taken as rigid (its PD is far stiffer than gravity):

    - elbow in doubt, shoulder held: the forearm, ψ = q1 + q2, band h2 (q1 is measured);
    - shoulder in doubt, elbow held: the whole arm about the shoulder, g_1(q1; q2), band h1;
    - both in doubt: the upper arm (g1 cos q1, band h1) and the forearm (g2 cos(q1 + q2), band
      h1 + h2) each on its own, τ2 = u_forearm, τ1 = u_upper + u_forearm (eq. 44's G: the
      equilibria of the two links decouple, s g1 cos q1 = τ1 − τ2, s g2 cos(q1 + q2) = τ2;
      both stable iff ∂G/∂q = [[a + b, b], [b, b]] is positive definite, i.e. a > 0 and b > 0
      with a, b the two links' slopes).

    Real-time: plain floats.
    """
    q1, q2 = believed_rad
    h1, h2 = params.support_hidden_rad
    theta = q1 + q2
    fore, fore_slope = arm.g2 * math.cos(theta), -arm.g2 * math.sin(theta)
    upper, upper_slope = arm.g1 * math.cos(q1), -arm.g1 * math.sin(q1)
    if untrusted[0] and untrusted[1]:
        u_upper, upper_ok = link_support_nm(params, upper, upper_slope, h1)
        u_fore, fore_ok = link_support_nm(params, fore, fore_slope, h1 + h2)
        return SupportTorque((u_upper + u_fore, u_fore), (upper_ok, fore_ok))
    if untrusted[1]:
        u_fore, fore_ok = link_support_nm(params, fore, fore_slope, h2)
        return SupportTorque((upper + fore, u_fore), (True, fore_ok))
    if untrusted[0]:
        u_arm, arm_ok = link_support_nm(params, upper + fore, upper_slope + fore_slope, h1)
        return SupportTorque((u_arm, fore), (arm_ok, True))
    return SupportTorque((upper + fore, fore), (True, True))
