"""Loop stalls in lockstep: the daemon not running for 20-400 ms while its drives keep time.

The simulated clock's next wait returns late by the stall; the loop skips the periods it
missed and advances the in-process emulator through the stall before any frame of the late
tick goes out (plant time is loop time), so the emulated drives' watchdog meets the stall as
real drives' would. Everything is read from the bus (a passive tap), the core's records and
the emulator's state.
"""

from collections.abc import Callable

import pytest
from daemon_support import (
    Rig,
    assert_reset_and_rearm_from_zero,
    assert_safe_stop,
    assert_torque_within_limits,
    bus_records,
    last_tick,
    replies,
)

from exohil.modes import Mode
from exohil.safety import FaultKind
from sim_bus.bus_runner import BusRunner

STALL_AT = 300
"""The tick after which the daemon stalls (armed and tracking by then)."""


class ServiceLog:
    """The loop's in-process emulator, recording every advance: (dt, emulator time after it,
    applied torques after it, watchdog trips after it)."""

    def __init__(self, runner: BusRunner) -> None:
        self.runner = runner
        self.calls: list[tuple[float, float, tuple[float, ...], tuple[int, ...]]] = []

    def service(self, dt_s: float) -> None:
        """Advance the wrapped runner, then record."""
        self.runner.service(dt_s)
        emulator = self.runner.emulator
        trips = tuple(d.hw.watchdog_trips for d in emulator.drives)
        self.calls.append((dt_s, emulator.now_s, emulator.applied_torques_nm(), trips))


#: A config that holds after trusted faults and supports after untrusted ones: a stall must
#: still damp (the drives may have passed their watchdog: no torque without a re-arm).
HOLD_AND_SUPPORT = {"safe_stop": {"trusted": "hold", "untrusted": "support"}}
#: The hardware templates' timing (config/emulated.yaml, a desktop demo, allows 40 ms against
#: a 50 ms watchdog): the drives' watchdog 20 ms, ``max_stall_s`` 15 ms.
HARDWARE_TIMING: dict[str, object] = {
    "drives": {"mit": {"command_timeout_s": 0.02}},
    "emulator": {"drive": {"command_timeout_s": 0.02}},
}


def _hardware_rig(rig_factory: Callable[..., Rig], safety: dict[str, object] | None = None) -> Rig:
    """A rig with the hardware templates' timing, ``safety`` merged into its safety section."""
    return rig_factory({**HARDWARE_TIMING, "safety": {"max_stall_s": 0.015, **(safety or {})}})


def _stalled_rig(
    rig_factory: Callable[..., Rig], stall_s: float, safety: dict[str, object] | None = None
) -> tuple[Rig, ServiceLog]:
    """A rig (hardware timing) whose loop does not run for ``stall_s`` after ``STALL_AT``."""
    rig = _hardware_rig(rig_factory, safety)
    runner = rig.daemon.emulator_runner
    assert runner is not None
    log = ServiceLog(runner)
    rig.loop.emulator = log

    def stall(r: Rig) -> None:
        r.clock.extra_delay_s = stall_s

    def resume(r: Rig) -> None:
        r.clock.extra_delay_s = 0.0

    rig.actions[STALL_AT] = stall
    for tick in range(STALL_AT + 1, STALL_AT + 2 + round(stall_s * 1000)):
        rig.actions[tick] = resume
    return rig, log


def _first_after(rig: Rig, tick: int) -> int:
    """The first tick the loop ran after ``tick``."""
    return min(t for t in rig.core_ticks if t > tick)


@pytest.mark.parametrize("policy", [None, HOLD_AND_SUPPORT], ids=["damp", "hold_and_support"])
@pytest.mark.parametrize("stall_ms", [20, 150, 400])
def test_a_stall_faults_and_the_first_frames_after_it_are_the_safe_stop(
    rig_factory: Callable[..., Rig], stall_ms: int, policy: dict[str, object] | None
) -> None:
    """Fault: the daemon does not run for 20, 150 or 400 ms while armed and tracking (the
    issue's SIGSTOP: no fault, exit 0).

    Target: loop_stall (system) latched at the first tick that runs after the stall; the first
    frames on the bus after the stall are the session's safe stop (zero torque, Kd), sent at
    that tick's start instead of the command computed before the stall (reaction 0 ticks);
    nothing is on the bus during the stall; the damp stop follows (never a hold: no torque is
    resumed without a re-arm), latched; the emulator lived through the stall (its time advanced
    by the stall before the safe frames arrived) and, beyond the drives' 20 ms watchdog, each
    drive's watchdog tripped and its applied torque is zero by the end of the stall; once the
    loop runs on time again reset is accepted and re-arming starts from zero torque. The same
    with a config that holds or supports after other faults.
    """
    stall_s = stall_ms * 1e-3
    rig, log = _stalled_rig(rig_factory, stall_s, policy)
    rig.run(STALL_AT + 1200)
    before = rig.core_ticks[STALL_AT]
    assert before.mode is Mode.ARMED
    after = _first_after(rig, STALL_AT)
    dt = 1.0 / rig.daemon.cfg.daemon.rate_hz
    assert (after - STALL_AT) * dt == pytest.approx(stall_s + dt, abs=1.5 * dt)
    records = bus_records(rig)
    assert any(abs(tau) > rig.torque_lsb_nm for tau, _ in records[STALL_AT].commands.values())
    assert all(t not in records or not records[t].commands for t in range(STALL_AT + 1, after))
    fault = rig.daemon.core.faults[0]
    assert (fault.kind, fault.joint, fault.tick) == (FaultKind.LOOP_STALL, None, after)
    assert f"{stall_ms - 1}" in fault.detail or f"{stall_ms}." in fault.detail, fault.detail
    first = records[after]
    kd = rig.daemon.cfg.safety.fault_damping_nm_s_per_rad
    assert rig.is_safe(first), f"the first frames after the stall: {first.commands}"
    assert all(abs(d - kd) < 0.01 for _, d in first.commands.values()), first.commands
    assert first.specials == []
    # the emulator: through the stall (one advance of the time the loop did not run), before
    # the frames of the late tick reached it
    catch_up = [c for c in log.calls if c[0] > 2 * dt]
    assert len(catch_up) == 1
    advanced_s, _, torques, trips = catch_up[0]
    assert advanced_s == pytest.approx(stall_s, abs=dt)
    if stall_s > 0.02 + 2 * dt:  # beyond the emulated drives' watchdog
        assert trips == (1, 1)
        assert all(abs(tau) < 1e-6 for tau in torques), torques
    assert_torque_within_limits(rig)
    faulted_until = last_tick(rig)
    assert_safe_stop(rig, fault, until=faulted_until)
    assert all(c.new is not Mode.ARMED for c in rig.daemon.core.changes if c.tick >= after)
    assert all(
        rig.is_safe(records[t]) or not records[t].commands
        for t in range(after, faulted_until + 1)
        if t in records
    ), "torque on the bus after the stall"
    assert_reset_and_rearm_from_zero(rig)


