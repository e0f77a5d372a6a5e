"""Loop, operator and process-death faults in lockstep: overrun streaks, missed periods,
estop (core request and the ``exohil ctl`` handler), the safe-stop sequence itself, and a
killed daemon (the drive-side watchdog), asserted from the bus and the emulator.
"""

import itertools
import math
import threading
from collections.abc import Callable
from concurrent.futures import Future

import pytest
from daemon_support import (
    Rig,
    assert_detected,
    assert_reset_and_rearm_from_zero,
    assert_safe_stop,
    assert_torque_within_limits,
    bus_records,
    detection_target,
    last_tick,
    request,
)

from exohil.daemon.ctl import handle
from exohil.modes import Event, Mode
from exohil.safety import FaultKind
from sim_bus.config import parse_emulator


def _late_s(rig: Rig) -> float:
    """Lateness above which a tick is an overrun (``late_fraction · period``)."""
    daemon = rig.daemon.cfg.daemon
    return daemon.late_fraction / daemon.rate_hz


#: The overrun streak docs/safety.md's loop_overrun target is written for ("3 consecutive late
#: ticks": 3 ms at the rig's 1 kHz, the default and the hardware templates'; config/emulated.yaml
#: tolerates 20 ms because its in-process emulator shares the loop's 1 ms on a busy machine).
STREAK = detection_target(FaultKind.LOOP_OVERRUN)
PERIOD_S = 1e-3
_STREAK_OVERRIDE = {"safety": {"overrun_streak_s": STREAK * PERIOD_S}}


def _first_over_streak(stalled: list[int]) -> int:
    """The first of consecutive late ticks ``stalled`` at which the loop has been late for
    ``STREAK`` periods in a row (elapsed time from the first one's deadline to the end of the
    tick's period, the periods skipped in between included)."""
    return next(t for t in stalled if t + 1 - stalled[0] >= STREAK)


def _stall(rig: Rig, first: int, ticks: int, delay_s: float) -> None:
    """Make the ``ticks`` executed ticks after tick ``first`` start ``delay_s`` late."""
    done = [0]

    def action(r: Rig) -> None:
        done[0] += 1
        r.clock.extra_delay_s = delay_s if done[0] <= ticks else 0.0

    for tick in range(first, first + 10 * ticks * (1 + math.ceil(delay_s * 1000))):
        rig.actions[tick] = action


def _estop(rig: Rig) -> None:
    rig.daemon.loop.request(Event.ESTOP)


def test_overrun_streak_trips_loop_overrun(rig_factory: Callable[..., Rig]) -> None:
    """Fault: ``STREAK`` + 2 consecutive ticks from 301 on start 0.6 ms late, more than
    ``late_fraction · period`` (0.5 ms) but less than a period; ``safety.overrun_streak_s`` =
    ``STREAK`` periods.

    Target: loop_overrun ≤ TARGETS["loop_overrun"] ticks after the first late tick (on the
    ``STREAK``-th), every overrun counted, no period missed; safe stop within the reaction
    target, latched; with the loop on time again reset is accepted and re-arming starts from
    zero torque.
    """
    rig = rig_factory(_STREAK_OVERRIDE)
    _stall(rig, 300, STREAK + 2, 1.2 * _late_s(rig))
    rig.run(900)
    late = sorted(t for t, lateness in rig.lateness_s.items() if lateness > _late_s(rig))
    assert late == list(range(301, 301 + STREAK + 2))
    assert rig.loop.stats.overruns == STREAK + 2 and rig.loop.stats.missed_ticks == 0
    fault = assert_detected(rig, FaultKind.LOOP_OVERRUN, late[0], joint=None)
    assert fault.tick == late[STREAK - 1]
    assert_torque_within_limits(rig)
    faulted_until = last_tick(rig)
    assert_reset_and_rearm_from_zero(rig)
    assert_torque_within_limits(rig)
    assert_safe_stop(rig, fault, until=faulted_until)


