"""The safe-stop policy table, the hold and support laws (pure functions of exohil.safe_stop)."""

import math

import pytest
from exohil_support import CONFIG_DIR
from hypothesis import given, settings
from hypothesis import strategies as st

from exohil.arm_model import compile_arm, gravity_vector
from exohil.config import load_config
from exohil.errors import ConfigError
from exohil.safe_stop import (
    NO_JOINTS,
    TRUSTED_FEEDBACK,
    SafeStopParams,
    hold_pose,
    hold_scale,
    hold_torque,
    link_support_nm,
    stop_policy,
    support_position,
    support_torque,
    untrusted_joints,
)
from exohil.safety import FaultKind

HOLD = SafeStopParams(trusted="hold", hold_s=1.0, hold_ramp_s=0.5)
SUPPORT = SafeStopParams(trusted="hold", untrusted="support")
FEEDBACK_KINDS = {
    FaultKind.STALE_FEEDBACK,
    FaultKind.STUCK_ENCODER,
    FaultKind.POSITION_JUMP,
    FaultKind.FEEDBACK_IMPLAUSIBLE,
    FaultKind.TORQUE_NOT_APPLIED,
    FaultKind.DRIVE_FAULT,
    FaultKind.DRIVE_STATE,
    FaultKind.BUS_ERROR,
    FaultKind.MALFORMED_FRAMES,
    FaultKind.DISCOVERY,
    FaultKind.EXCEPTION,
    # the drives' watchdog may have dropped torque during a stall: no hold resumes it
    FaultKind.LOOP_STALL,
}


def test_the_trusted_set_names_fault_kinds_and_no_feedback_fault() -> None:
    """Every trusted name is a FaultKind; feedback, drive, bus and daemon faults are not."""
    kinds = {k.value for k in FaultKind}
    assert kinds >= TRUSTED_FEEDBACK
    assert not {k.value for k in FEEDBACK_KINDS} & TRUSTED_FEEDBACK
    assert {k.value for k in FaultKind} - {k.value for k in FEEDBACK_KINDS} == TRUSTED_FEEDBACK


@pytest.mark.parametrize("kind", list(FaultKind), ids=[k.value for k in FaultKind])
def test_each_kind_holds_only_if_trusted_and_configured(kind: FaultKind) -> None:
    expected = "damp" if kind in FEEDBACK_KINDS else "hold"
    assert stop_policy(HOLD, [kind.value]) == expected
    assert stop_policy(SafeStopParams(), [kind.value]) == "damp"


def test_one_untrusted_fault_in_the_set_damps() -> None:
    assert stop_policy(HOLD, ["operator_estop", "velocity_limit"]) == "hold"
    assert stop_policy(HOLD, ["operator_estop", "stale_feedback"]) == "damp"
    assert stop_policy(HOLD, ["a_kind_added_later"]) == "damp"


@pytest.mark.parametrize("kind", list(FaultKind), ids=[k.value for k in FaultKind])
def test_with_untrusted_support_each_damp_class_kind_supports(kind: FaultKind) -> None:
    """``untrusted: support``: every damp-class kind supports, except an exception in the
    loop (the daemon's own state) and a loop stall (the drives may have passed their
    watchdog: torque only after a re-arm), which always damp; trusted kinds follow
    ``trusted``."""
    if kind in (FaultKind.EXCEPTION, FaultKind.LOOP_STALL):
        expected = "damp"
    elif kind in FEEDBACK_KINDS:
        expected = "support"
    else:
        expected = "hold"
    assert stop_policy(SUPPORT, [kind.value]) == expected
    damp_trusted = SafeStopParams(untrusted="support")
    assert stop_policy(damp_trusted, [kind.value]) == ("damp" if expected == "hold" else expected)


def test_one_untrusted_fault_in_the_set_supports_and_an_exception_damps() -> None:
    assert stop_policy(SUPPORT, ["operator_estop", "stale_feedback"]) == "support"
    assert stop_policy(SUPPORT, ["stale_feedback", "loop_stall"]) == "damp"
    assert stop_policy(SUPPORT, ["a_kind_added_later"]) == "support"
    assert stop_policy(SUPPORT, ["stale_feedback", "exception"]) == "damp"


def test_the_joints_in_doubt_are_those_the_damp_class_faults_name() -> None:
    """A damp-class kind names its joint (1-based), or every joint with None; trusted kinds
    put no joint in doubt."""
    assert untrusted_joints([]) == NO_JOINTS
    assert untrusted_joints([("position_jump", 1)]) == (True, False)
    assert untrusted_joints([("stale_feedback", 2)]) == (False, True)
    assert untrusted_joints([("bus_error", None)]) == (True, True)
    assert untrusted_joints([("velocity_limit", 1), ("operator_estop", None)]) == NO_JOINTS
    assert untrusted_joints([("velocity_limit", 1), ("stuck_encoder", 2)]) == (False, True)


