"""The safe-stop policy: what the drives do after a fault, chosen per fault class (pure).

``safety.safe_stop.trusted`` picks the stop after faults whose feedback is trusted
(:data:`TRUSTED_FEEDBACK`), ``safety.safe_stop.untrusted`` the stop after every other fault:

- ``damp`` (either): zero torque with drive-side damping (CiA 402: quick stop) for
  ``daemon.fault_damping_s``, then disable. An arm without holding brakes falls.
- ``hold`` (trusted): the drives stay enabled and the daemon holds the last trusted pose with a
  gravity-compensated PD, τ = g(q) + Kp (q_hold − q) − Kd q̇ (g of eq. 44, the nominal model).
- ``support`` (untrusted): the drives stay enabled; each joint whose feedback the faults put in
  doubt (:func:`untrusted_joints`) gets the open-loop gravity torque of the last trusted pose,
  τ = g(q*), with no feedback of its own and drive-side damping where the protocol has it (MIT
  Kd); a joint the faults do not name is held as in ``hold``, and g is evaluated with its
  measured angle. Below the horizontal a constant gravity torque makes the trusted pose a
  stable equilibrium of the true arm (a mass mismatch shifts it); a drive that cannot apply
  torque (faulted, silent, bus down) ignores it.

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
from typing import Final, Literal

from exohil.config_loader import (
    check_all_non_negative,
    check_all_positive,
    check_non_negative,
    check_positive,
)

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
    """

    trusted: TrustedPolicy = "damp"
    untrusted: UntrustedPolicy = "damp"
    hold_kp_nm_per_rad: Pair = (40.0, 20.0)
    hold_kd_nm_s_per_rad: Pair = (4.0, 2.0)
    hold_s: float | None = None
    hold_ramp_s: float = 1.0

    def __post_init__(self) -> None:
        check_all_non_negative("hold_kp_nm_per_rad", self.hold_kp_nm_per_rad)
        check_all_non_negative("hold_kd_nm_s_per_rad", self.hold_kd_nm_s_per_rad)
        if self.hold_s is not None:
            check_positive("hold_s", self.hold_s)
        check_non_negative("hold_ramp_s", self.hold_ramp_s)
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
