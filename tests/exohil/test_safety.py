"""The safety supervisor called directly: every check's trip, joint and threshold boundary,
torque shaping (soft limits, clamp, slew), purity, and the validation of its parameters.

The parameters below use powers of two (period 2⁻¹⁰ s, limits such as 8 rad/s and 1/64 rad)
so that every product the supervisor compares with is exact and the boundaries can be probed
bit for bit with ``math.nextafter``. Shoulder and elbow get different limits, so a check that
reads the wrong joint's limits fails.
"""

import dataclasses
import math
from typing import Any

import pytest
from hypothesis import given
from hypothesis import strategies as st

from exohil.arm_model import ArmParams, compile_arm, gravity_vector, mass_matrix
from exohil.daemon.timing import overrun
from exohil.errors import ConfigError
from exohil.reachable import JointReach, ReachState
from exohil.safety import (
    CHECKS,
    TIME_TOLERANCE_S,
    Decision,
    FaultKind,
    JointLimits,
    SafetyParams,
    SupervisorState,
    TickInput,
    stall_limit_s,
    supervise,
)
from exohil.thermal import ThermalLimits, torque_scale

DT_S = 2.0**-10

SHOULDER = JointLimits(
    position_hard_rad=(-2.0, 2.5),
    position_soft_rad=(-1.5, 2.0),
    soft_stiffness_nm_per_rad=64.0,
    velocity_max_rad_s=8.0,
    torque_max_nm=48.0,
    torque_slew_nm_per_s=16384.0,
)
ELBOW = JointLimits(
    position_hard_rad=(-0.5, 3.0),
    position_soft_rad=(0.0, 2.5),
    soft_stiffness_nm_per_rad=32.0,
    velocity_max_rad_s=4.0,
    torque_max_nm=24.0,
    torque_slew_nm_per_s=8192.0,
)
#: The time bounds of ``P`` in periods of DT_S (exact binary fractions of a second).
STALE_TICKS, STREAK_TICKS, STALL_TICKS, WINDOW_TICKS = 5, 3, 15, 100
P = SafetyParams(
    joints=(SHOULDER, ELBOW),
    stale_feedback_s=STALE_TICKS * DT_S,
    overrun_streak_s=STREAK_TICKS * DT_S,
    max_stall_s=STALL_TICKS * DT_S,
    malformed_per_window=5,
    malformed_window_s=WINDOW_TICKS * DT_S,
    bus_errors_allowed=2,
    stuck_encoder_ticks=10,
    stuck_error_growth_rad=2.0**-5,
    model_acceleration_error_rad_s2=(32.0, 16.0),
    stuck_stop_distance_rad=2.0**-6,
    feedback_velocity_tolerance_rad_s=2.0**-6,
    jump_margin=2.0,
    d_hat_max=1000.0,
    surface_max=10.0,
    fault_damping_nm_s_per_rad=1.0,
)

#: Every joint inside its soft limits, fresh feedback, healthy drives, a request the shaping
#: leaves alone (inside ±torque_max and within one slew step of the previous torque).
NOMINAL = TickInput(
    tick=1000,
    dt_s=DT_S,
    position_rad=(0.25, 1.25),
    velocity_rad_s=(0.5, -0.25),
    feedback_age_s=(0.0, 0.0),
    drive_fault_codes=(0, 0),
    drive_enabled=(True, True),
    expect_enabled=True,
    reference_position_rad=(0.3, 1.2),
    torque_request_nm=(5.0, -3.0),
    surface=(0.1, -0.2),
    d_hat=(2.0, 5.0, 9.0),
    overrun_s=0.0,
    malformed_frames=0,
    bus_errors=0,
    t_s=1000 * DT_S,
)
#: A state one tick after a healthy tick close to ``NOMINAL`` (the jump check is active).
NOMINAL_STATE = SupervisorState(
    last_torque_nm=(4.0, -2.0),
    last_position_rad=(0.249, 1.251),
    fresh_tick=(NOMINAL.tick - 1, NOMINAL.tick - 1),
)
#: A state with no previous position: the jump and stuck-encoder checks are inactive.
FRESH = SupervisorState()


def _tick(**overrides: Any) -> TickInput:
    """``NOMINAL`` with some fields replaced."""
    return NOMINAL._replace(**overrides)


def _with(pair: tuple[Any, ...], j: int, value: Any) -> tuple[Any, ...]:
    """``pair`` with element ``j`` replaced by ``value``."""
    return (*pair[:j], value, *pair[j + 1 :])


def _faults(d: Decision) -> set[tuple[FaultKind, int | None]]:
    return {(tr.kind, tr.joint) for tr in d.trips}


def _up(x: float) -> float:
    return math.nextafter(x, math.inf)


def _down(x: float) -> float:
    return math.nextafter(x, -math.inf)


def _step(lim: JointLimits, dt_s: float = DT_S) -> float:
    """The most the commanded torque may change in one tick."""
    return lim.torque_slew_nm_per_s * dt_s


def _allowed_jump(j: int, ticks: int = 1) -> float:
    """The largest position change the jump check accepts over ``ticks`` ticks."""
    return P.joints[j].velocity_max_rad_s * DT_S * P.jump_margin * ticks


# -- nominal ---------------------------------------------------------------------------------


def test_nominal_tick_passes_the_request_through() -> None:
    """All inside the limits, fresh feedback, no faults: no trip, the requested torque is
    commanded unchanged, nothing clamped or soft-limited."""
    decision, _ = supervise(P, NOMINAL_STATE, NOMINAL)
    assert decision == Decision(NOMINAL.torque_request_nm, (), (), ())


def test_nominal_tick_updates_the_state() -> None:
    """The returned state remembers this tick's torque, position and ages; the counters do not
    move."""
    _, state = supervise(P, NOMINAL_STATE, NOMINAL)
    assert state.last_torque_nm == NOMINAL.torque_request_nm
    assert state.last_position_rad == NOMINAL.position_rad
    assert state.fresh_tick == (NOMINAL.tick, NOMINAL.tick)
    assert all(js.frozen_ticks == 0 for js in state.reach.joints)
    assert state.malformed_events == ()
    assert (state.clamp_count, state.soft_limit_count) == (0, 0)


def test_default_params_accept_the_nominal_tick() -> None:
    """The shipped defaults are consistent with a healthy 1 kHz tick."""
    decision, _ = supervise(SafetyParams(), NOMINAL_STATE, _tick(dt_s=1e-3))
    assert decision.trips == ()
    assert decision.torque_nm == NOMINAL.torque_request_nm


# -- NON_FINITE ------------------------------------------------------------------------------

NON_FINITE_CASES = [
    ("position_rad", 0, 1),
    ("position_rad", 1, 2),
    ("velocity_rad_s", 0, 1),
    ("velocity_rad_s", 1, 2),
    ("torque_request_nm", 0, 1),
    ("torque_request_nm", 1, 2),
    ("surface", 0, 1),
    ("surface", 1, 2),
    ("d_hat", 0, None),
    ("d_hat", 1, None),
    ("d_hat", 2, None),
]


@pytest.mark.parametrize("value", [math.nan, math.inf, -math.inf], ids=["nan", "inf", "-inf"])
@pytest.mark.parametrize(
    ("field", "index", "joint"), NON_FINITE_CASES, ids=[f"{f}[{i}]" for f, i, _ in NON_FINITE_CASES]
)
def test_non_finite_input_trips_on_its_joint(
    field: str, index: int, joint: int | None, value: float
) -> None:
    """NaN or ±Inf in one feedback, controller-output or adaptive-state value raises exactly one
    NON_FINITE trip, on that joint (None for d̂, which is system-wide), and zeroes the torque."""
    tick = _tick(**{field: _with(getattr(NOMINAL, field), index, value)})
    decision, _ = supervise(P, NOMINAL_STATE, tick)
    non_finite = {f for f in _faults(decision) if f[0] is FaultKind.NON_FINITE}
    assert non_finite == {(FaultKind.NON_FINITE, joint)}
    assert decision.torque_nm == (0.0, 0.0)


@pytest.mark.parametrize("j", [0, 1], ids=["shoulder", "elbow"])
def test_non_finite_feedback_keeps_the_last_finite_reading(j: int) -> None:
    """A NaN position is not remembered: the state keeps the previous finite reading (both
    joints) for the jump and stuck checks of the next tick; a non-finite reading starts the
    stuck check's reachable intervals afresh."""
    position = _tick(position_rad=_with(NOMINAL.position_rad, j, math.nan))
    _, state = supervise(P, NOMINAL_STATE, position)
    assert state.last_position_rad == NOMINAL_STATE.last_position_rad
    velocity = _tick(velocity_rad_s=_with(NOMINAL.velocity_rad_s, j, -math.inf))
    tracking = NOMINAL_STATE._replace(reach=NOMINAL_STATE.reach._replace(commanding=True))
    _, state = supervise(P, tracking, velocity)
    assert math.isnan(state.reach.joints[j].anchor_rad)


