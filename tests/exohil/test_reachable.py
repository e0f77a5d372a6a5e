"""The stuck-encoder check's reachable intervals (exohil.reachable), as properties.

The arm is the paper's nominal arm without gravity, with the elbow at q2 = 0 and still: there
the model is exact and state-independent (M depends on q2 only, C q̇ vanishes with sin q2, and a
torque (M11·a, M12·a) accelerates the shoulder at a and the elbow not at all), so a "true"
shoulder can be made to move exactly as the model predicts within ±b.
"""

import dataclasses
import math

import pytest
from hypothesis import given
from hypothesis import strategies as st

from exohil import reachable
from exohil.arm_model import (
    ArmParams,
    LinkParams,
    compile_arm,
    forward_dynamics,
    gravity_vector,
    mass_matrix,
)
from exohil.reachable import Limits, ReachState

DT_S = 1e-3
ARM = compile_arm(ArmParams(gravity_m_s2=0.0))
M11, M12, _ = mass_matrix(ARM, 0.0)
B_RAD_S2 = 2.0
H_RAD_S = 0.02
D_RAD = 0.002
LIM = Limits((B_RAD_S2, B_RAD_S2), H_RAD_S, D_RAD, 1)
#: The reading's LSB: a frozen honest reading is within one LSB of where the anchor's was.
LSB_RAD = 0.99 * D_RAD


def _torque(a: float) -> tuple[float, float]:
    """The torque that accelerates the shoulder at ``a`` and holds the elbow (model)."""
    return (M11 * a, M12 * a)


def _read(q: float) -> float:
    return round(q / LSB_RAD) * LSB_RAD


