"""Link and bus faults in lockstep: lost, late, reordered and duplicated replies, garbage
frames and error frames, asserted from the frames that went onto the bus.

Faults the daemon must ride through are compared with one shared undisturbed run of the same
scenario (``undisturbed``): the *true* (emulated) arm must stay within
``metrics.converge_threshold_rad`` of it, and the controller must act on the newest reply on
the bus every tick. Faults that must trip are checked against docs/safety.md (``TARGETS``).
"""

from collections.abc import Callable

import pytest
from daemon_support import (
    UNDISTURBED_TICKS,
    Rig,
    assert_detected,
    assert_feedback_is_newest_reply,
    assert_reset_and_rearm_from_zero,
    assert_reset_refused,
    assert_safe_stop,
    assert_torque_within_limits,
    assert_tracks_like_undisturbed,
    bus_records,
    first_tick,
    last_tick,
    malformed_on_bus,
    replies,
)

from exohil.modes import Mode
from exohil.safety import FaultKind
from sim_bus.faults import LinkFaults


def _longest_reply_gap(rig: Rig, joint: int) -> int:
    """Most consecutive ticks (while the loop ran) without a reply from ``joint`` on the bus."""
    records = bus_records(rig)
    longest = run = 0
    for tick in sorted(rig.core_ticks):
        run = 0 if joint in replies(rig, records[tick]) else run + 1
        longest = max(longest, run)
    return longest


def _ride_through(rig: Rig, undisturbed: Rig) -> None:
    """No fault, still armed, tracking like the undisturbed run, newest feedback, torque bound."""
    core = rig.daemon.core
    assert core.faults == [], core.faults
    assert core.mode is Mode.ARMED
    assert_tracks_like_undisturbed(rig, undisturbed)
    assert_feedback_is_newest_reply(rig)
    assert_torque_within_limits(rig)


@pytest.mark.slow
def _stale_ticks(rig: Rig) -> int:
    """``safety.stale_feedback_s`` in ticks of the rig's rate."""
    cfg = rig.daemon.cfg
    return round(cfg.safety.stale_feedback_s * cfg.daemon.rate_hz)


def test_moderate_reply_loss_does_not_trip(
    rig_factory: Callable[..., Rig], undisturbed: Rig
) -> None:
    """Fault: 20 % of the drives' replies are lost from tick 100 on,
    ``safety.stale_feedback_s`` = 5 ms.

    Target: no trip (no drive goes longer than ``stale_feedback_s`` without a reply), and the
    run tracks like the undisturbed one with the controller on the newest reply.
    """
    rig = rig_factory({"safety": {"stale_feedback_s": 0.005}})
    rig.actions[100] = lambda r: r.emulator.set_link_faults(LinkFaults(drop_rate_to_daemon=0.2))
    rig.run(UNDISTURBED_TICKS)
    assert rig.emulator.stats.dropped_to_daemon > 400
    assert 1 < max(_longest_reply_gap(rig, j) for j in (0, 1)) <= _stale_ticks(rig)
    _ride_through(rig, undisturbed)


@pytest.mark.slow
def test_link_latency_delays_feedback_without_tripping(
    rig_factory: Callable[..., Rig], undisturbed: Rig
) -> None:
    """Fault: 3 ms added one-way latency from tick 100 on (3 ms to the drive, 3 ms back).

    Behaviour (what the code does): at the onset no reply reaches the bus for 5 ticks (the
    6 ms round trip on the 1 ms lockstep grid: a reply now answers the command sent 5 ticks
    earlier) — exactly ``stale_feedback_s``, so no trip — then one delayed reply per drive per tick,
    each taken as fresh; tracking continues like the undisturbed run, every command within the
    limits.
    """
    latency_s = 0.003
    rig = rig_factory()
    rig.actions[100] = lambda r: r.emulator.set_link_faults(LinkFaults(latency_s=latency_s))
    rig.run(UNDISTURBED_TICKS)
    gap = round(2 * latency_s * rig.daemon.cfg.daemon.rate_hz) - 1
    records = bus_records(rig)
    silent = [t for t in range(101, 120) if not replies(rig, records[t])]
    assert silent == list(range(101, 101 + gap))
    assert gap <= _stale_ticks(rig)
    _ride_through(rig, undisturbed)


@pytest.mark.slow
def test_reordered_replies_do_not_trip(rig_factory: Callable[..., Rig], undisturbed: Rig) -> None:
    """Fault: up to 2 ms random extra delay per frame from tick 100 on (frames reorder and
    bunch up).

    Target: replies do arrive out of order (joint 2's before joint 1's) and bunched (two of one
    joint in a tick); no trip, tracking like the undisturbed run, the controller on the newest
    reply.
    """
    rig = rig_factory()
    rig.actions[100] = lambda r: r.emulator.set_link_faults(LinkFaults(jitter_s=0.002))
    rig.run(UNDISTURBED_TICKS)
    codec = rig.codec
    orders = [
        [codec.decode_feedback(f).joint for f in rec.replies] for rec in bus_records(rig).values()
    ]
    assert any(order[:2] == [1, 0] for order in orders)
    assert any(order.count(0) >= 2 or order.count(1) >= 2 for order in orders)
    _ride_through(rig, undisturbed)