def test_no_adaptive_state_is_not_a_fault() -> None:
    """d̂ = None (a controller without adaptation) is neither non-finite nor divergent."""
    decision, _ = supervise(P, NOMINAL_STATE, _tick(d_hat=None))
    assert decision.trips == ()


# -- POSITION_HARD_LIMIT, VELOCITY_LIMIT ------------------------------------------------------


@pytest.mark.parametrize("side", [0, 1], ids=["min", "max"])
@pytest.mark.parametrize("j", [0, 1], ids=["shoulder", "elbow"])
def test_position_hard_limit_boundary(j: int, side: int) -> None:
    """Exactly at a hard limit is allowed (lo <= q <= hi); one ulp beyond trips
    POSITION_HARD_LIMIT on that joint only."""
    bound = P.joints[j].position_hard_rad[side]
    at, _ = supervise(P, FRESH, _tick(position_rad=_with(NOMINAL.position_rad, j, bound)))
    assert at.trips == ()
    beyond_q = _up(bound) if side else _down(bound)
    beyond, _ = supervise(P, FRESH, _tick(position_rad=_with(NOMINAL.position_rad, j, beyond_q)))
    assert _faults(beyond) == {(FaultKind.POSITION_HARD_LIMIT, j + 1)}


@pytest.mark.parametrize("sign", [1.0, -1.0], ids=["positive", "negative"])
@pytest.mark.parametrize("j", [0, 1], ids=["shoulder", "elbow"])
def test_velocity_limit_boundary(j: int, sign: float) -> None:
    """|q̇| = velocity_max is allowed; one ulp above trips VELOCITY_LIMIT on that joint only,
    in either direction."""
    vmax = P.joints[j].velocity_max_rad_s
    at, _ = supervise(P, NOMINAL_STATE, _tick(velocity_rad_s=_with((0.0, 0.0), j, sign * vmax)))
    assert at.trips == ()
    above = _tick(velocity_rad_s=_with((0.0, 0.0), j, sign * _up(vmax)))
    decision, _ = supervise(P, NOMINAL_STATE, above)
    assert _faults(decision) == {(FaultKind.VELOCITY_LIMIT, j + 1)}


# -- STALE_FEEDBACK ---------------------------------------------------------------------------


@pytest.mark.parametrize("j", [0, 1], ids=["shoulder", "elbow"])
def test_stale_feedback_boundary(j: int) -> None:
    """Feedback exactly ``stale_feedback_s`` old is tolerated (also with the rounding of
    float tick times, ``TIME_TOLERANCE_S``); 1 µs older, or one period older, trips
    STALE_FEEDBACK on that joint only."""
    bound = P.stale_feedback_s
    for age in (bound, bound + TIME_TOLERANCE_S):
        at, _ = supervise(P, NOMINAL_STATE, _tick(feedback_age_s=_with((0.0, 0.0), j, age)))
        assert at.trips == ()
    for age in (bound + 1e-6, bound + DT_S):
        over = _tick(feedback_age_s=_with((0.0, 0.0), j, age))
        decision, _ = supervise(P, NOMINAL_STATE, over)
        assert _faults(decision) == {(FaultKind.STALE_FEEDBACK, j + 1)}


def test_stale_feedback_is_elapsed_time_not_ticks() -> None:
    """The same bound in time at another rate: at a period of 4·DT_S, a joint unheard for two
    periods (8·DT_S) is stale, although only two ticks passed; at DT_S, 5 ticks are not."""
    slow = _tick(dt_s=4 * DT_S, feedback_age_s=(8 * DT_S, 0.0))
    decision, _ = supervise(P, NOMINAL_STATE, slow)
    assert _faults(decision) == {(FaultKind.STALE_FEEDBACK, 1)}
    fast, _ = supervise(P, NOMINAL_STATE, _tick(feedback_age_s=(STALE_TICKS * DT_S, 0.0)))
    assert fast.trips == ()


# -- DRIVE_FAULT, DRIVE_STATE -----------------------------------------------------------------


@pytest.mark.parametrize("code", [1, 0x40, -1], ids=["1", "0x40", "-1"])
@pytest.mark.parametrize("j", [0, 1], ids=["shoulder", "elbow"])
def test_drive_fault_code_trips_its_joint(j: int, code: int) -> None:
    """Any non-zero drive fault code trips DRIVE_FAULT on that joint only."""
    decision, _ = supervise(P, NOMINAL_STATE, _tick(drive_fault_codes=_with((0, 0), j, code)))
    assert _faults(decision) == {(FaultKind.DRIVE_FAULT, j + 1)}


@pytest.mark.parametrize(
    ("expect_enabled", "enabled", "trips"),
    [
        (True, False, True),
        (True, None, False),
        (True, True, False),
        (False, False, False),
        (False, None, False),
        (False, True, False),
    ],
)
@pytest.mark.parametrize("j", [0, 1], ids=["shoulder", "elbow"])
def test_drive_state(j: int, expect_enabled: bool, enabled: bool | None, trips: bool) -> None:
    """DRIVE_STATE trips only when the mode expects torque and the drive says it is not
    enabled; None ("cannot tell") never trips, nor does a disabled drive when none is
    expected."""
    tick = _tick(expect_enabled=expect_enabled, drive_enabled=_with((True, True), j, enabled))
    decision, _ = supervise(P, NOMINAL_STATE, tick)
    assert _faults(decision) == ({(FaultKind.DRIVE_STATE, j + 1)} if trips else set())


# -- POSITION_JUMP ----------------------------------------------------------------------------


@pytest.mark.parametrize("sign", [1.0, -1.0], ids=["up", "down"])
@pytest.mark.parametrize("j", [0, 1], ids=["shoulder", "elbow"])
def test_position_jump_boundary(j: int, sign: float) -> None:
    """A step of exactly velocity_max · dt · jump_margin is accepted; one ulp more trips
    POSITION_JUMP on that joint only."""
    last = NOMINAL.position_rad
    state = NOMINAL_STATE._replace(last_position_rad=last)
    q_at = last[j] + sign * _allowed_jump(j)
    assert abs(q_at - last[j]) == _allowed_jump(j)  # exact: the boundary really is probed
    at, _ = supervise(P, state, _tick(position_rad=_with(last, j, q_at)))
    assert at.trips == ()
    q_over = _up(q_at) if sign > 0 else _down(q_at)
    over, _ = supervise(P, state, _tick(position_rad=_with(last, j, q_over)))
    assert _faults(over) == {(FaultKind.POSITION_JUMP, j + 1)}


@pytest.mark.parametrize("gap", [1, 3, STALE_TICKS])
@pytest.mark.parametrize("j", [0, 1], ids=["shoulder", "elbow"])
def test_position_jump_allows_the_gap_after_stale_ticks(j: int, gap: int) -> None:
    """A fresh sample after ``gap`` stale ticks may have moved gap + 1 ticks' worth (exactly
    that is accepted, one ulp more trips); the other joint, fresh all along, keeps the one-tick
    allowance."""
    last = NOMINAL.position_rad
    fresh_tick = _with(NOMINAL_STATE.fresh_tick, j, NOMINAL.tick - 1 - gap)
    state = NOMINAL_STATE._replace(last_position_rad=last, fresh_tick=fresh_tick)
    q_at = last[j] + _allowed_jump(j, gap + 1)
    at, _ = supervise(P, state, _tick(position_rad=_with(last, j, q_at)))
    assert at.trips == ()
    over, _ = supervise(P, state, _tick(position_rad=_with(last, j, _up(q_at))))
    assert _faults(over) == {(FaultKind.POSITION_JUMP, j + 1)}
    k = 1 - j
    other = _tick(position_rad=_with(last, k, last[k] + _allowed_jump(k, 2)))
    decision, _ = supervise(P, state, other)
    assert _faults(decision) == {(FaultKind.POSITION_JUMP, k + 1)}


@pytest.mark.parametrize("skipped", [1, 4])
def test_position_jump_allows_the_ticks_the_loop_skipped(skipped: int) -> None:
    """The loop skips tick indices it missed: a fresh sample at tick k after one at k − 1 −
    skipped may have moved skipped + 1 ticks' worth (one ulp more trips)."""
    last = NOMINAL.position_rad
    state = NOMINAL_STATE._replace(last_position_rad=last)
    later = NOMINAL.tick + skipped
    q_at = (last[0] + _allowed_jump(0, skipped + 1), last[1] - _allowed_jump(1, skipped + 1))
    at, _ = supervise(P, state, _tick(tick=later, position_rad=q_at))
    assert at.trips == ()
    over, _ = supervise(P, state, _tick(tick=later, position_rad=(_up(q_at[0]), q_at[1])))
    assert _faults(over) == {(FaultKind.POSITION_JUMP, 1)}


