"""The fault campaign (tools/fault_campaign.py) on fewer trials: the properties that hold.

Three trials per class on config/emulated.yaml (MIT, the paper's arm): every class is
detected, within the docs/safety.md detection target of the fault it was caught as (counted
from the injection, which shows on the bus at the next tick at the latest) and with safe-stop
frames on the bus within the reaction target of the latch; the motion the feedback hid until
then stays below 0.1 rad and no true joint passes a hard limit. The classes that fail today
are strict xfails with the reason: they flip once the daemon checks feedback plausibility
and elapsed time.
"""

import pytest
from daemon_support import TARGETS
from fault_campaign import run_campaign

from exohil.safety import FaultKind

TRIALS = 3
SEED = 1
#: Hidden motion the daemon must detect before (issue 10, outcome 1), rad.
HIDDEN_MAX_RAD = 0.1
#: A feedback-class fault is caught within the slowest feedback target (stuck_encoder).
FEEDBACK_TARGET_TICKS = TARGETS[FaultKind.STUCK_ENCODER.value][0]
#: The human arm's stuck-encoder target (docs/safety.md, the stuck_encoder row: the growth rule).
HUMAN_STUCK_TARGET_TICKS = 80

_XFAIL = {
    "encoder_creep": "caught as feedback_implausible with < 0.01 rad hidden, but 26-41 ticks "
    "after the first step, above the 5-tick target (measured from the first step, not from "
    "when the hidden motion reaches the bound)",
    "lost_motor_mode": "caught as torque_not_applied, but 24-29 ticks after the lost frame, "
    "above the 20-tick target (the check waits for two commanded ticks)",
    "loop_stall": "a stall counts as one late tick: no fault, the drive watchdog drops torque",
}
CASES = [
    pytest.param(name, "emulated.yaml", id=name)
    for name in ("drive_fault", "silent_drive", "encoder_jump", "controller_nan", "stuck_encoder")
] + [
    pytest.param("stuck_encoder", "emulated_cia402.yaml", id="stuck_encoder-cia402"),
    # the nominal model of the light human arm is too uncertain (b = 5-8 rad/s²) to show a
    # slow freeze: the error-growth rule catches it; the damp stop then lets it fall
    pytest.param(
        "stuck_encoder",
        "emulated_human_arm.yaml",
        id="stuck_encoder-human_arm",
        marks=pytest.mark.xfail(
            strict=True,
            reason="caught by the error-growth rule 75-77 ticks after the freeze with < 0.03 "
            "rad hidden, but the damp stop (a stuck encoder's feedback is not trusted) lets "
            "the unbraked arm fall 0.54 rad past a hard limit",
        ),
    ),
    pytest.param("operator_estop", "emulated.yaml", id="operator_estop"),
    *(
        pytest.param(
            name, "emulated.yaml", id=name, marks=pytest.mark.xfail(strict=True, reason=reason)
        )
        for name, reason in _XFAIL.items()
    ),
    # the shipped human arm holds after trusted-feedback faults (docs/safety.md, safe stop):
    # the unbraked elbow no longer falls past its hard limit
    pytest.param("operator_estop", "emulated_human_arm.yaml", id="estop_holds-human_arm"),
]


@pytest.mark.slow
@pytest.mark.parametrize(("fault_class", "config"), CASES)
def test_campaign_class_is_caught_in_time_without_hidden_motion(
    fault_class: str, config: str
) -> None:
    """Every trial: detected; detection ≤ target + 1 tick from the injection; safe-stop frames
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
            f"{where}: {r.fault_kind} latched {r.detection_ticks} ticks after the injection "
            f"(target {detection} + 1, + {stalled} stalled)"
        )
        if fault_class in _XFAIL:
            assert r.detection_ticks <= stalled + FEEDBACK_TARGET_TICKS + 1, (
                f"{where}: caught only after {r.detection_ticks} ticks"
            )
        assert r.safe_tick is not None and r.latch_tick is not None
        assert r.safe_tick - r.latch_tick <= (reaction or 1), (
            f"{where}: safe-stop frames on the bus {r.safe_tick - r.latch_tick} ticks after "
            f"the latch"
        )
        assert r.hidden_rad < HIDDEN_MAX_RAD, f"{where}: {r.hidden_rad:.3f} rad hidden"
        if fault_class != "loop_stall":  # while the daemon is stopped only the drives act
            assert r.margin_rad >= 0.0, (
                f"{where}: a true joint {-r.margin_rad:.3f} rad past a hard limit"
            )


@pytest.mark.slow
def test_stuck_encoder_on_the_human_arm_is_caught_before_it_hides_0_1_rad() -> None:
    """The human-arm stuck encoder's detection, apart from the fall in the damp stop after it
    (the strict xfail above): every trial caught as stuck_encoder within the human arm's target
    + 1 tick of the injection, with under 0.1 rad hidden until the latch."""
    results = run_campaign(["stuck_encoder"], ["emulated_human_arm.yaml"], TRIALS, SEED)
    for r in results:
        where = f"trial {r.trial} (joint {r.joint})"
        assert not r.false_trip and r.fault_kind == FaultKind.STUCK_ENCODER.value, where
        assert r.detection_ticks is not None
        assert r.detection_ticks <= HUMAN_STUCK_TARGET_TICKS + 1, (where, r.detection_ticks)
        assert r.hidden_rad < HIDDEN_MAX_RAD, (where, r.hidden_rad)
