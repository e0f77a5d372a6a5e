"""Every fault the emulator injects is observable on the bus, from the daemon's side.

Each test injects through the emulator's API (or the config's ``emulator.faults``), drives
the rig in lockstep, and asserts on the frames the daemon's transport received, with the
emulator's own counters as the cross-check.
"""

import math
from collections import Counter

import pytest
from sim_bus_support import TICK_S, Rig, RigFactory, count_rad, lsb

from drives.codec import JointFeedback, collect_feedback
from drives.mit import MitError, MitSpecial
from sim_bus.faults import DriveFault, LinkFaults
from sim_bus.mit_drive import MitEmulatedDrive


def _binomial_bound(n: int, p: float) -> float:
    """Four standard deviations of a binomial count."""
    return 4.0 * math.sqrt(n * p * (1.0 - p))


def _ticks_until_reply(rig: Rig, joint: int, limit: int = 100) -> int:
    """Send one special frame to ``joint``, then count ticks until its reply arrives."""
    received = rig.special(MitSpecial.EXIT_MOTOR_MODE, joints=(joint,))
    ticks = 1
    while not received:
        assert ticks < limit, "no reply"
        received = rig.tick()
        ticks += 1
    assert len(received) == 1
    return ticks


# -- link faults --------------------------------------------------------------------------


@pytest.mark.parametrize("direction", ["to_drive", "to_daemon"])
def test_drops_lose_frames_at_the_configured_rate(rig: Rig, direction: str) -> None:
    """With drop rate p in one direction, the daemon gets replies for ≈ (1 − p) of its
    commands (within 4σ), and every missing reply is one the emulator counts as dropped."""
    rate = 0.2
    rig.emulator.set_link_faults(LinkFaults(**{f"drop_rate_{direction}": rate}))
    ticks = 1000
    replies = 0
    for _ in range(ticks):
        replies += len(rig.torques((0.0, 0.0)))
    sent = 2 * ticks
    stats = rig.emulator.stats
    dropped = stats.dropped_to_drive if direction == "to_drive" else stats.dropped_to_daemon
    other = stats.dropped_to_daemon if direction == "to_drive" else stats.dropped_to_drive
    assert dropped == sent - replies
    assert other == 0
    assert abs(dropped - rate * sent) <= _binomial_bound(sent, rate)
    assert rig.transport.stats.rx == replies


def test_latency_delays_each_reply_by_two_one_way_delays(rig: Rig) -> None:
    """latency_s each way: the drive acts on a frame latency_s after it was sent, and its
    reply reaches the daemon 2·latency/tick ticks after the frame (one tick without latency)."""
    assert _ticks_until_reply(rig, 0) == 1
    latency_s = 0.005
    one_way = round(latency_s / TICK_S)
    rig.emulator.set_link_faults(LinkFaults(latency_s=latency_s))
    drive = rig.emulator.drives[1]
    assert isinstance(drive, MitEmulatedDrive)
    received = rig.special(MitSpecial.ENTER_MOTOR_MODE, joints=(1,))  # tick 1 ...
    received += rig.idle(one_way - 1)  # ... to tick latency/tick: in flight
    assert not drive.motor_mode
    received += rig.idle(1)  # the tick starting latency_s after the send
    assert drive.motor_mode
    received += rig.idle(one_way - 2)  # up to tick 2·latency/tick − 1
    assert received == []
    assert len(rig.tick()) == 1  # tick 2·latency/tick
    assert _ticks_until_reply(rig, 0) == 2 * one_way
    rig.emulator.set_link_faults(LinkFaults())
    assert _ticks_until_reply(rig, 1) == 1


def test_latency_holds_a_steady_stream_back_by_the_same_number_of_ticks(rig: Rig) -> None:
    """Commanding every tick under latency: nothing for the first 2·latency/tick − 1 ticks,
    then two replies a tick, and the shift is exact: all sent frames are answered."""
    latency_s = 0.003
    rig.emulator.set_link_faults(LinkFaults(latency_s=latency_s))
    delay = round(2 * latency_s / TICK_S)
    counts = [len(rig.torques((0.0, 0.0))) for _ in range(30)]
    assert counts[: delay - 1] == [0] * (delay - 1)
    assert counts[delay - 1 :] == [2] * (30 - delay + 1)


def test_jitter_spreads_reply_delays_within_bounds(rig: Rig) -> None:
    """jitter_s: each way adds uniform [0, jitter] delay, so the round trip varies between
    one tick and 1 + 2·jitter/tick ticks, taking several distinct values."""
    jitter_s = 0.004
    rig.emulator.set_link_faults(LinkFaults(jitter_s=jitter_s))
    delays = Counter(_ticks_until_reply(rig, 0) for _ in range(60))
    assert min(delays) >= 1
    assert max(delays) <= 1 + round(2 * jitter_s / TICK_S)
    assert len(delays) >= 4


