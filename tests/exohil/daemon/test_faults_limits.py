"""Limit faults in lockstep, asserted from the frames that went onto the bus.

Position hard limit (and the soft limit's push-back), velocity limit, per-joint torque clamp
and slew rate, NaN/Inf controller output (and why NaN feedback cannot reach the controller),
controller divergence (d̂ and ‖S‖). Targets: docs/safety.md via ``TARGETS``; limits: the rig's
config. Every test also checks the whole-run torque bound (``assert_torque_within_limits``).
"""

import math
from collections.abc import Callable

import pytest
from campaign_rig import PoisonedController
from daemon_support import (
    CONFIG_DIR,
    LOOSE_TRACKING,
    Rig,
    TickFrames,
    assert_detected,
    assert_reset_and_rearm_from_zero,
    assert_safe_stop,
    assert_slew_limited,
    assert_torque_within_limits,
    bus_records,
    fast_approach,
    first_tick,
    joint_limits,
    last_tick,
    replies,
)
from hypothesis import given, settings
from hypothesis import strategies as st

from drives.codec import JointFeedback, collect_feedback
from drives.frame import CanFrame
from drives.mit import MitCodec
from exohil.config import load_config
from exohil.controllers.base import ControlOutput
from exohil.modes import Mode
from exohil.protocols import build_codec
from exohil.safety import FaultKind

_BASE = load_config(CONFIG_DIR / "emulated.yaml")


@pytest.mark.slow
def test_position_hard_limit_trips_and_the_soft_limit_pushes_back(
    rig_factory: Callable[..., Rig],
) -> None:
    """Fault: the approach (0.8 → 0.2 rad, 0.5 rad/s at its middle) carries joint 1 down past a
    hard min of 0.55 rad (soft min 0.57): the arm's momentum outruns the soft spring.

    Target: detection ≤ TARGETS["position_hard_limit"] ticks after a reply below 0.55 rad is on
    the bus, safe stop within the reaction target. Also: every tick the daemon saw joint 1
    beyond the soft min, the torque it put on the bus next pushed back at least as hard as the
    virtual spring (τ ≥ k·(q_soft − q) − 1 LSB), and ``core.counters.soft_limit_ticks`` counts
    exactly the ticks spent beyond a soft limit.
    """
    base = _BASE.safety.joints[0]
    hi_hard, hi_soft = base.position_hard_rad[1], base.position_soft_rad[1]
    limits = joint_limits(
        {0: {"position_hard_rad": [0.55, hi_hard], "position_soft_rad": [0.57, hi_soft]}}
    )
    rig = rig_factory({"safety": {"joints": limits, **LOOSE_TRACKING}})
    rig.run(2000)
    visible = first_tick(
        rig, 0, lambda rec: 0 in (r := replies(rig, rec)) and r[0].position_rad < 0.55
    )
    fault = assert_detected(rig, FaultKind.POSITION_HARD_LIMIT, visible, joint=1)
    assert_torque_within_limits(rig)
    core, records = rig.daemon.core, bus_records(rig)
    stiffness = core.safety.joints[0].soft_stiffness_nm_per_rad
    beyond = [
        rec
        for rec in rig.core_ticks.values()
        if rec.mode is Mode.ARMED and rec.feedback[0].position_rad < 0.57 and not rec.decision.trips
    ]
    assert len(beyond) >= 5, "the arm must cross the soft limit before the hard one"
    for rec in beyond:
        q = rec.feedback[0].position_rad
        tau_bus = records[rec.tick + 1].commands[0][0]
        assert 1 in rec.decision.soft_limited
        assert tau_bus >= stiffness * (0.57 - q) - rig.torque_lsb_nm, (
            f"tick {rec.tick + 1}: {tau_bus:.3f} N·m at q = {q:.4f} rad beyond the soft min"
        )
    outside_soft = sum(
        1
        for rec in rig.core_ticks.values()
        if not rec.decision.trips
        and any(
            not lim.position_soft_rad[0] <= fb.position_rad <= lim.position_soft_rad[1]
            for fb, lim in zip(rec.feedback, core.safety.joints, strict=True)
        )
    )
    assert core.counters.soft_limit_ticks == outside_soft > 0
    assert_safe_stop(rig, fault)


