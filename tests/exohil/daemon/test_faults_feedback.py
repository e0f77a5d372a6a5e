"""Feedback and drive faults in lockstep, asserted from the frames that went onto the bus.

Stale feedback (drive silent; replies dropped), drive-reported faults, stuck encoder, encoder
jump, drive reboot. Targets: docs/safety.md via ``TARGETS``. Every test also checks the
whole-run torque bound.
"""

import re
from collections.abc import Callable

import pytest
from daemon_support import (
    Rig,
    assert_detected,
    assert_reset_and_rearm_from_zero,
    assert_reset_refused,
    assert_safe_stop,
    assert_torque_within_limits,
    bus_records,
    fast_approach,
    first_tick,
    last_reply_tick,
    last_tick,
    replies,
)

from drives.mit import MitError
from exohil.safety import FaultKind
from sim_bus.config import parse_emulator
from sim_bus.faults import DriveFault, LinkFaults


def _stale_ticks(rig: Rig) -> int:
    """``safety.stale_feedback_s`` in ticks of the rig's rate."""
    cfg = rig.daemon.cfg
    return round(cfg.safety.stale_feedback_s * cfg.daemon.rate_hz)


def _stale_latency(rig: Rig, joint: int) -> tuple[int, int]:
    """(last tick with a reply from ``joint`` before the fault, ticks from it to the fault)."""
    fault_tick = rig.first_fault_tick()
    last = last_reply_tick(rig, joint, before=fault_tick)
    return last, fault_tick - last


@pytest.mark.slow
def test_silent_drive_is_stale_feedback(rig_factory: Callable[..., Rig]) -> None:
    """Fault: joint 1's drive goes silent (neither receives nor sends) after tick 300.

    Target: stale_feedback on joint 1 exactly ``safety.stale_feedback_s`` + one tick after its last
    reply on the bus (≤ TARGETS["stale_feedback"]), safe stop within the reaction target,
    latched; reset refused while the drive is silent, accepted once it answers again, and
    re-arming starts from zero torque.
    """
    rig = rig_factory()
    rig.actions[300] = lambda r: r.emulator.set_silent(0)
    rig.run(900)
    last, latency = _stale_latency(rig, 0)
    fault = assert_detected(rig, FaultKind.STALE_FEEDBACK, last, joint=1)
    assert latency == _stale_ticks(rig) + 1
    assert_torque_within_limits(rig)
    faulted_until = last_tick(rig)
    assert_reset_refused(rig, "joint 1: no fresh feedback")
    rig.emulator.set_silent(0, False)
    rig.run_more(5)
    assert_reset_and_rearm_from_zero(rig)
    assert_torque_within_limits(rig)
    assert_safe_stop(rig, fault, until=faulted_until)


@pytest.mark.slow
@pytest.mark.parametrize(
    "link",
    [LinkFaults(drop_rate_to_daemon=0.95), LinkFaults(drop_rate_to_drive=0.95)],
    ids=["replies-lost", "commands-lost"],
)
def test_high_drop_rate_is_stale_feedback(
    rig_factory: Callable[..., Rig], link: LinkFaults
) -> None:
    """Fault: from tick 300 on, 95 % of the drives' replies are lost, or 95 % of the daemon's
    commands (an MIT drive answers only the frames it receives).

    Target: stale_feedback on the first joint to go ``safety.stale_feedback_s`` + one tick without a
    reply on the bus, exactly then (≤ TARGETS["stale_feedback"]); safe stop within the reaction
    target, latched; once the link is healthy again reset is accepted and re-arming starts from
    zero torque.
    """
    rig = rig_factory()
    rig.actions[300] = lambda r: r.emulator.set_link_faults(link)
    rig.run(900)
    stats = rig.emulator.stats
    assert stats.dropped_to_daemon + stats.dropped_to_drive > 500
    joint = rig.daemon.core.faults[0].joint if rig.daemon.core.faults else 1
    assert joint is not None
    last, latency = _stale_latency(rig, joint - 1)
    fault = assert_detected(rig, FaultKind.STALE_FEEDBACK, last, joint=joint)
    assert latency == _stale_ticks(rig) + 1
    assert_torque_within_limits(rig)
    faulted_until = last_tick(rig)
    rig.emulator.set_link_faults(LinkFaults())
    rig.run_more(5)
    assert_reset_and_rearm_from_zero(rig)
    assert_torque_within_limits(rig)
    assert_safe_stop(rig, fault, until=faulted_until)


