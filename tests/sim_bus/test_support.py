"""The emulated person (passive support) and the drives' mounting."""

import math

import pytest
from hypothesis import given
from hypothesis import strategies as st

from exohil.calibration import JointCalibration
from sim_bus.support import DriveMounting, PassiveSupport, SupportParams

HELD = SupportParams(enabled=True, release_s=0.1, release_torque_nm=0.5)
G = (5.0, 1.0)


@given(
    st.sampled_from((1, -1)),
    st.floats(-3.0, 3.0),
    st.floats(0.5, 20.0),
    st.floats(-3.0, 3.0),
    st.floats(-10.0, 10.0),
)
def test_the_matching_calibration_reads_the_joint(
    sign: int, zero: float, n: float, q: float, tau: float
) -> None:
    """A calibration with the mounting's own sign, zero and ratio undoes it both ways: the
    daemon reads the true angle and its joint torque reaches the joint."""
    mount = DriveMounting(sign, zero, n)
    cal = JointCalibration(sign, zero, n)
    assert cal.joint_position_rad(mount.drive_position_rad(q)) == pytest.approx(q, abs=1e-9)
    assert mount.joint_torque_nm(cal.drive_torque_nm(tau)) == pytest.approx(tau, abs=1e-9)


def test_the_person_carries_the_weight_and_holds_the_pose() -> None:
    hands = PassiveSupport(HELD, (0.1, 0.2))
    at_rest = hands.torques_nm(0.0, (0.1, 0.2), (0.0, 0.0), G, (False, False), (0.0, 0.0))
    assert at_rest == pytest.approx(G)
    pushed = hands.torques_nm(0.001, (0.2, 0.2), (0.0, 0.0), G, (False, False), (0.0, 0.0))
    assert pushed[0] == pytest.approx(G[0] - HELD.stiffness_nm_per_rad[0] * 0.1)


def test_lets_go_once_the_drive_takes_the_load_and_catches_it_after() -> None:
    hands = PassiveSupport(HELD, (0.0, 0.0))
    q, w = (0.0, 0.0), (0.0, 0.0)
    hands.torques_nm(0.0, q, w, G, (True, True), (0.0, 0.0))  # enabled at zero torque
    assert hands.holding(0) and hands.holding(1)
    hands.torques_nm(0.01, q, w, G, (True, True), (2.0, 0.1))  # joint 1 driven
    hands.torques_nm(0.2, q, w, G, (True, True), (2.0, 0.1))
    assert not hands.holding(0) and hands.holding(1)
    caught = hands.torques_nm(0.3, (0.5, 0.0), w, G, (False, True), (0.0, 0.1))
    assert hands.holding(0) and hands.hold_rad(0, 0.3) == 0.5
    assert caught[0] == pytest.approx(G[0])


def test_a_hand_motion_is_minimum_jerk() -> None:
    hands = PassiveSupport(HELD, (0.0, 0.0))
    hands.move(1, 0.3, 1.0, 0.0, 0.0)
    assert hands.hold_rad(1, 0.5) == pytest.approx(0.15)
    assert hands.hold_rad(1, 2.0) == pytest.approx(0.3)


def test_nobody_there_gives_no_torque() -> None:
    hands = PassiveSupport(SupportParams(), (0.0, 0.0))
    assert hands.torques_nm(0.0, (1.0, 1.0), (1.0, 1.0), G, (False, False), (0.0, 0.0)) == (
        0.0,
        0.0,
    )
    assert not hands.holding(0)
    assert math.isfinite(hands.hold_rad(0, 0.0))
