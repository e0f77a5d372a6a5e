"""Can a frozen reading be true? Where the nominal model says a joint can have gone since.

Pure (time is the tick index times the period, passed in); the safety supervisor
(:mod:`exohil.safety`) calls :func:`check` every tick for its stuck-encoder check
(:attr:`~exohil.safety.FaultKind.STUCK_ENCODER`), which does not look at the reference.

While the drives apply torque commands, the true joint obeys the arm's dynamics (eq. 42),
``q̈ = M(q)⁻¹ (τ − C(q, q̇) q̇ − G(q))`` (eq. 42-44 with the controller's nominal arm), up to
an acceleration error ``|q̈_true − q̈_model| ≤ b_j`` per joint (unmodelled friction, the
parameter mismatch, disturbances). b_j is a constant, sized per arm from normal running
(docs/safety.md), or, with structured terms configured, the smaller of that constant and a
**structured** allowance (:func:`allowance`)::

    b_j = min(B_j, b0_j + ε·|(M⁻¹ τ)_j| + Σ_k |(M⁻¹)_jk|·T_k)

If the true arm's inertia, Coriolis and gravity terms are the nominal ones scaled by
``1 + δ``, ``q̈_true − q̈_model = −δ/(1 + δ)·M⁻¹τ − M_true⁻¹(τ_f + τ_dist)`` exactly: the
mismatch acts through the torque (ε ≥ |δ|/(1 − |δ|)), friction and disturbances, at most
``T_k`` N·m per joint, through the inverse inertia; b0 is a margin for the rest (a mismatch
that does not scale every term alike, viscous friction, the drive's current loop). The
constant B must cover the mismatch at the largest torque of normal running (the light human
arm's elbow: 8 rad/s²); the structured allowance is as small as the torque on the bus
allows, and both are bounds, so the smaller one is. From a
joint's latest reading that changed (the *anchor*: position y, velocity in
``[w − h, w + h]``, h the velocity reading's tolerance) the check integrates, period by
period, the interval of velocities and displacements the joint can have reached::

    v_lo ← v_lo + (a_lo − b)·Δt,   d_lo ← d_lo + v_lo·Δt + ½ (a_lo − b)·Δt²   (hi alike)

with ``[a_lo, a_hi]`` the model's acceleration for every torque between the last two commands
(the drive's current loop moves the applied torque from the one to the other during the
period) and b its largest allowance over them, both evaluated at the believed state (the
readings: what b is measured against; the intervals of a joint frozen for long grow without
bound and stand for no state). A fresh
reading that still equals the anchor while ``[d_lo, d_hi]`` lies outside ``[−d, d]`` (d a few
position LSBs: the anchor's own rounding) cannot be true: the joint must have moved more than
d. With the model's
acceleration zero this is ``v0² > 2·b·d``, the rule it generalises; with the model, a
controller that pushes a joint whose reading froze (it sees no motion, so it pushes harder)
is caught however slowly the joint moved when the reading froze.

The anchor's velocity interval is the reading's ``[w − h, w + h]`` intersected with the
interval propagated from the previous anchor; when the two are disjoint the reading cannot be
what the joint did and the propagated interval is kept (a stuck encoder takes the velocity
estimate down in the very reply where the position last moved).

The second line, for an arm whose model is too uncertain to show a slow freeze, is the
**error-growth rule** (it looks at the reference): a reading frozen for ``min_ticks`` while
|q − q_d| grew by more than ``error_growth_rad`` above its smallest value since the freeze
(the reference moves away from the frozen reading) cannot be true either. Its baseline, the
smallest |e| since the first frozen tick, is kept with the intervals (:class:`JointReach`).

The check rests (and starts afresh) whenever the torque on the bus over the period is not a
torque command (disabled, braked or damped drives, and the tick that enables them), and when
the loop skipped periods (stalls are their own fault). A joint that stands still and reads
still under a torque the model says it cannot resist trips too: an external torque beyond
``M·b`` (a blocked joint, a wearer resisting) cannot be told from a frozen reading.
"""

import math
from typing import Final, NamedTuple

from exohil.arm_model import ArmCoefficients, coriolis_vector, gravity_vector, mass_matrix

Pair = tuple[float, float]


class JointReach(NamedTuple):
    """What the check knows about one joint since its reading last changed.

    Attributes:
        anchor_rad: The reading the displacements are measured from (NaN: not tracking).
        frozen_ticks: Fresh ticks since then whose reading equalled it.
        v_lo_rad_s, v_hi_rad_s: The joint's velocity interval at the next sample, rad/s.
        d_lo_rad, d_hi_rad: Its displacement interval from the anchor at the next sample, rad.
        frozen_error_rad: The smallest |q − q_d| over the frozen ticks (the error-growth
            rule's baseline; NaN: not frozen yet, or no reference).
    """

    anchor_rad: float = math.nan
    frozen_ticks: int = 0
    v_lo_rad_s: float = 0.0
    v_hi_rad_s: float = 0.0
    d_lo_rad: float = 0.0
    d_hi_rad: float = 0.0
    frozen_error_rad: float = math.nan