def test_duplicates_repeat_a_reply_byte_for_byte(rig: Rig) -> None:
    """duplicate_rate: some replies arrive twice, identical, in the same tick; the number of
    extra frames equals stats.duplicated and matches the rate within 4σ."""
    rate = 0.3
    rig.emulator.set_link_faults(LinkFaults(duplicate_rate=rate))
    ticks = 500
    extra = 0
    for _ in range(ticks):
        frames = rig.torques((0.0, 0.0))
        per_joint: dict[int, list[bytes]] = {}
        for frame in frames:
            per_joint.setdefault(frame.data[0], []).append(frame.data)
        assert sorted(per_joint) == [1, 2]
        for copies in per_joint.values():
            assert len(copies) in (1, 2)
            assert len(set(copies)) == 1
            extra += len(copies) - 1
    assert extra == rig.emulator.stats.duplicated
    assert abs(extra - rate * 2 * ticks) <= _binomial_bound(2 * ticks, rate)


# -- joint faults -------------------------------------------------------------------------


def test_stuck_encoder_freezes_the_reported_position_while_the_joint_moves(rig: Rig) -> None:
    """While stuck, joint 1's replies repeat one position (velocity 0) as the true joint
    moves; released, they track the truth again."""
    rig.special(MitSpecial.ENTER_MOTOR_MODE)
    rig.emulator.set_stuck_encoder(0)
    q_start = rig.emulator.state.q1_rad
    reported = set()
    for _ in range(200):
        replies = rig.by_joint(rig.torques((30.0, 0.0)))
        reported.add(replies[0][0].position_rad)
        assert abs(replies[0][0].velocity_rad_s) <= lsb(rig.codec, 0, "velocity_rad_s")
    assert len(reported) == 1
    assert rig.emulator.state.q1_rad - q_start > 0.02
    rig.emulator.set_stuck_encoder(0, stuck=False)
    replies = rig.by_joint(rig.torques((0.0, 0.0)))
    tolerance = count_rad(rig.cfg) + lsb(rig.codec, 0, "position_rad")
    assert abs(replies[0][0].position_rad - rig.state_at_reply.q1_rad) <= tolerance


def test_encoder_jump_shows_in_the_next_reply(rig: Rig) -> None:
    """After encoder_jump(delta), the next reply's position exceeds the true angle by delta
    (within a count and an LSB); the other joint is unaffected."""
    delta = 0.3
    tolerance = count_rad(rig.cfg) + lsb(rig.codec, 0, "position_rad")
    rig.emulator.encoder_jump(0, delta)
    replies = rig.by_joint(rig.special(MitSpecial.EXIT_MOTOR_MODE))
    truth = rig.state_at_reply
    assert abs(replies[0][0].position_rad - (truth.q1_rad + delta)) <= tolerance
    assert abs(replies[1][0].position_rad - truth.q2_rad) <= tolerance


def test_encoder_jump_persists_in_later_replies(rig: Rig) -> None:
    """An encoder that jumped keeps reading delta off: a slipped encoder does not heal at the
    next physics step (else the jump is only visible to frames handled before that step)."""
    delta = 0.3
    tolerance = count_rad(rig.cfg) + lsb(rig.codec, 0, "position_rad")
    rig.emulator.encoder_jump(0, delta)
    rig.special(MitSpecial.EXIT_MOTOR_MODE)
    for _ in range(10):
        replies = rig.by_joint(rig.special(MitSpecial.EXIT_MOTOR_MODE))
        assert abs(replies[0][0].position_rad - (rig.state_at_reply.q1_rad + delta)) <= tolerance