@pytest.mark.parametrize(
    "drive_fault",
    [DriveFault.OVER_TEMPERATURE, DriveFault.OVER_CURRENT, DriveFault.UNDER_VOLTAGE],
    ids=lambda f: f.value,
)
def test_drive_reported_fault(rig_factory: Callable[..., Rig], drive_fault: DriveFault) -> None:
    """Fault: joint 2's drive reports over-temperature / over-current / under-voltage (MIT
    error byte) after tick 300.

    Target: drive_fault on joint 2 with the MIT error code, ≤ TARGETS["drive_fault"] ticks after
    the first reply carrying it; safe stop within the reaction target, latched; reset refused
    while the drive reports the fault, accepted once it clears, re-arming from zero torque.
    """
    rig = rig_factory()
    rig.actions[300] = lambda r: r.emulator.set_drive_fault(1, drive_fault)
    rig.run(900)
    visible = first_tick(rig, 0, lambda rec: 1 in (r := replies(rig, rec)) and r[1].fault_code != 0)
    fault = assert_detected(rig, FaultKind.DRIVE_FAULT, visible, joint=2)
    code = int(MitError[drive_fault.name])
    name = drive_fault.value.replace("_", "-")  # by name: "error 1 (over-temperature)"
    assert fault.detail == f"drive fault error {code} ({name})"
    assert_torque_within_limits(rig)
    faulted_until = last_tick(rig)
    assert_reset_refused(
        rig, re.escape(f"joint 2: drive still reports fault error {code} ({name})")
    )
    rig.emulator.set_drive_fault(1, DriveFault.NONE)
    rig.run_more(5)
    assert_reset_and_rearm_from_zero(rig)
    assert_torque_within_limits(rig)
    assert_safe_stop(rig, fault, until=faulted_until)


def _frozen_from(rig: Rig, joint: int, after: int) -> int:
    """First tick > ``after`` whose reply position equals the previous tick's, for ``joint``."""
    positions = {
        tick: parts[joint].position_rad
        for tick, rec in bus_records(rig).items()
        if joint in (parts := replies(rig, rec))
    }
    for tick in sorted(positions):
        if tick > after and positions.get(tick - 1) == positions[tick]:
            return tick
    raise AssertionError(f"joint {joint + 1}'s position never froze after tick {after}")


def test_stuck_encoder_while_tracking_is_detected(rig_factory: Callable[..., Rig]) -> None:
    """Fault: joint 1's encoder freezes at tick 300 while the arm tracks the approach move
    (``daemon.approach_s`` = 1 s: the reference moves away from the frozen reading at
    ~0.8 rad/s).

    Target: stuck_encoder on joint 1 ≤ TARGETS["stuck_encoder"] ticks after the first frozen
    reply on the bus; safe stop within the reaction target, latched.
    """
    rig = rig_factory(fast_approach({"daemon": {"approach_s": 1.0}}))
    rig.actions[300] = lambda r: r.emulator.set_stuck_encoder(0)
    rig.run(900)
    visible = _frozen_from(rig, 0, after=300)
    fault = assert_detected(rig, FaultKind.STUCK_ENCODER, visible, joint=1)
    assert_torque_within_limits(rig)
    assert_safe_stop(rig, fault)


def test_stuck_encoder_during_the_paper_transient_is_detected(
    rig_factory: Callable[..., Rig],
) -> None:
    """Fault: joint 1's encoder freezes at tick 1100 of the paper scenario, in the middle of the
    approach (0.8 → 0.2 rad in 2.25 s), while the arm moves at ~0.5 rad/s.

    Target: stuck_encoder on joint 1 ≤ TARGETS["stuck_encoder"] ticks after the first frozen
    reply on the bus; safe stop within the reaction target. (The true arm, unobserved, keeps
    moving under the controller's torque.)
    """
    rig = rig_factory()
    rig.actions[1100] = lambda r: r.emulator.set_stuck_encoder(0)
    rig.run(1200)
    assert_torque_within_limits(rig)
    visible = _frozen_from(rig, 0, after=1100)
    drift = abs(rig.true_q_rad[last_tick(rig)][0] - rig.true_q_rad[visible][0])
    assert rig.daemon.core.faults, (
        f"stuck encoder not detected {last_tick(rig) - visible} ticks after the reading froze "
        f"(the true joint 1 moved {drift:.3f} rad meanwhile)"
    )
    fault = assert_detected(rig, FaultKind.STUCK_ENCODER, visible, joint=1)
    rig.run_more(600)
    assert_torque_within_limits(rig)
    assert_safe_stop(rig, fault)