@pytest.mark.slow
def test_soft_limit_wall_holds_the_arm_without_tripping(rig_factory: Callable[..., Rig]) -> None:
    """Fault: the reference asks joint 1 to go to 1.25 rad, beyond a soft max of 1.0 rad (hard
    limit left far away).

    Target: no trip; beyond the soft max no torque pushes further out (τ ≤ −k·(q − q_soft) +
    1 LSB on the bus, i.e. the outward part is removed and the spring pulls back), the counter
    counts those ticks, and the true arm never reaches the hard limit.
    """
    limits = joint_limits(
        {0: {"position_soft_rad": [_BASE.safety.joints[0].position_soft_rad[0], 1.0]}}
    )
    # The wall holds the arm up to 0.25 rad off q_d for seconds: tracking lost, by design, were
    # it not loosened here (this test is about the wall).
    rig = rig_factory({"safety": {"joints": limits, **LOOSE_TRACKING}})
    rig.run(5000)
    core, records = rig.daemon.core, bus_records(rig)
    assert core.faults == [] and core.mode is Mode.ARMED
    stiffness = core.safety.joints[0].soft_stiffness_nm_per_rad
    final = max(rig.core_ticks)  # its command is never sent: the loop closes with disable
    beyond = [
        rec
        for rec in rig.core_ticks.values()
        if rec.feedback[0].position_rad > 1.0 and rec.tick < final
    ]
    assert len(beyond) > 100, "the reference must drive the arm into the soft zone"
    for rec in beyond:
        q = rec.feedback[0].position_rad
        tau_bus = records[rec.tick + 1].commands[0][0]
        assert tau_bus <= -stiffness * (q - 1.0) + rig.torque_lsb_nm, (
            f"tick {rec.tick + 1}: {tau_bus:.3f} N·m pushes out at q = {q:.4f} rad"
        )
    assert core.counters.soft_limit_ticks == len(beyond) + (
        rig.core_ticks[final].feedback[0].position_rad > 1.0
    )
    hard_max = core.safety.joints[0].position_hard_rad[1]
    assert max(q1 for q1, _ in rig.true_q_rad.values()) < hard_max
    assert_torque_within_limits(rig)


def test_velocity_limit_trips_on_the_initial_transient(rig_factory: Callable[..., Rig]) -> None:
    """Fault: velocity_max_rad_s = 0.3 on both joints, which the paper's initial transient
    exceeds (~0.5 rad/s).

    Target: detection ≤ TARGETS["velocity_limit"] ticks after the first reply on the bus with
    |q̇| above the limit, on the joint that showed it first; safe stop within the reaction target,
    latched.
    """
    limits = joint_limits({0: {"velocity_max_rad_s": 0.3}, 1: {"velocity_max_rad_s": 0.3}})
    rig = rig_factory(fast_approach({"safety": {"joints": limits}}))
    rig.run(700)

    def too_fast(joint: int) -> Callable[[TickFrames], bool]:
        return lambda rec: joint in (r := replies(rig, rec)) and abs(r[joint].velocity_rad_s) > 0.3

    # After the safe stop the brakes hold the arm: the joint that did not trip may never show it.
    records = sorted(bus_records(rig).items())
    seen = {
        j: next(tick for tick, rec in records if tick > 0 and too_fast(j)(rec))
        for j in (0, 1)
        if any(too_fast(j)(rec) for _, rec in records)
    }
    assert seen, "no reply on the bus ever showed |q̇| above the limit"
    joint = min(seen, key=lambda j: (seen[j], j))
    fault = assert_detected(rig, FaultKind.VELOCITY_LIMIT, seen[joint], joint=joint + 1)
    assert_torque_within_limits(rig)
    assert_safe_stop(rig, fault)