@pytest.mark.parametrize("fault", [f for f in DriveFault if f is not DriveFault.NONE])
def test_drive_fault_is_reported_and_disables_torque_until_cleared_and_re_entered(
    rig: Rig, fault: DriveFault
) -> None:
    """A drive fault: the error byte carries the MIT code, torque drops to 0 at once and stays
    0 despite commands and enter-motor-mode; cleared, the byte reads 0 but torque returns only
    after enter-motor-mode is sent again."""
    code = MitError[fault.name]
    rig.special(MitSpecial.ENTER_MOTOR_MODE)
    for _ in range(5):
        rig.torques((10.0, 10.0))
    assert rig.emulator.applied_torques_nm()[0] > 9.0
    rig.emulator.set_drive_fault(0, fault)
    assert rig.emulator.applied_torques_nm()[0] == 0.0
    for request in ("torque", "enter", "torque", "torque"):
        frames = (
            rig.torques((10.0, 10.0))
            if request == "torque"
            else rig.special(MitSpecial.ENTER_MOTOR_MODE)
        )
        faulted, healthy = sorted(frames, key=lambda f: f.data[0])
        assert faulted.data[7] == code
        assert healthy.data[7] == MitError.NONE
        assert rig.emulator.applied_torques_nm()[0] == 0.0
    feedback = collect_feedback(rig.codec, [faulted], (JointFeedback(), JointFeedback())).joints
    assert feedback[0].fault_code == code
    # an injected over-temperature reports at least 95 °C; else the winding (ambient here)
    expected_temperature = 95.0 if fault is DriveFault.OVER_TEMPERATURE else 25.0
    assert faulted.data[6] == expected_temperature
    rig.emulator.set_drive_fault(0, DriveFault.NONE)
    for _ in range(3):
        (cleared, _) = sorted(rig.torques((10.0, 10.0)), key=lambda f: f.data[0])
        assert cleared.data[7] == MitError.NONE
        assert rig.emulator.applied_torques_nm()[0] == 0.0
    rig.special(MitSpecial.ENTER_MOTOR_MODE)
    for _ in range(5):
        rig.torques((10.0, 10.0))
    assert rig.emulator.applied_torques_nm()[0] > 9.0


def test_silent_drive_sends_nothing_until_released(rig: Rig) -> None:
    """A silent drive sends nothing while silent (the other keeps answering) and answers
    again when released."""
    rig.emulator.set_silent(1)
    for _ in range(50):
        replies = rig.by_joint(rig.torques((0.0, 0.0)))
        assert [len(r) for r in replies] == [1, 0]
    rig.emulator.set_silent(1, silent=False)
    assert [len(r) for r in rig.by_joint(rig.torques((0.0, 0.0)))] == [1, 1]


def test_silent_drive_does_not_receive_enter_motor_mode(rig: Rig) -> None:
    """Frames sent to a silent drive are lost: enter-motor-mode sent meanwhile has no effect."""
    rig.emulator.set_silent(0)
    rig.special(MitSpecial.ENTER_MOTOR_MODE)
    rig.emulator.set_silent(0, silent=False)
    for _ in range(5):
        rig.torques((10.0, 10.0))
    applied = rig.emulator.applied_torques_nm()
    assert applied[0] == 0.0
    assert applied[1] > 9.0


def test_reboot_is_silent_for_boot_time_then_answers_out_of_motor_mode(
    make_rig: RigFactory,
) -> None:
    """Reboot: torque off at once, no replies for boot_time_s, then replies; commanded torque
    is not applied until enter-motor-mode is sent again."""
    boot_s = 0.02
    rig = make_rig({"boot_time_s": boot_s})
    rig.special(MitSpecial.ENTER_MOTOR_MODE)
    for _ in range(5):
        rig.torques((10.0, 10.0))
    rig.emulator.reboot(0)
    assert rig.emulator.applied_torques_nm()[0] == 0.0
    silent = 0
    while not rig.by_joint(rig.torques((10.0, 10.0)))[0]:
        silent += 1
        assert silent < 10 * boot_s / TICK_S, "the drive never came back"
    assert boot_s / TICK_S - 1 <= silent <= boot_s / TICK_S + 1
    for _ in range(10):
        replies = rig.by_joint(rig.torques((10.0, 10.0)))
        assert [len(r) for r in replies] == [1, 1]
        assert rig.emulator.applied_torques_nm()[0] == 0.0
    assert rig.emulator.applied_torques_nm()[1] > 9.0
    rig.special(MitSpecial.ENTER_MOTOR_MODE, joints=(0,))
    for _ in range(5):
        rig.torques((10.0, 10.0))
    assert rig.emulator.applied_torques_nm()[0] > 9.0


def test_reboot_forgets_the_zero_offset(make_rig: RigFactory) -> None:
    """A zero set with FE is lost on reboot: replies read the absolute angle again."""
    rig = make_rig({"mit": {"zero_silence_s": 0.005}, "boot_time_s": 0.005})
    tolerance = count_rad(rig.cfg) + lsb(rig.codec, 0, "position_rad")
    rig.special(MitSpecial.SET_ZERO, joints=(0,))
    rig.idle(10)
    (relative,), _ = rig.by_joint(rig.special(MitSpecial.EXIT_MOTOR_MODE))
    assert abs(relative.position_rad) < 0.01
    rig.emulator.reboot(0)
    rig.idle(10)
    (absolute,), _ = rig.by_joint(rig.special(MitSpecial.EXIT_MOTOR_MODE))
    assert abs(absolute.position_rad - rig.state_at_reply.q1_rad) <= tolerance


