"""Reference trajectories: analytic derivatives, boundary conditions and bounds."""

import math

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from exohil.references import (
    ApproachReference,
    MinJerkParams,
    MinJerkReference,
    PaperReference,
    PaperReferenceParams,
    PeriodicParams,
    PeriodicReference,
    Reference,
    ReferenceParams,
    Waypoint,
    build_reference,
    min_jerk_duration_s,
)

START_RAD = (0.8, 0.9)
WAYPOINTS = (
    Waypoint((0.6, 1.2), 2.0, 1.0),
    Waypoint((0.2, 0.5), 1.5, 0.0),
    Waypoint((1.0, 0.3), 0.8, 0.5),
)
H = 1e-6


def _min_jerk(repeat: bool) -> MinJerkReference:
    return MinJerkReference(MinJerkParams(WAYPOINTS, repeat=repeat), START_RAD)


def _boundaries(ref: MinJerkReference, cycles: int) -> list[float]:
    """Every move start/end and hold end over ``cycles`` passes."""
    times, t = [], 0.0
    for _ in range(cycles):
        for w in WAYPOINTS:
            times += [t, t + w.move_s]
            t += w.move_s + w.hold_s
    return [*times, t]


REFERENCES: dict[str, tuple[Reference, float]] = {
    "paper": (PaperReference(PaperReferenceParams()), 10.0),
    "min_jerk": (_min_jerk(False), 10.0),
    "min_jerk_repeat": (_min_jerk(True), 3 * _min_jerk(True).cycle_s + 1.0),
    "periodic": (PeriodicReference(PeriodicParams()), 10.0),
}


def _sample_times(name: str, t_end: float) -> list[float]:
    times = list(np.linspace(2 * H, t_end, 1999))
    ref = REFERENCES[name][0]
    if isinstance(ref, MinJerkReference):
        times += [t for t in _boundaries(ref, 4) if 2 * H <= t <= t_end]
    return [float(t) for t in times]


@pytest.mark.parametrize("name", sorted(REFERENCES))
def test_velocity_and_acceleration_are_derivatives_of_position(name: str) -> None:
    """q̇_d and q̈_d equal central differences of q_d and q̇_d at many times, including every
    segment boundary of the minimum-jerk moves and the wrap of a repeating one."""
    ref, t_end = REFERENCES[name]
    for t in _sample_times(name, t_end):
        lo, mid, hi = ref.sample(t - H), ref.sample(t), ref.sample(t + H)
        for j in range(2):
            dq = (hi[j] - lo[j]) / (2 * H)
            dv = (hi[2 + j] - lo[2 + j]) / (2 * H)
            assert mid[2 + j] == pytest.approx(dq, abs=1e-6), f"q̇ joint {j + 1} at t={t}"
            assert mid[4 + j] == pytest.approx(dv, abs=1e-4), f"q̈ joint {j + 1} at t={t}"


def test_paper_reference_matches_section5() -> None:
    """q_di = A_i − (7/5) e^{−t} + (7/20) e^{−4t}, A = (1.25, 1.4), starting at rest."""
    ref = PaperReference(PaperReferenceParams())
    for t in (0.0, 0.3, 1.0, 2.5, 10.0):
        s = ref.sample(t)
        common = -7 / 5 * math.exp(-t) + 7 / 20 * math.exp(-4 * t)
        assert (s.q1_rad, s.q2_rad) == pytest.approx((1.25 + common, 1.4 + common), rel=1e-12)
    s0 = ref.sample(0.0)
    assert (s0.q1_rad, s0.q2_rad) == pytest.approx((0.2, 0.35))
    assert (s0.v1_rad_s, s0.v2_rad_s) == pytest.approx((0.0, 0.0), abs=1e-15)