def test_duplicated_replies_do_not_corrupt_feedback(
    rig_factory: Callable[..., Rig], undisturbed: Rig
) -> None:
    """Fault: half of the drives' frames are sent twice from tick 100 on.

    Target: no trip; duplicates neither delay nor corrupt the feedback (the controller acts on
    the newest reply every tick, no backlog builds up) and the run tracks like the undisturbed
    one.
    """
    rig = rig_factory()
    rig.actions[100] = lambda r: r.emulator.set_link_faults(LinkFaults(duplicate_rate=0.5))
    rig.run(UNDISTURBED_TICKS)
    assert rig.emulator.stats.duplicated > 500
    assert any(len(rec.replies) > 2 for rec in bus_records(rig).values())
    _ride_through(rig, undisturbed)


def test_garbage_frames_trip_malformed_frames(rig_factory: Callable[..., Rig]) -> None:
    """Fault: garbage frames at 2 kHz on the drives' reply id from tick 300 on.

    Target: malformed_frames ≤ TARGETS["malformed_frames"] ticks after the first undecodable
    frame on the bus, safe stop within the reaction target, latched; once the garbage stops
    and the malformed-frame window has passed, reset is accepted and re-arming starts from
    zero torque.
    """
    rig = rig_factory()
    rig.actions[300] = lambda r: r.emulator.set_babble(2000.0)
    rig.run(900)
    visible = first_tick(rig, 300, lambda rec: malformed_on_bus(rig, rec) > 0)
    fault = assert_detected(rig, FaultKind.MALFORMED_FRAMES, visible, joint=None)
    assert_torque_within_limits(rig)
    faulted_until = last_tick(rig)
    rig.emulator.set_babble(0.0)
    cfg = rig.daemon.cfg
    rig.run_more(round(cfg.safety.malformed_window_s * cfg.daemon.rate_hz) + 5)
    assert_reset_and_rearm_from_zero(rig)
    assert_torque_within_limits(rig)
    assert_safe_stop(rig, fault, until=faulted_until)


def test_reset_is_refused_while_garbage_continues(rig_factory: Callable[..., Rig]) -> None:
    """Fault: garbage frames at 2 kHz on the reply id from tick 100 on, still going when the
    operator asks for a reset.

    Target (docs/safety.md: a fault is cleared "only when healthy"): the reset is refused and
    the daemon stays in FAULT with the original fault record.
    """
    rig = rig_factory()
    rig.actions[100] = lambda r: r.emulator.set_babble(2000.0)
    rig.run(150)
    assert rig.daemon.core.faults[0].kind is FaultKind.MALFORMED_FRAMES
    assert_reset_refused(rig, "malformed")
    assert_torque_within_limits(rig)


@pytest.mark.slow
def test_low_garbage_rate_does_not_trip(rig_factory: Callable[..., Rig], undisturbed: Rig) -> None:
    """Fault: garbage frames on the reply id from tick 100 on at a tenth of the rate
    ``safety.malformed_per_window`` allows.

    Target: the garbage is on the bus and counted as decode errors, no window exceeds the
    allowance, so no trip; tracking like the undisturbed run with the controller on the newest
    valid reply.
    """
    rig = rig_factory()
    safety, dt = rig.daemon.cfg.safety, 1.0 / rig.daemon.cfg.daemon.rate_hz
    rate_hz = 0.1 * safety.malformed_per_window / safety.malformed_window_s
    rig.actions[100] = lambda r: r.emulator.set_babble(rate_hz)
    rig.run(UNDISTURBED_TICKS)
    records = bus_records(rig)
    garbage = {t: malformed_on_bus(rig, rec) for t, rec in records.items()}
    assert sum(garbage.values()) >= 3
    assert rig.daemon.core.counters.decode_errors == sum(garbage.values())
    window = round(safety.malformed_window_s / dt)
    assert all(
        sum(garbage.get(t - k, 0) for k in range(window)) <= safety.malformed_per_window
        for t in records
    )
    _ride_through(rig, undisturbed)


def test_error_frames_trip_bus_error(rig_factory: Callable[..., Rig]) -> None:
    """Fault: error frames on the bus at 2 kHz from tick 300 on.

    Target: bus_error ≤ TARGETS["bus_error"] ticks after the first error frame on the bus
    (``safety.bus_errors_allowed`` = 0), safe stop within the reaction target, latched.
    """
    rig = rig_factory()
    rig.actions[300] = lambda r: r.emulator.set_error_frames(2000.0)
    rig.run(900)
    visible = first_tick(rig, 0, lambda rec: rec.error_frames > 0)
    fault = assert_detected(rig, FaultKind.BUS_ERROR, visible, joint=None)
    assert_torque_within_limits(rig)
    assert_safe_stop(rig, fault)


def test_reset_after_error_frames_stopped_rearms(rig_factory: Callable[..., Rig]) -> None:
    """Fault: error frames for 10 ticks (ticks 301-310), then a clean bus for ~600 ticks.

    Target: bus_error ≤ TARGETS["bus_error"] ticks after the first error frame, safe stop,
    latched; once the bus has been clean for the whole damping window, reset is accepted, the
    daemon stays healthy in READY, and re-arming starts from zero torque without a new fault.
    """
    rig = rig_factory()
    rig.actions[300] = lambda r: r.emulator.set_error_frames(2000.0)
    rig.actions[310] = lambda r: r.emulator.set_error_frames(0.0)
    rig.run(900)
    visible = first_tick(rig, 0, lambda rec: rec.error_frames > 0)
    fault = assert_detected(rig, FaultKind.BUS_ERROR, visible, joint=None)
    assert all(rec.error_frames == 0 for t, rec in bus_records(rig).items() if t > 320)
    faulted_until = last_tick(rig)
    assert_reset_and_rearm_from_zero(rig)
    assert_torque_within_limits(rig)
    assert_safe_stop(rig, fault, until=faulted_until)
