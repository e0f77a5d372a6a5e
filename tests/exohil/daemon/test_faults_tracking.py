"""Tracking lost, re-arm without jumps and the slew limit per second, in lockstep, from the bus.

Tracking lost: the paper's printed ANTSMC gains (config/paper.yaml) on the emulated bus cannot
hold the paper's arm on its reference; the daemon must fault within ``tracking_error_s`` (+ a
tick) of |q_d − q| going above ``tracking_error_rad`` and put the safe frames on the bus.
Re-arm: after a stop and after a fault reset, q_d starts at the measured pose and the torque
stays bounded, with d̂ as ``daemon.rearm_adaptation`` says. Slew: after a late tick the next
command goes out sooner than a period after the late one; the step between them on the bus
must stay within ``torque_slew_nm_per_s`` times the time between their sends.
"""

import itertools
from collections.abc import Callable

import pytest
from daemon_support import (
    CONFIG_DIR,
    Rig,
    assert_detected,
    assert_safe_stop,
    assert_torque_within_limits,
    bus_records,
    replies,
    request,
)

from drives.frame import CanFrame
from drives.mit import recognise_special
from exohil.config import load_config
from exohil.modes import Event, Mode
from exohil.safety import FaultKind

pytestmark = pytest.mark.slow  # closed-loop lockstep runs, each over a second

_PAPER = load_config(CONFIG_DIR / "paper.yaml").controllers.antsmc
#: The ANTSMC gains as printed (config/paper.yaml) instead of the calibrated ones.
PRINTED_GAINS = {
    "controllers": {
        "antsmc": {
            "beta": list(_PAPER.beta),
            "sigma": list(_PAPER.sigma),
            "d_hat_initial": list(_PAPER.d_hat_initial),
        }
    }
}


def _error_on_bus(rig: Rig) -> dict[int, tuple[float, float]]:
    """|q_d − q| per controlled tick (armed, or the tick that tripped; no test here stops):
    q from the newest reply on the bus, q_d from the core."""
    records = bus_records(rig)
    errors: dict[int, tuple[float, float]] = {}
    for tick, rec in sorted(rig.core_ticks.items()):
        if rec.reference is None:
            continue
        parts = replies(rig, records[tick])
        if 0 not in parts or 1 not in parts:
            continue
        ref = (rec.reference.q1_rad, rec.reference.q2_rad)
        errors[tick] = (abs(ref[0] - parts[0].position_rad), abs(ref[1] - parts[1].position_rad))
    return errors


def test_printed_paper_gains_lose_tracking_and_fault(rig_factory: Callable[..., Rig]) -> None:
    """Fault: the printed gains (d̂(0) = 0, σ = 0.1, β = 2) leave the arm far off its reference.

    Target: tracking_lost on the joint whose |q_d − q| (q from the bus) has stayed above
    ``tracking_error_rad`` for longer than ``tracking_error_s``: latched no earlier than that
    and within the detection target (``tracking_error_s`` + 1 tick) of the stretch's first tick;
    safe stop on the bus within the reaction target, latched.
    """
    rig = rig_factory(PRINTED_GAINS)
    rig.run(5000)
    core = rig.daemon.core
    assert core.faults, "the printed gains never lost tracking"
    fault = core.faults[0]
    assert fault.kind is FaultKind.TRACKING_LOST and fault.joint is not None, fault
    bound, hold_s = core.safety.tracking_error_rad, core.safety.tracking_error_s
    errors = _error_on_bus(rig)
    j = fault.joint - 1
    start = fault.tick
    while start - 1 in errors and errors[start - 1][j] > bound:
        start -= 1
    assert errors[fault.tick][j] > bound
    assert fault.tick - start >= round(hold_s * core.daemon.rate_hz), "tripped too early"
    assert_detected(rig, FaultKind.TRACKING_LOST, start, joint=fault.joint)
    assert_torque_within_limits(rig)
    assert_safe_stop(rig, fault)