def test_the_believed_pose_takes_the_target_of_each_joint_in_doubt() -> None:
    measured, target = (0.4, math.nan), (0.5, 1.0)
    assert support_position(measured, target, (False, True)) == (0.4, 1.0)
    assert support_position(measured, target, (True, True)) == target
    assert support_position((0.4, 1.2), target, NO_JOINTS) == (0.4, 1.2)


def test_the_pose_is_clamped_into_the_soft_limits() -> None:
    soft = ((-1.0, 1.0), (0.3, 2.3))
    assert hold_pose((0.5, 2.6), soft) == (0.5, 2.3)
    assert hold_pose((-1.5, 0.1), soft) == (-1.0, 0.3)


def test_the_scale_holds_then_ramps_then_ends() -> None:
    assert hold_scale(HOLD, 0.0) == 1.0
    assert hold_scale(HOLD, 0.999) == 1.0
    assert hold_scale(HOLD, 1.25) == pytest.approx(0.5)
    assert hold_scale(HOLD, 1.5) is None
    assert hold_scale(SafeStopParams(trusted="hold"), 1e6) == 1.0  # hold_s None: until reset
    assert hold_scale(SafeStopParams(hold_s=1.0, hold_ramp_s=0.0), 1.0) is None


def test_the_hold_law_is_gravity_plus_pd() -> None:
    params = SafeStopParams(hold_kp_nm_per_rad=(10.0, 5.0), hold_kd_nm_s_per_rad=(2.0, 1.0))
    tau = hold_torque(params, (3.0, 1.0), (0.5, 1.0), (0.4, 1.2), (0.1, -0.5))
    assert tau == pytest.approx((3.0 + 10.0 * 0.1 - 0.2, 1.0 - 1.0 + 0.5))
    assert hold_torque(params, (3.0, 1.0), (0.5, 1.0), (math.nan, 1.2), (0.0, 0.0)) is None
    assert hold_torque(params, (3.0, 1.0), (0.5, 1.0), (0.4, 1.2), (0.0, math.inf)) is None


def test_the_support_law_is_gravity_alone_on_the_joints_in_doubt() -> None:
    """A joint in doubt gets g alone: its (maybe non-finite) feedback is not used; the other
    joint is held with the PD as in a hold; non-finite feedback of a held joint is None."""
    params = SafeStopParams(hold_kp_nm_per_rad=(10.0, 5.0), hold_kd_nm_s_per_rad=(2.0, 1.0))
    g, target = (3.0, 1.0), (0.5, 1.0)
    tau = hold_torque(params, g, target, (0.4, 1.7), (0.1, 9.0), (False, True))
    assert tau == pytest.approx((3.0 + 10.0 * 0.1 - 0.2, 1.0))
    assert hold_torque(params, g, target, (math.nan, math.nan), (math.inf, 0.0), (True, True)) == g
    assert hold_torque(params, g, target, (0.4, math.nan), (0.0, 0.0), (True, False)) is None


def test_the_support_torque_is_the_nominal_gravity_of_the_last_trusted_pose() -> None:
    """On the human arm's nominal model, eq. 44 at the believed pose: g2 = m2 l2 g cos(q1 + q2)
    with the measured shoulder and the elbow's last trusted angle, whatever it reads now."""
    arm = compile_arm(load_config(CONFIG_DIR / "human_arm.yaml").arm)
    measured, target = (-1.40, 0.95), (-1.35, 0.60)  # the elbow reading jumped by 0.35 rad
    q = support_position(measured, target, (False, True))
    tau = hold_torque(SUPPORT, gravity_vector(arm, *q), target, measured, (0.0, 0.3), (False, True))
    assert tau is not None
    g2 = 1.6 * 0.35 * 9.81 * math.cos(-1.40 + 0.60)
    assert tau[1] == pytest.approx(g2)
    g1 = (2.2 + 1.6) * 0.30 * 9.81 * math.cos(-1.40) + g2
    assert tau[0] == pytest.approx(g1 + 40.0 * (-1.35 + 1.40))