_IDLE = JointReach()


class ReachState(NamedTuple):
    """Both joints' reachable intervals and what went onto the bus.

    Attributes:
        joints: Per joint.
        torque_before_nm: The command before the latest (the current loop moves from it).
        commanding: The latest command goes out as torque commands (armed, stopping, holding).
        last_tick: The tick the state was last updated (None: never).
    """

    joints: tuple[JointReach, JointReach] = (_IDLE, _IDLE)
    torque_before_nm: Pair = (0.0, 0.0)
    commanding: bool = False
    last_tick: int | None = None


class Limits(NamedTuple):
    """The check's settings (from ``safety:``; see :class:`exohil.safety.SafetyParams`).

    Attributes:
        acceleration_error_rad_s2: B per joint, rad/s²: the constant allowance (and the
            structured one's cap).
        velocity_tolerance_rad_s: h, rad/s.
        stop_distance_rad: d, rad.
        min_ticks: A reading must have been frozen for at least this many fresh ticks.
        error_growth_rad: The error-growth rule's bound, rad (inf: the rule is off).
        mass_error: ε, the structured allowance's share of |M⁻¹τ| (dimensionless).
        torque_error_nm: T per joint, N·m: friction and disturbance torques the model lacks,
            allowed through |M⁻¹|.
        margin_rad_s2: b0 per joint, rad/s²: the structured allowance's constant part.
            With ε, T and b0 all 0 (the default) the allowance is B alone.
    """

    acceleration_error_rad_s2: Pair
    velocity_tolerance_rad_s: float
    stop_distance_rad: float
    min_ticks: int
    error_growth_rad: float = math.inf
    mass_error: float = 0.0
    torque_error_nm: Pair = (0.0, 0.0)
    margin_rad_s2: Pair = (0.0, 0.0)


class Finding(NamedTuple):
    """One joint (1-based) whose frozen reading cannot be true, and the evidence."""

    joint: int
    detail: str


def _inverse_mass(arm: ArmCoefficients, q2: float) -> tuple[float, float, float]:
    """M(q)⁻¹ as ``(i11, i12, i22)``, kg⁻¹·m⁻² (eq. 44)."""
    m11, m12, m22 = mass_matrix(arm, q2)
    det = m11 * m22 - m12 * m12
    return m22 / det, -m12 / det, m11 / det


def _box(inv: tuple[float, float, float], r: Pair, s: Pair) -> tuple[float, float, float, float]:
    """M⁻¹ over the box ``r ± s`` (N·m): its centre and half-width per joint, rad/s²."""
    i11, i12, i22 = inv
    return (
        i11 * r[0] + i12 * r[1],
        i12 * r[0] + i22 * r[1],
        abs(i11) * s[0] + abs(i12) * s[1],
        abs(i12) * s[0] + abs(i22) * s[1],
    )


def model_acceleration_range(
    arm: ArmCoefficients | None, q: Pair, w: Pair, torque_nm: Pair, torque_before_nm: Pair
) -> tuple[Pair, Pair]:
    """The nominal model's acceleration (eq. 42-44) for every torque between two commands.

    Args:
        arm: The nominal arm (None: no model, the acceleration is taken as zero).
        q, w: The state it is evaluated at, rad and rad/s.
        torque_nm, torque_before_nm: The latest command and the one before, N·m per joint.

    Returns:
        ``((lo1, hi1), (lo2, hi2))``, rad/s²: q̈ = M⁻¹(τ − C q̇ − G) over the box of torques
        between the two commands (exact: the map is affine in τ).

    Real-time: plain floats, one 2x2 inverse.
    """
    if arm is None:
        return (0.0, 0.0), (0.0, 0.0)
    h1, h2 = coriolis_vector(arm, q[1], w[0], w[1])
    g1, g2 = gravity_vector(arm, q[0], q[1])
    mid, half = _torque_box(torque_nm, torque_before_nm)
    a1, a2, spread1, spread2 = _box(
        _inverse_mass(arm, q[1]), (mid[0] - h1 - g1, mid[1] - h2 - g2), half
    )
    return (a1 - spread1, a1 + spread1), (a2 - spread2, a2 + spread2)