def test_gravity_compensation_is_held_to_no_reference(rig_factory: Callable[..., Rig]) -> None:
    """Gravity compensation follows no reference: |q_d − q| grows to ~0.7 rad in 3 s (the
    reference moves, the arm does not follow it) without tracking_lost or stuck_encoder."""
    rig = rig_factory({"scenario": {"controller": "gravity"}})
    rig.run(3000)
    core = rig.daemon.core
    assert core.faults == [] and core.mode is Mode.ARMED
    worst = max(max(e) for e in _error_on_bus(rig).values())
    assert worst > 3 * core.safety.tracking_error_rad


# -- re-arm ---------------------------------------------------------------------------------


def _arm_tick(rig: Rig, after: int) -> int:
    """The tick of the first ARM transition after tick ``after``."""
    return next(c.tick for c in rig.daemon.core.changes if c.new is Mode.ARMED and c.tick > after)


def _assert_smooth_rearm(rig: Rig, armed_at: int) -> None:
    """q_d at the first armed tick is the pose measured at the arm (within 1 mrad); over the
    next 0.5 s q_d never moves faster than the approach bound, and no torque on the bus
    exceeds 25 N·m (the paper's arm needs ≲ 15 N·m to hold; a q_d jump of 1 rad asked 52)."""
    core = rig.daemon.core
    measured = core_feedback = rig.core_ticks[armed_at].feedback
    first = min(t for t, rec in rig.core_ticks.items() if t > armed_at and rec.reference)
    ref = rig.core_ticks[first].reference
    assert ref is not None
    assert abs(ref.q1_rad - measured[0].position_rad) <= 1e-3
    assert abs(ref.q2_rad - core_feedback[1].position_rad) <= 1e-3
    window = [
        rec for t, rec in rig.core_ticks.items() if armed_at < t <= armed_at + 500 and rec.reference
    ]
    assert len(window) >= 400
    v_max = core.daemon.approach_velocity_rad_s
    assert all(
        max(abs(r.reference.v1_rad_s), abs(r.reference.v2_rad_s)) <= v_max * (1 + 1e-9)
        for r in window
        if r.reference is not None
    )
    records = bus_records(rig)
    torques = [
        abs(tau)
        for t in range(armed_at + 1, armed_at + 502)
        if t in records
        for tau, _ in records[t].commands.values()
    ]
    assert torques and max(torques) <= 25.0, max(torques)


def _d_hat_at(rig: Rig, tick: int) -> tuple[float, float, float]:
    rec = rig.core_ticks[tick]
    assert rec.control is not None and rec.control.d_hat is not None
    return rec.control.d_hat


@pytest.mark.parametrize("adaptation", ["reset", "keep"])
def test_rearm_after_stop_starts_from_the_measured_pose(
    rig_factory: Callable[..., Rig], adaptation: str
) -> None:
    """Track 3 s, stop (ramp, disable: the brakes hold the arm), arm again.

    Target: the re-arm's q_d starts at the measured pose, bounded speed and torque
    (``_assert_smooth_rearm``); d̂ at the first re-armed tick is ``d_hat_initial`` (reset) or
    where the previous armed period left it (keep), and the arm's log line says which.
    """
    rig = rig_factory({"daemon": {"rearm_adaptation": adaptation}})
    rig.run(3000)
    stop = request(rig, Event.STOP, ticks=400)
    assert stop.result(timeout=0) == "stopping"
    core = rig.daemon.core
    assert core.mode is Mode.READY and core.faults == []
    last_controlled = max(t for t, rec in rig.core_ticks.items() if rec.control is not None)
    before = rig.loop.tick_index
    arm = request(rig, Event.ARM, ticks=600)
    assert arm.result(timeout=0) == "armed"
    assert core.faults == [] and core.mode is Mode.ARMED
    armed_at = _arm_tick(rig, before)
    _assert_smooth_rearm(rig, armed_at)
    first = armed_at + 1
    change = next(c for c in core.changes if c.tick == armed_at and c.new is Mode.ARMED)
    assert f"rearm_adaptation {adaptation}" in change.reason
    d_hat = _d_hat_at(rig, first)
    if adaptation == "reset":
        assert d_hat == core.controller.initial_state()[:3]
        assert "d̂ reset" in change.reason
    else:
        assert d_hat != core.controller.initial_state()[:3]
        assert "d̂ kept" in change.reason
        assert d_hat == pytest.approx(_d_hat_at(rig, last_controlled), rel=1e-3)