@pytest.mark.slow
def test_torque_is_clamped_per_joint_and_slew_limited_on_the_bus(
    rig_factory: Callable[..., Rig],
) -> None:
    """Fault: the approach and the paper trajectory ask for up to ~16 / 7 N·m; torque_max_nm is
    10 (joint 1) and 5 (joint 2), torque_slew_nm_per_s 2000 (2 N·m per tick), through arm,
    track, stop ramp.

    Target: no command beyond its own joint's limit + 1 LSB, each limit actually reached
    (clamp acted) and counted (``supervisor_clamps`` ≥ the armed ticks that asked for more),
    and consecutive torques on the bus never differ by more than slew·dt + 1 LSB, starting
    from zero.
    """
    limits = joint_limits(
        {
            0: {"torque_max_nm": 10.0, "torque_slew_nm_per_s": 2000.0},
            1: {"torque_max_nm": 5.0, "torque_slew_nm_per_s": 2000.0},
        }
    )
    rig = rig_factory({"safety": {"joints": limits, **LOOSE_TRACKING}}, duration_s=1.5)
    rig.run(2000)
    core = rig.daemon.core
    assert core.faults == []
    assert [c.new for c in core.changes][-3:] == [Mode.STOPPING, Mode.READY, Mode.STOPPED]
    assert_torque_within_limits(rig)
    lsb = rig.torque_lsb_nm
    beyond = 0
    for joint, top in ((0, 10.0), (1, 5.0)):
        torques = [abs(rec.commands[joint][0]) for rec in rig.ticks if joint in rec.commands]
        assert max(torques) >= top - lsb, f"joint {joint + 1} never reached its clamp"
        # every armed tick whose controller asked for more than the limit was clamped and
        # counted (a request just under the limit may also encode to the top code: not a
        # clamp; the stop ramp scales the request down first)
        beyond += sum(
            1
            for rec in rig.core_ticks.values()
            if rec.mode is Mode.ARMED
            and rec.control is not None
            and abs(rec.control.torque_nm[joint]) > top
        )
    assert core.counters.supervisor_clamps >= beyond > 0
    assert_slew_limited(rig, rig.ticks)


@pytest.mark.parametrize("value", [math.nan, math.inf], ids=["nan", "inf"])
def test_non_finite_controller_output_trips(rig_factory: Callable[..., Rig], value: float) -> None:
    """Fault: the controller returns NaN / +Inf torque for joint 1 from tick 301 on.

    Target: detection ≤ TARGETS["non_finite"] ticks after the first non-finite controller
    output, safe stop within the reaction target; nothing non-finite ever reaches the bus (the
    encoder would raise: the fault kind would be ``exception``); once the controller is healthy
    again reset is accepted and re-arming starts from zero torque.
    """
    rig = rig_factory()
    controller = PoisonedController(rig.daemon.core.controller)
    rig.daemon.core.controller = controller

    def poison(out: ControlOutput) -> ControlOutput:
        return out._replace(torque_nm=(value, out.torque_nm[1]))

    rig.actions[300] = lambda r: setattr(controller, "poison", poison)
    rig.run(900)
    visible = min(
        tick
        for tick, rec in rig.core_ticks.items()
        if rec.control is not None and not all(math.isfinite(t) for t in rec.control.torque_nm)
    )
    fault = assert_detected(rig, FaultKind.NON_FINITE, visible, joint=1)
    assert "controller output" in fault.detail
    assert all(math.isfinite(t) for rec in rig.ticks for t, _ in rec.commands.values())
    faulted_until = last_tick(rig)
    controller.poison = None
    assert_reset_and_rearm_from_zero(rig)
    assert_torque_within_limits(rig)
    assert_safe_stop(rig, fault, until=faulted_until)


def _mit_codec() -> MitCodec:
    codec = build_codec(_BASE.drives, CONFIG_DIR)
    assert isinstance(codec, MitCodec)
    return codec


_CODEC = _mit_codec()
_DRIVER_IDS = _CODEC.drive_ids
_REPLY_BYTES = {d.driver_id: d.reply_bytes for d in _CODEC.drives}


def _assert_finite_feedback(frame: CanFrame) -> None:
    batch = collect_feedback(_CODEC, [frame], (JointFeedback(), JointFeedback()))
    for fb in batch.joints:
        assert math.isfinite(fb.position_rad)
        assert math.isfinite(fb.velocity_rad_s)
        assert math.isfinite(fb.torque_nm)
        assert fb.temperature_c is None or math.isfinite(fb.temperature_c)
    for fb, drive in zip(batch.joints, _CODEC.drives, strict=True):
        if fb.fresh:
            r = drive.ranges
            assert r.position_rad.minimum <= fb.position_rad <= r.position_rad.maximum
            assert r.velocity_rad_s.minimum <= fb.velocity_rad_s <= r.velocity_rad_s.maximum