def test_a_long_stall_does_not_disable_the_jump_check() -> None:
    """After the loop skipped many periods the allowance stops at stale_feedback_s + one
    period's worth (a longer gap is stale anyway): a jump across the joint's whole range still
    trips."""
    last = NOMINAL.position_rad
    state = NOMINAL_STATE._replace(last_position_rad=last)
    later = NOMINAL.tick + 400
    q_at = last[0] + _allowed_jump(0, STALE_TICKS + 1)
    at, _ = supervise(P, state, _tick(tick=later, position_rad=(q_at, last[1])))
    assert at.trips == ()
    over, _ = supervise(P, state, _tick(tick=later, position_rad=(_up(q_at), last[1])))
    assert _faults(over) == {(FaultKind.POSITION_JUMP, 1)}
    lo, hi = P.joints[0].position_hard_rad
    across = _tick(tick=later, position_rad=(hi, last[1]))
    decision, _ = supervise(P, state._replace(last_position_rad=(lo, last[1])), across)
    assert _faults(decision) == {(FaultKind.POSITION_JUMP, 1)}


def test_the_first_tick_dates_its_samples_by_their_age() -> None:
    """Without a previous position the state records each sample's tick as tick − age."""
    _, state = supervise(P, FRESH, _tick(feedback_age_s=(0.0, 3 * DT_S)))
    assert state.fresh_tick == (NOMINAL.tick, NOMINAL.tick - 3)


def test_no_jump_check_without_a_previous_position() -> None:
    """Without a remembered position (first tick, after arming) any position is accepted."""
    far = (NOMINAL.position_rad[0] + 1.0, NOMINAL.position_rad[1] - 1.0)
    decision, _ = supervise(P, FRESH, _tick(position_rad=far))
    assert decision.trips == ()


# -- STUCK_ENCODER ----------------------------------------------------------------------------


def _frozen_state(j: int, unchanged: int, frozen_error: float) -> SupervisorState:
    """Joint ``j``'s reading frozen at ``NOMINAL.position_rad`` for ``unchanged`` fresh ticks
    while the torque goes out as commands, the smallest |e| since the freeze ``frozen_error``
    (NaN: not frozen yet), and no displacement the model could show."""
    anchored = JointReach(NOMINAL.position_rad[j], unchanged, frozen_error_rad=frozen_error)
    reach = ReachState(
        joints=(anchored, JointReach()) if j == 0 else (JointReach(), anchored),
        commanding=True,
        last_tick=NOMINAL.tick - 1,
    )
    return NOMINAL_STATE._replace(last_position_rad=NOMINAL.position_rad, reach=reach)


def _reference_with_growth(j: int, frozen_error: float, growth: float) -> tuple[float, float]:
    """A reference whose |q − q_d| on joint ``j`` is ``frozen_error + growth`` (exact)."""
    q = NOMINAL.position_rad[j]
    sign = 1.0 if j == 0 else -1.0  # away from the reading, upwards on one joint, down on the other
    ref = q + sign * (frozen_error + growth)
    assert abs(q - ref) - frozen_error == growth
    return _with(NOMINAL.position_rad, j, ref)


@pytest.mark.parametrize("j", [0, 1], ids=["shoulder", "elbow"])
def test_stuck_encoder_by_error_growth_boundary(j: int) -> None:
    """Frozen for stuck_encoder_ticks with |e| grown by more than stuck_error_growth_rad trips
    STUCK_ENCODER on that joint; growth of exactly the threshold does not (strict >), nor does
    a large growth after only stuck_encoder_ticks − 1 frozen ticks (>=)."""
    n, g, e0 = P.stuck_encoder_ticks, P.stuck_error_growth_rad, 0.125
    frozen = _frozen_state(j, n, e0)
    at, _ = supervise(P, frozen, _tick(reference_position_rad=_reference_with_growth(j, e0, g)))
    assert at.trips == ()
    more = _tick(reference_position_rad=_reference_with_growth(j, e0, 2.0 * g))
    over, _ = supervise(P, frozen, more)
    assert _faults(over) == {(FaultKind.STUCK_ENCODER, j + 1)}
    short, _ = supervise(P, _frozen_state(j, n - 1, e0), more)
    assert short.trips == ()


def _freeze_run(j: int, v: float, frozen: int, arm: Any = None) -> list[Decision]:
    """Tick 0 arms (the torque goes out as commands from then on); tick 1 joint ``j`` reads
    q with velocity ``v`` (the anchor); then ``frozen`` ticks repeat q with velocity 0 (the
    drive's estimate freezes with the position), the other joint still."""
    q = NOMINAL.position_rad
    ticks = [
        _tick(
            tick=k,
            position_rad=_with(q, j, q[j] - v * DT_S) if k == 0 else q,
            velocity_rad_s=_with((0.0, 0.0), j, v if k <= 1 else 0.0),
            reference_position_rad=None,
            torque_request_nm=(0.0, 0.0),
            arm=arm,
        )
        for k in range(2 + frozen)
    ]
    return _run(ticks)


def _critical_speed(j: int, frozen: int) -> float:
    """The anchor speed v at which the reachable displacement after ``frozen`` periods with
    no model (q̈_model = 0) is exactly d: (v − h)·T − ½·b·T² = d, T = frozen·dt."""
    t = frozen * DT_S
    b = P.model_acceleration_error_rad_s2[j]
    v = (P.stuck_stop_distance_rad + 0.5 * b * t * t) / t + P.feedback_velocity_tolerance_rad_s
    d_lo = (v - P.feedback_velocity_tolerance_rad_s) * t - 0.5 * b * t * t
    assert d_lo == P.stuck_stop_distance_rad  # exact: powers of two
    return v


@pytest.mark.parametrize("j", [0, 1], ids=["shoulder", "elbow"])
def test_stuck_encoder_cannot_stop_dead_boundary(j: int) -> None:
    """No model (q̈_model = 0: the v0 rule): a reading frozen after moving at v trips
    STUCK_ENCODER on its joint at the frozen tick where (v − h)·T − ½·b·T² first exceeds d:
    just outside the reachable set (v a hair above the critical speed for T = 16 periods) it
    trips at the 16th frozen tick and not before; just inside (a hair below) not by then."""
    n = 16
    v = _critical_speed(j, n)
    outside = _freeze_run(j, v + 2.0**-12, n)
    first = next(k for k, d in enumerate(outside) if d.trips)
    assert first == 1 + n
    assert _faults(outside[first]) == {(FaultKind.STUCK_ENCODER, j + 1)}
    inside = _freeze_run(j, v - 2.0**-12, n)
    assert all(d.trips == () for d in inside)


@pytest.mark.parametrize("j", [0, 1], ids=["shoulder", "elbow"])
def test_stuck_encoder_waits_for_stuck_encoder_ticks(j: int) -> None:
    """However fast the joint moved, a reading repeated fewer than stuck_encoder_ticks times is
    not judged; the trip comes at the stuck_encoder_ticks-th repeat."""
    n = P.stuck_encoder_ticks
    decisions = _freeze_run(j, 2.0 * _critical_speed(j, n), n + 3)
    first = next(k for k, d in enumerate(decisions) if d.trips)
    assert first == 1 + n
    assert _faults(decisions[first]) == {(FaultKind.STUCK_ENCODER, j + 1)}


def test_a_frozen_reading_under_the_models_push_trips_and_a_held_one_does_not() -> None:
    """With the nominal arm (b = 1 rad/s²): a joint at rest whose reading stays frozen while
    the torque on the bus is the model's gravity torque plus a push of 2·b on the shoulder
    (the model: it accelerates at 2 rad/s², the elbow not at all) trips STUCK_ENCODER on the
    shoulder once ½·(2 − 1)·T² − h·T > d (T ≈ 0.2 s); the gravity torque alone (the arm holds
    still) never trips."""
    params = dataclasses.replace(P, model_acceleration_error_rad_s2=(1.0, 1.0))
    arm = compile_arm(ArmParams())
    q = NOMINAL.position_rad
    gravity = gravity_vector(arm, *q)
    m11, m12, _ = mass_matrix(arm, q[1])
    push = 2.0
    cases = {
        "held": gravity,
        "pushed": (gravity[0] + m11 * push, gravity[1] + m12 * push),  # q̈ = (push, 0)
    }
    h, d = P.feedback_velocity_tolerance_rad_s, P.stuck_stop_distance_rad
    t_trip = (h + math.sqrt(h * h + 4.0 * 0.5 * (push - 1.0) * d)) / (push - 1.0)
    first: dict[str, int | None] = {}
    for name, torque in cases.items():
        state = NOMINAL_STATE._replace(last_torque_nm=torque)
        first[name] = None
        for k in range(400):
            tick = _tick(
                tick=k,
                position_rad=q,
                velocity_rad_s=(0.0, 0.0),
                reference_position_rad=None,
                torque_request_nm=torque,
                arm=arm,
            )
            decision, state = supervise(params, state, tick)
            if decision.trips:
                assert _faults(decision) == {(FaultKind.STUCK_ENCODER, 1)}
                first[name] = k
                break
    assert first["held"] is None
    assert first["pushed"] is not None
    assert abs(first["pushed"] * DT_S - t_trip) <= 3 * DT_S, (first["pushed"], t_trip)


