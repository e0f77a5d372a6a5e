"""Feedback plausibility (``exohil.plausibility``) through the supervisor, at its boundaries.

Position against reported velocity (a two-sided CUSUM of Δq − ∫v dt beyond a drift allowance)
and commanded against reported torque, with dyadic numbers so the boundary arithmetic is
exact.
"""

import math

from exohil.plausibility import JointPlausibility, Limits, PlausibilityState, check, commanded
from exohil.safety import FaultKind, SafetyParams, SupervisorState, TickInput, supervise

DT_S = 2.0**-10
B = 2.0**-6  # feedback_mismatch_rad
H = 2.0**-5  # feedback_velocity_tolerance_rad_s
LIM = Limits(
    mismatch_rad=B,
    velocity_tolerance_rad_s=H,
    torque_mismatch_nm=2.0,
    torque_mismatch_s=16 * DT_S,
    max_gap_s=6 * DT_S,
)


def _run(samples: list[tuple[float, float]], fresh: bool = True) -> list[tuple[str, ...]]:
    """Feed joint 1 the (position, velocity) samples, one per tick; the findings per tick."""
    state = PlausibilityState()
    out = []
    for k, (q, v) in enumerate(samples):
        state, found = check(LIM, state, k, DT_S, (fresh, True), (q, 0.0), (v, 0.0), (None, None))
        out.append(tuple(f.check for f in found))
    return out


def test_a_still_joint_reading_still_never_trips() -> None:
    """100 000 ticks (~100 s) of a still joint whose velocity reads +12.2 mrad/s (a still MIT
    joint: half the 24.4 mrad/s LSB) against a 0.02 rad/s tolerance: no finding."""
    lim = LIM._replace(mismatch_rad=0.01, velocity_tolerance_rad_s=0.02)
    state = PlausibilityState()
    v = 0.012210012210012167
    for k in range(100_000):
        state, found = check(lim, state, k, 0.001, (True, True), (1.0, -1.0), (v, -v), (0.0, 0.0))
        assert found == ()


def test_a_position_step_trips_only_beyond_the_bound() -> None:
    """With the velocity reading 0, a step of exactly B + H·dt leaves the CUSUM at B: no trip;
    one ulp more trips (feedback_implausible)."""
    edge = B + H * DT_S
    assert _run([(0.0, 0.0), (edge, 0.0)]) == [(), ()]
    assert _run([(0.0, 0.0), (math.nextafter(edge, 1.0), 0.0)]) == [(), ("motion",)]


def test_a_creep_of_small_steps_adds_up() -> None:
    """Steps of B/4 per tick with the velocity reading 0: the CUSUM grows by B/4 − H·dt per tick
    and trips at the fifth step (4·(B/4 − H·dt) < B < 5·(B/4 − H·dt))."""
    samples = [(k * B / 4, 0.0) for k in range(8)]
    found = _run(samples)
    assert found[:5] == [()] * 5 and found[5] == ("motion",)


def test_a_frozen_position_with_a_live_velocity_trips() -> None:
    """The position stands while the velocity reads 1 rad/s: ∫(v − H) dt passes B after
    ceil(B / ((1 − H)·dt)) ticks, not before."""
    ticks = math.ceil(B / ((1.0 - H) * DT_S))
    found = _run([(0.0, 1.0)] * (ticks + 2))
    assert found.index(("motion",)) == ticks


def test_the_velocity_tolerance_hides_a_creep_slower_than_it() -> None:
    """A creep at exactly H rad/s with the velocity reading 0 never trips (the documented
    limit: slower than the tolerance cannot be told from quantisation)."""
    assert all(f == () for f in _run([(k * H * DT_S, 0.0) for k in range(5000)]))


def test_stale_samples_do_not_count_and_a_long_gap_restarts() -> None:
    """Samples not fresh are skipped; a gap of more than max_gap_s between fresh samples
    restarts the sum (stale feedback is its own fault), one within it is integrated."""
    state = PlausibilityState()
    state, _ = check(LIM, state, 0, DT_S, (True, True), (0.0, 0.0), (0.0, 0.0), (None, None))
    for k in range(1, 7):  # stale: the carried-over sample does not count
        state, found = check(
            LIM, state, k, DT_S, (False, True), (1.0, 0.0), (0.0, 0.0), (None, None)
        )
        assert found == ()
    state, found = check(LIM, state, 7, DT_S, (True, True), (1.0, 0.0), (0.0, 0.0), (None, None))
    assert found == ()  # 7 ticks since the last fresh sample: restarted
    for k in range(8, 13):  # stale again, the loop still ticking
        state, _ = check(LIM, state, k, DT_S, (False, True), (2.0, 0.0), (0.0, 0.0), (None, None))
    state, found = check(LIM, state, 13, DT_S, (True, True), (2.0, 0.0), (0.0, 0.0), (None, None))
    assert [f.check for f in found] == ["motion"]  # 6 ticks: integrated, a 1 rad step