@pytest.mark.parametrize(
    ("kwargs", "key"),
    [
        ({"hold_kp_nm_per_rad": (-1.0, 1.0)}, "hold_kp_nm_per_rad[0]"),
        ({"hold_kd_nm_s_per_rad": (1.0, -1.0)}, "hold_kd_nm_s_per_rad[1]"),
        ({"hold_s": 0.0}, "hold_s"),
        ({"hold_ramp_s": -0.1}, "hold_ramp_s"),
        ({"trusted": "hold", "hold_kp_nm_per_rad": (0.0, 1.0)}, "hold_kp_nm_per_rad[0]"),
        ({"untrusted": "support", "hold_kp_nm_per_rad": (1.0, 0.0)}, "hold_kp_nm_per_rad[1]"),
        ({"support_hidden_rad": (0.1, -0.1)}, "support_hidden_rad[1]"),
        ({"support_mass_mismatch": 1.0}, "support_mass_mismatch"),
        ({"support_mass_mismatch": math.nan}, "support_mass_mismatch"),
        ({"support_margin_rad": 1.6}, "support_margin_rad"),
    ],
)
def test_invalid_settings_name_their_key(kwargs: dict[str, object], key: str) -> None:
    with pytest.raises(ConfigError) as info:
        SafeStopParams(**kwargs)  # type: ignore[arg-type]
    assert info.value.key == key


# -- the support law's stability classification (docs/safety.md, "Why support is safe") -------

HUMAN_ARM = compile_arm(load_config(CONFIG_DIR / "human_arm.yaml").arm)
#: The support law's settings on the human arm: a 0.1 rad band, masses within ±15 %.
LAW = SafeStopParams(trusted="hold", untrusted="support")
#: A link's inertia about its joint (the human forearm's, with the 10 % heavier wearer), kg·m².
LINK_J = 0.28
SIM_DT_S = 1e-3


def _swing(
    tau_nm: float, amplitude_nm: float, psi0_rad: float, damping: float, seconds: float
) -> list[float]:
    """The true link under a constant torque: J ψ̈ = τ − A cos ψ − c ψ̇ from rest at ψ0
    (semi-implicit Euler), every angle (rad)."""
    psi, w, out = psi0_rad, 0.0, []
    for _ in range(round(seconds / SIM_DT_S)):
        w += (tau_nm - amplitude_nm * math.cos(psi) - damping * w) / LINK_J * SIM_DT_S
        psi += w * SIM_DT_S
        out.append(psi)
    return out


@settings(max_examples=150, deadline=None)
@given(
    amplitude_nm=st.floats(0.5, 20.0),
    psi_rad=st.floats(-math.pi, math.pi),
    band_rad=st.floats(0.0, 0.3),
    offset=st.floats(-1.0, 1.0),
    mass_scale=st.floats(1.0 - LAW.support_mass_mismatch, 1.0 + LAW.support_mass_mismatch),
    damping=st.sampled_from([0.0, 0.2, 1.0]),
)
def test_constant_support_never_drives_a_link_over_the_top(
    amplitude_nm: float,
    psi_rad: float,
    band_rad: float,
    offset: float,
    mass_scale: float,
    damping: float,
) -> None:
    """A link believed at ψ* (from the horizontal, ψ < 0 below), nominal gravity A cos ψ, truly
    anywhere in ψ* ± band, at rest, with a true mass s·nominal, s within the mismatch bound,
    under :func:`link_support_nm`'s constant torque (2 s, friction or drive damping c):

    - plain gravity support only if the whole band is restoring (∂g/∂ψ = −A sin ψ ≥ A sin ε)
      and an equilibrium exists for the lightest arm; then the true link never passes the
      true unstable equilibrium (it is not pushed over the top);
    - a band below the horizontal but too near it for the mismatch: the torque the lightest
      arm balances ε below the horizontal, and again never over the top;
    - otherwise a capped torque no larger than g(ψ*), below the lightest arm's need at every
      pose of the band: the link never rises above where it started (it descends).
    """
    gravity, slope = amplitude_nm * math.cos(psi_rad), -amplitude_nm * math.sin(psi_rad)
    tau, stable = link_support_nm(LAW, gravity, slope, band_rad)
    eps, keep = LAW.support_margin_rad, 1.0 - LAW.support_mass_mismatch
    true_amplitude = mass_scale * amplitude_nm
    psi0 = psi_rad + offset * band_rad
    # the angle measured towards the link's own "up": a forward link (cos > 0) rises as ψ
    # grows, a backward one as it falls (a band across the vertical gets no torque: each
    # start falls to its own side)
    up = 1.0 if math.cos(psi0) >= 0.0 else -1.0
    path = _swing(tau, true_amplitude, psi0, damping, 2.0)
    low = psi_rad - band_rad >= -math.pi + eps and psi_rad + band_rad <= -eps
    if stable:
        assert low and tau == gravity
    if low:
        if not stable:
            assert abs(tau) <= keep * math.cos(eps) * amplitude_nm + 1e-12
            assert abs(tau) < abs(gravity)
        # the true arm's balance points above the horizontal, forward and backward
        unstable = math.acos(tau / true_amplitude)
        assert unstable - 2.0 * math.pi < min(path) and max(path) < unstable
    else:
        assert not stable
        assert abs(tau) <= abs(gravity) + 1e-12
        assert tau == 0.0 or math.copysign(1.0, tau) == math.copysign(1.0, gravity)
        for edge in (psi_rad - band_rad, psi_rad + band_rad):
            assert abs(tau) <= keep * amplitude_nm * abs(math.cos(edge)) + 1e-9
        assert max(up * (p - psi0) for p in path) <= 1e-3  # the integrator's energy error


