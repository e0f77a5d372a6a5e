"""tools/safety_soak.py on a short run: it measures, and normal running trips nothing."""

import pytest
from safety_soak import format_table, soak


@pytest.mark.slow
@pytest.mark.parametrize("controller", ["antsmc", "gravity"])
def test_a_short_soak_of_the_human_arm_trips_nothing_and_reports_headroom(
    controller: str,
) -> None:
    """3 s of the emulated human arm: no fault; the believed position within a few encoder
    counts of the truth, the CUSUM under its bound, the true joints inside their limits."""
    result = soak("emulated_human_arm.yaml", controller, 3.0)
    assert result.faults == (), result.faults
    assert result.false_trips == 0
    assert 0.0 < result.worst_believed_rad < 0.005
    assert result.worst_cusum_rad < result.cusum_bound_rad
    assert result.worst_stuck_rad < result.stuck_bound_rad
    assert result.margin_rad > 0.0
    if controller == "antsmc":
        assert 0.0 < result.worst_tracking_rad < result.tracking_bound_rad
    else:  # gravity compensation follows no reference: no tracking statistic
        assert result.worst_tracking_rad == 0.0
    assert "emulated_human_arm.yaml" in format_table([result])
