"""Live gain changes (``exohil.controllers.live``): declared ranges, requests, refusals."""

from pathlib import Path

import pytest
import yaml

from exohil.arm_model import ArmParams, compile_arm
from exohil.config import load_config
from exohil.controllers.antsmc import Antsmc
from exohil.controllers.live import GainRefusedError, LiveRange, SetGain, set_gain
from exohil.controllers.params import AntsmcParams, GravityParams
from exohil.errors import ConfigError

LIVE = (LiveRange("beta", 0.2, 2.0), LiveRange("delta", 0.005, 0.1))


def _params() -> AntsmcParams:
    return AntsmcParams(beta=(0.5, 0.5), live=LIVE)


def test_a_list_gain_is_set_whole_or_by_element() -> None:
    p = _params()
    whole, change = set_gain(p, p.live, SetGain("beta", 1.0))
    assert whole.beta == (1.0, 1.0) and change == "beta: [0.5, 0.5] → [1, 1]"
    one, change = set_gain(p, p.live, SetGain("beta[1]", 0.8))
    assert one.beta == (0.5, 0.8) and change == "beta: [0.5, 0.5] → [0.5, 0.8]"
    scalar, change = set_gain(p, p.live, SetGain("delta", 0.03))
    assert scalar.delta == 0.03 and change == "delta: 0.015 → 0.03"
    assert p.beta == (0.5, 0.5)  # the original is untouched


@pytest.mark.parametrize(
    ("request_", "message"),
    [
        (SetGain("beta", 2.5), r"beta = 2.5 is outside its range \[0.2, 2\]"),
        (SetGain("beta", 0.1), r"outside its range"),
        (SetGain("beta", float("nan")), r"outside its range"),
        (SetGain("beta[2]", 1.0), r"index out of range \(0..1\)"),
        (SetGain("delta[0]", 0.02), r"a single number, not a list"),
        (SetGain("sigma", 1.0), r"sigma: not a live gain \(declared live: beta, delta\)"),
        (SetGain("Beta!", 1.0), r"expected NAME or NAME\[i\]"),
    ],
)
def test_refused_requests_say_why(request_: SetGain, message: str) -> None:
    p = _params()
    with pytest.raises(GainRefusedError, match=message):
        set_gain(p, p.live, request_)


def test_the_sections_own_validation_still_applies() -> None:
    """A range wider than the section allows: the section's check refuses the value."""
    p = GravityParams(live=(LiveRange("scale", 0.0, 3.0),))
    with pytest.raises(GainRefusedError, match="over-compensating gravity"):
        set_gain(p, p.live, SetGain("scale", 2.0))


def test_retune_keeps_the_controller_kind_and_changes_its_torque() -> None:
    arm = compile_arm(ArmParams())
    ctl = Antsmc.create(arm, _params())
    new, change = ctl.retune(SetGain("beta", 1.5))
    assert isinstance(new, Antsmc) and new.p.beta == (1.5, 1.5) and new.surface.beta == (1.5, 1.5)
    assert change.startswith("beta: ")


def _config(tmp_path: Path, live: object, beta: object = (0.5, 0.5)) -> Path:
    path = tmp_path / "live.yaml"
    path.write_text(
        yaml.safe_dump({"controllers": {"antsmc": {"beta": list(beta), "live": live}}}),  # type: ignore[call-overload]
        encoding="utf-8",
    )
    return path


@pytest.mark.parametrize(
    ("live", "key", "message"),
    [
        ([{"key": "switching", "low": 0, "high": 1}], "controllers.antsmc.live[0].key", "numeric"),
        ([{"key": "nope", "low": 0, "high": 1}], "controllers.antsmc.live[0].key", "one of: "),
        ([{"key": "beta", "low": 1.0, "high": 2.0}], "controllers.antsmc.live[0].low", "outside"),
        ([{"key": "beta", "low": 0.4, "high": 0.3}], "controllers.antsmc.live[0].high", ">= low"),
        ([{"key": "beta[0]", "low": 0, "high": 1}], "controllers.antsmc.live[0].key", "field"),
        (
            [{"key": "beta", "low": 0, "high": 1}, {"key": "beta", "low": 0, "high": 1}],
            "controllers.antsmc.live[1].key",
            "twice",
        ),
        (
            [{"key": "beta", "low": 0, "high": 1, "hi": 2}],
            "controllers.antsmc.live[0].hi",
            "unknown key",
        ),
    ],
)
def test_bad_live_ranges_fail_at_load_naming_the_key(
    tmp_path: Path, live: object, key: str, message: str
) -> None:
    with pytest.raises(ConfigError, match=message) as err:
        load_config(_config(tmp_path, live))
    assert err.value.key == key


def test_shipped_emulated_configs_declare_live_gains() -> None:
    root = Path(__file__).resolve().parents[2] / "config"
    for name in ("emulated.yaml", "emulated_human_arm.yaml"):
        cfg = load_config(root / name)
        assert {r.key for r in cfg.controllers.antsmc.live} >= {"beta", "sigma"}, name