def _run(ticks: list[TickInput], state: SupervisorState = FRESH) -> list[Decision]:
    decisions = []
    for t in ticks:
        d, state = supervise(P, state, t)
        decisions.append(d)
    return decisions


def test_an_arm_holding_still_never_trips_stuck() -> None:
    """A constant reading with a constant reference (an arm holding still) is not a stuck
    encoder, however long it lasts."""
    q = NOMINAL.position_rad
    ticks = [
        _tick(tick=k, position_rad=q, velocity_rad_s=(0.0, 0.0), reference_position_rad=(0.3, 1.2))
        for k in range(5 * P.stuck_encoder_ticks)
    ]
    assert all(d.trips == () for d in _run(ticks))


def test_a_reading_frozen_while_the_reference_moves_away_trips_stuck() -> None:
    """The elbow's reading freezes at rest while its reference moves away slowly: no trip while
    |e| has grown by at most stuck_error_growth_rad since the freeze, STUCK_ENCODER on joint 2
    within two ticks after it grew by more."""
    rate = 0.3  # rad/s: the reference's speed, far too slow for the cannot-stop variant
    q1 = 1.25
    ticks = [
        _tick(
            tick=k,
            position_rad=(0.25, q1),
            velocity_rad_s=(0.0, 0.0),
            reference_position_rad=(0.25, q1 + 0.01 + k * rate * DT_S),
        )
        for k in range(400)
    ]
    decisions = _run(ticks)
    first = next(k for k, d in enumerate(decisions) if d.trips)
    assert _faults(decisions[first]) == {(FaultKind.STUCK_ENCODER, 2)}
    # |e| at tick k is 0.01 + k·rate·dt; the reading anchors at tick 1 (tick 0 arms), its
    # first frozen tick and smallest |e| since is tick 2
    growth = (first - 2) * rate * DT_S
    assert growth > P.stuck_error_growth_rad
    assert growth - 2 * rate * DT_S <= P.stuck_error_growth_rad
    assert first >= P.stuck_encoder_ticks


def test_frozen_count_resets_when_the_reading_moves_or_nothing_is_armed() -> None:
    """The frozen-tick count grows by one per exactly repeated fresh reading, and starts afresh
    when the reading changes or when no torque command is on the bus (not armed)."""
    state = _frozen_state(0, 4, 0.05)
    _, same = supervise(P, state, _tick(position_rad=NOMINAL.position_rad))
    assert [js.frozen_ticks for js in same.reach.joints] == [5, 0]  # the elbow anchors now
    moved = _tick(position_rad=(_up(NOMINAL.position_rad[0]), NOMINAL.position_rad[1]))
    _, after_move = supervise(P, state, moved)
    assert after_move.reach.joints[0].frozen_ticks == 0
    idle = state._replace(reach=state.reach._replace(commanding=False))
    _, unarmed = supervise(P, idle, _tick(reference_position_rad=None))
    assert [js.frozen_ticks for js in unarmed.reach.joints] == [0, 0]


@pytest.mark.parametrize("j", [0, 1], ids=["shoulder", "elbow"])
def test_frozen_error_baseline_is_the_smallest_error_since_the_freeze(j: int) -> None:
    """The growth baseline starts at |e| on the first frozen tick and then only shrinks (a
    reference passing the frozen reading first reduces |e|); a moving reading resets it."""
    q = NOMINAL.position_rad
    first = _frozen_state(j, 0, math.nan)
    _, state = supervise(P, first, _tick(reference_position_rad=_with(q, j, q[j] + 0.25)))
    assert state.reach.joints[j].frozen_error_rad == 0.25
    _, closer = supervise(P, state, _tick(reference_position_rad=_with(q, j, q[j] - 0.125)))
    assert closer.reach.joints[j].frozen_error_rad == 0.125
    _, farther = supervise(P, closer, _tick(reference_position_rad=_with(q, j, q[j] + 0.5)))
    assert farther.reach.joints[j].frozen_error_rad == 0.125
    moved = _tick(position_rad=_with(q, j, _up(q[j])))
    _, after_move = supervise(P, farther, moved)
    assert math.isnan(after_move.reach.joints[j].frozen_error_rad)


def test_no_growth_rule_without_a_reference() -> None:
    """With no reference (gravity compensation follows none) a frozen reading is judged by the
    model alone: no error-growth trip, however long it stays frozen, and no baseline kept (the
    rule starts afresh when a reference returns)."""
    for baseline in (math.nan, 0.125):
        frozen = _frozen_state(0, 4 * P.stuck_encoder_ticks, baseline)
        decision, state = supervise(P, frozen, _tick(reference_position_rad=None))
        assert decision.trips == ()
        assert math.isnan(state.reach.joints[0].frozen_error_rad)


# -- LOOP_OVERRUN, BUS_ERROR, MALFORMED_FRAMES ------------------------------------------------


def test_loop_overrun_at_the_streak_threshold() -> None:
    """Late for one period less than ``overrun_streak_s`` in a row is tolerated (1 µs less
    too); late for ``overrun_streak_s`` trips LOOP_OVERRUN (system-wide, joint None), also
    with the rounding of float tick times."""
    bound = P.overrun_streak_s
    for late_s in (bound - DT_S, bound - 1e-6):
        below, _ = supervise(P, NOMINAL_STATE, _tick(overrun_s=late_s))
        assert below.trips == ()
    for late_s in (bound - TIME_TOLERANCE_S, bound, bound + DT_S):
        at, _ = supervise(P, NOMINAL_STATE, _tick(overrun_s=late_s))
        assert _faults(at) == {(FaultKind.LOOP_OVERRUN, None)}


def test_a_streak_of_late_ticks_is_measured_in_time() -> None:
    """The loop's overrun time (exohil.daemon.timing.overrun) over a streak of late ticks: at
    DT_S, STREAK_TICKS consecutive late ticks reach ``overrun_streak_s``; two late ticks with
    a skipped period between them cover three periods of elapsed time and trip too; an on-time
    tick ends the streak."""
    since, late_s = None, 0.0
    decisions = []
    for k in range(STREAK_TICKS):
        since, late_s = overrun(since, k * DT_S, DT_S, late=True)
        decisions.append(supervise(P, NOMINAL_STATE, _tick(overrun_s=late_s))[0])
    assert [d.trips == () for d in decisions] == [True] * (STREAK_TICKS - 1) + [False]
    assert late_s == STREAK_TICKS * DT_S
    since, first = overrun(None, 0.0, DT_S, late=True)
    assert first == DT_S
    since, skipped = overrun(since, 2 * DT_S, DT_S, late=True)  # tick 1 skipped
    assert skipped == 3 * DT_S
    assert _faults(supervise(P, NOMINAL_STATE, _tick(overrun_s=skipped))[0]) == {
        (FaultKind.LOOP_OVERRUN, None)
    }
    assert overrun(since, 3 * DT_S, DT_S, late=False) == (None, 0.0)


# -- LOOP_STALL -------------------------------------------------------------------------------


def test_loop_stall_at_max_stall_s() -> None:
    """A tick starting ``max_stall_s`` late is tolerated (with float rounding); 1 µs or a
    period later is a loop stall (system-wide). A stall is not an overrun streak by itself
    (one late tick)."""
    bound = P.max_stall_s
    for stall_s in (bound - DT_S, bound, bound + TIME_TOLERANCE_S):
        ok, _ = supervise(P, NOMINAL_STATE, _tick(stall_s=stall_s, overrun_s=DT_S))
        assert ok.trips == ()
    for stall_s in (bound + 1e-6, bound + DT_S, 0.4):
        over, _ = supervise(P, NOMINAL_STATE, _tick(stall_s=stall_s, overrun_s=DT_S))
        assert _faults(over) == {(FaultKind.LOOP_STALL, None)}
        assert over.torque_nm == (0.0, 0.0)