@pytest.mark.parametrize("repeat", [False, True])
def test_min_jerk_starts_at_rest_and_reaches_each_waypoint_at_rest(repeat: bool) -> None:
    """t = 0: start pose at rest; the end of each move: exactly the waypoint, at rest; during a
    hold the pose is constant."""
    ref = _min_jerk(repeat)
    assert ref.sample(0.0) == pytest.approx((*START_RAD, 0.0, 0.0, 0.0, 0.0))
    t = 0.0
    for w in WAYPOINTS:
        t += w.move_s
        for tt in (t, t + 0.5 * w.hold_s):
            assert ref.sample(tt) == pytest.approx((*w.pose_rad, 0.0, 0.0, 0.0, 0.0), abs=1e-12)
        t += w.hold_s


def test_min_jerk_holds_the_last_pose_forever_without_repeat() -> None:
    """After the last waypoint the reference stays there, at rest."""
    ref = _min_jerk(False)
    last = WAYPOINTS[-1].pose_rad
    for t in (ref.cycle_s, ref.cycle_s + 1.0, 1e4):
        assert ref.sample(t) == pytest.approx((*last, 0.0, 0.0, 0.0, 0.0))


def test_min_jerk_repeat_returns_to_the_first_waypoint_each_pass() -> None:
    """With ``repeat``, every later pass moves from the last pose back through the waypoints,
    reaching each one at the same offset into the pass."""
    ref = _min_jerk(True)
    cycle = ref.cycle_s
    for k in (1, 2, 5):
        t = k * cycle
        for w in WAYPOINTS:
            t += w.move_s
            assert ref.sample(t) == pytest.approx((*w.pose_rad, 0, 0, 0, 0), abs=1e-9)
            t += w.hold_s
    # halfway through the first move of pass 2 it is between the last and the first pose
    mid = ref.sample(cycle + 0.5 * WAYPOINTS[0].move_s)
    expected = [0.5 * (WAYPOINTS[-1].pose_rad[j] + WAYPOINTS[0].pose_rad[j]) for j in range(2)]
    assert (mid.q1_rad, mid.q2_rad) == pytest.approx(expected)


def test_min_jerk_is_the_quintic_profile() -> None:
    """Midway through a move the minimum-jerk profile is at half distance with peak speed
    (15/8)·Δq/T and zero acceleration."""
    ref = _min_jerk(False)
    w = WAYPOINTS[0]
    s = ref.sample(0.5 * w.move_s)
    for j in range(2):
        d = w.pose_rad[j] - START_RAD[j]
        assert s[j] == pytest.approx(START_RAD[j] + 0.5 * d)
        assert s[2 + j] == pytest.approx(15 / 8 * d / w.move_s)
        assert s[4 + j] == pytest.approx(0.0, abs=1e-12)


@given(
    t=st.floats(0.0, 1e4),
    lo1=st.floats(-2.0, 2.0),
    lo2=st.floats(-2.0, 2.0),
    span1=st.floats(0.0, 2.0),
    span2=st.floats(0.0, 2.0),
    period=st.floats(0.2, 20.0),
)
def test_periodic_stays_within_its_bounds(
    t: float, lo1: float, lo2: float, span1: float, span2: float, period: float
) -> None:
    """The flexion/extension reference never leaves [lower, upper]."""
    p = PeriodicParams((lo1, lo2), (lo1 + span1, lo2 + span2), period)
    s = PeriodicReference(p).sample(t)
    eps = 1e-12
    assert p.lower_rad[0] - eps <= s.q1_rad <= p.upper_rad[0] + eps
    assert p.lower_rad[1] - eps <= s.q2_rad <= p.upper_rad[1] + eps


def test_periodic_starts_at_rest_at_lower_and_peaks_at_upper_midperiod() -> None:
    """q(0) = lower with q̇ = 0; q(period/2) = upper with q̇ = 0; period-periodic."""
    p = PeriodicParams((0.2, 0.4), (0.8, 1.4), 4.0)
    ref = PeriodicReference(p)
    s0 = ref.sample(0.0)
    assert (s0.q1_rad, s0.q2_rad, s0.v1_rad_s, s0.v2_rad_s) == pytest.approx((0.2, 0.4, 0, 0))
    s_half = ref.sample(2.0)
    assert (s_half.q1_rad, s_half.q2_rad) == pytest.approx((0.8, 1.4))
    assert (s_half.v1_rad_s, s_half.v2_rad_s) == pytest.approx((0.0, 0.0), abs=1e-12)
    assert ref.sample(13.7) == pytest.approx(ref.sample(13.7 - 4.0 * 3), abs=1e-9)