def allowance(
    lim: Limits, arm: ArmCoefficients | None, q: Pair, torque_nm: Pair, torque_before_nm: Pair
) -> Pair:
    """The acceleration error b_j the check allows, per joint (module docstring), rad/s².

    ``min(B_j, b0_j + ε·max |(M⁻¹τ)_j| + Σ_k |(M⁻¹)_jk|·T_k)``, the maximum over the box of
    torques between the two commands, M at the believed q (no model, or no structured terms:
    B).

    Real-time: plain floats, one 2x2 inverse.
    """
    if arm is None or not _structured(lim):
        return lim.acceleration_error_rad_s2
    mid, half = _torque_box(torque_nm, torque_before_nm)
    return _allowance(lim, _inverse_mass(arm, q[1]), mid, half)


_NONE: Final = (0.0, 0.0)


def _structured(lim: Limits) -> bool:
    """Whether structured terms are configured (else the allowance is the constant B)."""
    return lim.mass_error != 0.0 or lim.torque_error_nm != _NONE or lim.margin_rad_s2 != _NONE


def _allowance(lim: Limits, inv: tuple[float, float, float], mid: Pair, half: Pair) -> Pair:
    """:func:`allowance` from M⁻¹ and the torque box (centre, half-width)."""
    cap = lim.acceleration_error_rad_s2
    if not _structured(lim):
        return cap
    b0 = lim.margin_rad_s2
    eps = lim.mass_error
    t1, t2 = lim.torque_error_nm
    p1, p2, spread1, spread2 = _box(inv, mid, half)
    i11, i12, i22 = inv
    return (
        min(cap[0], b0[0] + eps * (abs(p1) + spread1) + abs(i11) * t1 + abs(i12) * t2),
        min(cap[1], b0[1] + eps * (abs(p2) + spread2) + abs(i12) * t1 + abs(i22) * t2),
    )


def acceleration_bounds(
    lim: Limits,
    arm: ArmCoefficients | None,
    q: Pair,
    w: Pair,
    torque_nm: Pair,
    torque_before_nm: Pair,
) -> tuple[Pair, Pair]:
    """The accelerations the check lets a joint have over the period, rad/s²: the model's range
    (:func:`model_acceleration_range`) widened by the allowance (:func:`allowance`).

    Real-time: plain floats, one 2x2 inverse.
    """
    if arm is None:
        b1, b2 = lim.acceleration_error_rad_s2
        return (-b1, b1), (-b2, b2)
    h1, h2 = coriolis_vector(arm, q[1], w[0], w[1])
    g1, g2 = gravity_vector(arm, q[0], q[1])
    mid, half = _torque_box(torque_nm, torque_before_nm)
    inv = _inverse_mass(arm, q[1])
    a1, a2, spread1, spread2 = _box(inv, (mid[0] - h1 - g1, mid[1] - h2 - g2), half)
    b1, b2 = _allowance(lim, inv, mid, half)
    return (a1 - spread1 - b1, a1 + spread1 + b1), (a2 - spread2 - b2, a2 + spread2 + b2)


def _torque_box(torque_nm: Pair, torque_before_nm: Pair) -> tuple[Pair, Pair]:
    """The box of torques between two commands: centre and half-width per joint, N·m."""
    return (
        (0.5 * (torque_nm[0] + torque_before_nm[0]), 0.5 * (torque_nm[1] + torque_before_nm[1])),
        (
            0.5 * abs(torque_nm[0] - torque_before_nm[0]),
            0.5 * abs(torque_nm[1] - torque_before_nm[1]),
        ),
    )


def _anchor(lim: Limits, js: JointReach, q: float, w: float) -> JointReach:
    """Start afresh from a changed reading: its velocity, narrowed by the propagated one."""
    h = lim.velocity_tolerance_rad_s
    lo, hi = w - h, w + h
    if not math.isnan(js.anchor_rad):
        if lo <= js.v_hi_rad_s and js.v_lo_rad_s <= hi:
            lo, hi = max(lo, js.v_lo_rad_s), min(hi, js.v_hi_rad_s)
        else:  # the velocity reading cannot be what the joint did
            lo, hi = js.v_lo_rad_s, js.v_hi_rad_s
    return JointReach(q, 0, lo, hi, 0.0, 0.0)


def _allowance_text(lim: Limits, j: int) -> str:
    """The allowance's terms for a trip's detail."""
    cap = f"{lim.acceleration_error_rad_s2[j]} rad/s²"
    if not _structured(lim):
        return cap
    return (
        f"min({cap}, {lim.margin_rad_s2[j]} rad/s² + {lim.mass_error}·|M⁻¹τ| + "
        f"|M⁻¹|·{list(lim.torque_error_nm)} N·m)"
    )