def test_missed_periods_are_counted_and_skipped_never_caught_up(
    rig_factory: Callable[..., Rig],
) -> None:
    """Fault: ``STREAK`` executed ticks in a row start 2.6 ms late (two whole periods + 0.6 ms);
    ``safety.overrun_streak_s`` = ``STREAK`` periods.

    Target: each skips the two missed periods (``loop.stats.missed_ticks`` = 2 per stalled
    tick, tick indices jump by 3), the loop never catches up (no burst of ticks: after the
    stall every tick runs on its own deadline, indices step by 1 again), the late ticks trip
    loop_overrun at the first whose streak has lasted ``STREAK`` periods of elapsed time (the
    second: 4 ms from the first one's deadline), no loop_stall (2.6 ms is below
    ``max_stall_s``), and the safe stop follows within the reaction target.
    """
    rig = rig_factory(_STREAK_OVERRIDE)
    _stall(rig, 300, STREAK, 2.6e-3)
    rig.run(900)
    executed = sorted(rig.lateness_s)
    assert rig.loop.stats.missed_ticks == 2 * STREAK
    stalled = [300 + 3 * (i + 1) for i in range(STREAK)]
    jumps = [(a, b) for a, b in itertools.pairwise(executed) if b - a != 1]
    assert jumps == [(t - 3, t) for t in stalled]
    assert len(executed) == executed[-1] - executed[0] + 1 - 2 * STREAK
    after = [t for t in executed if t > stalled[-1]]
    assert all(rig.lateness_s[t] <= _late_s(rig) for t in after)
    faults = rig.daemon.core.faults
    expected = (FaultKind.LOOP_OVERRUN, _first_over_streak(stalled))
    assert faults and (faults[0].kind, faults[0].tick) == expected
    # nothing else: the samples across the skipped periods span their elapsed time (the
    # emulator advanced through them), so the plausibility check integrates them, no false trip
    assert {f.kind for f in faults} == {FaultKind.LOOP_OVERRUN}
    assert_torque_within_limits(rig)
    assert_safe_stop(rig, faults[0])


def test_missed_whole_periods_count_as_overruns(rig_factory: Callable[..., Rig]) -> None:
    """Fault: ``STREAK`` executed ticks in a row start 3.2 ms late: three whole periods missed
    and 0.2 ms into the next one; ``safety.overrun_streak_s`` = ``STREAK`` periods.

    Target: a tick that starts 3.2 ms after its deadline started later than
    ``late_fraction · period`` (exohil/daemon/loop.py: "a tick that starts later than
    late_fraction · period is an overrun"), so every stalled tick is an overrun: loop_overrun
    once the streak has lasted ``STREAK`` periods of elapsed time (the second stalled tick),
    3 missed periods counted per stalled tick, safe stop.
    """
    rig = rig_factory(_STREAK_OVERRIDE)
    _stall(rig, 300, STREAK, 3.2e-3)
    rig.run(900)
    assert rig.loop.stats.missed_ticks == 3 * STREAK
    stalled = [300 + 4 * (i + 1) for i in range(STREAK)]
    assert all(t in rig.lateness_s and t - 1 not in rig.lateness_s for t in stalled)
    overruns = rig.loop.stats.overruns
    assert overruns >= STREAK, (
        f"{overruns} overruns counted for {STREAK} ticks that started 3.2 ms late "
        f"(lateness recorded {[round(rig.lateness_s[t] * 1e6) for t in stalled]} µs)"
    )
    assert rig.daemon.core.faults, "no loop_overrun fault"
    fault = rig.daemon.core.faults[0]
    assert (fault.kind, fault.tick) == (FaultKind.LOOP_OVERRUN, _first_over_streak(stalled))
    assert_torque_within_limits(rig)
    assert_safe_stop(rig, fault)


def test_operator_estop_through_the_loop(rig_factory: Callable[..., Rig]) -> None:
    """Fault: the operator's estop (``loop.request(Event.ESTOP)``) queued after tick 300.

    Target: operator_estop ≤ TARGETS["operator_estop"] ticks after the request, safe stop within
    the reaction target, latched; reset is accepted at once (nothing unhealthy), re-arming starts
    from zero torque, and a second estop trips again.
    """
    rig = rig_factory()
    futures: list[Future[str]] = []
    rig.actions[300] = lambda r: futures.append(r.daemon.loop.request(Event.ESTOP))
    rig.run(900)
    assert futures[0].result(timeout=0) == "estop: safe stop"
    fault = assert_detected(rig, FaultKind.OPERATOR_ESTOP, 300, joint=None)
    assert_torque_within_limits(rig)
    faulted_until = last_tick(rig)
    assert_reset_and_rearm_from_zero(rig)
    assert request(rig, Event.ESTOP).result(timeout=0) == "estop: safe stop"
    assert rig.daemon.core.mode is Mode.FAULT
    assert_torque_within_limits(rig)
    assert_safe_stop(rig, fault, until=faulted_until)


