"""The safe-stop policy table, the hold and support laws (pure functions of exohil.safe_stop)."""

import math

import pytest
from exohil_support import CONFIG_DIR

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
    stop_policy,
    support_position,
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
    ],
)
def test_invalid_settings_name_their_key(kwargs: dict[str, object], key: str) -> None:
    with pytest.raises(ConfigError) as info:
        SafeStopParams(**kwargs)  # type: ignore[arg-type]
    assert info.value.key == key
