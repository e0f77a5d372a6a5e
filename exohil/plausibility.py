"""Feedback plausibility: does each drive's reply agree with itself and with the command?

Pure (time is the tick index times the period, passed in); the safety supervisor
(:mod:`exohil.safety`) calls :func:`check` every tick, in every mode, independent of the
reference. Two checks per joint:

* **Position against velocity** (:attr:`~exohil.safety.FaultKind.FEEDBACK_IMPLAUSIBLE`): between
  two fresh samples the position must change by what the reported velocity integrates to
  (trapezoid rule), Δq = ∫v dt. The mismatch is summed as a two-sided CUSUM with a drift
  allowance of ``feedback_velocity_tolerance_rad_s`` per second (the velocity reading's
  quantisation: half an LSB, 12.2 mrad/s for the AK presets' 12-bit field over ±50 rad/s;
  a still MIT joint reads +12.2 mrad/s):
  ``up_k = max(0, up_{k-1} + δ_k − h·Δt)``, ``down_k = max(0, down_{k-1} − δ_k − h·Δt)`` with
  ``δ_k = Δq_k − ½(v_{k-1} + v_k)·Δt``. ``up`` is the largest ``(Δq − ∫v dt) − h·T`` over every
  window ending now, in O(1) state; above ``feedback_mismatch_rad`` is a fault. The healthy
  mismatch telescopes to the end points (position LSB, 0.38 mrad for the 16-bit field over
  ±12.5 rad; the velocity estimate's lag, about τ·Δv with τ ≈ 0.5 ms), so a joint that is
  still and reads still, or moves and reads its motion, never trips. A position that moves
  while the velocity says not (stepping, creeping, slipping encoders) or stands still while
  the velocity says it moves (a frozen position with a live velocity) is caught once the
  hidden motion exceeds the bound; a creep slower than the allowance cannot be told from
  quantisation. A gap of more than ``stale_feedback_s`` + one period between fresh samples
  restarts the sum (stale feedback is its own fault; a loop stall longer than that too). A
  shorter gap, periods the loop skipped included, is integrated over its elapsed time (tick
  indices are absolute: ``t0 + k·period``), which is also the time the in-process emulator
  advanced across it (``exohil.daemon.loop``: plant time is loop time).
* **Commanded against reported torque** (:attr:`~exohil.safety.FaultKind.TORQUE_NOT_APPLIED`):
  while the drives are expected to apply torque, the reported torque must lie within
  ``torque_mismatch_nm`` of the torques commanded in the last two ticks (the reply reflects
  the previous command or the one before it, depending on when the drive samples); outside
  for longer than ``torque_mismatch_s`` is a fault. This confirms MIT motor mode from the
  replies (a drive out of motor mode, faulted or braked applies and reports ~0 N·m) from
  the first armed ticks on, and watches it while armed. It cannot see a drive that ignores a
  command within ``torque_mismatch_nm`` of zero.
"""

import math
from typing import NamedTuple


class JointPlausibility(NamedTuple):
    """What the checks remember about one joint.

    Attributes:
        tick: Tick of the last fresh sample (None: none yet).
        position_rad: Its position.
        velocity_rad_s: Its velocity.
        up_rad: CUSUM of Δq − ∫v dt above the allowance (position ahead of the velocity).
        down_rad: CUSUM of ∫v dt − Δq above the allowance (position behind the velocity).
        torque_off_since_tick: First tick of the current stretch with the reported torque
            outside the commanded band (None: inside, or not checked).
    """

    tick: int | None = None
    position_rad: float = 0.0
    velocity_rad_s: float = 0.0
    up_rad: float = 0.0
    down_rad: float = 0.0
    torque_off_since_tick: int | None = None


class PlausibilityState(NamedTuple):
    """Both joints' plausibility state and the torques commanded in the last two ticks (N·m)."""

    joints: tuple[JointPlausibility, JointPlausibility] = (
        JointPlausibility(),
        JointPlausibility(),
    )
    commanded_nm: tuple[float, float] = (0.0, 0.0)
    commanded_before_nm: tuple[float, float] = (0.0, 0.0)
    commanding: bool = False
    commanding_before: bool = False


class Finding(NamedTuple):
    """One joint's implausibility: which check (``"motion"`` or ``"torque"``) and evidence."""

    joint: int
    check: str
    detail: str


class Limits(NamedTuple):
    """The checks' settings (from ``safety:``; see :class:`exohil.safety.SafetyParams`)."""

    mismatch_rad: float
    velocity_tolerance_rad_s: float
    torque_mismatch_nm: float
    torque_mismatch_s: float
    max_gap_s: float


