"""The fault campaign (tools/fault_campaign.py) on fewer trials: the properties that hold.

Three trials per class on config/emulated.yaml (MIT, the paper's arm): every class is
detected, within the docs/safety.md detection target of the fault it was caught as (counted
from the tick the fault became visible: the injection, which shows on the bus at the next tick
at the latest, or for a creep the tick its hidden offset passed the plausibility bound, for a
lost enter-motor-mode frame the tick after the command left the torque band) and with safe-stop
frames on the bus within the reaction target of the latch; the motion the feedback hid until
then stays below 0.1 rad and no true joint passes a hard limit (a stall: while the daemon is
stopped only the drives act). The stuck encoder also on CiA 402 and on both human arms, within
the same target. On config/emulated_human_arm.yaml (no brakes) the damp-class faults are supported
(docs/safety.md, safe stop): no true joint passes a hard limit, except where the faulty drive
itself applies no torque.
"""

from pathlib import Path

import fault_campaign
import pytest
from campaign_rig import CONFIG_DIR, build_rig, scratch_folder
from daemon_support import TARGETS
from fault_campaign import run_campaign

from exohil.config import load_config
from exohil.safety import FaultKind

TRIALS = 3
SEED = 1
#: Hidden motion the daemon must detect before (issue 10, outcome 1), rad.
HIDDEN_MAX_RAD = 0.1
#: A feedback-class fault is caught within the slowest feedback target (stuck_encoder).
FEEDBACK_TARGET_TICKS = TARGETS[FaultKind.STUCK_ENCODER.value][0]
#: Stuck-encoder trials per human-arm config (injected at random phases of the reference).
HUMAN_STUCK_TRIALS = 5

CASES = [
    pytest.param(name, "emulated.yaml", id=name)
    for name in (
        "drive_fault",
        "silent_drive",
        "encoder_jump",
        "encoder_creep",
        "lost_motor_mode",
        "controller_nan",
        "loop_stall",
        "stuck_encoder",
    )
] + [
    pytest.param("stuck_encoder", "emulated_cia402.yaml", id="stuck_encoder-cia402"),
    pytest.param("operator_estop", "emulated.yaml", id="operator_estop"),
    # the shipped human arm holds after trusted-feedback faults (docs/safety.md, safe stop):
    # the unbraked elbow no longer falls past its hard limit
    pytest.param("operator_estop", "emulated_human_arm.yaml", id="estop_holds-human_arm"),
]


@pytest.mark.slow
@pytest.mark.parametrize(("fault_class", "config"), CASES)
def test_campaign_class_is_caught_in_time_without_hidden_motion(
    fault_class: str, config: str
) -> None:
    """Every trial: detected; detection ≤ target + 1 tick from visibility; safe-stop frames
    on the bus ≤ the reaction target after the latch; hidden motion < 0.1 rad until the
    latch; the true joints stay inside their hard limits."""
    results = run_campaign([fault_class], [config], TRIALS, SEED)
    assert len(results) == TRIALS
    for r in results:
        where = f"trial {r.trial} (joint {r.joint}, amplitude {r.amplitude:g})"
        assert not r.false_trip, f"{where}: a fault latched before the injection"
        assert r.fault_kind is not None, f"{where}: not detected"
        detection, reaction = TARGETS.get(r.fault_kind, (None, None))
        detection = FEEDBACK_TARGET_TICKS if detection is None else detection
        # a stalled daemon can act only once it runs again: the stall's ticks are allowed
        stalled = round(r.amplitude * 1e-3 * r.rate_hz) if fault_class == "loop_stall" else 0
        assert r.detection_ticks is not None and r.detection_ticks <= stalled + detection + 1, (
            f"{where}: {r.fault_kind} latched {r.detection_ticks} ticks after it was visible "
            f"(target {detection} + 1, + {stalled} stalled)"
        )
        assert r.safe_tick is not None and r.latch_tick is not None
        assert r.safe_tick - r.latch_tick <= (1 if reaction is None else reaction), (
            f"{where}: safe-stop frames on the bus {r.safe_tick - r.latch_tick} ticks after "
            f"the latch"
        )
        assert r.hidden_rad < HIDDEN_MAX_RAD, f"{where}: {r.hidden_rad:.3f} rad hidden"
        if fault_class != "loop_stall":  # while the daemon is stopped only the drives act
            assert r.margin_rad >= 0.0, (
                f"{where}: a true joint {-r.margin_rad:.3f} rad past a hard limit"
            )