def test_a_stall_beyond_the_drive_watchdog_is_a_fault_whatever_max_stall_s_says() -> None:
    """With ``max_stall_s`` raised above the drive watchdog (an override in the config), a stall
    longer than the watchdog still trips LOOP_STALL; one within both does not; without a known
    watchdog ``max_stall_s`` alone decides."""
    relaxed = dataclasses.replace(P, max_stall_s=0.1)
    watchdog_s = 0.02
    within, _ = supervise(relaxed, NOMINAL_STATE, _tick(stall_s=0.019, drive_watchdog_s=0.02))
    assert within.trips == ()
    beyond = _tick(stall_s=0.021, drive_watchdog_s=watchdog_s)
    decision, _ = supervise(relaxed, NOMINAL_STATE, beyond)
    assert _faults(decision) == {(FaultKind.LOOP_STALL, None)}
    assert "drive watchdog 20 ms" in decision.trips[0].detail
    unknown, _ = supervise(relaxed, NOMINAL_STATE, _tick(stall_s=0.05))
    assert unknown.trips == ()
    assert stall_limit_s(relaxed, watchdog_s) == watchdog_s
    assert stall_limit_s(P, watchdog_s) == P.max_stall_s
    assert stall_limit_s(relaxed, None) == 0.1


def test_bus_errors_above_allowed() -> None:
    """bus_errors_allowed errors in a tick are tolerated; one more trips BUS_ERROR (joint
    None)."""
    at, _ = supervise(P, NOMINAL_STATE, _tick(bus_errors=P.bus_errors_allowed))
    assert at.trips == ()
    over, _ = supervise(P, NOMINAL_STATE, _tick(bus_errors=P.bus_errors_allowed + 1))
    assert _faults(over) == {(FaultKind.BUS_ERROR, None)}


def test_default_bus_errors_allowed_makes_any_bus_error_a_fault() -> None:
    """With the default bus_errors_allowed = 0 a single bus error trips BUS_ERROR."""
    params = SafetyParams()
    assert params.bus_errors_allowed == 0
    decision, _ = supervise(params, NOMINAL_STATE, _tick(dt_s=1e-3, bus_errors=1))
    assert _faults(decision) == {(FaultKind.BUS_ERROR, None)}


@pytest.mark.parametrize("earlier", [0, 1, P.malformed_per_window])
def test_malformed_frames_over_the_window(earlier: int) -> None:
    """Malformed frames this tick plus those remembered in the window: exactly
    malformed_per_window is tolerated, one more trips MALFORMED_FRAMES (joint None)."""
    events = ((NOMINAL.tick - 1, earlier),) if earlier else ()
    state = NOMINAL_STATE._replace(malformed_events=events)
    at, _ = supervise(P, state, _tick(malformed_frames=P.malformed_per_window - earlier))
    assert at.trips == ()
    over, _ = supervise(P, state, _tick(malformed_frames=P.malformed_per_window - earlier + 1))
    assert _faults(over) == {(FaultKind.MALFORMED_FRAMES, None)}


def test_malformed_frames_are_remembered_with_their_tick() -> None:
    """A tick with malformed frames appends (tick time, count) to the state; a clean tick adds
    nothing."""
    _, state = supervise(P, FRESH, _tick(tick=7, t_s=7 * DT_S, malformed_frames=2))
    assert state.malformed_events == ((7 * DT_S, 2),)
    _, state = supervise(P, state, _tick(tick=8, t_s=8 * DT_S))
    assert state.malformed_events == ((7 * DT_S, 2),)
    _, state = supervise(P, state, _tick(tick=9, t_s=9 * DT_S, malformed_frames=1))
    assert state.malformed_events == ((7 * DT_S, 2), (9 * DT_S, 1))


def _malformed_run(ticks: list[int], counts: dict[int, int]) -> list[Decision]:
    return _run(
        [
            # a still joint reading still: these runs are long enough for the plausibility
            # check to catch NOMINAL's constant position with a non-zero velocity
            _tick(
                tick=k,
                t_s=k * DT_S,
                reference_position_rad=None,
                velocity_rad_s=(0.0, 0.0),
                malformed_frames=counts.get(k, 0),
            )
            for k in ticks
        ]
    )


def test_malformed_events_age_out_of_the_window() -> None:
    """malformed_per_window frames at tick 0, one more at tick W − 1 (still inside the window of
    W periods, ``malformed_window_s``) trips; the same frame at tick W (tick 0 has left the
    window) does not."""
    w, n = WINDOW_TICKS, P.malformed_per_window
    inside = _malformed_run(list(range(w)), {0: n, w - 1: 1})
    assert all(d.trips == () for d in inside[:-1])
    assert _faults(inside[-1]) == {(FaultKind.MALFORMED_FRAMES, None)}
    outside = _malformed_run(list(range(w + 1)), {0: n, w: 1})
    assert all(d.trips == () for d in outside)


def test_malformed_window_counts_ticks_even_when_the_loop_skips_some() -> None:
    """The loop skips tick indices it missed (exohil/daemon/loop.py). malformed_per_window frames
    at tick 0, the loop then misses tick W − 1 and calls again at tick W with one more frame:
    tick 0 is outside the window [1, W], so this must not trip."""
    w, n = WINDOW_TICKS, P.malformed_per_window
    decisions = _malformed_run([*range(w - 1), w], {0: n, w: 1})
    assert all(d.trips == () for d in decisions[:-1])
    assert decisions[-1].trips == ()


# -- CONTROLLER_DIVERGENCE --------------------------------------------------------------------


@pytest.mark.parametrize("i", [0, 1, 2])
def test_d_hat_above_max_is_divergence(i: int) -> None:
    """Any adaptive estimate exactly at d_hat_max is tolerated; one ulp above trips
    CONTROLLER_DIVERGENCE (joint None)."""
    assert NOMINAL.d_hat is not None
    at, _ = supervise(P, NOMINAL_STATE, _tick(d_hat=_with(NOMINAL.d_hat, i, P.d_hat_max)))
    assert at.trips == ()
    over = _tick(d_hat=_with(NOMINAL.d_hat, i, _up(P.d_hat_max)))
    decision, _ = supervise(P, NOMINAL_STATE, over)
    assert _faults(decision) == {(FaultKind.CONTROLLER_DIVERGENCE, None)}


def test_surface_norm_above_max_is_divergence() -> None:
    """‖S‖ exactly surface_max is tolerated; one ulp above trips CONTROLLER_DIVERGENCE (joint
    None). It is the Euclidean norm: (0.6, 0.8) · surface_max is at the limit, a little more
    trips although each component is well below surface_max."""
    m = P.surface_max
    for surface in [(m, 0.0), (0.0, -m)]:
        at, _ = supervise(P, NOMINAL_STATE, _tick(surface=surface))
        assert at.trips == ()
    for surface in [(_up(m), 0.0), (0.0, -_up(m)), (0.6 * m, 0.8 * m * 1.001)]:
        over, _ = supervise(P, NOMINAL_STATE, _tick(surface=surface))
        assert _faults(over) == {(FaultKind.CONTROLLER_DIVERGENCE, None)}


# -- every trip zeroes the torque -------------------------------------------------------------

ONE_FAULT_TICKS: dict[str, dict[str, Any]] = {
    "non_finite": {"torque_request_nm": (math.nan, -3.0)},
    "position_hard_limit": {"position_rad": (0.25, _up(ELBOW.position_hard_rad[1]))},
    "velocity_limit": {"velocity_rad_s": (-_up(SHOULDER.velocity_max_rad_s), 0.0)},
    "stale_feedback": {"feedback_age_s": (P.stale_feedback_s + DT_S, 0.0)},
    "drive_fault": {"drive_fault_codes": (0, 3)},
    "drive_state": {"drive_enabled": (False, True)},
    "position_jump": {"position_rad": (0.25, 1.25 + 0.5)},
    "loop_overrun": {"overrun_s": P.overrun_streak_s},
    "loop_stall": {"stall_s": P.max_stall_s + DT_S},
    "bus_error": {"bus_errors": P.bus_errors_allowed + 1},
    "malformed_frames": {"malformed_frames": P.malformed_per_window + 1},
    "controller_divergence": {"d_hat": (2.0, 2.0 * P.d_hat_max, 9.0)},
}


@pytest.mark.parametrize("kind", sorted(ONE_FAULT_TICKS))
def test_any_trip_zeroes_both_joints(kind: str) -> None:
    """Whatever trips, both joints get exactly zero torque (even the healthy one, with a
    request that would otherwise pass), nothing is reported as clamped or soft-limited, and the
    state remembers zero torque (the next healthy tick slews up from zero)."""
    decision, state = supervise(P, NOMINAL_STATE, _tick(**ONE_FAULT_TICKS[kind]))
    assert FaultKind(kind) in {tr.kind for tr in decision.trips}
    assert decision.torque_nm == (0.0, 0.0)
    assert (decision.clamped, decision.soft_limited) == ((), ())
    assert state.last_torque_nm == (0.0, 0.0)
    big = (SHOULDER.torque_max_nm, -ELBOW.torque_max_nm)
    healthy = state._replace(last_position_rad=None, malformed_events=())
    after, _ = supervise(P, healthy, _tick(torque_request_nm=big))
    assert after.torque_nm == (_step(SHOULDER), -_step(ELBOW))


