"""Feedback that lies and drives that do not apply torque, in lockstep, read from the bus and the
emulator's true joint state.

Creeping encoders (steps just under the jump threshold), positions frozen while the velocity
goes on, an MIT drive whose "enter motor mode" frame was lost, reset after a feedback fault,
and 20 s of normal running on every shipped emulated config with no plausibility trip. Fault
times and joints are drawn from a seeded generator (the failing seed is in the test id).
"""

import logging
import random
import uuid
from collections.abc import Callable
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import pytest
import yaml
from daemon_support import (
    CONFIG_DIR,
    Rig,
    SimClock,
    assert_reset_and_rearm_from_zero,
    assert_reset_refused,
    assert_safe_stop,
    assert_torque_within_limits,
    detection_target,
    fast_approach,
    last_tick,
    request,
)

from drives.frame import CanFrame
from drives.mit import MitSpecial, recognise_special
from exohil.app import build_daemon
from exohil.config import load_config
from exohil.daemon import ctl
from exohil.daemon.requests import AcknowledgeReset
from exohil.limits_check import MAX_HIDDEN_MOTION_RAD
from exohil.modes import Event, Mode
from exohil.safety import FEEDBACK_FAULTS, FaultKind

pytestmark = pytest.mark.slow  # closed-loop lockstep runs, each over a second

HUMAN = {"extends": str(CONFIG_DIR / "emulated_human_arm.yaml")}
ARMS = {"paper": None, "human": HUMAN}


def _hidden_until_detection(rig: Rig, joint: int, since: int) -> float:
    """Largest |q_true − q_believed| of ``joint`` (0-based) from tick ``since`` up to the first
    fault (the whole run if none): what the daemon did not see."""
    faults = rig.daemon.core.faults
    end = faults[0].tick if faults else last_tick(rig)
    return max(
        abs(rig.true_q_rad[t][joint] - rig.core_ticks[t].feedback[joint].position_rad)
        for t in rig.core_ticks
        if since <= t <= end
    )


def _assert_inside_hard_limits(rig: Rig) -> None:
    """The true (emulated) joints never passed a hard limit up to the safe stop on the bus (the
    first fault + its reaction; the whole run if none). What the safe stop does afterwards is
    the stop policy's (an unbraked elbow falls in zero torque + damping)."""
    faults = rig.daemon.core.faults
    end = faults[0].tick + 1 if faults else last_tick(rig)
    seen = [q for t, q in rig.true_q_rad.items() if t <= end]
    for j, lim in enumerate(rig.daemon.cfg.safety.joints):
        lo, hi = lim.position_hard_rad
        worst = min(q[j] for q in seen), max(q[j] for q in seen)
        assert lo <= worst[0] and worst[1] <= hi, f"true joint {j + 1} in {worst}, limits {lo, hi}"


def _trials(n: int, seed: int) -> list[tuple[str, int, int]]:
    rng = random.Random(seed)
    return [
        (rng.choice(sorted(ARMS)), rng.randrange(2), rng.randrange(300, 3000)) for _ in range(n)
    ]


@pytest.mark.parametrize(("arm", "joint", "start"), _trials(4, 10), ids=str)
def test_creep_just_under_the_jump_threshold_is_implausible(
    rig_factory: Callable[..., Rig], arm: str, joint: int, start: int
) -> None:
    """Fault: from tick ``start`` on, the encoder of ``joint`` steps every tick by half the
    jump check's per-tick bound (velocity_max · dt · jump_margin) while the drive's velocity does
    not see it.

    Target: feedback_implausible on that joint, first, within TARGETS["feedback_implausible"]
    ticks, before the true joint is 0.1 rad from what the daemon believes, never past a hard
    limit; safe stop latched.
    """
    rig = rig_factory(ARMS[arm])
    cfg = rig.daemon.cfg.safety
    step = 0.5 * cfg.joints[joint].velocity_max_rad_s * 0.001 * cfg.jump_margin
    for k in range(start, start + 400):
        rig.actions[k] = lambda r: r.emulator.encoder_jump(joint, step)
    rig.run(start + 900)
    fault = rig.daemon.core.faults[0]
    assert (fault.kind, fault.joint) == (FaultKind.FEEDBACK_IMPLAUSIBLE, joint + 1), fault
    assert 0 <= fault.tick - start <= detection_target(FaultKind.FEEDBACK_IMPLAUSIBLE)
    assert _hidden_until_detection(rig, joint, start) < MAX_HIDDEN_MOTION_RAD
    _assert_inside_hard_limits(rig)
    assert_torque_within_limits(rig)
    assert_safe_stop(rig, fault)