def test_operator_estop_through_the_ctl_handler(
    rig_factory: Callable[..., Rig], monkeypatch: pytest.MonkeyPatch
) -> None:
    """Fault: ``exohil ctl estop``: ``handle(daemon, {"cmd": "estop"})`` from another thread (it
    waits for the next tick), issued after tick 300.

    Target: the handler answers ok with the estop result, operator_estop ≤
    TARGETS["operator_estop"] ticks after the request, safe stop within the reaction target,
    latched; ``status`` reports mode fault and the estop record; unknown commands and
    non-object requests are answered with an error, not an exception.
    """
    rig = rig_factory()
    loop = rig.daemon.loop
    queued = threading.Event()
    original = loop.request

    def request_and_signal(event: Event) -> Future[str]:
        future = original(event)
        queued.set()
        return future

    monkeypatch.setattr(loop, "request", request_and_signal)
    answers: list[dict[str, object]] = []

    def operator() -> None:
        answers.append(handle(rig.daemon, {"cmd": "estop"}))

    thread = threading.Thread(target=operator, name="exohil-ctl-test")

    def issue(r: Rig) -> None:
        thread.start()
        assert queued.wait(timeout=10.0), "the ctl handler never queued the estop"

    rig.actions[300] = issue
    rig.run(900)
    thread.join(timeout=10.0)
    assert answers == [{"ok": True, "result": "estop: safe stop"}]
    fault = assert_detected(rig, FaultKind.OPERATOR_ESTOP, 300, joint=None)
    status = handle(rig.daemon, {"cmd": "status"})
    assert status["ok"] is True
    report = status["status"]
    assert isinstance(report, dict)
    assert report["mode"] == "fault"
    assert report["faults"] == [
        {
            "kind": "operator_estop",
            "joint": None,
            "detail": "operator estop",
            "t_s": fault.t_s - rig.daemon.core.changes[0].t_s,  # run-relative
            "tick": fault.tick,
        }
    ]
    unknown = handle(rig.daemon, {"cmd": "self-destruct"})
    assert unknown["ok"] is False and "unknown command" in str(unknown["error"])
    assert handle(rig.daemon, ["estop"])["ok"] is False
    assert_torque_within_limits(rig)
    assert_safe_stop(rig, fault)


@pytest.mark.parametrize(
    ("after_tick", "stall_tick"),
    [(76, None), (300, None), (300, 800)],
    ids=["fault-at-tick-77", "fault-at-tick-301", "fault-at-301-tick-801-missed"],
)
def test_exit_motor_mode_follows_the_damping_window_at_any_tick(
    rig_factory: Callable[..., Rig], after_tick: int, stall_tick: int | None
) -> None:
    """Fault: an estop queued after tick ``after_tick`` (the fault latches at the next tick);
    in the third case the loop also misses the period in which the damping window ends
    (tick 801 skipped).

    Target: whatever the tick, the safe stop is the same on the bus: zero torque with Kd for
    ``daemon.fault_damping_s`` (round(fault_damping_s · rate) ticks), then exit motor mode for
    both drives (at the first tick that runs after the window), then zero-torque polls. The
    window's end must depend neither on float rounding of the tick times (at tick 77 the
    deadlines 500 ticks apart differ by 0.49999… s) nor on that exact tick running.
    """
    rig = rig_factory()
    rig.actions[after_tick] = _estop
    if stall_tick is not None:
        _stall(rig, stall_tick, 1, 1.6e-3)
    rig.run(after_tick + 700)
    fault = assert_detected(rig, FaultKind.OPERATOR_ESTOP, after_tick, joint=None)
    if stall_tick is not None:
        assert rig.loop.stats.missed_ticks == 1 and stall_tick + 1 not in rig.core_ticks
    assert_torque_within_limits(rig)
    assert_safe_stop(rig, fault)