# -- shaping: soft limits, clamp, slew --------------------------------------------------------

SOFT_CASES = [
    # (joint, q, requested torque): beyond the soft max / below the soft min, pushing out / back in
    (0, 2.125, 5.0),
    (0, 2.125, -3.0),
    (0, -1.625, -5.0),
    (0, -1.625, 3.0),
    (1, 2.625, 5.0),
    (1, 2.625, -3.0),
    (1, -0.125, -5.0),
    (1, -0.125, 3.0),
]


@pytest.mark.parametrize(("j", "q", "tau"), SOFT_CASES)
def test_soft_limit_removes_outward_torque_and_adds_the_wall(j: int, q: float, tau: float) -> None:
    """Beyond a soft limit the torque pushing further out is removed and a spring of
    soft_stiffness · overshoot pulls back towards the soft range (torque pushing back in is
    kept and the spring added); the joint is reported in soft_limited, the other joint's torque
    is untouched."""
    lim = P.joints[j]
    lo, hi = lim.position_soft_rad
    assert lim.position_hard_rad[0] < q < lim.position_hard_rad[1]
    if q > hi:
        expected = min(tau, 0.0) - lim.soft_stiffness_nm_per_rad * (q - hi)
    else:
        assert q < lo
        expected = max(tau, 0.0) + lim.soft_stiffness_nm_per_rad * (lo - q)
    assert abs(expected) <= min(lim.torque_max_nm, _step(lim))  # neither clamp nor slew binds
    tick = _tick(
        position_rad=_with(NOMINAL.position_rad, j, q),
        torque_request_nm=_with(NOMINAL.torque_request_nm, j, tau),
    )
    decision, state = supervise(P, FRESH, tick)
    assert decision.trips == ()
    assert decision.torque_nm == _with(NOMINAL.torque_request_nm, j, expected)
    assert decision.soft_limited == (j + 1,)
    assert decision.clamped == ()
    assert state.soft_limit_count == FRESH.soft_limit_count + 1


@pytest.mark.parametrize("side", [0, 1], ids=["min", "max"])
@pytest.mark.parametrize("j", [0, 1], ids=["shoulder", "elbow"])
def test_soft_limit_boundary_is_not_shaped(j: int, side: int) -> None:
    """Exactly at a soft limit the request passes unshaped; one ulp beyond, the joint is
    soft-limited."""
    bound = P.joints[j].position_soft_rad[side]
    outward = 5.0 if side else -5.0
    request = _with(NOMINAL.torque_request_nm, j, outward)
    at, _ = supervise(
        P,
        FRESH,
        _tick(position_rad=_with(NOMINAL.position_rad, j, bound), torque_request_nm=request),
    )
    assert at.torque_nm == request
    assert at.soft_limited == ()
    beyond_q = _up(bound) if side else _down(bound)
    beyond, _ = supervise(
        P,
        FRESH,
        _tick(position_rad=_with(NOMINAL.position_rad, j, beyond_q), torque_request_nm=request),
    )
    assert beyond.soft_limited == (j + 1,)
    assert beyond.torque_nm[j] * outward < 0.0  # the wall pushes back, however small


def test_a_wall_stronger_than_torque_max_is_clamped() -> None:
    """A virtual-wall torque above torque_max is clamped too: both soft_limited and clamped."""
    stiff = dataclasses.replace(SHOULDER, soft_stiffness_nm_per_rad=1000.0)
    params = dataclasses.replace(P, joints=(stiff, ELBOW))
    state = FRESH._replace(last_torque_nm=(-SHOULDER.torque_max_nm, 0.0))
    decision, _ = supervise(params, state, _tick(position_rad=(2.25, 1.25)))
    assert decision.torque_nm[0] == -SHOULDER.torque_max_nm
    assert decision.soft_limited == (1,)
    assert decision.clamped == (1,)


@pytest.mark.parametrize("sign", [1.0, -1.0], ids=["positive", "negative"])
@pytest.mark.parametrize("j", [0, 1], ids=["shoulder", "elbow"])
def test_torque_clamped_at_torque_max(j: int, sign: float) -> None:
    """A request of exactly ±torque_max passes unclamped; beyond it the torque is ±torque_max
    and the joint (1-based) is reported in clamped and counted."""
    top = P.joints[j].torque_max_nm
    state = NOMINAL_STATE._replace(last_torque_nm=_with((0.0, 0.0), j, sign * top))
    at, _ = supervise(P, state, _tick(torque_request_nm=_with((0.0, 0.0), j, sign * top)))
    assert at.torque_nm[j] == sign * top
    assert at.clamped == ()
    over = _tick(torque_request_nm=_with((0.0, 0.0), j, sign * (top + 10.0)))
    decision, new_state = supervise(P, state, over)
    assert decision.trips == ()
    assert decision.torque_nm[j] == sign * top
    assert decision.clamped == (j + 1,)
    assert new_state.clamp_count == state.clamp_count + 1


@pytest.mark.parametrize("sign", [1.0, -1.0], ids=["rising", "falling"])
@pytest.mark.parametrize("j", [0, 1], ids=["shoulder", "elbow"])
def test_slew_limited_relative_to_last_torque(j: int, sign: float) -> None:
    """The torque moves at most torque_slew · dt from state.last_torque_nm per tick: exactly one
    step passes unclamped, more is cut to one step and reported as clamped."""
    lim = P.joints[j]
    last = -sign * 5.0
    state = NOMINAL_STATE._replace(last_torque_nm=_with((0.0, 0.0), j, last))
    step = _step(lim)
    assert abs(last + sign * (step + 1.0)) < lim.torque_max_nm  # the clamp does not bind
    at, _ = supervise(P, state, _tick(torque_request_nm=_with((0.0, 0.0), j, last + sign * step)))
    assert at.torque_nm[j] == last + sign * step
    assert at.clamped == ()
    more = _tick(torque_request_nm=_with((0.0, 0.0), j, last + sign * (step + 1.0)))
    decision, _ = supervise(P, state, more)
    assert decision.torque_nm[j] == last + sign * step
    assert decision.clamped == (j + 1,)


def test_both_joints_clamped_are_reported_in_order() -> None:
    """When both joints are clamped, clamped is (1, 2) and the counter grows by two."""
    state = NOMINAL_STATE._replace(last_torque_nm=(SHOULDER.torque_max_nm, -ELBOW.torque_max_nm))
    request = (2.0 * SHOULDER.torque_max_nm, -2.0 * ELBOW.torque_max_nm)
    decision, new_state = supervise(P, state, _tick(torque_request_nm=request))
    assert decision.torque_nm == (SHOULDER.torque_max_nm, -ELBOW.torque_max_nm)
    assert decision.clamped == (1, 2)
    assert new_state.clamp_count == state.clamp_count + 2


def test_slew_follows_the_tick_period() -> None:
    """The slew step is torque_slew · dt_s of this tick: doubling dt doubles the step."""
    request = (SHOULDER.torque_max_nm, 0.0)
    for dt_s in (DT_S, 2.0 * DT_S):
        decision, _ = supervise(P, FRESH, _tick(dt_s=dt_s, torque_request_nm=request))
        assert decision.torque_nm[0] == _step(SHOULDER, dt_s)


# -- the check table --------------------------------------------------------------------------


def test_check_table_covers_every_tick_fault_once() -> None:
    """Every fault kind the supervisor detects appears in exactly one row of CHECKS; the kinds
    raised outside the tick (operator estop, discovery, exception) appear in none."""
    listed = [k for kinds, _, _ in CHECKS for k in kinds]
    assert len(listed) == len(set(listed))
    outside = {FaultKind.OPERATOR_ESTOP, FaultKind.DISCOVERY, FaultKind.EXCEPTION}
    assert set(listed) == set(FaultKind) - outside
    assert all(reaction.startswith("safe stop") for _, _, reaction in CHECKS)


# -- properties -------------------------------------------------------------------------------


def _pair(bound: float) -> st.SearchStrategy[tuple[float, float]]:
    return st.tuples(st.floats(-bound, bound), st.floats(-bound, bound))


def _ints(lo: int, hi: int) -> st.SearchStrategy[tuple[int, int]]:
    return st.tuples(st.integers(lo, hi), st.integers(lo, hi))