def _motion(
    lim: Limits, s: JointPlausibility, tick: int, dt_s: float, q: float, v: float
) -> tuple[JointPlausibility, str | None]:
    """Fold one fresh sample into the CUSUM; the evidence if it went above the bound."""
    gap_s = 0.0 if s.tick is None else (tick - s.tick) * dt_s
    if s.tick is None or gap_s > lim.max_gap_s + 1e-9 or tick <= s.tick:
        return s._replace(
            tick=tick, position_rad=q, velocity_rad_s=v, up_rad=0.0, down_rad=0.0
        ), None
    delta = (q - s.position_rad) - 0.5 * (s.velocity_rad_s + v) * gap_s
    allowance = lim.velocity_tolerance_rad_s * gap_s
    up = max(0.0, s.up_rad + delta - allowance)
    down = max(0.0, s.down_rad - delta - allowance)
    found = None
    if up > lim.mismatch_rad or down > lim.mismatch_rad:
        ahead = "ahead of" if up > down else "behind"
        found = (
            f"position {max(up, down):.4f} rad {ahead} what its velocity integrates to "
            f"(|Δq − ∫v dt| beyond {lim.mismatch_rad} rad + "
            f"{lim.velocity_tolerance_rad_s} rad/s·T)"
        )
        up = down = 0.0  # latched: the next stretch is measured afresh
    return JointPlausibility(tick, q, v, up, down, s.torque_off_since_tick), found


def _torque(
    lim: Limits,
    s: JointPlausibility,
    tick: int,
    dt_s: float,
    reported_nm: float,
    band: tuple[float, float] | None,
) -> tuple[JointPlausibility, str | None]:
    """Reported torque against the band of the last two commands (None: not checked)."""
    if band is None:
        return s._replace(torque_off_since_tick=None), None
    lo, hi = band
    off = max(lo - reported_nm, reported_nm - hi, 0.0)
    if not off > lim.torque_mismatch_nm:  # also NaN: the non-finite check reports it
        return s._replace(torque_off_since_tick=None), None
    since = tick if s.torque_off_since_tick is None else s.torque_off_since_tick
    held_s = (tick - since + 1) * dt_s
    found = None
    if held_s > lim.torque_mismatch_s:
        found = (
            f"reports {reported_nm:.3f} N·m, commanded [{lo:.3f}, {hi:.3f}] N·m: off by "
            f"{off:.3f} N·m (> {lim.torque_mismatch_nm}) for {held_s:.3f} s "
            f"(> {lim.torque_mismatch_s} s)"
        )
    return s._replace(torque_off_since_tick=since), found


def check(
    lim: Limits,
    s: PlausibilityState,
    tick: int,
    dt_s: float,
    fresh: tuple[bool, bool],
    position_rad: tuple[float, float],
    velocity_rad_s: tuple[float, float],
    torque_reported_nm: tuple[float | None, float | None],
) -> tuple[PlausibilityState, tuple[Finding, ...]]:
    """Fold this tick's feedback into both joints' checks.

    Args:
        lim: The settings.
        s: The state after the previous tick.
        tick: Tick index.
        dt_s: Control period, s.
        fresh: Per joint, whether this tick's sample is fresh (only fresh samples count).
        position_rad, velocity_rad_s: The samples.
        torque_reported_nm: The torque each drive reports, N·m (None: it reports none). It is
            checked only when the drives were expected to apply the supervisor's torque in
            both of the last two ticks (:func:`commanded`); otherwise the torque check rests.

    Returns:
        The new state (the caller adds this tick's commanded torque with :func:`commanded`)
        and the findings.

    Real-time: plain floats, a few small tuples per tick.
    """
    findings: list[Finding] = []
    joints = list(s.joints)
    both = s.commanding and s.commanding_before
    for j in range(2):
        js = joints[j]
        q, v = position_rad[j], velocity_rad_s[j]
        if fresh[j] and math.isfinite(q) and math.isfinite(v):
            js, found = _motion(lim, js, tick, dt_s, q, v)
            if found is not None:
                findings.append(Finding(j + 1, "motion", found))
        reported = torque_reported_nm[j]
        band = None
        if both and fresh[j] and reported is not None:
            a, b = s.commanded_nm[j], s.commanded_before_nm[j]
            band = (min(a, b), max(a, b))
        js, found = _torque(lim, js, tick, dt_s, 0.0 if reported is None else reported, band)
        if found is not None:
            findings.append(Finding(j + 1, "torque", found))
        joints[j] = js
    state = s._replace(joints=(joints[0], joints[1]))
    return state, tuple(findings)


def commanded(
    s: PlausibilityState, torque_nm: tuple[float, float], commanding: bool
) -> PlausibilityState:
    """Note the torque decided this tick (sent at the start of the next one) and whether the
    drives are expected to apply it (armed or stopping)."""
    return s._replace(
        commanded_nm=torque_nm,
        commanded_before_nm=s.commanded_nm,
        commanding=commanding,
        commanding_before=s.commanding,
    )