@pytest.mark.parametrize(("arm", "joint", "start"), _trials(6, 11), ids=str)
def test_a_frozen_position_with_a_live_velocity_is_caught_within_the_bound(
    rig_factory: Callable[..., Rig], arm: str, joint: int, start: int
) -> None:
    """Fault: at tick ``start`` the position of ``joint`` freezes while its velocity goes on
    being reported (any trajectory phase: approach, fast, slow or settled reference).

    Target: until a feedback-class fault is latched the true joint never is 0.1 rad from what
    the daemon believes (a joint that stays still needs no detection), and it never passes a
    hard limit.
    """
    rig = rig_factory(ARMS[arm])
    rig.actions[start] = lambda r: r.emulator.set_stuck_encoder(joint, True, velocity_live=True)
    rig.run(start + 2000)
    hidden = _hidden_until_detection(rig, joint, start)
    assert hidden < MAX_HIDDEN_MOTION_RAD, (hidden, rig.daemon.core.faults[:1])
    faults = rig.daemon.core.faults
    assert not faults or faults[0].kind in FEEDBACK_FAULTS, faults[0]
    _assert_inside_hard_limits(rig)
    assert_torque_within_limits(rig)


def _drop_enter_motor_mode(rig: Rig, joint: int) -> None:
    """The emulator never receives ``joint``'s "enter motor mode" frame."""
    emulator = rig.emulator
    receive = emulator.receive
    driver_id = rig.codec.drive_ids[joint]

    def lossy(frame: CanFrame) -> None:
        if frame.arbitration_id == driver_id and (
            recognise_special(frame.data) is MitSpecial.ENTER_MOTOR_MODE
        ):
            return
        receive(frame)

    emulator.receive = lossy


@pytest.mark.parametrize("joint", [0, 1])
@pytest.mark.parametrize("arm", sorted(ARMS))
def test_a_lost_enter_motor_mode_is_torque_not_applied(
    rig_factory: Callable[..., Rig], arm: str, joint: int
) -> None:
    """Fault: ``joint``'s MIT drive never gets its "enter motor mode" frame, so it ignores every
    torque command (and reports ~0 N·m; the paper arm's brake holds, the human arm falls).

    Target: torque_not_applied on that joint exactly TARGETS["torque_not_applied"] ticks
    (``torque_mismatch_s`` at 1 kHz: the tick that makes it longer) after the first tick of the
    stretch in which both commands the reply may
    reflect are more than ``torque_mismatch_nm`` from its ~0 N·m began, before it has moved
    0.1 rad since arming; never past a hard limit; safe stop latched.
    """
    rig = rig_factory(ARMS[arm])
    _drop_enter_motor_mode(rig, joint)
    rig.run(1500)
    core = rig.daemon.core
    assert not rig.emulator.drives[joint].motor_mode
    fault = core.faults[0]
    assert (fault.kind, fault.joint) == (FaultKind.TORQUE_NOT_APPLIED, joint + 1), fault
    s = rig.daemon.cfg.safety
    armed = [t for t, rec in sorted(rig.core_ticks.items()) if rec.mode is Mode.ARMED]
    torque = {t: rig.core_ticks[t].decision.torque_nm[joint] for t in armed}

    def off(t: int) -> bool:
        reported = rig.core_ticks[t].feedback[joint].torque_nm
        band = (torque.get(t - 1, 0.0), torque.get(t - 2, 0.0))
        return max(min(band) - reported, reported - max(band)) > s.torque_mismatch_nm

    since = fault.tick  # the check runs once two armed commands went out
    while since - 1 >= armed[0] + 2 and off(since - 1):
        since -= 1
    assert fault.tick - since == detection_target(FaultKind.TORQUE_NOT_APPLIED)
    moved = abs(rig.true_q_rad[fault.tick][joint] - rig.true_q_rad[armed[0]][joint])
    assert moved < MAX_HIDDEN_MOTION_RAD
    _assert_inside_hard_limits(rig)
    assert_torque_within_limits(rig)
    assert_safe_stop(rig, fault)


def test_reset_is_refused_while_stuck_and_accepted_once_healthy(
    rig_factory: Callable[..., Rig],
) -> None:
    """Fault: joint 1's encoder freezes at tick 300 during the approach (stuck_encoder).

    Reset is refused while the reading still has the value it stuck at, and for
    ``feedback_healthy_s`` after the encoder is released (its reading jumps to the true pose:
    more feedback faults, latched in FAULT); then accepted, the re-arm starts from zero torque,
    and a second freeze is caught within the same bound.
    """
    rig = rig_factory(fast_approach({"daemon": {"approach_s": 1.0}}))
    rig.actions[300] = lambda r: r.emulator.set_stuck_encoder(0)
    rig.run(900)
    fault = rig.daemon.core.faults[0]
    assert (fault.kind, fault.joint) == (FaultKind.STUCK_ENCODER, 1)
    hidden = _hidden_until_detection(rig, 0, 300)
    faulted_until = last_tick(rig)
    assert_reset_refused(rig, "joint 1: stuck_encoder: the reading is still")
    rig.emulator.set_stuck_encoder(0, False)
    rig.run_more(50)
    assert_reset_refused(rig, r"joint 1: \w+: feedback plausible for 0\.\d+ s of the 0.5 s")
    rig.run_more(600)
    assert_reset_and_rearm_from_zero(rig, armed_ticks=300)
    assert_safe_stop(rig, fault, until=faulted_until)
    again = last_tick(rig)
    rig.emulator.set_stuck_encoder(0)
    rig.run_more(600)
    second = rig.daemon.core.faults[0]
    assert second.kind in FEEDBACK_FAULTS and second.joint == 1, second
    assert _hidden_until_detection(rig, 0, again) < max(hidden, 0.01) + 0.02
    _assert_inside_hard_limits(rig)