def test_rearm_after_a_fault_reset_starts_from_the_measured_pose(
    rig_factory: Callable[..., Rig],
) -> None:
    """Track 3 s, estop (safe stop: the arm sags during the damping window, then the brakes
    hold it), reset, arm again: same bounds as after a stop; d̂ reset (the default)."""
    rig = rig_factory()
    rig.run(3000)
    request(rig, Event.ESTOP, ticks=700)
    core = rig.daemon.core
    assert core.mode is Mode.FAULT
    reset = request(rig, Event.RESET, ticks=3)
    assert reset.result(timeout=0).startswith("reset")
    before = rig.loop.tick_index
    arm = request(rig, Event.ARM, ticks=600)
    assert arm.result(timeout=0) == "armed"
    assert core.faults == [] and core.mode is Mode.ARMED
    armed_at = _arm_tick(rig, before)
    _assert_smooth_rearm(rig, armed_at)
    assert _d_hat_at(rig, armed_at + 1) == core.controller.initial_state()[:3]


# -- slew per second on the bus -------------------------------------------------------------

LATE_S = 0.74e-3


def test_slew_holds_per_second_between_frames_after_a_late_tick(
    rig_factory: Callable[..., Rig],
) -> None:
    """Fault: with a slew of 200 N·m/s (0.2 N·m per period) the torque ramps up from zero after
    arming; tick 13 starts 0.74 ms late, so its command goes out 0.74 ms late and the next one
    only 0.26 ms after it.

    Target: between every two consecutive command frames of a joint on the bus, |Δτ| ≤
    slew · (time between their sends) + 1 LSB; the pair around the late tick is 0.26 ms apart
    and the limit binds on the ramp.
    """
    slew = 200.0
    limits = [
        {**lim, "torque_slew_nm_per_s": slew}
        for lim in (
            {
                "position_hard_rad": [-0.5, 2.5],
                "position_soft_rad": [-0.3, 2.3],
                "velocity_max_rad_s": 4.0,
                "torque_max_nm": 60.0,
            },
        )
        * 2
    ]
    rig = rig_factory({"safety": {"joints": limits}})
    sent: list[tuple[float, tuple[CanFrame, ...]]] = []
    transport = rig.loop.transport
    send_batch = transport.send_batch

    def recording_send(frames: tuple[CanFrame, ...]) -> int:
        sent.append((rig.clock(), tuple(frames)))
        return send_batch(frames)

    transport.send_batch = recording_send  # type: ignore[method-assign]

    def late(r: Rig) -> None:
        r.clock.extra_delay_s = LATE_S

    def on_time(r: Rig) -> None:
        r.clock.extra_delay_s = 0.0

    rig.actions[12] = late
    rig.actions[13] = on_time
    rig.run(60)
    assert rig.daemon.core.faults == []
    codec, lsb = rig.codec, rig.torque_lsb_nm
    commands: dict[int, list[tuple[float, float]]] = {0: [], 1: []}
    for t_s, frames in sent:
        for frame in frames:
            if frame.arbitration_id not in codec.command_ids or recognise_special(frame.data):
                continue
            torque = codec.decode_request(frame).payload.torque_nm  # type: ignore[union-attr]
            commands[codec.joint_of(frame.arbitration_id)].append((t_s, torque))
    short = binding = 0
    for joint, series in commands.items():
        assert len(series) > 40
        for (t0, tau0), (t1, tau1) in itertools.pairwise(series):
            gap = t1 - t0
            assert gap > 0.0
            assert abs(tau1 - tau0) <= slew * gap + lsb, (
                f"joint {joint + 1}: {tau0:.3f} → {tau1:.3f} N·m in {gap * 1e3:.3f} ms "
                f"({abs(tau1 - tau0) / gap:.0f} N·m/s, limit {slew})"
            )
            short += gap < 0.5e-3
            binding += abs(tau1 - tau0) >= slew * gap - lsb and tau1 != tau0
    assert short == 2, "the late tick must put two command pairs 0.26 ms apart"
    assert binding > 10, "the slew limit must bind on the ramp"
