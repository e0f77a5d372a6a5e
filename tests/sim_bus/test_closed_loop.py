"""ANTSMC in closed loop with the emulator over the virtual bus: lockstep and real time.

The daemon side is what the daemon runs each tick: drain replies → collect_feedback →
reference → controller → encode_torques → send_batch, with the nominal arm in the controller
and the true arm in the emulator. Lockstep is compared with the offline simulator for the same
config; the real-time run only has to converge on a noisy shared machine.
"""

import contextlib
import threading
import time
from collections.abc import Iterator
from dataclasses import dataclass

import pytest
from sim_bus_support import TICK_S, Rig, RigFactory

from drives.codec import JointFeedback, collect_feedback
from drives.mit import MitSpecial
from exohil.arm_model import compile_arm
from exohil.controllers.factory import build_controller
from exohil.metrics import compute_metrics
from exohil.references import build_reference
from exohil.sim import simulate

RUN_S = 5.0
SETTLED_FROM_S = 3.0
BOUND_RAD = 0.01


@dataclass
class LockstepRun:
    """What the lockstep run recorded, per tick."""

    t_s: list[float]
    error_rad: list[tuple[float, float]]
    clamped_ticks: int
    stale_ticks: int


def _run_lockstep(rig: Rig, duration_s: float) -> LockstepRun:
    cfg, codec = rig.cfg, rig.codec
    controller = build_controller("antsmc", compile_arm(cfg.arm), cfg.controllers)
    reference = build_reference(cfg.reference, cfg.scenario.initial_position_rad)
    dt = 1.0 / cfg.scenario.control_rate_hz
    assert dt == TICK_S
    frames = rig.special(MitSpecial.ENTER_MOTOR_MODE)
    feedback: tuple[JointFeedback, ...] = (JointFeedback(), JointFeedback())
    state = controller.initial_state()
    run = LockstepRun([], [], 0, 0)
    for k in range(round(duration_s / dt)):
        t = k * dt
        batch = collect_feedback(codec, frames, feedback)
        assert not batch.errors
        feedback = batch.joints
        run.stale_ticks += sum(not j.fresh for j in feedback)
        q = (feedback[0].position_rad, feedback[1].position_rad)
        w = (feedback[0].velocity_rad_s, feedback[1].velocity_rad_s)
        ref = reference.sample(t)
        out, state = controller.step(t, dt, q, w, ref, state)
        encoded = codec.encode_torques(out.torque_nm)
        run.clamped_ticks += bool(encoded.clamped)
        frames = rig.tick(encoded.frames)
        run.t_s.append(t)
        run.error_rad.append((q[0] - ref.q1_rad, q[1] - ref.q2_rad))
    return run


@pytest.mark.slow
def test_antsmc_tracks_the_paper_trajectory_in_lockstep(make_rig: RigFactory) -> None:
    """Over the bus, with drive physics in the loop: |e| < 0.01 rad on both joints from 3 s
    to the end of a 5 s run, IAE within 25 % of the offline simulator's, and no commanded
    torque clamped by the codec."""
    rig = make_rig()
    run = _run_lockstep(rig, RUN_S)
    offline = compute_metrics(simulate(rig.cfg, "antsmc", RUN_S), rig.cfg.metrics)
    assert run.stale_ticks == 0
    settled = [e for t, e in zip(run.t_s, run.error_rad, strict=True) if t >= SETTLED_FROM_S]
    worst = [max(abs(e[j]) for e in settled) for j in (0, 1)]
    assert worst[0] < BOUND_RAD
    assert worst[1] < BOUND_RAD
    iae = [sum(abs(e[j]) for e in run.error_rad) * TICK_S for j in (0, 1)]
    for j in (0, 1):
        assert iae[j] == pytest.approx(offline.joints[j].iae, rel=0.25)
    assert run.clamped_ticks == 0
    for drive in rig.emulator.drives:
        assert drive.hw.actuator.saturations == 0
        assert drive.hw.watchdog_trips == 0


# -- real time ----------------------------------------------------------------------------

REALTIME_RUN_S = 3.0
REALTIME_RATE_HZ = 500.0
REALTIME_BOUND_RAD = 0.05


@contextlib.contextmanager
def _emulator_thread(rig: Rig) -> Iterator[list[int]]:
    """Run the rig's emulator on the wall clock in a thread until the block exits."""
    stop = threading.Event()
    late: list[int] = []
    failure: list[BaseException] = []

    def target() -> None:
        try:
            late.append(rig.runner.run_realtime(stop))
        except BaseException as exc:  # re-raised in the test thread
            failure.append(exc)

    thread = threading.Thread(target=target, name="emulator", daemon=True)
    thread.start()
    try:
        yield late
    finally:
        stop.set()
        thread.join(timeout=10.0)
    assert not thread.is_alive(), "run_realtime did not return after stop was set"
    if failure:
        raise failure[0]


@pytest.mark.slow
def test_antsmc_converges_against_the_real_time_emulator(make_rig: RigFactory) -> None:
    """The emulator on the wall clock in its own thread, the control loop at 500 Hz on
    absolute deadlines (drain with a deadline, missed ticks skipped): after 3 s both joint
    errors are below 0.05 rad. No timing is asserted."""
    rig = make_rig()
    cfg, codec, transport = rig.cfg, rig.codec, rig.transport
    controller = build_controller("antsmc", compile_arm(cfg.arm), cfg.controllers)
    reference = build_reference(cfg.reference, cfg.scenario.initial_position_rad)
    dt = 1.0 / REALTIME_RATE_HZ
    clock = transport.clock
    with _emulator_thread(rig) as late:
        transport.send_batch([codec.encode_special(j, MitSpecial.ENTER_MOTOR_MODE) for j in (0, 1)])
        frames = transport.drain(clock() + 1.0, expected=2)
        assert len(frames) == 2, "the emulator did not answer enter-motor-mode"
        feedback: tuple[JointFeedback, ...] = (JointFeedback(), JointFeedback())
        state = controller.initial_state()
        start = clock()
        k = ticks = 0
        error = (float("inf"), float("inf"))
        while (due := start + k * dt) < start + REALTIME_RUN_S:
            now = clock()
            if now > due + dt:
                k += int((now - due) / dt)
                continue
            if due > now:
                time.sleep(due - now)
            t = clock() - start
            feedback = collect_feedback(codec, frames, feedback).joints
            q = (feedback[0].position_rad, feedback[1].position_rad)
            w = (feedback[0].velocity_rad_s, feedback[1].velocity_rad_s)
            ref = reference.sample(t)
            out, state = controller.step(t, dt, q, w, ref, state)
            transport.send_batch(codec.encode_torques(out.torque_nm).frames)
            frames = transport.drain(due + 0.8 * dt, expected=2)
            error = (q[0] - ref.q1_rad, q[1] - ref.q2_rad)
            k += 1
            ticks += 1
        transport.send_batch(codec.encode_torques((0.0, 0.0)).frames)
    assert late, "run_realtime returned no late count"
    assert ticks > 0.5 * REALTIME_RUN_S * REALTIME_RATE_HZ
    assert abs(error[0]) < REALTIME_BOUND_RAD
    assert abs(error[1]) < REALTIME_BOUND_RAD
    assert rig.emulator.now_s > 0.8 * REALTIME_RUN_S
