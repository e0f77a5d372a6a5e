"""The safe-stop policy: what the drives do after a fault, chosen per fault class (pure).

Two policies (``safety.safe_stop.trusted`` picks the one for faults whose feedback is trusted):

- ``damp``: zero torque with drive-side damping (CiA 402: quick stop) for
  ``daemon.fault_damping_s``, then disable. The only choice when the feedback cannot be trusted
  (a frozen, jumping, stale or implausible encoder, a drive or bus fault): a hold would push
  against a pose the daemon does not know.
- ``hold``: the drives stay enabled and the daemon holds the last trusted pose with a
  gravity-compensated PD, τ = g(q) + Kp (q_hold − q) − Kd q̇ (g of eq. 44, the nominal model),
  through the supervisor's soft-limit, slew and torque limits, for ``hold_s`` (None: until an
  operator reset or the daemon exits), then ramps that torque to zero over ``hold_ramp_s`` and
  disables. Any fault of the damp class during the hold, or non-finite feedback, switches to
  ``damp`` at once (latched).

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
StopPolicy = Literal["damp", "hold"]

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
    }
)


@dataclass(frozen=True, slots=True)
class SafeStopParams:
    """The ``safety.safe_stop:`` config section.

    Attributes:
        trusted: Policy after faults whose feedback is trusted (:data:`TRUSTED_FEEDBACK`):
            ``hold`` or ``damp``. Every other fault always damps.
        hold_kp_nm_per_rad: Hold stiffness Kp per joint, N·m/rad.
        hold_kd_nm_s_per_rad: Hold damping Kd per joint, N·m·s/rad.
        hold_s: How long the hold lasts before its ramp-down (s); None: until an operator reset
            or the daemon exits (an arm without holding brakes falls once disabled).
        hold_ramp_s: The held torque ramps linearly to zero over this long, then the drives
            disable (s; 0: disable at once).
    """

    trusted: StopPolicy = "damp"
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
        if self.trusted == "hold":  # a hold with no stiffness would let the arm drift off
            check_all_positive("hold_kp_nm_per_rad", self.hold_kp_nm_per_rad)


def stop_policy(params: SafeStopParams, kinds: Iterable[str]) -> StopPolicy:
    """The policy for a fault set: ``hold`` only if configured and every kind is trusted."""
    if params.trusted != "hold":
        return "damp"
    return "hold" if all(kind in TRUSTED_FEEDBACK for kind in kinds) else "damp"


def hold_pose(position_rad: Pair, soft_rad: tuple[Pair, Pair]) -> Pair:
    """The pose to hold: the measured one, clamped into each joint's soft limits (rad)."""
    (lo0, hi0), (lo1, hi1) = soft_rad
    return (min(max(position_rad[0], lo0), hi0), min(max(position_rad[1], lo1), hi1))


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
) -> Pair | None:
    """τ = g(q) + Kp (q_hold − q) − Kd q̇ per joint, N·m (eq. 44's G for g); None if the
    feedback or the result is not finite (the caller damps instead).

    Real-time: plain floats.
    """
    kp0, kp1 = params.hold_kp_nm_per_rad
    kd0, kd1 = params.hold_kd_nm_s_per_rad
    tau0 = gravity_nm[0] + kp0 * (target_rad[0] - position_rad[0]) - kd0 * velocity_rad_s[0]
    tau1 = gravity_nm[1] + kp1 * (target_rad[1] - position_rad[1]) - kd1 * velocity_rad_s[1]
    if not (math.isfinite(tau0) and math.isfinite(tau1)):
        return None
    return (tau0, tau1)