@settings(max_examples=200, deadline=None)
@given(
    q1_rad=st.floats(-2.37, 0.54),
    q2_rad=st.floats(0.10, 2.50),
    doubt=st.sampled_from([(False, True), (True, False), (True, True)]),
)
def test_support_is_gravity_exactly_where_every_moving_link_hangs_low(
    q1_rad: float, q2_rad: float, doubt: tuple[bool, bool]
) -> None:
    """Over the human arm's hard-limit box: the support torque is eq. 44's g(q*) on a joint in
    doubt iff the links that joint moves (the forearm for the elbow, the whole arm for the
    shoulder alone, each link for both) are below the horizontal by the band and the margin
    with the mass-mismatch condition; the joints not in doubt always get g_j; no joint in
    doubt ever gets more than |g_j(q*)| for its link, and a capped forearm never gets more than
    the lightest arm needs anywhere in its band."""
    g = gravity_vector(HUMAN_ARM, q1_rad, q2_rad)
    law = support_torque(LAW, HUMAN_ARM, (q1_rad, q2_rad), doubt)
    h1, h2 = LAW.support_hidden_rad
    eps, keep = LAW.support_margin_rad, 1.0 - LAW.support_mass_mismatch
    theta = q1_rad + q2_rad
    fore_h = h1 + h2 if doubt == (True, True) else h2
    fore_low = -math.pi + eps + fore_h <= theta <= -eps - fore_h
    fore_ok = fore_low and abs(math.cos(theta)) <= keep * math.cos(eps)
    if doubt[1]:
        assert law.stable[1] <= fore_ok  # condition 3 may cap it further
        if law.stable[1]:
            assert law.torque_nm[1] == pytest.approx(g[1])
        elif fore_low:  # near the horizontal: at most what the lightest arm balances ε below it
            assert abs(law.torque_nm[1]) <= keep * math.cos(eps) * HUMAN_ARM.g2 + 1e-12
        else:
            worst = min(abs(math.cos(theta - fore_h)), abs(math.cos(theta + fore_h)))
            if abs(math.cos(theta)) > math.cos(fore_h):  # no vertical pose inside the band
                assert abs(law.torque_nm[1]) <= keep * HUMAN_ARM.g2 * worst + 1e-9
        if not fore_ok:
            assert abs(law.torque_nm[1]) <= abs(g[1]) + 1e-12
    else:
        assert law.stable[1] and law.torque_nm[1] == g[1]
    if not doubt[0]:
        assert law.stable[0] and law.torque_nm[0] == pytest.approx(g[0])
    if doubt == (True, True):
        upper_ok = -math.pi + eps + h1 <= q1_rad <= -eps - h1
        upper_ok = upper_ok and abs(math.cos(q1_rad)) <= keep * math.cos(eps)
        assert law.stable[0] <= upper_ok
        if law.stable == (True, True):
            assert law.torque_nm == pytest.approx(g)


def test_the_forearm_frozen_above_the_horizontal_gets_a_capped_torque() -> None:
    """The campaign's runaway (elbow frozen at q* = (−0.613, 1.589) rad, the forearm 0.98 rad
    above the horizontal): not plain support; the capped torque is the lightest arm's need at
    the top of the band, (1 − m) g2 cos(θ* + h) = 0.85 · 5.49 · cos(1.076) = 2.22 N·m, below
    g2(q*) = 3.08 N·m. Below the horizontal (q* = (−1.4, 0.6), θ* = −0.8 rad) support is plain
    g(q*) on every joint set."""
    law = support_torque(LAW, HUMAN_ARM, (-0.613, 1.589), (False, True))
    g2 = 1.6 * 0.35 * 9.81
    assert law.stable == (True, False)
    assert law.torque_nm[1] == pytest.approx(0.85 * g2 * math.cos(-0.613 + 1.589 + 0.1))
    assert law.torque_nm[1] < gravity_vector(HUMAN_ARM, -0.613, 1.589)[1]
    for doubt in ((False, True), (True, False), (True, True)):
        low = support_torque(LAW, HUMAN_ARM, (-1.4, 0.6), doubt)
        assert low.stable == (True, True)
        assert low.torque_nm == pytest.approx(gravity_vector(HUMAN_ARM, -1.4, 0.6))
