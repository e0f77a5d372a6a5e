"""MIT protocol conformance of the emulated drives, seen from the daemon's side of the bus.

The daemon's codec drives the emulator over the virtual bus in lockstep, and every assertion
is about what came back on the bus (or, for torque, what the drive applies to the true arm).
"""

import contextlib
import itertools
import math

import can
import pytest
from hypothesis import HealthCheck, assume, given, settings
from hypothesis import strategies as st
from sim_bus_support import TICK_S, Rig, RigFactory, count_rad, load_rig_config, lsb, unique_channel

from drives.errors import EncodeError
from drives.frame import CanFrame
from drives.mit import MitCodec, MitCommand, MitError, MitSpecial
from exohil.config import ExohilConfig
from sim_bus.config import parse_emulator


@pytest.fixture(scope="module")
def shipped(tmp_path_factory: pytest.TempPathFactory) -> tuple[ExohilConfig, MitCodec]:
    """The shipped vcan config on the virtual bus, loaded once (each example gets a channel)."""
    return load_rig_config(tmp_path_factory.mktemp("conformance"))


_REQUESTS = st.lists(
    st.tuples(
        st.sampled_from([0, 1, None]),  # joint 0, joint 1, or both
        st.one_of(
            st.sampled_from([MitSpecial.ENTER_MOTOR_MODE, MitSpecial.EXIT_MOTOR_MODE]),
            st.builds(
                MitCommand,
                position_rad=st.floats(-12.5, 12.5),
                velocity_rad_s=st.floats(-50.0, 50.0),
                kp_nm_per_rad=st.floats(0.0, 50.0),
                kd_nm_s_per_rad=st.floats(0.0, 5.0),
                torque_nm=st.floats(-65.0, 65.0),
            ),
        ),
    ),
    min_size=1,
    max_size=15,
)


def _frame(codec: MitCodec, joint: int, request: MitCommand | MitSpecial) -> CanFrame:
    if isinstance(request, MitSpecial):
        return codec.encode_special(joint, request)
    try:
        return codec.encode_command(joint, request).frame
    except EncodeError:
        assume(False)  # the command would be a special frame on the wire: not a command
        raise


@settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(requests=_REQUESTS)
def test_every_command_and_special_frame_gets_one_reply_on_the_reply_id(
    shipped: tuple[ExohilConfig, MitCodec],
    requests: list[tuple[int | None, MitCommand | MitSpecial]],
) -> None:
    """Each frame to a drive is answered once, in the same tick, on id 0 with data[0] = the
    driver id, 8 bytes, no error, whatever the command and the motor mode."""
    cfg, codec = shipped
    with contextlib.closing(Rig(cfg, codec, unique_channel())) as rig:
        for target, request in requests:
            joints = (0, 1) if target is None else (target,)
            frames = [_frame(codec, j, request) for j in joints]
            replies = rig.tick(frames)
            assert len(replies) == len(frames)
            for frame, reply in zip(frames, replies, strict=True):
                assert reply.arbitration_id == codec.reply_id == 0
                assert not reply.is_extended_id
                assert len(reply.data) == 8
                assert reply.data[0] == frame.arbitration_id
                assert reply.data[7] == MitError.NONE


def test_replies_use_the_driver_id_when_no_reply_id_is_configured(make_rig: RigFactory) -> None:
    """``reply_id: null``: each drive answers on its own arbitration id."""
    rig = make_rig(
        drives={
            "mit": {
                "reply_id": None,
                "joints": [
                    {"driver_id": 5, "model": "AK10-9-v1.1"},
                    {"driver_id": 9, "model": "AK10-9-v1.1"},
                ],
            }
        }
    )
    replies = rig.special(MitSpecial.EXIT_MOTOR_MODE)
    assert sorted((f.arbitration_id, f.data[0]) for f in replies) == [(5, 5), (9, 9)]


def test_commands_before_enter_motor_mode_apply_no_torque(rig: Rig) -> None:
    """Out of motor mode the drive answers commands but applies (and reports) zero torque."""
    for _ in range(20):
        replies = rig.by_joint(rig.torques((20.0, -15.0)))
        assert [len(r) for r in replies] == [1, 1]
        assert rig.emulator.applied_torques_nm() == (0.0, 0.0)
        for joint in (0, 1):
            assert abs(replies[joint][0].torque_nm) <= lsb(rig.codec, joint, "torque_nm")