# -- bus faults ---------------------------------------------------------------------------


def test_babble_reaches_the_daemon_as_frames_it_cannot_decode(rig: Rig) -> None:
    """Babble on the reply id: the daemon receives every garbage frame, the codec rejects
    them (decode errors counted), and the real replies still decode."""
    rig.emulator.set_babble(400.0)
    feedback: tuple[JointFeedback, ...] = (JointFeedback(), JointFeedback())
    received = errors = 0
    for _ in range(300):
        frames = rig.torques((0.0, 0.0))
        received += len(frames)
        batch = collect_feedback(rig.codec, frames, feedback)
        errors += len(batch.errors)
        feedback = batch.joints
        assert all(j.fresh for j in feedback)
    babble = rig.emulator.stats.babble
    assert babble > 50
    assert received == 2 * 300 + babble
    assert babble - 2 <= errors <= babble
    rig.emulator.set_babble(0.0)
    before = rig.emulator.stats.babble
    rig.idle(100)
    assert rig.emulator.stats.babble == before


def test_error_frames_are_counted_by_the_daemons_transport(rig: Rig) -> None:
    """Injected error frames reach the daemon: Transport.stats.error_frames counts each one
    the emulator sent."""
    rig.emulator.set_error_frames(500.0)
    rig.idle(200)
    sent = rig.emulator.stats.error_frames
    assert sent > 50
    rig.emulator.set_error_frames(0.0)
    rig.idle(5)
    assert rig.transport.stats.error_frames == sent


def test_error_frames_are_counted_when_the_transport_installs_no_filters(
    make_rig: RigFactory,
) -> None:
    """Control case for the test above: with ``bus.install_filters: false`` the same error
    frames are counted, so what hides them is the id filter on the daemon's bus."""
    rig = make_rig(bus={"install_filters": False})
    rig.emulator.set_error_frames(500.0)
    rig.idle(200)
    rig.emulator.set_error_frames(0.0)
    rig.idle(5)
    assert rig.transport.stats.error_frames == rig.emulator.stats.error_frames > 50


def test_error_frames_do_not_hold_back_replies(rig: Rig) -> None:
    """With error frames on the bus, every reply of a tick is still drained that tick."""
    rig.emulator.set_error_frames(1000.0)
    for _ in range(100):
        assert len(rig.torques((0.0, 0.0))) == 2


# -- faults from the config ---------------------------------------------------------------


def test_config_silent_joint_never_answers(make_rig: RigFactory) -> None:
    """``emulator.faults.joints: [{silent: true}, {}]``: joint 1 never answers, joint 2 does."""
    rig = make_rig({"faults": {"joints": [{"silent": True}, {}]}})
    rig.special(MitSpecial.ENTER_MOTOR_MODE)
    for _ in range(100):
        replies = rig.by_joint(rig.torques((5.0, 5.0)))
        assert [len(r) for r in replies] == [0, 1]
    assert rig.emulator.applied_torques_nm()[0] == 0.0


def test_config_drive_fault_and_stuck_encoder_are_present_from_the_first_reply(
    make_rig: RigFactory,
) -> None:
    """A configured drive fault shows in the very first reply; a configured stuck encoder
    never moves although the joint does."""
    rig = make_rig(
        {"faults": {"joints": [{"drive_fault": "over_temperature"}, {"stuck_encoder": True}]}}
    )
    first = sorted(rig.special(MitSpecial.ENTER_MOTOR_MODE), key=lambda f: f.data[0])
    assert first[0].data[7] == MitError.OVER_TEMPERATURE
    assert first[0].data[6] == 95
    assert first[1].data[7] == MitError.NONE
    positions = set()
    q2_start = rig.emulator.state.q2_rad
    for _ in range(200):
        replies = rig.by_joint(rig.torques((5.0, 20.0)))
        positions.add(replies[1][0].position_rad)
    assert len(positions) == 1
    assert abs(rig.emulator.state.q2_rad - q2_start) > 0.02
    assert rig.emulator.applied_torques_nm()[0] == 0.0


def test_config_link_faults_apply_from_the_start(make_rig: RigFactory) -> None:
    """``emulator.faults.link.latency_s`` delays the very first reply."""
    rig = make_rig({"faults": {"link": {"latency_s": 0.004}}})
    assert _ticks_until_reply(rig, 0) == 8