#: Damp-class classes on the human arm whose drives go on applying the daemon's torque: every
#: trial stays inside the hard limits (the whole campaign: 10 trials each, docs/safety.md).
HUMAN_SUPPORTED = (
    "encoder_jump",
    "encoder_creep",
    "stuck_encoder",
    "lost_replies",
    "corrupt_frames",
    "babble",
    "error_frames",
)
#: Classes whose faulty drive applies no torque: its own joint falls whatever the daemon sends
#: (a limp elbow swings past its hard limit); a fault on the shoulder's drive must not let the
#: supported elbow fall.
HUMAN_DRIVE_DEAD = ("silent_drive", "drive_fault")


@pytest.mark.slow
@pytest.mark.parametrize("fault_class", HUMAN_SUPPORTED + HUMAN_DRIVE_DEAD)
def test_human_arm_damp_class_faults_keep_the_joints_inside_their_hard_limits(
    fault_class: str,
) -> None:
    """Every trial is detected and its stop keeps every true joint inside its hard limits
    through the damping window and 0.1 s after (damp: 0.06-0.57 rad past); for the drive-dead
    classes, every trial on the shoulder's drive."""
    results = run_campaign([fault_class], ["emulated_human_arm.yaml"], TRIALS, SEED)
    assert len(results) == TRIALS
    checked = 0
    for r in results:
        where = f"trial {r.trial} (joint {r.joint}, amplitude {r.amplitude:g})"
        assert not r.false_trip, f"{where}: a fault latched before the injection"
        assert r.fault_kind is not None, f"{where}: not detected"
        if fault_class in HUMAN_DRIVE_DEAD and r.joint == 2:
            continue
        checked += 1
        assert r.margin_rad >= 0.0, f"{where}: a true joint {-r.margin_rad:.3f} rad past a limit"
    assert checked > 0


@pytest.mark.slow
@pytest.mark.parametrize("config", ["emulated_human_arm.yaml", "emulated_human_arm_cia402.yaml"])
def test_stuck_encoder_on_the_human_arm_is_caught_before_it_hides_0_1_rad(config: str) -> None:
    """The human-arm stuck encoder's detection (its stop: the supported classes above), both
    protocols: every trial caught as stuck_encoder within the docs/safety.md target + 1 tick of
    the injection, with under 0.1 rad hidden until the latch."""
    results = run_campaign(["stuck_encoder"], [config], HUMAN_STUCK_TRIALS, SEED)
    for r in results:
        where = f"trial {r.trial} (joint {r.joint})"
        assert not r.false_trip and r.fault_kind == FaultKind.STUCK_ENCODER.value, where
        assert r.detection_ticks is not None
        assert r.detection_ticks <= FEEDBACK_TARGET_TICKS + 1, (where, r.detection_ticks)
        assert r.hidden_rad < HIDDEN_MAX_RAD, (where, r.hidden_rad)