def test_applied_torque_follows_the_command_through_the_current_loop_lag(rig: Rig) -> None:
    """In motor mode the applied torque is the first-order response (τ = current-loop time
    constant) to the decoded command, and each reply reports the torque applied so far."""
    tau = parse_emulator(rig.cfg.emulator).drive.current_loop_time_constant_s
    assert tau > 0.0
    rig.special(MitSpecial.ENTER_MOTOR_MODE)
    assert rig.emulator.applied_torques_nm() == (0.0, 0.0)
    decay = math.exp(-TICK_S / tau)
    expected = [0.0, 0.0]
    profile = [(10.0, -5.0)] * 3 + [(-20.0, 12.0)] * 3 + [(0.5, 0.25)] * 2
    for command in profile:
        batch = rig.codec.encode_torques(command)
        demand = []
        for frame in batch.frames:
            payload = rig.codec.decode_request(frame).payload
            assert isinstance(payload, MitCommand)
            demand.append(payload.torque_nm)
        replies = rig.by_joint(rig.tick(batch.frames))
        for j in (0, 1):
            assert replies[j][0].torque_nm == pytest.approx(
                expected[j], abs=lsb(rig.codec, j, "torque_nm")
            )
            expected[j] = demand[j] + (expected[j] - demand[j]) * decay
        assert rig.emulator.applied_torques_nm() == pytest.approx(expected, rel=1e-9, abs=1e-12)


def test_commanded_torque_moves_the_joint_against_the_passive_arm(make_rig: RigFactory) -> None:
    """The same torque commands move the arm in motor mode and leave it passive without:
    after 0.2 s the driven joints are ahead of the passive ones in the torque's direction."""
    driven, passive = make_rig(), make_rig()
    driven.special(MitSpecial.ENTER_MOTOR_MODE)
    passive.special(MitSpecial.EXIT_MOTOR_MODE)
    for _ in range(200):
        driven.torques((30.0, -20.0))
        passive.torques((30.0, -20.0))
    q_driven, q_passive = driven.emulator.state, passive.emulator.state
    assert q_driven.q1_rad - q_passive.q1_rad > 0.05
    assert q_driven.q2_rad - q_passive.q2_rad < -0.05
    assert passive.emulator.applied_torques_nm() == (0.0, 0.0)


def test_exit_motor_mode_stops_applying_commands(rig: Rig) -> None:
    """After exit, commands are answered but their torque is not applied: the applied torque
    only decays towards zero and is gone within a few ticks."""
    rig.special(MitSpecial.ENTER_MOTOR_MODE)
    for _ in range(5):
        rig.torques((25.0, -25.0))
    rig.special(MitSpecial.EXIT_MOTOR_MODE)
    magnitudes = [max(abs(t) for t in rig.emulator.applied_torques_nm())]
    for _ in range(20):
        assert [len(r) for r in rig.by_joint(rig.torques((25.0, -25.0)))] == [1, 1]
        magnitudes.append(max(abs(t) for t in rig.emulator.applied_torques_nm()))
    assert all(b <= a for a, b in itertools.pairwise(magnitudes))
    assert magnitudes[-1] < 1e-9


def test_exit_motor_mode_drops_torque_at_once(rig: Rig) -> None:
    """Leaving motor mode disables the drive: zero torque at once, as a fault or a reboot do
    (``TorqueActuator.reset``: "drive disabled, rebooted or faulted")."""
    rig.special(MitSpecial.ENTER_MOTOR_MODE)
    for _ in range(5):
        rig.torques((25.0, -25.0))
    assert min(abs(t) for t in rig.emulator.applied_torques_nm()) > 20.0
    rig.special(MitSpecial.EXIT_MOTOR_MODE)
    assert rig.emulator.applied_torques_nm() == (0.0, 0.0)