def test_config_babble_rate_applies_from_the_start(make_rig: RigFactory) -> None:
    """``emulator.faults.babble_rate_hz`` puts garbage on the bus with no API call."""
    rig = make_rig({"faults": {"babble_rate_hz": 500.0}})
    frames = rig.idle(100)
    assert len(frames) == rig.emulator.stats.babble > 10


def test_encoder_creep_steps_the_reading_unseen_by_the_velocity_estimate(rig: Rig) -> None:
    """encoder_creep(step, interval, n): the reported position drifts from the truth by one
    step per interval, n times (then stays off by n·step); the reported velocity does not see
    the steps (the joint is at rest: it stays within an LSB of zero)."""
    step, interval_ticks, steps = 0.004, 5, 6
    tolerance = count_rad(rig.cfg) + lsb(rig.codec, 0, "position_rad")
    rig.emulator.encoder_creep(0, step, interval_ticks * TICK_S, steps)
    offsets = []
    for _ in range(interval_ticks * (steps + 3)):
        replies = rig.by_joint(rig.special(MitSpecial.EXIT_MOTOR_MODE))
        offsets.append(replies[0][0].position_rad - rig.state_at_reply.q1_rad)
        assert abs(replies[0][0].velocity_rad_s) <= lsb(rig.codec, 0, "velocity_rad_s")
        assert abs(replies[1][0].position_rad - rig.state_at_reply.q2_rad) <= tolerance
    levels = [round(o / step) for o in offsets]
    assert levels == sorted(levels) and levels[-1] == steps
    assert all(abs(o - lvl * step) <= tolerance for o, lvl in zip(offsets, levels, strict=True))
    assert [levels.count(k) for k in range(1, steps)] == [interval_ticks] * (steps - 1)


def test_drop_next_frame_loses_only_that_frame_once(rig: Rig) -> None:
    """drop_next_frame(joint, data): the next frame to that drive with exactly those bytes is
    lost (counted as dropped), once; the other drive's copy and later copies pass. A lost MIT
    "enter motor mode" leaves that drive out of motor mode: it applies no torque."""
    enter = rig.codec.encode_special(0, MitSpecial.ENTER_MOTOR_MODE).data
    rig.emulator.drop_next_frame(0, enter)
    received = rig.special(MitSpecial.ENTER_MOTOR_MODE)
    drives = rig.emulator.drives
    assert isinstance(drives[0], MitEmulatedDrive) and isinstance(drives[1], MitEmulatedDrive)
    assert [r.driver_id for r in rig.by_joint(received)[1]] == [rig.codec.drive_ids[1]]
    assert rig.by_joint(received)[0] == []
    assert (drives[0].motor_mode, drives[1].motor_mode) == (False, True)
    assert rig.emulator.stats.dropped_to_drive == 1
    for _ in range(5):
        rig.torques((5.0, 5.0))
    assert rig.emulator.applied_torques_nm()[0] == 0.0
    assert abs(rig.emulator.applied_torques_nm()[1] - 5.0) < 0.01
    rig.special(MitSpecial.ENTER_MOTOR_MODE)
    assert drives[0].motor_mode and rig.emulator.stats.dropped_to_drive == 1


def test_corrupt_frames_arrive_with_one_bit_flipped(rig: Rig) -> None:
    """With corrupt_rate_to_daemon p, ≈ p of the drives' replies (within 4σ) reach the daemon
    with exactly one data bit flipped against the reply the drive sent, and the emulator
    counts them; none is lost. (Out of motor mode, braked, each drive sends the same reply
    every tick: the two most common payloads are the true ones.)"""
    rate, ticks = 0.3, 400
    rig.emulator.set_link_faults(LinkFaults(corrupt_rate_to_daemon=rate))
    received = [frame for _ in range(ticks) for frame in rig.torques((0.0, 0.0))]
    assert len(received) == 2 * ticks
    corrupted = rig.emulator.stats.corrupted
    assert abs(corrupted - rate * 2 * ticks) <= _binomial_bound(2 * ticks, rate)
    # at rest the drives keep sending the same reply: a corrupted one differs in one bit
    clean = Counter(f.data for f in received).most_common(2)
    references = {data for data, _ in clean}
    flipped = 0
    for frame in received:
        if frame.data in references:
            continue
        distances = [
            sum(bin(a ^ b).count("1") for a, b in zip(frame.data, ref, strict=True))
            for ref in references
        ]
        assert min(distances) == 1, frame.data.hex()
        flipped += 1
    assert flipped == corrupted