@pytest.mark.parametrize("timeout_s", [None, 0.01], ids=["config-timeout", "timeout-10ms"])
def test_killed_daemon_drive_watchdog_zeroes_torque(
    rig_factory: Callable[..., Rig], timeout_s: float | None
) -> None:
    """Fault: the daemon is killed (SIGKILL equivalent: the loop stops mid-run, no safe-stop or
    disable frame) while the drives apply tracking torque; only the emulator keeps running.

    Target (docs/safety.md drive_watchdog): each drive's own watchdog trips once and its torque
    demand is zero from ``emulator.drive.command_timeout_s`` + one physics period after the last
    command frame (the config's timeout, and 10 ms): the applied torque (``applied_torques_nm``)
    holds the last command until the timeout, then follows zero with the current loop's lag
    (|τ| ≤ |τ_last|·exp(−(t − t_deadline)/τ_current)) and ends below one LSB.
    """
    overrides = (
        {} if timeout_s is None else {"emulator": {"drive": {"command_timeout_s": timeout_s}}}
    )
    rig = rig_factory(overrides)
    rig.run(300)
    emulator, cfg = rig.emulator, parse_emulator(rig.daemon.cfg.emulator).drive
    timeout = cfg.command_timeout_s
    assert timeout is not None and (timeout_s is None or timeout == timeout_s)
    lsb = rig.torque_lsb_nm
    records = bus_records(rig)
    last_frame_tick = max(t for t, rec in records.items() if rec.commands)
    commanded = records[last_frame_tick].commands
    assert all(abs(tau) > 10 * lsb and kd == 0.0 for tau, kd in commanded.values())
    t_last = max(drive.hw.last_command_s or 0.0 for drive in emulator.drives)
    rx = emulator.stats.rx
    runner = rig.daemon.emulator_runner
    assert runner is not None
    h = emulator.physics_period_s
    tau_current = cfg.current_loop_time_constant_s
    deadline = t_last + timeout + h

    samples: list[tuple[float, tuple[float, ...]]] = []
    while emulator.now_s < t_last + 3 * timeout:
        runner.service(h)
        samples.append((emulator.now_s, emulator.applied_torques_nm()))
    assert emulator.stats.rx == rx, "the killed daemon sent frames"
    assert [drive.hw.watchdog_trips for drive in emulator.drives] == [1, 1]
    for now, torques in samples:
        for joint, tau in enumerate(torques):
            if t_last + 10 * tau_current <= now <= t_last + timeout:
                assert abs(tau - commanded[joint][0]) <= lsb, (
                    f"t = {now:.4f} s: joint {joint + 1} dropped to {tau:.3f} N·m before the "
                    f"watchdog timeout"
                )
            if now >= deadline - 1e-9:
                decay = math.exp(-(now - deadline) / tau_current) if tau_current > 0 else 0.0
                assert abs(tau) <= abs(commanded[joint][0]) * decay + 1e-9, (
                    f"t_last + {(now - t_last) * 1e3:.1f} ms: joint {joint + 1} still applies "
                    f"{tau:.4f} N·m (timeout {timeout * 1e3:g} ms)"
                )
    assert all(abs(tau) <= lsb for tau in samples[-1][1])
    assert_torque_within_limits(rig)


def test_ctl_forwards_fault_injection_to_the_in_process_emulator(
    rig_factory: Callable[..., Rig],
) -> None:
    """``{"cmd": "fault", ...}`` reaches the in-process emulator's fault commands (under the
    bus runner's lock); a malformed command is answered with the offending key and changes
    nothing."""
    rig = rig_factory()
    reply = handle(rig.daemon, {"cmd": "fault", "fault": "silent", "joint": 2})
    assert reply == {"ok": True, "applied": "silent"}
    assert [d.hw.silent for d in rig.emulator.drives] == [False, True]
    bad = handle(rig.daemon, {"cmd": "fault", "fault": "silent", "joint": 3})
    assert bad["ok"] is False and str(bad["error"]).startswith("joint: ")
    assert [d.hw.silent for d in rig.emulator.drives] == [False, True]