def test_reply_position_and_velocity_match_the_true_plant(rig: Rig) -> None:
    """Every reply is the true state at the tick it answers, within one encoder count plus
    one codec LSB (position) and one count per physics step plus one LSB (velocity)."""
    codec, cfg = rig.codec, rig.cfg
    count = count_rad(cfg)
    h = rig.emulator.physics_period_s
    rig.special(MitSpecial.ENTER_MOTOR_MODE)
    fastest = 0.0
    for k in range(600):
        torques = (40.0, -25.0) if k < 300 else (-40.0, 25.0)
        replies = rig.by_joint(rig.torques(torques))
        x = rig.state_at_reply
        for j, (q, w) in enumerate(((x.q1_rad, x.w1_rad_s), (x.q2_rad, x.w2_rad_s))):
            (reply,) = replies[j]
            assert abs(reply.position_rad - q) <= count + lsb(codec, j, "position_rad")
            assert abs(reply.velocity_rad_s - w) <= count / h + lsb(codec, j, "velocity_rad_s")
            # no thermal model in this rig (build_emulator without thermal): ambient
            assert reply.temperature_c == rig.emulator.drives[j].hw.temperature_c() == 25.0
            assert reply.error is MitError.NONE
            fastest = max(fastest, abs(w))
    assert fastest > 1.0, "the motion was too slow for the velocity check to mean anything"


def test_set_zero_answers_then_is_silent_then_reports_relative_position(
    make_rig: RigFactory,
) -> None:
    """FE: the reply reads 0, the drive then ignores frames for zero_silence_s (the other
    drive answers throughout), and later replies read the angle from the new zero."""
    silence_s = 0.05
    rig = make_rig({"mit": {"zero_silence_s": silence_s}})
    codec, count = rig.codec, count_rad(rig.cfg)
    tolerance = count + lsb(codec, 0, "position_rad")
    (zero_reply,), _ = rig.by_joint(rig.special(MitSpecial.SET_ZERO, joints=(0,)))
    assert abs(zero_reply.position_rad) <= lsb(codec, 0, "position_rad")
    q_at_zero = rig.state_at_reply.q1_rad
    silent_ticks = 0
    while True:
        replies = rig.by_joint(rig.special(MitSpecial.EXIT_MOTOR_MODE))
        assert len(replies[1]) == 1
        if replies[0]:
            break
        silent_ticks += 1
        assert silent_ticks < 10 * silence_s / TICK_S, "the drive never answered again"
    assert silence_s / TICK_S - 1 <= silent_ticks <= silence_s / TICK_S + 1
    (reply,) = replies[0]
    relative = rig.state_at_reply.q1_rad - q_at_zero
    assert abs(reply.position_rad - relative) <= 2 * tolerance
    assert abs(reply.position_rad - rig.state_at_reply.q1_rad) > 0.5


@pytest.mark.parametrize("length", range(8))
def test_malformed_frame_is_counted_and_not_answered(rig: Rig, length: int) -> None:
    """A frame of the wrong length to a drive id: counted in hw.malformed_rx, no reply; the
    drive still answers the next valid frame."""
    assert rig.tick([CanFrame(rig.codec.drive_ids[0], bytes(length))]) == []
    assert rig.emulator.drives[0].hw.malformed_rx == 1
    assert rig.emulator.drives[1].hw.malformed_rx == 0
    replies = rig.by_joint(rig.special(MitSpecial.EXIT_MOTOR_MODE, joints=(0,)))
    assert [len(r) for r in replies] == [1, 0]


def test_remote_frame_to_a_drive_is_counted_by_the_runner_and_not_answered(rig: Rig) -> None:
    """A remote frame on a drive's id (sent by a third node) is malformed for the emulator:
    the bus runner counts it, no drive sees it, nothing is sent back."""
    with can.Bus(interface="virtual", channel=rig.cfg.bus.channel, ignore_config=True) as node:
        node.send(
            can.Message(
                arbitration_id=rig.codec.drive_ids[0],
                is_remote_frame=True,
                dlc=8,
                is_extended_id=False,
            )
        )
        assert rig.tick() == []
    assert rig.runner.malformed_rx == 1
    assert rig.emulator.stats.rx == 0
    assert [d.hw.malformed_rx for d in rig.emulator.drives] == [0, 0]