def test_build_reference_follows_kind() -> None:
    """``reference.kind`` selects the trajectory; min_jerk starts where the arm starts."""
    start = (0.1, 0.2)
    assert isinstance(build_reference(ReferenceParams(kind="paper"), start), PaperReference)
    assert isinstance(build_reference(ReferenceParams(kind="periodic"), start), PeriodicReference)
    mj = build_reference(ReferenceParams(kind="min_jerk"), start)
    assert isinstance(mj, MinJerkReference)
    assert mj.sample(0.0)[:2] == pytest.approx(start)


# -- the approach on arm ----------------------------------------------------------------------


@given(
    start=st.tuples(st.floats(-2.0, 2.5), st.floats(-2.0, 2.5)),
    min_s=st.sampled_from([0.0, 0.5, 2.0]),
    velocity=st.floats(0.1, 5.0),
    acceleration=st.floats(0.5, 50.0),
)
def test_the_bounded_approach_starts_at_the_pose_and_keeps_its_bounds(
    start: tuple[float, float], min_s: float, velocity: float, acceleration: float
) -> None:
    """From any measured pose: q_d(0) is that pose at rest (no jump), q_d(T) the reference's
    start, T ≥ min_s, and no joint's approach is faster than the velocity bound or accelerates
    harder than the acceleration bound (sampled at 2001 points)."""
    target = PaperReference(PaperReferenceParams())
    ref = ApproachReference.bounded(target, start, min_s, velocity, acceleration)
    t_end = ref.approach_s
    assert t_end >= min_s
    first = ref.sample(0.0)
    assert (first.q1_rad, first.q2_rad) == pytest.approx(start, abs=1e-12)
    assert (first.v1_rad_s, first.v2_rad_s) == (0.0, 0.0)
    goal = target.sample(0.0)
    end = ref.sample(t_end)
    assert (end.q1_rad, end.q2_rad) == (goal.q1_rad, goal.q2_rad)
    if t_end == 0.0:
        return
    samples = [ref.sample(t_end * i / 2000) for i in range(2001)]
    assert max(max(abs(r.v1_rad_s), abs(r.v2_rad_s)) for r in samples) <= velocity * (1 + 1e-9)
    assert max(max(abs(r.a1_rad_s2), abs(r.a2_rad_s2)) for r in samples[:-1]) <= acceleration * (
        1 + 1e-6
    )


def test_min_jerk_duration_is_the_tighter_of_the_two_bounds() -> None:
    """0.6 rad at 0.5 rad/s needs 1.875·0.6/0.5 = 2.25 s (the acceleration bound, 2 rad/s²,
    only √(5.7735·0.6/2) = 1.32 s); at 5 rad/s and 2 rad/s² the acceleration sets it; no
    distance, no time."""
    assert min_jerk_duration_s(0.6, 0.5, 2.0) == pytest.approx(2.25)
    assert min_jerk_duration_s(-0.6, 5.0, 2.0) == pytest.approx(math.sqrt(10 * math.sqrt(3) * 0.1))
    assert min_jerk_duration_s(0.0, 0.5, 2.0) == 0.0


def test_an_arm_at_the_start_gets_the_target_at_once() -> None:
    """Measured pose = the reference's start and no minimum: no approach, the target itself."""
    target = PaperReference(PaperReferenceParams())
    goal = target.sample(0.0)
    ref = ApproachReference.bounded(target, (goal.q1_rad, goal.q2_rad), 0.0, 0.5, 2.0)
    assert ref.approach_s == 0.0
    assert ref.sample(0.3) == target.sample(0.3)