def _frozen(
    lim: Limits, js: JointReach, j: int, q: float, ref: Pair | None
) -> tuple[JointReach, Finding | None]:
    """One more fresh tick with the reading at the anchor: the model rule, else the
    error-growth rule (on the ticks frozen before this one), and the growth baseline."""
    d = lim.stop_distance_rad
    finding = None
    if js.frozen_ticks + 1 >= lim.min_ticks and (js.d_lo_rad > d or js.d_hi_rad < -d):
        finding = Finding(
            j + 1,
            f"position frozen {js.frozen_ticks + 1} ticks at {q:.4f} rad, but the nominal model "
            f"(±{_allowance_text(lim, j)}) puts the joint "
            f"[{js.d_lo_rad:+.4f}, {js.d_hi_rad:+.4f}] rad from there, moving at "
            f"[{js.v_lo_rad_s:+.3f}, {js.v_hi_rad_s:+.3f}] rad/s (|d| ≤ {d} rad expected)",
        )
    error = math.nan if ref is None else abs(q - ref[j])
    growth = error - js.frozen_error_rad
    if finding is None and js.frozen_ticks >= lim.min_ticks and growth > lim.error_growth_rad:
        finding = Finding(
            j + 1,
            f"position frozen {js.frozen_ticks} ticks while |e| grew {growth:.4f} rad "
            f"(> {lim.error_growth_rad} rad)",
        )
    # No reference, no baseline (the rule starts afresh when one returns).
    keep = not (math.isnan(js.frozen_error_rad) or math.isnan(error))
    baseline = min(js.frozen_error_rad, error) if keep else error
    return js._replace(frozen_ticks=js.frozen_ticks + 1, frozen_error_rad=baseline), finding


def _propagate(js: JointReach, a_lo: float, a_hi: float, dt_s: float) -> JointReach:
    """The intervals one period on, under accelerations in [a_lo, a_hi]."""
    half = 0.5 * dt_s * dt_s
    return js._replace(
        v_lo_rad_s=js.v_lo_rad_s + a_lo * dt_s,
        v_hi_rad_s=js.v_hi_rad_s + a_hi * dt_s,
        d_lo_rad=js.d_lo_rad + js.v_lo_rad_s * dt_s + a_lo * half,
        d_hi_rad=js.d_hi_rad + js.v_hi_rad_s * dt_s + a_hi * half,
    )


def check(
    lim: Limits,
    s: ReachState,
    arm: ArmCoefficients | None,
    tick: int,
    dt_s: float,
    fresh: tuple[bool, bool],
    position_rad: Pair,
    velocity_rad_s: Pair,
    torque_nm: Pair,
    reference_position_rad: Pair | None = None,
) -> tuple[ReachState, tuple[Finding, ...]]:
    """Check this tick's readings against the reachable intervals, then propagate them over
    the period the latest command is on the bus.

    Args:
        lim: The settings.
        s: The state after the previous tick (:func:`commanded` noted what it sent).
        arm: The controller's nominal arm (None: the model's acceleration is taken as zero).
        tick: Tick index.
        dt_s: Control period, s.
        fresh: Per joint, whether this tick's sample is fresh.
        position_rad, velocity_rad_s: The samples.
        torque_nm: The latest command (decided in the previous tick, on the bus now), N·m.
        reference_position_rad: q_d for the error-growth rule (None: the controller follows
            no reference, and the rule rests).

    Returns:
        The new state (the caller then notes what goes out with :func:`commanded`) and the
        findings.

    Real-time: plain floats, a few small tuples per tick.
    """
    skipped = s.last_tick is not None and tick - s.last_tick > 1
    if not s.commanding or skipped:
        return s._replace(joints=(_IDLE, _IDLE), last_tick=tick), ()
    findings: list[Finding] = []
    joints = [s.joints[0], s.joints[1]]
    for j in range(2):
        js = joints[j]
        q, w = position_rad[j], velocity_rad_s[j]
        if not (fresh[j] and math.isfinite(q) and math.isfinite(w)):
            continue  # no new evidence: the intervals go on growing
        if q != js.anchor_rad:
            joints[j] = _anchor(lim, js, q, w)
            continue
        joints[j], finding = _frozen(lim, js, j, q, reference_position_rad)
        if finding is not None:
            findings.append(finding)
    believed = (*position_rad, *velocity_rad_s, *torque_nm, *s.torque_before_nm)
    if all(map(math.isfinite, believed)):
        bounds = acceleration_bounds(
            lim, arm, position_rad, velocity_rad_s, torque_nm, s.torque_before_nm
        )
        for j in range(2):
            if not math.isnan(joints[j].anchor_rad):
                joints[j] = _propagate(joints[j], *bounds[j], dt_s)
    else:  # non-finite state or torque: the non-finite check reports it; start afresh
        joints = [_IDLE, _IDLE]
    return s._replace(joints=(joints[0], joints[1]), last_tick=tick), tuple(findings)


def commanded(s: ReachState, torque_on_bus_nm: Pair, commanding: bool) -> ReachState:
    """Note, after this tick's check, the command on the bus now (the one before the next
    tick's latest) and whether the command decided this tick goes out as torque commands."""
    return s._replace(torque_before_nm=torque_on_bus_nm, commanding=commanding)
