"""The daemon's lifecycle in lockstep: discover, arm from zero torque, track, stop, faults."""

from collections.abc import Callable

import pytest
from daemon_support import TARGETS, Rig, fast_approach

from drives.mit import MitSpecial
from exohil.modes import Event, Mode, TransitionError
from exohil.safety import FaultKind
from sim_bus.faults import DriveFault


@pytest.mark.slow
def test_a_timed_run_discovers_arms_tracks_and_stops(rig_factory: Callable[..., Rig]) -> None:
    """Enter motor mode once, approach the paper trajectory's start (2.25 s), track it, ramp
    down, exit motor mode."""
    rig = rig_factory(duration_s=5.25)
    rig.run(max_ticks=7000)
    core = rig.daemon.core
    assert core.faults == []
    modes = [c.new for c in core.changes]
    assert modes == [
        Mode.DISCOVERING,
        Mode.READY,
        Mode.ARMED,
        Mode.STOPPING,
        Mode.READY,
        Mode.STOPPED,
    ]
    enters = [t.tick for t in rig.ticks for _, s in t.specials if s == MitSpecial.ENTER_MOTOR_MODE]
    exits = [t.tick for t in rig.ticks for _, s in t.specials if s == MitSpecial.EXIT_MOTOR_MODE]
    assert len(enters) == 2 and len(set(enters)) == 1
    assert exits and min(exits) > max(enters)
    first_torque = next(t for t in rig.ticks if t.tick > enters[0] and t.commands)
    assert all(abs(tau) < 60.0 for tau, _ in first_torque.commands.values())
    trace = rig.recorder.trace(core.dt_s)
    assert trace is not None
    assert trace.t_s[-1] == pytest.approx(5.25, abs=0.002)
    error = abs(trace.q_rad - trace.q_ref_rad)
    assert error[trace.t_s > 4.75].max() < 0.01


def test_commanded_torque_never_exceeds_the_limit(rig_factory: Callable[..., Rig]) -> None:
    """With a low torque limit the supervisor clamps every command on the bus."""
    limits = {
        "position_hard_rad": [-0.5, 2.5],
        "position_soft_rad": [-0.3, 2.3],
        "torque_max_nm": 20.0,
    }
    rig = rig_factory(fast_approach({"safety": {"joints": [limits, limits]}}), duration_s=0.5)
    rig.run(max_ticks=1000)
    torques = [abs(t) for rec in rig.ticks for t, _ in rec.commands.values()]
    assert max(torques) <= 20.0 + 0.032  # one MIT torque LSB at ±65 N·m
    assert rig.daemon.core.counters.supervisor_clamps > 0


def test_drive_fault_reaction_from_the_bus(rig_factory: Callable[..., Rig]) -> None:
    """An over-current fault at tick 300 is detected next tick; safe torque follows at once."""
    rig = rig_factory(duration_s=2.0)
    rig.actions[300] = lambda r: r.emulator.set_drive_fault(1, DriveFault.OVER_CURRENT)
    rig.run(max_ticks=3000)
    detection, reaction = TARGETS["drive_fault"]
    assert detection is not None and reaction is not None
    fault_tick = rig.first_fault_tick()
    assert rig.daemon.core.faults[0].kind is FaultKind.DRIVE_FAULT
    assert fault_tick - 300 <= detection
    assert rig.safe_tick_after(fault_tick) - fault_tick <= reaction
    # latched: stays faulted, no torque, until reset
    later = [rec for rec in rig.ticks if rec.tick > fault_tick + 1]
    assert all(rec.mode == "fault" for rec in later[:-1])
    assert later[-1].mode == "stopped"  # the frames sent on closing
    assert all(rec.commands == {} or rig.is_safe(rec) for rec in later)
    damped = [rec for rec in later if rec.commands][:100]
    assert all(kd > 0.5 for rec in damped for _, kd in rec.commands.values())


def test_arm_is_refused_while_faulted_and_reset_needs_health(
    rig_factory: Callable[..., Rig],
) -> None:
    """Re-arm only after an explicit reset, and reset only once the drive fault has cleared."""
    rig = rig_factory()
    rig.actions[100] = lambda r: r.emulator.set_drive_fault(0, DriveFault.OVER_TEMPERATURE)
    rig.run(max_ticks=800)
    core = rig.daemon.core
    assert core.mode is Mode.FAULT
    arm = rig.daemon.loop.request(Event.ARM)
    reset = rig.daemon.loop.request(Event.RESET)
    rig.run_more(5)
    with pytest.raises(TransitionError, match="arm needs mode ready"):
        arm.result(timeout=0)
    with pytest.raises(TransitionError, match=r"still reports fault error \d \("):
        reset.result(timeout=0)
    rig.emulator.set_drive_fault(0, DriveFault.NONE)
    rig.run_more(5)
    reset = rig.daemon.loop.request(Event.RESET)
    rig.run_more(5)
    assert reset.result(timeout=0).startswith("reset")
    assert core.mode is Mode.READY
    arm = rig.daemon.loop.request(Event.ARM)
    rig.run_more(20)
    assert arm.result(timeout=0) == "armed"
    assert core.mode is Mode.ARMED


def test_a_timed_run_that_faults_before_arming_ends(rig_factory: Callable[..., Rig]) -> None:
    """A drive fault while the daemon waits to arm (auto-arm off): the timed run still ends once
    the safe stop has settled, with the fault latched — it does not poll forever."""
    rig = rig_factory({"daemon": {"auto_arm": False}}, duration_s=2.0)
    rig.actions[20] = lambda r: r.emulator.set_drive_fault(0, DriveFault.OVER_TEMPERATURE)
    rig.run(max_ticks=5000)
    core = rig.daemon.core
    assert not core.armed_once
    # the drive's error byte, and its 95 °C report at or above safety.thermal.limit_c (90 °C)
    assert [f.kind for f in core.faults] == [
        FaultKind.DRIVE_FAULT,
        FaultKind.MOTOR_OVER_TEMPERATURE,
    ]
    fault_change = next(c for c in core.changes if c.new is Mode.FAULT)
    settle_ticks = round((core.daemon.fault_damping_s + 2 * core.dt_s) * core.daemon.rate_hz)
    assert rig.loop.tick_index - fault_change.tick <= settle_ticks + 1
    assert core.mode is Mode.STOPPED
    assert all(rec.commands == {} or rig.is_safe(rec) for rec in rig.ticks)
