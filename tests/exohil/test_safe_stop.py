"""The safe-stop policy table and the hold law (pure functions of exohil.safe_stop)."""

import math

import pytest

from exohil.errors import ConfigError
from exohil.safe_stop import (
    TRUSTED_FEEDBACK,
    SafeStopParams,
    hold_pose,
    hold_scale,
    hold_torque,
    stop_policy,
)
from exohil.safety import FaultKind

HOLD = SafeStopParams(trusted="hold", hold_s=1.0, hold_ramp_s=0.5)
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


@pytest.mark.parametrize(
    ("kwargs", "key"),
    [
        ({"hold_kp_nm_per_rad": (-1.0, 1.0)}, "hold_kp_nm_per_rad[0]"),
        ({"hold_kd_nm_s_per_rad": (1.0, -1.0)}, "hold_kd_nm_s_per_rad[1]"),
        ({"hold_s": 0.0}, "hold_s"),
        ({"hold_ramp_s": -0.1}, "hold_ramp_s"),
        ({"trusted": "hold", "hold_kp_nm_per_rad": (0.0, 1.0)}, "hold_kp_nm_per_rad[0]"),
    ],
)
def test_invalid_settings_name_their_key(kwargs: dict[str, object], key: str) -> None:
    with pytest.raises(ConfigError) as info:
        SafeStopParams(**kwargs)  # type: ignore[arg-type]
    assert info.value.key == key
