"""The reproduction logic of section 5: Table 2 rows and the paper's claims as verdicts."""

import dataclasses

import numpy as np
import pytest

from exohil.controllers.params import AntsmcParams, ControllersParams, MobayenParams, RntsmcParams
from exohil.errors import ConfigError
from exohil.metrics import JointMetrics, RunMetrics
from exohil.paper import (
    CHATTER_RATIO_MAX,
    CONVERGENCE_TOLERANCE,
    PAPER_CONVERGENCE_S,
    LayerUse,
    layer_use,
    own_parameters,
    relative_distance,
    shared_parameters,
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


def test_chatter_claim_is_not_tested_when_the_layer_is_never_entered() -> None:
    """Printed parameters: ‖S‖ never below δ, so a smooth ANTSMC torque says nothing about the
    boundary layer: the verdict is NOT TESTED (and not reproduced), with the evidence."""
    never = LayerUse(min_surface_norm=0.78, fraction_inside=0.0, delta=0.015)
    chatter = verdicts(_runs(), 0.01, never)[2]
    assert chatter.claim.startswith("the boundary layer")
    assert not chatter.tested and not chatter.reproduced
    assert "‖S‖ ≥ 0.78 rad throughout, above δ = 0.015" in chatter.evidence
    used = verdicts(_runs(), 0.01, LayerUse(0.0001, 0.62, 0.015))[2]
    assert used.tested and used.reproduced and "‖S‖ < δ on 62% of ticks" in used.evidence


def test_layer_use_from_the_surface() -> None:
    surface = np.array([[0.03, 0.04], [0.006, 0.008], [0.0, 0.001], [0.1, 0.0]])
    use = layer_use(surface, 0.015)
    assert use.min_surface_norm == pytest.approx(0.001)
    assert use.fraction_inside == 0.5 and use.delta == 0.015


def test_shared_parameters_must_agree_across_the_controllers() -> None:
    fair = ControllersParams(
        antsmc=AntsmcParams(beta=(0.5, 0.5)),
        rntsmc=RntsmcParams(beta=(0.5, 0.5)),
        mobayen=MobayenParams(beta=(0.5, 0.5)),
    )
    assert shared_parameters(fair) == "a/b = 7/5, β = 0.5, α1 = 1, α2 = 0.5 (all three controllers)"
    unfair = dataclasses.replace(fair, mobayen=MobayenParams(beta=(2.0, 2.0)))
    with pytest.raises(ConfigError, match=r"differs from controllers.antsmc.beta") as err:
        shared_parameters(unfair)
    assert err.value.key == "controllers.mobayen.beta"
    alpha = dataclasses.replace(fair, rntsmc=RntsmcParams(beta=(0.5, 0.5), alpha2=1.0))
    with pytest.raises(ConfigError) as err:
        shared_parameters(alpha)
    assert err.value.key == "controllers.rntsmc.alpha2"


def test_own_parameters_say_what_differs() -> None:
    c = ControllersParams(antsmc=AntsmcParams(sigma=(100.0,) * 3, d_hat_initial=(2, 5, 9)))
    assert own_parameters("antsmc", c) == "σ = 100, d̂(0) = (2, 5, 9), δ = 0.015"
    assert own_parameters("rntsmc", c) == "d = (2, 5, 9)"
    assert own_parameters("mobayen", c) == "K1 = 1, K2 = 1, p = 0.5"