def test_periods_the_loop_skipped_are_integrated_over_their_time() -> None:
    """Missed periods (the tick index jumps by 3): the plant moved for their elapsed time (the
    in-process emulator advances by the loop's time), so the step across the skip is judged
    against the velocity integrated over 3 periods: the motion the velocity reports passes,
    a 1 rad step the velocity does not report is caught at once (no fresh start hides it)."""
    state = PlausibilityState()
    state, _ = check(LIM, state, 0, DT_S, (True, True), (0.0, 0.0), (0.0, 0.0), (None, None))
    moving = (0.5 * (0.0 + 1.0) * 3 * DT_S, 0.0)  # trapezoid of 0 → 1 rad/s over 3 periods
    _, found = check(LIM, state, 3, DT_S, (True, True), moving, (1.0, 0.0), (None, None))
    assert found == ()
    _, found = check(LIM, state, 3, DT_S, (True, True), (1.0, 0.0), (0.0, 0.0), (None, None))
    assert [f.check for f in found] == ["motion"]


def _torque_run(reported: float, ticks: int, torque: float = 10.0) -> list[tuple[str, ...]]:
    state = PlausibilityState()
    out = []
    for k in range(ticks):
        state, found = check(
            LIM, state, k, DT_S, (True, True), (0.0, 0.0), (0.0, 0.0), (reported, torque)
        )
        out.append(tuple(f.check for f in found))
        state = commanded(state, (torque, torque), True)
    return out


def test_torque_not_applied_trips_after_the_time_not_before() -> None:
    """Commanded 10 N·m, reported 0: checked once two commands went out (tick 2 on); off for
    exactly torque_mismatch_s (16 ticks: ticks 2..17) is tolerated, the 17th tick trips."""
    found = _torque_run(0.0, 20)
    assert found[:18] == [()] * 18
    assert found[18] == ("torque",)


def test_torque_within_the_band_of_the_last_two_commands_is_applied() -> None:
    """The reply may reflect either of the last two commands: a reported torque between them,
    or within torque_mismatch_nm of that interval, is fine; just beyond is not."""
    state = PlausibilityState()
    state = commanded(commanded(state, (0.0, 0.0), True), (10.0, 0.0), True)
    inside = JointPlausibility(tick=0)
    for reported, off in (
        (5.0, False),
        (12.0, False),
        (-2.0, False),
        (math.nextafter(12.0, 13), True),
    ):
        s = state._replace(joints=(inside, inside))
        s, _ = check(LIM, s, 1, DT_S, (True, True), (0.0, 0.0), (0.0, 0.0), (reported, 0.0))
        assert (s.joints[0].torque_off_since_tick is not None) is off, reported


def test_torque_is_not_checked_unless_both_last_commands_were_torque() -> None:
    """Disabled drives (not commanding) report 0 while the supervisor's torque is anything."""
    state = PlausibilityState()
    for k in range(100):
        state, found = check(LIM, state, k, DT_S, (True, True), (0.0, 0.0), (0.0, 0.0), (0.0, 0.0))
        assert found == ()
        state = commanded(state, (10.0, 10.0), k % 2 == 0)


def test_supervise_reports_the_kinds_and_zeroes_the_torque() -> None:
    """Through supervise: a 0.1 rad step without velocity is FEEDBACK_IMPLAUSIBLE on that joint
    (the jump check's bound is larger here) and the torque is zero."""
    p = SafetyParams(jump_margin=100.0)
    tick = TickInput(
        tick=1,
        dt_s=0.001,
        position_rad=(0.5, 0.5),
        velocity_rad_s=(0.0, 0.0),
        feedback_age_s=(0.0, 0.0),
        drive_fault_codes=(0, 0),
        drive_enabled=(None, None),
        expect_enabled=False,
        reference_position_rad=None,
        torque_request_nm=(0.0, 0.0),
        surface=(0.0, 0.0),
        d_hat=None,
        overrun_s=0.0,
        malformed_frames=0,
        bus_errors=0,
    )
    _, state = supervise(p, SupervisorState(), tick)
    decision, _ = supervise(p, state, tick._replace(tick=2, position_rad=(0.6, 0.5)))
    assert [(t.kind, t.joint) for t in decision.trips] == [(FaultKind.FEEDBACK_IMPLAUSIBLE, 1)]
    assert decision.torque_nm == (0.0, 0.0)