@pytest.mark.slow
def test_the_cia402_start_up_runs_in_lockstep_with_its_frames() -> None:
    """The CiA 402 SDO start-up advances the emulator per frame, not with the wall clock: two
    rigs of the unbraked human arm start from the same plant time and state, a few ms per
    transfer in, the arm still at its initial pose (it fell past the velocity limit during a
    slow real-time start-up before)."""
    states = []
    for _ in range(2):
        with scratch_folder() as folder:
            rig = build_rig("emulated_human_arm_cia402.yaml", {}, Path(folder))
            try:
                states.append((rig.emulator.now_s, rig.emulator.state))
            finally:
                rig.close()
    (t0, x0), (t1, x1) = states
    assert (t0, x0) == (t1, x1)
    assert 0.0 < t0 < 0.5, t0
    initial = load_config(CONFIG_DIR / "emulated_human_arm_cia402.yaml").scenario
    assert abs(x0.q1_rad - initial.initial_position_rad[0]) < 0.05, x0
    assert abs(x0.q2_rad - initial.initial_position_rad[1]) < 0.05, x0


@pytest.mark.slow
def test_the_slow_stuck_encoder_freezes_a_joint_moving_slower_than_0_1_rad_s() -> None:
    """The campaign's slow freeze (stuck_encoder_slow) injects while the true joint moves at
    0.02-0.1 rad/s (± the match tolerance), on random drawn speeds, and the paper's arm
    catches it as stuck_encoder with under 0.1 rad hidden, inside its hard limits (its
    detection time: docs/safety.md, not the 60-tick target)."""
    results = run_campaign(["stuck_encoder_slow"], ["emulated.yaml"], TRIALS, SEED)
    assert len(results) == TRIALS
    lo, hi = fault_campaign.SLOW_RAD_S, fault_campaign.MOVING_RAD_S
    tolerance = fault_campaign.SLOW_MATCH_RAD_S
    for r in results:
        where = f"trial {r.trial} (joint {r.joint}, {r.amplitude:+.4f} rad/s)"
        assert lo - tolerance <= abs(r.amplitude) <= hi + tolerance, where
        assert not r.false_trip and r.fault_kind == FaultKind.STUCK_ENCODER.value, where
        assert r.hidden_rad < HIDDEN_MAX_RAD, (where, r.hidden_rad)
        assert r.margin_rad >= 0.0, (where, r.margin_rad)
    assert len({r.amplitude for r in results}) == TRIALS, "the freeze speeds are drawn"


#: Slow-freeze trials on the human arms (config, trial of seed 1) that hid 0.10-0.29 rad with
#: the constant b alone: the controller pushed the frozen elbow by 0.7-1.5 N·m within a tick
#: (docs/safety.md, "Slow freezes"); the structured allowance catches them within 30 ticks.
HUMAN_SLOW_TRIALS = [
    pytest.param("emulated_human_arm.yaml", 16, id="mit-16"),
    pytest.param("emulated_human_arm.yaml", 6, id="mit-6"),
    pytest.param("emulated_human_arm_cia402.yaml", 6, id="cia402-6"),
    # Open (issue 10, outcome 1): the elbow at q2 ≈ 0.6 rad, where M⁻¹ is largest, the
    # structured allowance stays at its 8 rad/s² cap against a push of about 5 rad/s².
    pytest.param(
        "emulated_human_arm_cia402.yaml",
        4,
        id="cia402-4-open",
        marks=pytest.mark.xfail(strict=True, reason="slow freeze at q2 ≈ 0.6 hides 0.2 rad"),
    ),
]


@pytest.mark.slow
@pytest.mark.parametrize(("config", "trial"), HUMAN_SLOW_TRIALS)
def test_a_slow_freeze_on_the_human_arm_is_caught_before_it_hides_0_1_rad(
    config: str, trial: int
) -> None:
    """A freeze while the joint moves at 0.02-0.1 rad/s (stuck_encoder_slow) on either human
    arm, in closed loop with the emulator: caught as stuck_encoder before the true joint is
    0.1 rad from the frozen reading."""
    r = fault_campaign.run_trial("stuck_encoder_slow", config, trial, SEED)
    where = f"trial {r.trial} (joint {r.joint}, {r.amplitude:+.4f} rad/s)"
    assert not r.false_trip and r.fault_kind == FaultKind.STUCK_ENCODER.value, where
    assert r.hidden_rad < HIDDEN_MAX_RAD, (where, r.hidden_rad)