@settings(derandomize=True, database=None, max_examples=400, deadline=None)
@given(
    driver_id=st.sampled_from(_DRIVER_IDS),
    body=st.binary(min_size=7, max_size=7),
    error=st.integers(0, 6),
)
def test_any_well_formed_mit_reply_decodes_to_finite_feedback(
    driver_id: int, body: bytes, error: int
) -> None:
    """Fault: NaN feedback reaching the controller. Property: every reply a drive can put on
    the bus (any bit pattern, any valid error code) decodes, through ``collect_feedback`` as the
    core folds it, to finite position, velocity and torque inside the configured ranges: the
    MIT wire format is fixed-point and cannot carry NaN/Inf.
    """
    length = _REPLY_BYTES[driver_id]
    data = (bytes([driver_id]) + body)[: length - 1] + bytes([error if length == 8 else body[-1]])
    reply_id = _CODEC.reply_id if _CODEC.reply_id is not None else driver_id
    _assert_finite_feedback(CanFrame(reply_id, data[:length]))


@settings(derandomize=True, database=None, max_examples=400, deadline=None)
@given(arbitration_id=st.integers(0, 0x7FF), data=st.binary(min_size=0, max_size=8))
def test_any_garbage_frame_is_rejected_or_finite(arbitration_id: int, data: bytes) -> None:
    """Fault: garbage on the bus. Property: an arbitrary classic frame either fails to decode
    (counted as malformed by the core) or yields finite feedback; never NaN/Inf."""
    _assert_finite_feedback(CanFrame(arbitration_id, data))


def test_adaptive_estimate_divergence_trips(rig_factory: Callable[..., Rig]) -> None:
    """Fault: ``safety.d_hat_max`` set 1.0 above ANTSMC's initial d̂, so the growing estimate
    crosses it during the paper transient.

    Target: detection ≤ TARGETS["controller_divergence"] ticks after the first controller
    output with max(d̂) above the bound, safe stop within the reaction target, latched; reset
    is accepted, re-arming restarts d̂ below the bound and torque from zero.
    """
    d_hat_max = max(_BASE.controllers.antsmc.d_hat_initial) + 1.0
    rig = rig_factory(fast_approach({"safety": {"d_hat_max": d_hat_max}}))
    rig.run(900)
    visible = min(
        tick
        for tick, rec in rig.core_ticks.items()
        if rec.control is not None
        and rec.control.d_hat is not None
        and max(rec.control.d_hat) > d_hat_max
    )
    assert visible > 50, "d̂ must cross the bound during the run, not at arming"
    fault = assert_detected(rig, FaultKind.CONTROLLER_DIVERGENCE, visible, joint=None)
    faulted_until = last_tick(rig)
    # re-armed, the paper's initial error drives d̂ over the bound again within ~25 ticks: a
    # short armed window shows the restart from d̂(0) and zero torque
    assert_reset_and_rearm_from_zero(rig, armed_ticks=10)
    rearmed = [rec for t, rec in rig.core_ticks.items() if t > faulted_until and rec.control]
    assert rearmed[0].control is not None and rearmed[0].control.d_hat is not None
    assert max(rearmed[0].control.d_hat) < d_hat_max
    assert_torque_within_limits(rig)
    assert_safe_stop(rig, fault, until=faulted_until)


def test_sliding_surface_divergence_trips(rig_factory: Callable[..., Rig]) -> None:
    """Fault: ``safety.surface_max`` = 0.5, below the ‖S‖ ≈ 1-4 that a fast approach (5 rad/s,
    which the paper's arm cannot follow) builds up within its first 50 ticks.

    Target: detection ≤ TARGETS["controller_divergence"] ticks after the first controller output
    with ‖S‖ above the bound, safe stop within the reaction target: no torque other than zero
    reaches the bus after the tick that saw it.
    """
    rig = rig_factory(fast_approach({"safety": {"surface_max": 0.5}}))
    rig.run(700)
    visible = min(
        tick
        for tick, rec in rig.core_ticks.items()
        if rec.control is not None and math.hypot(*rec.control.surface) > 0.5
    )
    fault = assert_detected(rig, FaultKind.CONTROLLER_DIVERGENCE, visible, joint=None)
    assert "‖S‖" in fault.detail
    lsb = rig.torque_lsb_nm
    assert all(
        abs(t) <= lsb for rec in rig.ticks if rec.tick > visible for t, _ in rec.commands.values()
    )
    assert_torque_within_limits(rig)
    assert_safe_stop(rig, fault)
