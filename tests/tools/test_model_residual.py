"""No stuck-encoder trip in normal running (tools/model_residual.py, the check on).

Every shipped emulated config with every controller, gravity compensation included (on the
human arm it lets the arm sag until friction holds it: a joint at rest under a torque the
model does not fully explain), 20 s simulated each (hours: tools/safety_soak.py): no
feedback-class fault, and the check's
closest approach (the largest displacement bound while a reading repeated) stays below
``stuck_stop_distance_rad``. Gravity compensation on the paper arm is not meant to hold it (10 %
heavier than modelled, it sinks into a hard limit: a true position_hard_limit).
"""

import pytest
from campaign_rig import CONFIG_DIR
from model_residual import CONFIGS, CONTROLLERS, measure

from exohil.config import load_config
from exohil.safety import FEEDBACK_FAULTS

SECONDS = 20.0


@pytest.mark.slow
@pytest.mark.parametrize("controller", CONTROLLERS)
@pytest.mark.parametrize("config", CONFIGS)
def test_no_stuck_encoder_trip_in_normal_running(config: str, controller: str) -> None:
    """20 s lockstep: no feedback-class fault; closest approach below d."""
    r = measure(config, controller, SECONDS, check=True)
    feedback = {k.value for k in FEEDBACK_FAULTS}
    assert not any(f.split("@")[0] in feedback for f in r.faults.split(",") if f), r.faults
    d = load_config(CONFIG_DIR / config)
    assert r.closest_rad < d.safety.stuck_stop_distance_rad, r.closest_rad
    assert r.ticks > 1000


@pytest.mark.slow
@pytest.mark.parametrize("controller", ["antsmc", "gravity"])
@pytest.mark.parametrize("config", ["emulated_human_arm.yaml", "emulated_human_arm_cia402.yaml"])
def test_no_stuck_encoder_trip_while_the_safe_stop_holds(config: str, controller: str) -> None:
    """The human arm (``trusted: hold``) estopped after 5 s holds its pose for 15 s with the
    drives commanded torque: the stuck check runs all along and never trips."""
    r = measure(config, controller, SECONDS, check=True, estop_s=5.0)
    assert r.faults.startswith("operator_estop@") and "," not in r.faults, r.faults
    assert r.closest_rad < load_config(CONFIG_DIR / config).safety.stuck_stop_distance_rad
