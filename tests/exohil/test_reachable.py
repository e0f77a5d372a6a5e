"""The stuck-encoder check's reachable intervals (exohil.reachable), as properties.

The arm is the paper's nominal arm without gravity, with the elbow at q2 = 0 and still: there
the model is exact and state-independent (M depends on q2 only, C q̇ vanishes with sin q2, and a
torque (M11·a, M12·a) accelerates the shoulder at a and the elbow not at all), so a "true"
shoulder can be made to move exactly as the model predicts within ±b.
"""

import math

from hypothesis import given
from hypothesis import strategies as st

from exohil import reachable
from exohil.arm_model import ArmParams, compile_arm, mass_matrix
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