TICKS = st.builds(
    TickInput,
    tick=st.integers(0, 10**6),
    dt_s=st.floats(1e-4, 1e-2),
    position_rad=_pair(4.0),
    velocity_rad_s=_pair(12.0),
    feedback_age_s=st.tuples(st.floats(0.0, 0.02), st.floats(0.0, 0.02)),
    drive_fault_codes=_ints(0, 2),
    drive_enabled=st.tuples(*[st.sampled_from([True, False, None])] * 2),
    expect_enabled=st.booleans(),
    reference_position_rad=st.none() | _pair(4.0),
    torque_request_nm=_pair(1e4),
    surface=_pair(15.0),
    d_hat=st.none() | st.tuples(*[st.floats(-2000.0, 2000.0)] * 3),
    overrun_s=st.floats(0.0, 0.01),
    malformed_frames=st.integers(0, 8),
    bus_errors=st.integers(0, 4),
    t_s=st.floats(0.0, 1e4),
    tracking=st.booleans(),
    command_interval_s=st.none() | st.floats(-1e-2, 1e-1),
    stall_s=st.floats(0.0, 0.05),
    drive_watchdog_s=st.none() | st.floats(1e-3, 0.1),
    arm=st.none() | st.just(compile_arm(ArmParams())),
)
STATES = st.builds(
    SupervisorState,
    last_torque_nm=st.tuples(
        st.floats(-SHOULDER.torque_max_nm, SHOULDER.torque_max_nm),
        st.floats(-ELBOW.torque_max_nm, ELBOW.torque_max_nm),
    ),
    last_position_rad=st.none() | _pair(4.0),
    malformed_events=st.lists(st.tuples(st.integers(0, 10**6), st.integers(1, 3)), max_size=3).map(
        tuple
    ),
    fresh_tick=_ints(0, 10**6),
    clamp_count=st.integers(0, 1000),
    soft_limit_count=st.integers(0, 1000),
)


@given(state=STATES, tick=TICKS)
def test_torque_is_bounded_and_slew_limited_for_any_finite_input(
    state: SupervisorState, tick: TickInput
) -> None:
    """For any finite input: |τ_j| <= torque_max_j; either something tripped and τ = 0, or
    |τ_j − last_τ_j| <= torque_slew_j · interval (the command interval, one period when
    unknown, none when not positive; float tolerance); clamped/soft_limited name 1-based joints
    in order, and the counters grow by their lengths."""
    decision, new_state = supervise(P, state, tick)
    interval = tick.dt_s if tick.command_interval_s is None else max(0.0, tick.command_interval_s)
    for j, lim in enumerate(P.joints):
        assert abs(decision.torque_nm[j]) <= lim.torque_max_nm
        if not decision.trips:
            change = abs(decision.torque_nm[j] - state.last_torque_nm[j])
            assert change <= _step(lim, interval) * (1.0 + 1e-12) + 1e-12
    if decision.trips:
        assert decision.torque_nm == (0.0, 0.0)
        assert (decision.clamped, decision.soft_limited) == ((), ())
    for joints in (decision.clamped, decision.soft_limited):
        assert list(joints) == sorted(set(joints))
        assert set(joints) <= {1, 2}
    assert new_state.clamp_count == state.clamp_count + len(decision.clamped)
    assert new_state.soft_limit_count == state.soft_limit_count + len(decision.soft_limited)


@given(state=STATES, tick=TICKS)
def test_supervise_is_pure(state: SupervisorState, tick: TickInput) -> None:
    """The same inputs give the same decision and state (no hidden memory), and the input
    state compares equal to a copy taken before the call (compared by repr: a generated state
    may hold NaN, which compares unequal to itself)."""
    before = repr(state)
    first = supervise(P, state, tick)
    second = supervise(P, state, tick)
    assert repr(first) == repr(second)
    assert repr(state) == before


@given(state=STATES, tick=TICKS)
def test_returned_state_remembers_the_commanded_torque(
    state: SupervisorState, tick: TickInput
) -> None:
    """The returned state's last_torque_nm is the decision's torque (the next slew limit starts
    from what was really commanded)."""
    decision, new_state = supervise(P, state, tick)
    assert new_state.last_torque_nm == decision.torque_nm


@given(state=STATES, tick=TICKS)
def test_each_check_raises_only_its_declared_kinds(state: SupervisorState, tick: TickInput) -> None:
    """Every check in CHECKS reports only the fault kinds its row declares, with joint 1, 2 or
    None; supervise reports exactly the union of the checks' trips."""
    union = []
    for kinds, check, _ in CHECKS:
        found = check(P, state, tick)
        assert all(tr.kind in kinds and tr.joint in (None, 1, 2) for tr in found)
        union.extend(found)
    decision, _ = supervise(P, state, tick)
    assert list(decision.trips) == union


NON_FINITE_FIELDS = [(f, i) for f, i, _ in NON_FINITE_CASES]


@given(
    state=STATES,
    tick=TICKS,
    where=st.sampled_from(NON_FINITE_FIELDS),
    value=st.sampled_from([math.nan, math.inf, -math.inf]),
)
def test_any_non_finite_value_trips_and_zeroes(
    state: SupervisorState, tick: TickInput, where: tuple[str, int], value: float
) -> None:
    """Whatever else the tick holds, a NaN/Inf in any checked value trips NON_FINITE and the
    commanded torque is exactly zero."""
    field, index = where
    current = getattr(tick, field)
    if current is None:  # d_hat absent: supply one to poison
        current = (1.0, 2.0, 3.0)
    poisoned: dict[str, Any] = {field: _with(current, index, value)}
    tick = tick._replace(**poisoned)
    decision, _ = supervise(P, state, tick)
    assert FaultKind.NON_FINITE in {tr.kind for tr in decision.trips}
    assert decision.torque_nm == (0.0, 0.0)


# -- parameter validation ---------------------------------------------------------------------


@pytest.mark.parametrize(
    ("kwargs", "key"),
    [
        ({"position_hard_rad": (1.0, 1.0)}, "position_hard_rad"),
        ({"position_hard_rad": (2.0, -2.0)}, "position_hard_rad"),
        ({"position_hard_rad": (math.nan, 3.2)}, "position_hard_rad"),
        ({"position_soft_rad": (-3.5, 3.0)}, "position_soft_rad"),
        ({"position_soft_rad": (-3.0, 3.5)}, "position_soft_rad"),
        ({"position_soft_rad": (1.0, 1.0)}, "position_soft_rad"),
        ({"position_soft_rad": (1.0, -1.0)}, "position_soft_rad"),
        ({"soft_stiffness_nm_per_rad": 0.0}, "soft_stiffness_nm_per_rad"),
        ({"velocity_max_rad_s": 0.0}, "velocity_max_rad_s"),
        ({"velocity_max_rad_s": -6.0}, "velocity_max_rad_s"),
        ({"velocity_max_rad_s": math.nan}, "velocity_max_rad_s"),
        ({"torque_max_nm": 0.0}, "torque_max_nm"),
        ({"torque_max_nm": -1.0}, "torque_max_nm"),
        ({"torque_slew_nm_per_s": 0.0}, "torque_slew_nm_per_s"),
    ],
)
def test_joint_limits_reject_bad_values(kwargs: dict[str, Any], key: str) -> None:
    """Inconsistent or non-positive joint limits raise ConfigError naming the key."""
    with pytest.raises(ConfigError) as info:
        JointLimits(**kwargs)
    assert info.value.key == key


def test_joint_limits_accept_soft_limits_equal_to_hard_limits() -> None:
    """Soft limits may coincide with the hard limits (the inclusive boundary is valid)."""
    lim = JointLimits(position_hard_rad=(-1.0, 1.0), position_soft_rad=(-1.0, 1.0))
    assert lim.position_soft_rad == lim.position_hard_rad


@pytest.mark.parametrize(
    ("kwargs", "key"),
    [
        ({"stale_feedback_s": 0.0}, "stale_feedback_s"),
        ({"overrun_streak_s": -0.003}, "overrun_streak_s"),
        ({"max_stall_s": 0.0}, "max_stall_s"),
        ({"malformed_window_s": 0.0}, "malformed_window_s"),
        ({"stuck_encoder_ticks": 0}, "stuck_encoder_ticks"),
        ({"malformed_per_window": -1}, "malformed_per_window"),
        ({"bus_errors_allowed": -1}, "bus_errors_allowed"),
        ({"stuck_error_growth_rad": -0.02}, "stuck_error_growth_rad"),
        # zero would call any frozen reading with a growing error stuck: stick-slip trips it
        ({"stuck_error_growth_rad": 0.0}, "stuck_error_growth_rad"),
        ({"jump_margin": 0.0}, "jump_margin"),
        ({"model_acceleration_error_rad_s2": (1.0, 0.0)}, "model_acceleration_error_rad_s2[1]"),
        ({"model_mass_error": 1.0}, "model_mass_error"),
        ({"model_mass_error": -0.1}, "model_mass_error"),
        ({"model_mass_error": math.nan}, "model_mass_error"),
        ({"model_torque_error_nm": (0.3, -0.1)}, "model_torque_error_nm[1]"),
        ({"model_torque_error_nm": (math.inf, 0.3)}, "model_torque_error_nm[0]"),
        (
            {"model_acceleration_margin_rad_s2": (math.nan, 1.0)},
            "model_acceleration_margin_rad_s2[0]",
        ),
        ({"stuck_stop_distance_rad": 0.0}, "stuck_stop_distance_rad"),
        ({"d_hat_max": 0.0}, "d_hat_max"),
        ({"surface_max": -1.0}, "surface_max"),
        ({"fault_damping_nm_s_per_rad": -0.5}, "fault_damping_nm_s_per_rad"),
        ({"fault_damping_nm_s_per_rad": math.nan}, "fault_damping_nm_s_per_rad"),
    ],
)
def test_safety_params_reject_bad_values(kwargs: dict[str, Any], key: str) -> None:
    """Out-of-range supervisor thresholds raise ConfigError naming the offending key."""
    with pytest.raises(ConfigError) as info:
        SafetyParams(**kwargs)
    assert info.value.key == key