@pytest.mark.parametrize(
    ("stall_ms", "faults"), [(14, False), (16, True)], ids=["below-max", "above-max"]
)
def test_max_stall_s_is_the_boundary(
    rig_factory: Callable[..., Rig], stall_ms: int, faults: bool
) -> None:
    """Fault: a stall just below and just above ``safety.max_stall_s`` (15 ms), within the
    drives' 20 ms watchdog.

    Target: below, no fault at all, and the command computed before the stall goes out after it
    (the drives never stopped applying torque: tracking goes on); above, loop_stall at the first
    tick after the stall, whose frames are the safe stop."""
    rig, _ = _stalled_rig(rig_factory, stall_ms * 1e-3)
    rig.run(STALL_AT + 200)
    after = _first_after(rig, STALL_AT)
    first = bus_records(rig)[after]
    kinds = [f.kind for f in rig.daemon.core.faults]
    if faults:
        assert kinds == [FaultKind.LOOP_STALL]
        assert rig.daemon.core.faults[0].tick == after
        assert rig.is_safe(first)
    else:
        assert kinds == []
        assert rig.daemon.core.mode is Mode.ARMED
        assert not rig.is_safe(first) and all(d == 0.0 for _, d in first.commands.values())
    assert_torque_within_limits(rig)


def test_a_stall_beyond_the_drive_watchdog_faults_even_with_max_stall_s_raised(
    rig_factory: Callable[..., Rig],
) -> None:
    """Fault: a 30 ms stall with ``safety.max_stall_s`` raised to 50 ms by the named override
    ``stall_beyond_drive_watchdog`` (the emulated drives' watchdog is 20 ms).

    Target: loop_stall all the same (the drives dropped torque during it), its evidence naming
    the watchdog, and the first frames after the stall are the safe stop."""
    rig = _hardware_rig(
        rig_factory, {"max_stall_s": 0.05, "overrides": ["stall_beyond_drive_watchdog"]}
    )
    assert rig.daemon.core.drive_watchdog_s == 0.02
    runner = rig.daemon.emulator_runner
    assert runner is not None
    rig.actions[STALL_AT] = lambda r: setattr(r.clock, "extra_delay_s", 0.03)
    for tick in range(STALL_AT + 1, STALL_AT + 40):
        rig.actions[tick] = lambda r: setattr(r.clock, "extra_delay_s", 0.0)
    rig.run(STALL_AT + 200)
    after = _first_after(rig, STALL_AT)
    fault = rig.daemon.core.faults[0]
    assert (fault.kind, fault.tick) == (FaultKind.LOOP_STALL, after)
    assert "drive watchdog 20 ms" in fault.detail
    assert rig.is_safe(bus_records(rig)[after])


def test_stale_feedback_counts_the_periods_the_loop_skipped(
    rig_factory: Callable[..., Rig],
) -> None:
    """Fault: joint 1's drive goes silent after tick ``STALL_AT``, and the next tick starts
    3.5 ms late (3 periods skipped, well below ``max_stall_s``).

    Target: stale_feedback on joint 1 once ``stale_feedback_s`` (5 ms) of elapsed time has
    passed since its last reply, at tick ``STALL_AT`` + 6 (the third tick the loop ran since
    the reply, not the sixth: feedback age is time, not ticks run); no loop_stall."""
    rig, _ = _stalled_rig(rig_factory, 0.0035)
    stall = rig.actions[STALL_AT]

    def silence_and_stall(r: Rig) -> None:
        r.emulator.set_silent(0, True)
        stall(r)

    rig.actions[STALL_AT] = silence_and_stall
    rig.run(STALL_AT + 100)
    records = bus_records(rig)
    heard = [t for t, rec in records.items() if 0 in replies(rig, rec)]
    assert max(heard) == STALL_AT
    fault = rig.daemon.core.faults[0]
    assert (fault.kind, fault.joint) == (FaultKind.STALE_FEEDBACK, 1)
    stale_ticks = round(rig.daemon.cfg.safety.stale_feedback_s * rig.daemon.cfg.daemon.rate_hz)
    assert fault.tick == STALL_AT + stale_ticks + 1
    ran = sorted(t for t in rig.core_ticks if STALL_AT < t <= fault.tick)
    assert ran == [STALL_AT + 4, STALL_AT + 5, STALL_AT + 6]
    assert FaultKind.LOOP_STALL not in {f.kind for f in rig.daemon.core.faults}