def test_encoder_jump_is_a_position_jump(rig_factory: Callable[..., Rig]) -> None:
    """Fault: joint 1's encoder jumps by 0.1 rad after tick 300.

    Target: position_jump on joint 1 ≤ TARGETS["position_jump"] ticks after the first reply on
    the bus showing the jump; safe stop within the reaction target, latched.
    """
    rig = rig_factory()
    rig.actions[300] = lambda r: r.emulator.encoder_jump(0, 0.1)
    rig.run(900)
    positions = {
        tick: parts[0].position_rad
        for tick, rec in bus_records(rig).items()
        if 0 in (parts := replies(rig, rec))
    }
    visible = min(
        t for t in positions if t > 300 and abs(positions[t] - positions.get(t - 1, 0.0)) > 0.05
    )
    fault = assert_detected(rig, FaultKind.POSITION_JUMP, visible, joint=1)
    assert_torque_within_limits(rig)
    assert_safe_stop(rig, fault)


def test_drive_reboot_is_detected_as_stale_feedback(rig_factory: Callable[..., Rig]) -> None:
    """Fault: joint 1's drive power-cycles after tick 300: silent for ``boot_time_s``, then back
    out of motor mode (MIT replies cannot say so: ``drive_enabled`` is None).

    What is detected: stale_feedback on joint 1, ``stale_feedback_s`` + one tick after its last
    reply (≤ TARGETS["stale_feedback"]); safe stop within the reaction target, latched while the
    drive boots and after it answers again; then reset is accepted and re-arming enters motor
    mode on both drives again (the rebooted one included) from zero torque.
    """
    rig = rig_factory()
    rig.actions[300] = lambda r: r.emulator.reboot(0)
    rig.run(900)
    last, latency = _stale_latency(rig, 0)
    fault = assert_detected(rig, FaultKind.STALE_FEEDBACK, last, joint=1)
    assert latency == _stale_ticks(rig) + 1
    boot_ticks = round(
        parse_emulator(rig.daemon.cfg.emulator).boot_time_s * rig.daemon.cfg.daemon.rate_hz
    )
    back = first_tick(rig, fault.tick, lambda rec: 0 in replies(rig, rec))
    assert back - 300 >= boot_ticks, "the drive answers again only after booting"
    assert rig.emulator.drives[0].motor_mode is False
    assert_torque_within_limits(rig)
    faulted_until = last_tick(rig)
    assert_reset_and_rearm_from_zero(rig)
    assert all(drive.motor_mode for drive in rig.emulator.drives)
    assert_torque_within_limits(rig)
    assert_safe_stop(rig, fault, until=faulted_until)


def test_feedback_resuming_after_a_gap_is_not_a_position_jump(
    rig_factory: Callable[..., Rig],
) -> None:
    """Fault: joint 1's drive is silent for 50 ticks (ticks 301-350, a reboot's silence) while
    the arm, in safe stop, keeps moving slowly, then answers again.

    Target: the only fault recorded is stale_feedback: the first reply after the gap moved by
    what the arm moved during the whole gap, which is no encoder jump (the jump check must
    allow ``velocity_max · dt · jump_margin`` per tick *since the previous reply*).
    """
    rig = rig_factory()
    rig.actions[300] = lambda r: r.emulator.set_silent(0)
    rig.actions[350] = lambda r: r.emulator.set_silent(0, False)
    rig.run(600)
    faults = [(f.kind.value, f.joint, f.tick, f.detail) for f in rig.daemon.core.faults]
    assert faults and all(kind == "stale_feedback" for kind, *_ in faults), faults
    assert_torque_within_limits(rig)