def test_safety_params_accept_their_inclusive_boundaries() -> None:
    """Zero tolerated malformed frames / bus errors, zero fault damping and one-tick windows
    are valid settings."""
    params = SafetyParams(
        malformed_per_window=0,
        bus_errors_allowed=0,
        stuck_encoder_ticks=1,
        fault_damping_nm_s_per_rad=0.0,
    )
    assert params.stuck_encoder_ticks == 1


# -- tracking lost and the slew interval ------------------------------------------------------

#: ``P`` with exact tracking bounds: 1/16 rad for more than 1/8 s (128 ticks of DT_S).
P_TRACK = dataclasses.replace(P, tracking_error_rad=2.0**-4, tracking_error_s=2.0**-3)
T0_S = 1.0


def _tracking_tick(j: int, error_rad: float, t_s: float, tracking: bool = True) -> TickInput:
    """``NOMINAL`` tracking a reference ``error_rad`` away on joint ``j`` (exact on the other)."""
    q = NOMINAL.position_rad
    ref = _with(q, j, q[j] + error_rad)
    return _tick(reference_position_rad=ref, t_s=t_s, tracking=tracking)


@pytest.mark.parametrize("j", [0, 1], ids=["shoulder", "elbow"])
def test_tracking_lost_trips_once_the_error_outlasts_the_time_bound(j: int) -> None:
    """|e| above tracking_error_rad since T0: no trip at T0 + tracking_error_s exactly, a trip on
    that joint (only) one ulp later, naming the error and the time."""
    error = _up(P_TRACK.tracking_error_rad) + 0.25
    state = NOMINAL_STATE._replace(tracking_lost_since_s=_with((None, None), j, T0_S))
    at, kept = supervise(P_TRACK, state, _tracking_tick(j, error, T0_S + P_TRACK.tracking_error_s))
    assert at.trips == ()
    assert kept.tracking_lost_since_s == _with((None, None), j, T0_S)
    late = _tracking_tick(j, error, _up(T0_S + P_TRACK.tracking_error_s))
    decision, _ = supervise(P_TRACK, state, late)
    assert _faults(decision) == {(FaultKind.TRACKING_LOST, j + 1)}
    assert decision.torque_nm == (0.0, 0.0)
    assert "0.312 rad" in decision.trips[0].detail and "0.125 s" in decision.trips[0].detail


@pytest.mark.parametrize("j", [0, 1], ids=["shoulder", "elbow"])
def test_tracking_timer_starts_above_the_bound_and_clears_at_it(j: int) -> None:
    """The timer starts at the first tick with |e| above the bound (not at it), keeps its start
    while the error stays above, and clears as soon as |e| is back at the bound."""
    bound = P_TRACK.tracking_error_rad
    q = NOMINAL.position_rad
    _, at_bound = supervise(P_TRACK, FRESH, _tracking_tick(j, bound, T0_S))
    assert at_bound.tracking_lost_since_s == (None, None)
    above = _tick(reference_position_rad=_with(q, j, _up(q[j] + bound)), t_s=T0_S, tracking=True)
    _, started = supervise(P_TRACK, FRESH, above)
    assert started.tracking_lost_since_s == _with((None, None), j, T0_S)
    _, still = supervise(P_TRACK, started, _tracking_tick(j, 1.0, T0_S + DT_S))
    assert still.tracking_lost_since_s == _with((None, None), j, T0_S)
    _, cleared = supervise(P_TRACK, still, _tracking_tick(j, -bound, T0_S + 2 * DT_S))
    assert cleared.tracking_lost_since_s == (None, None)


def test_no_tracking_check_without_a_tracked_reference() -> None:
    """Not tracking (gravity compensation, or not ARMED) or no reference: any error for any time
    is no trip, and the timer is cleared."""
    old = NOMINAL_STATE._replace(tracking_lost_since_s=(0.0, 0.0))
    for tick in (
        _tracking_tick(0, 2.0, 100.0, tracking=False),
        _tick(reference_position_rad=None, t_s=100.0, tracking=True),
    ):
        decision, state = supervise(P_TRACK, old, tick)
        assert decision.trips == ()
        assert state.tracking_lost_since_s == (None, None)


def test_tracking_check_is_in_the_table() -> None:
    """TRACKING_LOST has its row in CHECKS."""
    assert any(FaultKind.TRACKING_LOST in kinds for kinds, _, _ in CHECKS)


@pytest.mark.parametrize("j", [0, 1], ids=["shoulder", "elbow"])
def test_slew_step_follows_the_command_interval_not_the_tick(j: int) -> None:
    """The slew step is torque_slew · command_interval_s (the time between command frames on
    the bus): a quarter period allows a quarter step, two periods two steps, a non-positive
    interval holds the last torque, None is one control period."""
    lim = P.joints[j]
    last = 1.0
    state = NOMINAL_STATE._replace(last_torque_nm=_with((0.0, 0.0), j, last))
    request = _with((0.0, 0.0), j, last + 2.5 * _step(lim))
    assert abs(request[j]) < lim.torque_max_nm
    for interval, expected in (
        (0.25 * DT_S, last + 0.25 * _step(lim)),
        (2.0 * DT_S, last + 2.0 * _step(lim)),
        (0.0, last),
        (-DT_S, last),
        (None, last + _step(lim)),
    ):
        decision, _ = supervise(
            P, state, _tick(torque_request_nm=request, command_interval_s=interval)
        )
        assert decision.torque_nm[j] == expected, interval
        assert decision.clamped == (j + 1,)


# -- thermal (exohil/thermal.py) ---------------------------------------------------------------


@pytest.mark.parametrize(
    ("temperature_c", "scale"),
    [(None, 1.0), (25.0, 1.0), (70.0, 1.0), (75.0, 0.75), (80.0, 0.5), (89.0, 0.05)],
)
def test_a_warm_joint_is_derated_linearly(temperature_c: float | None, scale: float) -> None:
    """From warning_c (70 °C) to limit_c (90 °C) the joint's torque limit falls linearly to 0:
    a request beyond it is clamped there (counted), the other joint is untouched."""
    top = P.joints[0].torque_max_nm
    request = (top, 1.0)
    d, _ = supervise(
        P,
        NOMINAL_STATE,
        _tick(
            temperature_c=(temperature_c, 30.0),
            torque_request_nm=request,
            command_interval_s=1.0,  # no slew limit: the torque limit alone
        ),
    )
    assert d.trips == ()
    assert d.torque_scale == (pytest.approx(scale), 1.0)
    assert d.torque_nm[0] == pytest.approx(top * scale)
    assert d.torque_nm[1] == pytest.approx(1.0)
    assert (1 in d.clamped) is (scale < 1.0)


def test_at_the_thermal_limit_the_joint_faults() -> None:
    """At limit_c (90 °C), and 1 µK above, a MOTOR_OVER_TEMPERATURE trip on that joint, zero
    torque; just below it, only derated. A non-finite report scales to zero."""
    for temperature in (90.0, _up(90.0), 150.0):
        d, _ = supervise(P, NOMINAL_STATE, _tick(temperature_c=(30.0, temperature)))
        assert _faults(d) == {(FaultKind.MOTOR_OVER_TEMPERATURE, 2)}
        assert d.torque_nm == (0.0, 0.0)
        assert "at or above safety.thermal.limit_c 90 °C" in d.trips[0].detail
    d, _ = supervise(P, NOMINAL_STATE, _tick(temperature_c=(30.0, _down(90.0))))
    assert d.trips == () and 0.0 < d.torque_scale[1] < 1e-9
    assert torque_scale(P.thermal, math.nan) == 0.0


@pytest.mark.parametrize(
    ("warning", "limit", "key"), [(90.0, 90.0, "warning_c"), (70.0, 250.0, "limit_c")]
)
def test_thermal_limits_are_checked(warning: float, limit: float, key: str) -> None:
    with pytest.raises(ConfigError, match=key):
        ThermalLimits(warning, limit)
