"""The reproduction logic of section 5: Table 2 rows and the paper's claims as verdicts."""

import pytest

from exohil.metrics import JointMetrics, RunMetrics
from exohil.paper import (
    CHATTER_RATIO_MAX,
    CONVERGENCE_TOLERANCE,
    PAPER_CONVERGENCE_S,
    relative_distance,
    table2_rows,
    verdicts,
)


def _run(
    name: str,
    iae: float = 0.5,
    ise: float = 0.2,
    t_conv: float | None = 1.0,
    chatter: float = 1.0,
) -> RunMetrics:
    joint = JointMetrics(iae, ise, t_conv, 10.0, chatter)
    return RunMetrics(name, 10.0, (joint, joint), None)


def _runs(**overrides: RunMetrics) -> dict[str, RunMetrics]:
    runs = {
        "rntsmc": _run("rntsmc", chatter=1000.0),
        "antsmc": _run("antsmc"),
        "mobayen": _run("mobayen", iae=0.6, ise=0.3),
    }
    runs.update(overrides)
    return runs


def test_table2_rows_compare_with_the_paper() -> None:
    """Rows carry ours, the paper's (ANTSMC and Mobayen only) and the element-wise ratio."""
    rows = {r.controller: r for r in table2_rows(_runs())}
    assert rows["rntsmc"].paper is None
    assert rows["rntsmc"].ratio is None
    assert rows["antsmc"].paper == (0.5324, 0.5186, 0.2159, 0.2846)
    assert rows["mobayen"].paper == (0.6017, 0.5725, 0.2932, 0.3057)
    assert rows["antsmc"].ratio == pytest.approx(
        (0.5 / 0.5324, 0.5 / 0.5186, 0.2 / 0.2159, 0.2 / 0.2846)
    )
    expected = (
        abs(0.5 / 0.5324 - 1)
        + abs(0.5 / 0.5186 - 1)
        + abs(0.2 / 0.2159 - 1)
        + abs(0.2 / 0.2846 - 1)
    ) / 4
    assert relative_distance(rows["antsmc"]) == pytest.approx(expected)
    assert relative_distance(rows["rntsmc"]) is None


def test_all_claims_reproduced_on_ideal_metrics() -> None:
    """Fast convergence, little chatter and better IAE/ISE than Mobayen: every verdict holds."""
    result = verdicts(_runs(), 0.01)
    assert len(result) == 4
    assert all(v.reproduced for v in result), [v.evidence for v in result]


@pytest.mark.parametrize(
    ("t_conv", "reproduced"),
    [
        (PAPER_CONVERGENCE_S * CONVERGENCE_TOLERANCE, True),
        (PAPER_CONVERGENCE_S * CONVERGENCE_TOLERANCE + 0.01, False),
        (None, False),
    ],
)
def test_convergence_claim_tolerance(t_conv: float | None, reproduced: bool) -> None:
    """ "Converges in about 1.3 s" holds up to 1.5 × 1.3 s; never converging fails it."""
    result = verdicts(_runs(antsmc=_run("antsmc", t_conv=t_conv)), 0.01)
    assert result[1].claim.startswith("ANTSMC converges")
    assert result[1].reproduced is reproduced
    assert result[0].reproduced  # RNTSMC unaffected


@pytest.mark.parametrize(
    ("ratio", "reproduced"), [(0.5 * CHATTER_RATIO_MAX, True), (CHATTER_RATIO_MAX, False)]
)
def test_chatter_claim_threshold(ratio: float, reproduced: bool) -> None:
    """ "Chatter removed" holds when ANTSMC's chatter is below 10 % of RNTSMC's."""
    result = verdicts(_runs(antsmc=_run("antsmc", chatter=1000.0 * ratio)), 0.01)
    assert "chattering" in result[2].claim
    assert result[2].reproduced is reproduced


def test_comparison_claim_needs_both_iae_and_ise() -> None:
    """Better IAE but worse ISE than Mobayen (the calibrated outcome) is not reproduced."""
    result = verdicts(_runs(antsmc=_run("antsmc", iae=0.55, ise=0.35)), 0.01)
    assert "Mobayen" in result[3].claim
    assert not result[3].reproduced