def test_an_acknowledged_reset_is_accepted_and_logged(
    rig_factory: Callable[..., Rig], caplog: pytest.LogCaptureFixture
) -> None:
    """While the encoder is still stuck, ``{"cmd": "reset", "acknowledge": true}`` (``exohil ctl
    reset --acknowledge``) is accepted: the mode change's reason says what was not shown
    healthy, and ctl logs it at WARNING."""
    rig = rig_factory(fast_approach({"daemon": {"approach_s": 1.0}}))
    rig.actions[300] = lambda r: r.emulator.set_stuck_encoder(0)
    rig.run(900)
    assert rig.daemon.core.faults[0].kind is FaultKind.STUCK_ENCODER
    with ThreadPoolExecutor(1) as pool, caplog.at_level(logging.WARNING, "exohil.daemon.ctl"):
        reply = pool.submit(ctl.handle, rig.daemon, {"cmd": "reset", "acknowledge": True})
        while not reply.done():
            rig.run_more(1)
    answer = reply.result()
    assert answer["ok"] is True and str(answer["result"]).startswith("reset (acknowledged)")
    assert rig.daemon.core.mode is Mode.READY
    reason = rig.daemon.core.changes[-1].reason
    assert "acknowledged" in reason and "joint 1: stuck_encoder" in reason
    assert any("acknowledged" in r.getMessage() for r in caplog.records)


def test_a_rearm_with_the_encoder_still_stuck_is_caught_within_the_same_bound(
    rig_factory: Callable[..., Rig],
) -> None:
    """Fault: joint 1's encoder freezes at tick 300 during the approach (stuck_encoder); the
    operator acknowledges the reset while it is still stuck and re-arms.

    Target: the re-arm's approach moves the true joint while its reading stays frozen: the
    same fault is caught again before the true joint has moved 0.1 rad from where it stood at
    the re-arm (the hidden-motion bound), inside its hard limits."""
    rig = rig_factory(fast_approach({"daemon": {"approach_s": 1.0}}))
    rig.actions[300] = lambda r: r.emulator.set_stuck_encoder(0)
    rig.run(900)
    core = rig.daemon.core
    assert (core.faults[0].kind, core.faults[0].joint) == (FaultKind.STUCK_ENCODER, 1)
    rig.daemon.loop.request(AcknowledgeReset())
    reset = request(rig, Event.RESET, ticks=3)
    assert reset.result(timeout=0).startswith("reset (acknowledged)")
    rearm = last_tick(rig)
    arm = request(rig, Event.ARM, ticks=600)
    assert arm.result(timeout=0) == "armed"
    again = core.faults[0]
    assert (again.kind, again.joint) == (FaultKind.STUCK_ENCODER, 1), again
    moved = max(
        abs(rig.true_q_rad[t][0] - rig.true_q_rad[rearm][0])
        for t in rig.true_q_rad
        if rearm <= t <= again.tick
    )
    assert moved < MAX_HIDDEN_MOTION_RAD, f"the true joint moved {moved:.3f} rad"
    _assert_inside_hard_limits(rig)


@pytest.mark.parametrize(
    ("config", "controller"),
    [
        ("emulated.yaml", None),
        ("emulated_cia402.yaml", None),
        ("emulated_human_arm.yaml", None),
        ("emulated.yaml", "gravity"),
        ("emulated_human_arm.yaml", "gravity"),
    ],
)
def test_no_plausibility_trip_in_20_s_of_normal_running(
    tmp_path: Path, config: str, controller: str | None
) -> None:
    """20 s lockstep of each shipped emulated config (gravity compensation too): no
    feedback-class fault. (Gravity compensation on the paper arm is not meant to hold it: the
    arm, 10 % heavier than modelled, sinks into its hard limit, a true position_hard_limit.)"""
    channel = f"plaus-{uuid.uuid4().hex[:8]}"
    data: dict[str, object] = {
        "extends": str(CONFIG_DIR / config),
        "bus": {"interface": "virtual", "channel": channel},
        "daemon": {"control_socket": None, "auto_arm": True},
    }
    if controller is not None:
        data["scenario"] = {"controller": controller}
    path = tmp_path / "cfg.yaml"
    path.write_text(yaml.safe_dump(data), encoding="utf-8")
    clock = SimClock()
    daemon = build_daemon(load_config(path), CONFIG_DIR, None, clock, clock.wait)
    try:
        if "cia402" in config:
            daemon.start_drives()
        daemon.loop.run(max_ticks=20_000)
        faults = [(f.kind.value, f.joint, f.tick, f.detail) for f in daemon.core.faults]
        assert not [f for f in daemon.core.faults if f.kind in FEEDBACK_FAULTS], faults
        if (config, controller) == ("emulated.yaml", "gravity"):
            assert all(kind == "position_hard_limit" for kind, *_ in faults), faults
        else:
            assert faults == [] and daemon.core.mode is Mode.ARMED
    finally:
        daemon.close()