@given(
    v0=st.floats(-1.0, 1.0),
    commands=st.lists(st.floats(-20.0, 20.0), min_size=1, max_size=8),
    residuals=st.lists(st.floats(-B_RAD_S2, B_RAD_S2), min_size=200, max_size=200),
    noise=st.lists(st.floats(-H_RAD_S, H_RAD_S), min_size=200, max_size=200),
)
def test_a_joint_moving_as_the_model_predicts_within_b_never_trips(
    v0: float, commands: list[float], residuals: list[float], noise: list[float]
) -> None:
    """The shoulder accelerates as the model says for the command on the bus, plus any
    residual within ±b, each period; it reads honestly (position rounded to an LSB below d,
    velocity within ±h): the check never trips, however often the reading repeats."""
    q, v = 0.3, v0
    state = ReachState(commanding=True)
    last = _torque(0.0)
    for k in range(200):
        a_cmd = commands[k * len(commands) // 200]
        tau = _torque(a_cmd)
        if k == 0:
            last = tau
        state = reachable.commanded(state, last, True)
        state, findings = reachable.check(
            LIM, state, ARM, k, DT_S, (True, True), (_read(q), 0.0), (v + noise[k], 0.0), tau
        )
        assert findings == (), (k, findings)
        a = a_cmd + residuals[k]  # the applied torque is the latest command here
        q, v = q + v * DT_S + 0.5 * a * DT_S * DT_S, v + a * DT_S
        last = tau


@given(
    a=st.floats(B_RAD_S2 + 0.5, 30.0),
    speed=st.floats(0.0, 1.0),
    sign=st.sampled_from([1.0, -1.0]),
    reading_noise=st.floats(-H_RAD_S, H_RAD_S),
)
def test_a_frozen_reading_with_model_motion_beyond_d_always_trips(
    a: float, speed: float, sign: float, reading_noise: float
) -> None:
    """The reading freezes (position and velocity) right after an anchor that read v0 (± h),
    while the command on the bus makes the model accelerate the shoulder at a beyond b, the
    same way: the check trips by the first period n at which the bound
    (|v0| − 2h)·T + ½ (|a| − b)·T², T = n·dt, exceeds d (plus rounding)."""
    a, v0 = sign * a, sign * speed
    tau = _torque(a)
    state = ReachState(commanding=True, torque_before_nm=tau)
    state, _ = reachable.check(
        LIM, state, ARM, 0, DT_S, (True, True), (0.3, 0.0), (v0 + reading_noise, 0.0), tau
    )
    state = reachable.commanded(state, tau, True)
    expected = next(
        n
        for n in range(1, 10_000)
        if (speed - 2 * H_RAD_S) * n * DT_S + 0.5 * (abs(a) - B_RAD_S2) * (n * DT_S) ** 2
        > D_RAD * (1 + 1e-9) + 1e-12
    )
    tripped = None
    for n in range(1, expected + 1):
        state, findings = reachable.check(
            LIM, state, ARM, n, DT_S, (True, True), (0.3, 0.0), (0.0, 0.0), tau
        )
        state = reachable.commanded(state, tau, True)
        if findings:
            tripped = n
            assert [f.joint for f in findings] == [1]
            break
    assert tripped is not None and tripped <= expected


def test_the_check_rests_while_no_torque_command_is_on_the_bus() -> None:
    """A braked or disabled joint reads still while the model (no torque, gravity) says it
    falls: while the latest command did not go out as torque, nothing is tracked."""
    arm = compile_arm(ArmParams())
    state = ReachState(commanding=False)
    for k in range(500):
        state, findings = reachable.check(
            LIM, state, arm, k, DT_S, (True, True), (0.3, 0.5), (0.0, 0.0), (0.0, 0.0)
        )
        assert findings == ()
        assert all(math.isnan(js.anchor_rad) for js in state.joints)
        state = reachable.commanded(state, (0.0, 0.0), False)


#: The human arm's nominal model (config/human_arm.yaml), for the structured allowance.
HUMAN_ARM = compile_arm(
    ArmParams(
        link1=LinkParams(mass_kg=2.2, length_m=0.30, inertia_kg_m2=0.12),
        link2=LinkParams(mass_kg=1.6, length_m=0.35, inertia_kg_m2=0.06),
        dynamics_form="textbook",
    )
)
MASS_ERROR_MAX = 0.12
TORQUE_ERROR_NM = (0.6, 0.35)
STRUCTURED = Limits(
    (math.inf, math.inf),
    H_RAD_S,
    D_RAD,
    1,
    mass_error=MASS_ERROR_MAX / (1.0 - MASS_ERROR_MAX),
    torque_error_nm=TORQUE_ERROR_NM,
    margin_rad_s2=(1e-9, 1e-9),
)
_angle = st.floats(-3.0, 3.0)
_speed = st.floats(-2.0, 2.0)
_torque_nm = st.floats(-25.0, 25.0)


@given(
    q=st.tuples(_angle, _angle),
    w=st.tuples(_speed, _speed),
    tau=st.tuples(_torque_nm, _torque_nm),
    before=st.tuples(_torque_nm, _torque_nm),
    share=st.tuples(st.floats(0.0, 1.0), st.floats(0.0, 1.0)),
    scale=st.floats(1.0 - MASS_ERROR_MAX, 1.0 + MASS_ERROR_MAX),
    unmodelled=st.tuples(st.floats(-1.0, 1.0), st.floats(-1.0, 1.0)),
)
def test_the_structured_allowance_holds_a_scaled_arm_with_bounded_friction(
    q: tuple[float, float],
    w: tuple[float, float],
    tau: tuple[float, float],
    before: tuple[float, float],
    share: tuple[float, float],
    scale: float,
    unmodelled: tuple[float, float],
) -> None:
    """A true arm whose M, C and G are the nominal ones × (1 + δ), |δ| ≤ 12 % (ε = δ/(1 − δ)),
    under any torque between the last two commands and any friction and disturbance within
    T·(1 − δ) per joint, accelerates inside the interval the check allows (b0 ≈ 0, no cap): the
    structured allowance is a bound, not a fit, at every state and torque."""
    true_arm = dataclasses.replace(
        HUMAN_ARM,
        **{f: getattr(HUMAN_ARM, f) * scale for f in ("p1", "p2", "p3", "j2", "g1", "g2")},
    )
    applied = tuple(b + s * (t - b) for t, b, s in zip(tau, before, share, strict=True))
    lost = tuple(
        u * t * (1.0 - MASS_ERROR_MAX) for u, t in zip(unmodelled, TORQUE_ERROR_NM, strict=True)
    )
    a_true = forward_dynamics(
        true_arm, q[0], q[1], w[0], w[1], applied[0] - lost[0], applied[1] - lost[1]
    )
    bounds = reachable.acceleration_bounds(STRUCTURED, HUMAN_ARM, q, w, tau, before)
    for a, (lo, hi) in zip(a_true, bounds, strict=True):
        slack = 1e-9 * (1.0 + abs(lo) + abs(hi))
        assert lo - slack <= a <= hi + slack, (a, lo, hi)


def test_the_structured_allowance_grows_with_the_push_up_to_the_constant() -> None:
    """Without structured terms the allowance is the constant B (as before); with them it is
    smallest where M⁻¹τ vanishes, grows by ε·|M⁻¹Δτ| with the torque, and never exceeds B."""
    q = (-1.0, 1.1)
    assert reachable.allowance(LIM, HUMAN_ARM, q, (5.0, 3.0), (5.0, 3.0)) == LIM[0]
    assert reachable.allowance(STRUCTURED, None, q, (5.0, 3.0), (5.0, 3.0)) == STRUCTURED[0]
    m11, m12, m22 = mass_matrix(HUMAN_ARM, q[1])
    det = m11 * m22 - m12 * m12
    inverse = ((m22 / det, -m12 / det), (-m12 / det, m11 / det))
    friction = [
        sum(abs(inverse[j][k]) * TORQUE_ERROR_NM[k] for k in range(2)) + 1e-9 for j in range(2)
    ]
    at_rest = reachable.allowance(STRUCTURED, HUMAN_ARM, q, (0.0, 0.0), (0.0, 0.0))
    assert at_rest == pytest.approx(friction)
    push = (0.0, 1.0)  # 1 N·m on the elbow only
    pushed = reachable.allowance(STRUCTURED, HUMAN_ARM, q, push, push)
    eps = STRUCTURED.mass_error
    for j in range(2):
        assert pushed[j] == pytest.approx(friction[j] + eps * abs(inverse[j][1]))
    capped = STRUCTURED._replace(acceleration_error_rad_s2=(3.0, 3.0))
    assert reachable.allowance(capped, HUMAN_ARM, q, (25.0, 12.0), (25.0, 12.0)) == (3.0, 3.0)


def test_a_slow_freeze_pushed_beyond_the_structured_allowance_trips() -> None:
    """The human arm's elbow reads 0.05 rad/s and then freezes while the controller adds
    1.5 N·m to the torque that held it (its push on a frozen reading, fault campaign): the
    model's extra acceleration (≈ 7 rad/s²) is within a constant b of 8 rad/s², never caught,
    but beyond the structured allowance at that torque, caught within 40 ms."""
    q = (-0.6, 1.6)
    hold = gravity_vector(HUMAN_ARM, *q)
    pushed = (hold[0], hold[1] + 1.5)
    constant = Limits((5.0, 8.0), H_RAD_S, 0.001, 10)
    structured = STRUCTURED._replace(
        acceleration_error_rad_s2=(5.0, 8.0),
        margin_rad_s2=(1.0, 1.0),
        stop_distance_rad=0.001,
        min_ticks=10,
    )
    caught = {}
    for name, lim in (("constant", constant), ("structured", structured)):
        state = ReachState(commanding=True, torque_before_nm=hold)
        state, _ = reachable.check(
            lim, state, HUMAN_ARM, 0, DT_S, (True, True), q, (0.0, 0.05), hold
        )
        state = reachable.commanded(state, hold, True)
        caught[name] = None
        for n in range(1, 500):
            tau = pushed if n > 1 else hold
            state, findings = reachable.check(
                lim, state, HUMAN_ARM, n, DT_S, (True, True), q, (0.0, 0.0), tau
            )
            state = reachable.commanded(state, tau, True)
            if findings:
                assert [f.joint for f in findings] == [2]
                caught[name] = n
                break
    assert caught["constant"] is None
    assert caught["structured"] is not None and caught["structured"] <= 40, caught
