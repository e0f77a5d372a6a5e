"""Configuration loading: the shipped files, and every error naming its dotted key."""

import copy
import dataclasses
import math
import re
from collections.abc import Callable
from pathlib import Path
from typing import Any

import pytest
import yaml
from exohil_support import CONFIG_DIR

from exohil.app import CheckedConfig, check_config
from exohil.calibration_file import fresh_file, update_joint, write_calibration
from exohil.config import ExohilConfig, load_config, parse_config
from exohil.controllers.params import AntsmcParams, MobayenParams, RntsmcParams
from exohil.errors import ConfigError, ExohilError
from exohil.limits_check import OVERRIDES, SafetyVerdict
from exohil.signals import SineTerm
from sim_bus.config import EmulatorParams, parse_emulator

Mutation = Callable[[dict[str, Any]], None]


@pytest.fixture(scope="module")
def paper_data(paper_config_path: Path) -> dict[str, Any]:
    """config/paper.yaml as parsed YAML (a plain dict to mutate)."""
    data: dict[str, Any] = yaml.safe_load(paper_config_path.read_text(encoding="utf-8"))
    return data


def _load_mutated(tmp_path: Path, data: dict[str, Any], mutate: Mutation) -> ExohilConfig:
    changed = copy.deepcopy(data)
    mutate(changed)
    path = tmp_path / "broken.yaml"
    path.write_text(yaml.safe_dump(changed), encoding="utf-8")
    return load_config(path)


def _set(dotted: str, value: object) -> Mutation:
    def mutate(data: dict[str, Any]) -> None:
        *parents, last = dotted.split(".")
        node = data
        for p in parents:
            node = node.setdefault(p, {})
        node[last] = value

    return mutate


def _all(*mutations: Mutation) -> Mutation:
    def mutate(data: dict[str, Any]) -> None:
        for m in mutations:
            m(data)

    return mutate


def _rename(dotted: str, new_name: str) -> Mutation:
    def mutate(data: dict[str, Any]) -> None:
        *parents, last = dotted.split(".")
        node = data
        for p in parents:
            node = node[p]
        node[new_name] = node.pop(last)

    return mutate


# ---------------------------------------------------------------- the shipped files


def test_paper_yaml_is_section5_as_printed(paper_cfg: ExohilConfig) -> None:
    """config/paper.yaml holds the paper's section 5 values (misprint 1 read as a/b = 7/5)."""
    c = paper_cfg
    assert (c.arm.link1.mass_kg, c.arm.link1.length_m, c.arm.link1.inertia_kg_m2) == (0.4, 1, 5)
    assert (c.arm.link2.mass_kg, c.arm.link2.length_m, c.arm.link2.inertia_kg_m2) == (1.2, 0.8, 5)
    assert c.arm.gravity_m_s2 == 9.8
    assert c.plant.mismatch.mass_scale == pytest.approx(1.1)
    assert c.scenario.initial_position_rad == (0.8, 0.9)
    assert c.scenario.initial_velocity_rad_s == (0.0, 0.0)
    assert c.reference.kind == "paper"
    omegas = [t.omega_rad_s for t in c.plant.disturbance.joint1]
    assert omegas == pytest.approx([3.0, 26 * math.pi])
    assert [t.amplitude_nm for t in c.plant.disturbance.joint2] == [0.1, 0.01]
    a = c.controllers.antsmc
    assert (a.a, a.b, a.beta, a.alpha1, a.alpha2) == (7, 5, (2.0, 2.0), 1.0, 0.5)
    assert (a.sigma, a.d_hat_initial, a.delta) == ((0.1, 0.1, 0.1), (0.0, 0.0, 0.0), 0.015)
    assert c.controllers.rntsmc.d == (2.0, 5.0, 9.0)


def test_calibrated_yaml_differs_in_the_shared_beta_and_the_fitted_own_gains(
    paper_cfg: ExohilConfig, calibrated_config_path: Path
) -> None:
    """paper_calibrated.yaml = paper.yaml except the shared β (the same for all three
    controllers), ANTSMC's σ and d̂(0), Mobayen's K1, K2, p (and the description)."""
    cal = load_config(calibrated_config_path)
    c = cal.controllers
    assert c.antsmc.beta == c.rntsmc.beta == c.mobayen.beta == (0.75, 0.75)
    assert c.antsmc.sigma == (300.0, 300.0, 300.0)
    assert c.antsmc.d_hat_initial == (2.0, 5.0, 9.0)
    assert (c.mobayen.k1_per_s2, c.mobayen.k2, c.mobayen.p) == ((0.1, 0.1), (1.0, 1.0), 0.2)
    printed = paper_cfg.controllers
    undone = dataclasses.replace(
        cal,
        description=paper_cfg.description,
        controllers=dataclasses.replace(
            c,
            antsmc=dataclasses.replace(
                c.antsmc,
                beta=printed.antsmc.beta,
                sigma=printed.antsmc.sigma,
                d_hat_initial=printed.antsmc.d_hat_initial,
            ),
            rntsmc=dataclasses.replace(c.rntsmc, beta=printed.rntsmc.beta),
            mobayen=printed.mobayen,
        ),
    )
    assert undone == paper_cfg


# ---------------------------------------------------------------- errors name the key

ERROR_CASES: list[tuple[str, Mutation, str]] = [
    ("unknown top-level key", _set("controler", "antsmc"), "controler"),
    (
        "unknown nested key",
        _set("plant.friction.stiction_nm", [1.0, 1.0]),
        "plant.friction.stiction_nm",
    ),
    ("mistyped key", _rename("controllers.antsmc.delta", "dleta"), "controllers.antsmc.dleta"),
    ("wrong type", _set("controllers.antsmc.delta", "small"), "controllers.antsmc.delta"),
    ("bool for a number", _set("controllers.antsmc.delta", True), "controllers.antsmc.delta"),
    ("float for an int", _set("controllers.antsmc.a", 7.5), "controllers.antsmc.a"),
    ("negative gain", _set("controllers.antsmc.delta", -0.015), "controllers.antsmc.delta"),
    ("zero gain", _set("controllers.rntsmc.alpha1", 0.0), "controllers.rntsmc.alpha1"),
    (
        "negative list item",
        _set("controllers.antsmc.sigma", [0.1, -0.1, 0.1]),
        "controllers.antsmc.sigma[1]",
    ),
    ("negative bound", _set("controllers.rntsmc.d", [2.0, 5.0, -9.0]), "controllers.rntsmc.d[2]"),
    ("list too long", _set("controllers.antsmc.beta", [2.0, 2.0, 2.0]), "controllers.antsmc.beta"),
    ("list too short", _set("controllers.rntsmc.d", [2.0, 5.0]), "controllers.rntsmc.d"),
    (
        "scalar for a list",
        _set("scenario.initial_position_rad", 0.8),
        "scenario.initial_position_rad",
    ),
    ("wrong item type", _set("controllers.mobayen.k2", [4.0, "x"]), "controllers.mobayen.k2[1]"),
    ("mapping expected", _set("controllers", [1, 2]), "controllers"),
    ("unknown choice", _set("arm.dynamics_form", "lagrange"), "arm.dynamics_form"),
    (
        "unknown safe stop for untrusted feedback",
        _set("safety.safe_stop.untrusted", "hold"),
        "safety.safe_stop.untrusted",
    ),
    (
        "support without stiffness for the joints it holds",
        _all(
            _set("safety.safe_stop.untrusted", "support"),
            _set("safety.safe_stop.hold_kp_nm_per_rad", [40.0, 0.0]),
        ),
        "safety.safe_stop.hold_kp_nm_per_rad[1]",
    ),
    ("rate out of range", _set("scenario.control_rate_hz", 50.0), "scenario.control_rate_hz"),
    ("mobayen p out of range", _set("controllers.mobayen.p", 1.5), "controllers.mobayen.p"),
    (
        "d_hat above its bound",
        _all(
            _set("controllers.antsmc.d_hat_initial", [2.0, 5.0, 9.0]),
            _set("controllers.antsmc.d_hat_max", 8.0),
        ),
        "controllers.antsmc.d_hat_initial",
    ),
    (
        "friction negative",
        _set("plant.friction.coulomb_nm", [0.1, -0.1]),
        "plant.friction.coulomb_nm[1]",
    ),
    ("mismatch zero", _set("plant.mismatch.mass_scale", 0.0), "plant.mismatch.mass_scale"),
    (
        "sine with two frequencies",
        _set(
            "plant.disturbance.joint1",
            [{"amplitude_nm": 0.2, "angular_frequency_rad_s": 3.0, "frequency_hz": 1.0}],
        ),
        "plant.disturbance.joint1[0].angular_frequency_rad_s",
    ),
    (
        "paper form of a real arm",
        _all(
            _set("arm.link1", {"mass_kg": 2.0, "length_m": 0.3, "inertia_kg_m2": 0.05}),
            _set("arm.link2", {"mass_kg": 1.5, "length_m": 0.35, "inertia_kg_m2": 0.02}),
        ),
        "arm.dynamics_form",
    ),
]


@pytest.mark.parametrize(
    ("mutate", "key"), [(m, k) for _, m, k in ERROR_CASES], ids=[c[0] for c in ERROR_CASES]
)
def test_invalid_value_is_a_config_error_naming_the_dotted_key(
    tmp_path: Path, paper_data: dict[str, Any], mutate: Mutation, key: str
) -> None:
    """Each broken file raises ConfigError (an ExohilError) whose key is the dotted path."""
    with pytest.raises(ConfigError) as info:
        _load_mutated(tmp_path, paper_data, mutate)
    assert info.value.key == key
    assert isinstance(info.value, ExohilError)
    assert str(info.value).startswith(f"{key}: ")


EMULATOR_ERROR_CASES: list[tuple[str, Mutation, str]] = [
    ("unknown key", _set("emulator.physics_rate", 1000.0), "emulator.physics_rate"),
    ("wrong type", _set("emulator.seed", "one"), "emulator.seed"),
    ("out of range", _set("emulator.physics_rate_hz", 60000.0), "emulator.physics_rate_hz"),
    (
        "nested value",
        _set("emulator.drive.encoder_counts_per_rev", 3),
        "emulator.drive.encoder_counts_per_rev",
    ),
    ("negative time", _set("emulator.mit.zero_silence_s", -1.0), "emulator.mit.zero_silence_s"),
    (
        "boot time under the MIT section (it moved to emulator.boot_time_s)",
        _set("emulator.mit.boot_time_s", 0.1),
        "emulator.mit.boot_time_s",
    ),
    ("negative boot time", _set("emulator.boot_time_s", -0.1), "emulator.boot_time_s"),
]


@pytest.mark.parametrize(
    ("mutate", "key"),
    [(m, k) for _, m, k in EMULATOR_ERROR_CASES],
    ids=[c[0] for c in EMULATOR_ERROR_CASES],
)
def test_the_emulator_section_is_checked_by_sim_bus_with_the_dotted_key(
    tmp_path: Path, paper_data: dict[str, Any], mutate: Mutation, key: str
) -> None:
    """exohil.config keeps the ``emulator:`` section as written; sim_bus's parser rejects a
    broken key there with its dotted path from the file's top."""
    cfg = _load_mutated(tmp_path, paper_data, mutate)
    with pytest.raises(ConfigError) as info:
        parse_emulator(cfg.emulator)
    assert info.value.key == key
    assert str(info.value).startswith(f"{key}: ")


def test_the_emulator_section_must_be_a_mapping(tmp_path: Path, paper_data: dict[str, Any]) -> None:
    """A section that is not a mapping is rejected by the config itself; an empty one means
    the emulator's defaults."""
    with pytest.raises(ConfigError) as info:
        _load_mutated(tmp_path, paper_data, _set("emulator", [1, 2]))
    assert info.value.key == "emulator"
    assert parse_emulator(_load_mutated(tmp_path, paper_data, _set("emulator", None)).emulator) == (
        EmulatorParams()
    )


def test_mistyped_key_error_lists_the_known_keys(
    tmp_path: Path, paper_data: dict[str, Any]
) -> None:
    """The error for a typo says which keys exist, so the fix is obvious."""
    with pytest.raises(ConfigError) as info:
        _load_mutated(tmp_path, paper_data, _rename("controllers.antsmc.delta", "dleta"))
    assert "unknown key" in info.value.message
    assert "delta" in info.value.message


@pytest.mark.parametrize(
    ("printed", "template", "key"),
    [
        ("delta: 0.015", "delta: {}", "controllers.antsmc.delta"),
        ("beta: [2.0, 2.0]", "beta: [{}, 2.0]", "controllers.antsmc.beta[0]"),
        (
            "converge_threshold_rad: 0.01",
            "converge_threshold_rad: {}",
            "metrics.converge_threshold_rad",
        ),
    ],
)
@pytest.mark.parametrize("bad", [".nan", ".inf", "-.inf"])
def test_nan_and_inf_in_yaml_are_rejected(
    tmp_path: Path, paper_config_path: Path, printed: str, template: str, key: str, bad: str
) -> None:
    """``.nan`` / ``.inf`` written in the YAML are errors at their dotted key."""
    text = paper_config_path.read_text(encoding="utf-8")
    assert printed in text
    path = tmp_path / "nan.yaml"
    path.write_text(text.replace(printed, template.format(bad), 1), encoding="utf-8")
    with pytest.raises(ConfigError) as info:
        load_config(path)
    assert info.value.key == key
    assert "finite" in info.value.message


def test_empty_file_is_a_config_error(tmp_path: Path) -> None:
    """An empty file is a whole-file error (empty key) that says so."""
    path = tmp_path / "empty.yaml"
    path.write_text("", encoding="utf-8")
    with pytest.raises(ConfigError) as info:
        load_config(path)
    assert info.value.key == ""
    assert "empty" in info.value.message


def test_yaml_syntax_error_is_a_config_error(tmp_path: Path) -> None:
    """Malformed YAML is a ConfigError (not a yaml exception leaking out)."""
    path = tmp_path / "syntax.yaml"
    path.write_text("controllers:\n  antsmc: {delta: [0.015\n", encoding="utf-8")
    with pytest.raises(ConfigError) as info:
        load_config(path)
    assert info.value.key == ""
    assert "invalid YAML" in info.value.message
    assert isinstance(info.value.__cause__, yaml.YAMLError)


@pytest.mark.parametrize(
    ("text", "where"),
    [
        ("drives: {protocol: mit}\nsafety: {}\ndrives: {protocol: cia402}\n", "3:1"),
        ("controllers:\n  antsmc:\n    beta: 0.5\n    beta: 2.0\n", "4:5"),
    ],
    ids=["top-level section", "nested key"],
)
def test_a_key_given_twice_is_refused_where_it_repeats(
    tmp_path: Path, text: str, where: str
) -> None:
    """A key given twice in one mapping: refused at the repeat, naming the first (plain
    ``safe_load`` would keep the last silently and drop a whole section)."""
    path = tmp_path / "twice.yaml"
    path.write_text(text, encoding="utf-8")
    with pytest.raises(ConfigError) as info:
        load_config(path)
    assert info.value.message.startswith(f"{path}:{where}: invalid YAML: duplicate key "), (
        info.value.message
    )
    assert "(first at line" in info.value.message


def test_missing_file_is_a_config_error(tmp_path: Path) -> None:
    """An unreadable path is a ConfigError naming the file."""
    with pytest.raises(ConfigError) as info:
        load_config(tmp_path / "nope.yaml")
    assert "nope.yaml" in info.value.message


def test_top_level_must_be_a_mapping() -> None:
    """A YAML list at the top is refused."""
    with pytest.raises(ConfigError, match="expected a mapping"):
        parse_config([1, 2, 3])


@pytest.mark.parametrize("section", ["antsmc", "rntsmc", "mobayen"])
def test_misprint1_a5_b7_is_rejected_with_the_misprint_named(
    tmp_path: Path, paper_data: dict[str, Any], section: str
) -> None:
    """Misprint 1: section 5 prints "b = 7, a = 5", which violates b < a < 2b; loading it
    fails at ``controllers.<name>.a`` with a message that names the misprint and the fix."""

    def swap(data: dict[str, Any]) -> None:
        data["controllers"][section]["a"] = 5
        data["controllers"][section]["b"] = 7

    with pytest.raises(ConfigError) as info:
        _load_mutated(tmp_path, paper_data, swap)
    assert info.value.key == f"controllers.{section}.a"
    assert info.value.key.endswith(".a")
    assert "misprint" in info.value.message
    assert "a: 7, b: 5" in info.value.message


@pytest.mark.parametrize("cls", [AntsmcParams, RntsmcParams, MobayenParams])
@pytest.mark.parametrize(("a", "b"), [(5, 5), (10, 5), (11, 5), (0, 5)])
def test_surface_exponent_must_satisfy_b_lt_a_lt_2b(cls: type, a: int, b: int) -> None:
    """Eq. 15 needs 1 < a/b < 2; a/b = 1 or ≥ 2 (or a ≤ 0) is refused at key ``a``."""
    with pytest.raises(ConfigError) as info:
        cls(a=a, b=b)
    assert info.value.key == "a"


# ---------------------------------------------------------------- plant payload keys


@pytest.mark.parametrize(
    ("plant", "key"),
    [
        ({"payload_kg": -1.0}, "plant.payload_kg"),
        (
            {"payload_kg": 1.0, "payload_distance_from_elbow_m": -0.1},
            "plant.payload_distance_from_elbow_m",
        ),
        (
            {"payload_kg": 0.2, "payload_distance_from_elbow_m": 1.3},
            "plant.payload_distance_from_elbow_m",
        ),
    ],
)
def test_plant_payload_errors_name_the_key_in_the_file(plant: dict[str, float], key: str) -> None:
    """A bad plant payload is reported at the key the user wrote (``plant.payload_kg`` /
    ``plant.payload_distance_from_elbow_m``), not at a key that does not exist in the file."""
    with pytest.raises(ConfigError) as info:
        parse_config({"plant": plant})
    assert info.value.key == key


def test_an_empty_mapping_gives_the_documented_defaults() -> None:
    """Every section is optional: ``{}`` is the paper's Table 1 arm and section 5 gains."""
    cfg = parse_config({})
    assert cfg.arm.dynamics_form == "paper"
    assert cfg.controllers.antsmc.a == 7
    assert cfg.controllers.antsmc.b == 5
    assert cfg.scenario.control_rate_hz == 1000.0


# ---------------------------------------------------------------- extends


def test_extends_deep_merges_with_the_child_winning(
    tmp_path: Path, paper_config_path: Path, paper_cfg: ExohilConfig
) -> None:
    """``extends: base.yaml`` starts from the base: mappings merge key by key, the child's
    values win and lists are replaced whole."""
    (tmp_path / "base.yaml").write_text(
        paper_config_path.read_text(encoding="utf-8"), encoding="utf-8"
    )
    child = tmp_path / "child.yaml"
    child.write_text(
        "extends: base.yaml\n"
        "controllers: {antsmc: {delta: 0.03, beta: [1.0, 1.5]}}\n"
        "plant: {disturbance: {joint1: [{amplitude_nm: 0.5, angular_frequency_rad_s: 1.0}]}}\n",
        encoding="utf-8",
    )
    cfg = load_config(child)
    antsmc = dataclasses.replace(paper_cfg.controllers.antsmc, delta=0.03, beta=(1.0, 1.5))
    disturbance = dataclasses.replace(
        paper_cfg.plant.disturbance, joint1=(SineTerm(0.5, angular_frequency_rad_s=1.0),)
    )
    expected = dataclasses.replace(
        paper_cfg,
        controllers=dataclasses.replace(paper_cfg.controllers, antsmc=antsmc),
        plant=dataclasses.replace(paper_cfg.plant, disturbance=disturbance),
    )
    assert cfg == expected


def test_extends_errors_still_name_the_dotted_key(tmp_path: Path, paper_config_path: Path) -> None:
    """A bad value in the child is reported at its dotted key after the merge."""
    (tmp_path / "base.yaml").write_text(
        paper_config_path.read_text(encoding="utf-8"), encoding="utf-8"
    )
    child = tmp_path / "child.yaml"
    child.write_text("extends: base.yaml\ncontrollers: {rntsmc: {d: [1, 2]}}\n", encoding="utf-8")
    with pytest.raises(ConfigError) as info:
        load_config(child)
    assert info.value.key == "controllers.rntsmc.d"


def test_circular_extends_is_a_config_error(tmp_path: Path) -> None:
    """a.yaml → b.yaml → a.yaml is refused at key ``extends`` instead of recursing forever."""
    (tmp_path / "a.yaml").write_text("extends: b.yaml\n", encoding="utf-8")
    (tmp_path / "b.yaml").write_text("extends: a.yaml\n", encoding="utf-8")
    with pytest.raises(ConfigError) as info:
        load_config(tmp_path / "a.yaml")
    assert info.value.key == "extends"
    assert "circular" in info.value.message


# ---------------------------------------------------------------- the safety rules (check_config)

SHIPPED = sorted((CONFIG_DIR).glob("*.yaml")) + sorted(
    p for p in (CONFIG_DIR / "templates").glob("*.yaml") if not p.name.endswith(".calibration.yaml")
)


def _calibrated_beside(path: Path, folder: Path) -> None:
    """A zeroed and sign-checked calibration file in ``folder`` for the config ``path`` names
    (the hardware templates require one)."""
    cfg = load_config(path)
    name = cfg.drives.calibration.file
    if name is None:
        return
    cal = fresh_file(cfg.drives.identities(), "test")
    for j in range(2):
        cal = update_joint(cal, j, "test", zeroed_utc="t", sign_checked_utc="t")
    write_calibration(folder / name, cal)


def _checked(tmp_path: Path, base: str, added: str) -> CheckedConfig:
    path = tmp_path / "changed.yaml"
    path.write_text(f"extends: {CONFIG_DIR / base}\n{added}\n", encoding="utf-8")
    _calibrated_beside(path, tmp_path)
    return check_config(load_config(path), path.parent)


@pytest.mark.parametrize(
    "path", SHIPPED, ids=[p.relative_to(CONFIG_DIR).as_posix() for p in SHIPPED]
)
def test_every_shipped_config_passes_the_safety_rules_without_an_override(
    path: Path, tmp_path: Path
) -> None:
    """Every shipped config and template is valid as it stands: no relaxation listed or used.
    The hardware templates require a calibration: as shipped (nothing zeroed) they are
    refused for it, and pass once their joints are zeroed and sign-checked."""
    cfg = load_config(path)
    if cfg.drives.calibration.required:
        with pytest.raises(
            ConfigError, match=r"joint 1 was never sign-checked or zeroed|does not exist and"
        ):
            check_config(cfg, path.parent)
        wrapper = tmp_path / path.name
        wrapper.write_text(f"extends: {path}\n", encoding="utf-8")
        _calibrated_beside(wrapper, tmp_path)
        path = wrapper
    checked = check_config(load_config(path), path.parent)
    assert checked.safety == SafetyVerdict((), ())


#: (override, base config, YAML that needs it, the key it relaxes).
RELAXABLE: list[tuple[str, str, str, str]] = [
    (
        "drive_watchdog_above_100ms",
        "templates/cia402_can0.yaml",
        "drives: {cia402: {rpdo_timeout_ms: 101}}",
        "drives.cia402.rpdo_timeout_ms",
    ),
    (
        "drive_watchdog_above_100ms",
        "templates/mit_can0.yaml",
        "drives: {mit: {command_timeout_s: 0.25}}",
        "drives.mit.command_timeout_s",
    ),
    (
        "no_drive_watchdog",
        "templates/mit_can0.yaml",
        "drives: {mit: {command_timeout_s: null}}",
        "drives.mit.command_timeout_s",
    ),
    (
        "no_drive_watchdog",
        "emulated_human_arm.yaml",
        "emulator: {drive: {command_timeout_s: null}}",
        "emulator.drive.command_timeout_s",
    ),
    (
        "slow_feedback_checks",
        "emulated.yaml",
        "safety: {stale_feedback_s: 0.025}",
        "safety.stale_feedback_s",
    ),
    (
        "slow_feedback_checks",
        "emulated.yaml",
        "safety: {stuck_encoder_ticks: 26}",
        "safety.stuck_encoder_ticks",
    ),
    ("slow_feedback_checks", "emulated.yaml", "safety: {jump_margin: 26.0}", "safety.jump_margin"),
    (
        "slow_feedback_checks",
        "emulated.yaml",
        "safety: {stuck_error_growth_rad: 0.2}",
        "safety.stuck_error_growth_rad",
    ),
    (
        "slow_feedback_checks",
        "emulated.yaml",
        "safety: {model_acceleration_error_rad_s2: [2.0, 4000.0]}",
        "safety.model_acceleration_error_rad_s2[1]",
    ),
    (
        "slow_feedback_checks",
        "emulated_human_arm.yaml",
        "safety: {stuck_stop_distance_rad: 0.2}",
        "safety.stuck_stop_distance_rad",
    ),
    (
        "slow_feedback_checks",
        "emulated.yaml",
        "safety: {feedback_mismatch_rad: 0.0501}",
        "safety.feedback_mismatch_rad",
    ),
    (
        "slow_feedback_checks",
        "emulated.yaml",
        "safety: {feedback_velocity_tolerance_rad_s: 0.0501}",
        "safety.feedback_velocity_tolerance_rad_s",
    ),
    (
        "slow_feedback_checks",
        "emulated_human_arm.yaml",
        "safety: {torque_mismatch_nm: 3.001}",
        "safety.torque_mismatch_nm",
    ),
    (
        "slow_feedback_checks",
        "emulated.yaml",
        "safety: {torque_mismatch_s: 0.101}",
        "safety.torque_mismatch_s",
    ),
    (
        "slow_feedback_checks",
        "emulated.yaml",
        "safety: {feedback_healthy_s: 0.099}",
        "safety.feedback_healthy_s",
    ),
    (
        "long_overrun_streak",
        "emulated.yaml",
        "safety: {overrun_streak_s: 0.101}",
        "safety.overrun_streak_s",
    ),
    (
        "stall_beyond_drive_watchdog",
        "emulated.yaml",
        "safety: {max_stall_s: 0.05}",
        "safety.max_stall_s",
    ),
    (
        "stall_beyond_drive_watchdog",
        "templates/cia402_can0.yaml",
        "safety: {max_stall_s: 0.05}",
        "safety.max_stall_s",
    ),
    (
        "unbounded_torque_slew",
        "emulated.yaml",
        "safety: {joints: [{}, {torque_slew_nm_per_s: 60001.0}]}",
        "safety.joints[1].torque_slew_nm_per_s",
    ),
    (
        "loose_divergence_thresholds",
        "emulated.yaml",
        "safety: {d_hat_max: 1201.0}",
        "safety.d_hat_max",
    ),
    (
        "loose_divergence_thresholds",
        "emulated.yaml",
        "safety: {surface_max: 18.0}",
        "safety.surface_max",
    ),
    (
        "loose_tracking_check",
        "emulated.yaml",
        "safety: {tracking_error_rad: 0.51}",
        "safety.tracking_error_rad",
    ),
    (
        "loose_tracking_check",
        "emulated.yaml",
        "safety: {tracking_error_s: 2.01}",
        "safety.tracking_error_s",
    ),
    (
        "stiff_hold_gains",
        "emulated_human_arm.yaml",
        "safety: {safe_stop: {hold_kd_nm_s_per_rad: [4.0, 200.0]}}",
        "safety.safe_stop.hold_kd_nm_s_per_rad[1]",
    ),
    (
        "stiff_hold_gains",
        "emulated_human_arm.yaml",
        "safety: {safe_stop: {hold_kp_nm_per_rad: [100000.0, 20.0]}}",
        "safety.safe_stop.hold_kp_nm_per_rad[0]",
    ),
]


def _with_override(added: str, name: str) -> str:
    """``added`` with ``safety.overrides: [name]`` (inside its own ``safety:`` mapping if any)."""
    if added.startswith("safety: {"):
        return added.replace("safety: {", f"safety: {{overrides: [{name}], ", 1)
    return f"{added}\nsafety: {{overrides: [{name}]}}"


@pytest.mark.parametrize(
    ("override", "base", "added", "key"),
    RELAXABLE,
    ids=[f"{c[0]}-{c[3]}" for c in RELAXABLE],
)
def test_a_bound_is_relaxed_only_by_its_named_override(
    tmp_path: Path, override: str, base: str, added: str, key: str
) -> None:
    """Just past its bound a setting is an error naming the key, the bound and the override to
    list; with that override listed the config passes and the verdict names it; another
    override does not help."""
    with pytest.raises(ConfigError) as info:
        _checked(tmp_path, base, added)
    assert info.value.key == key
    assert f"safety.overrides: [{override}]" in info.value.message
    other = next(name for name in OVERRIDES if name != override)
    with pytest.raises(ConfigError):
        _checked(tmp_path, base, _with_override(added, other))
    relaxed = _with_override(added, override)
    verdict = _checked(tmp_path, base, relaxed).safety
    assert [(a.name, a.key) for a in verdict.applied] == [(override, key)]
    assert verdict.unused == ()


def test_just_inside_each_bound_passes(tmp_path: Path) -> None:
    """The bounds are inclusive where a setting stays effective: 100 ms watchdogs, 100 ms of
    overrun, full torque per tick, exactly 0.1 rad of hidden motion, the Kd field's maximum."""
    _checked(tmp_path, "templates/cia402_can0.yaml", "drives: {cia402: {rpdo_timeout_ms: 100}}")
    added = (
        "safety: {overrun_streak_s: 0.1, jump_margin: 25.0, stuck_encoder_ticks: 25,"
        " fault_damping_nm_s_per_rad: 5.0}\nemulator: {drive: {command_timeout_s: 0.1}}"
    )
    assert _checked(tmp_path, "emulated.yaml", added).safety == SafetyVerdict((), ())


def test_a_config_that_cannot_drive_a_motor_needs_no_watchdog(tmp_path: Path) -> None:
    """The offline paper config (virtual bus, no in-process emulator: nothing to drive) needs
    no drive watchdog; the same on can0 does."""
    assert _checked(tmp_path, "paper.yaml", "").safety.applied == ()
    with pytest.raises(ConfigError) as info:
        _checked(tmp_path, "paper.yaml", "bus: {interface: socketcan, channel: can0}")
    assert info.value.key == "drives.mit.command_timeout_s"


def test_the_overrides_in_the_docs_are_the_overrides_in_the_code(repo_root: Path) -> None:
    """docs/safety.md documents every override name, and no other."""
    text = (repo_root / "docs" / "safety.md").read_text(encoding="utf-8")
    section = text.partition("| override | allows |")[2]
    documented = re.findall(r"^\| `([a-z0-9_]+)` \| ", section, flags=re.MULTILINE)
    assert documented == list(OVERRIDES)


@pytest.mark.parametrize(
    ("added", "key", "words"),
    [
        ("safety: {d_hat_max: " + "9" * 400 + "}", "safety.d_hat_max", "finite"),
        (
            "arm: {link2: {mass_kg: 1.6, length_m: 9.2e+76, inertia_kg_m2: 0.06}}",
            "arm",
            "too large to compute with",
        ),
        (
            "safety: {malformed_per_window: " + str(2**63) + "}",
            "safety.malformed_per_window",
            "64 bits",
        ),
        # the keys counted in ticks before the checks measured elapsed time name their successor
        ("safety: {stale_ticks: 5}", "safety.stale_ticks", "use safety.stale_feedback_s"),
        ("safety: {overrun_streak: 3}", "safety.overrun_streak", "use safety.overrun_streak_s"),
        (
            "safety: {malformed_window_ticks: 100}",
            "safety.malformed_window_ticks",
            "use safety.malformed_window_s",
        ),
        ("safety: {'stale ticks': 5}", "safety['stale ticks']", "unknown key"),
        ("safety: {7: 5}", "safety[7]", "unknown key"),
        ('safety: {"a\\nb": 5}', "safety['a\\nb']", "unknown key"),
    ],
)
def test_odd_numbers_and_keys_are_one_line_errors(
    tmp_path: Path, added: str, key: str, words: str
) -> None:
    """A number float cannot hold, an integer beyond 64 bits, a value whose validation
    overflows (found by the fuzz test), a key that is no identifier (shown as its repr, so the
    message stays on one line): ConfigError at the key."""
    with pytest.raises(ConfigError) as info:
        _checked(tmp_path, "emulated.yaml", added)
    assert info.value.key == key
    assert words in info.value.message
    assert "\n" not in str(info.value)


def test_a_broken_presets_file_names_the_key_and_the_place(tmp_path: Path) -> None:
    """A YAML syntax error in the motor presets file: ``drives.mit.presets_file:
    file:line:col: invalid YAML``."""
    (tmp_path / "presets.yaml").write_text("AK80-9: {ranges: [\n", encoding="utf-8")
    with pytest.raises(ConfigError) as info:
        _checked(
            tmp_path, "emulated.yaml", f"drives: {{mit: {{presets_file: {tmp_path}/presets.yaml}}}}"
        )
    assert info.value.key == "drives.mit.presets_file"
    assert re.match(
        rf"{re.escape(str(tmp_path))}/presets.yaml:2:1: invalid YAML: ", info.value.message
    )


def test_the_thermal_limit_must_lie_below_the_motors_own_trip(tmp_path: Path) -> None:
    """AK10-9's thermal preset trips at 100 °C: a supervisor limit there is refused naming the
    key; 99 °C is accepted; warning_c must stay below limit_c."""
    with pytest.raises(ConfigError, match=r"^safety.thermal.limit_c: 100 °C is not below joint 1"):
        _checked(tmp_path, "emulated.yaml", "safety: {thermal: {warning_c: 80, limit_c: 100}}")
    _checked(tmp_path, "emulated.yaml", "safety: {thermal: {warning_c: 80, limit_c: 99}}")
    with pytest.raises(ConfigError, match=r"^safety.thermal.warning_c: must be below limit_c"):
        _checked(tmp_path, "emulated.yaml", "safety: {thermal: {warning_c: 90, limit_c: 80}}")


def test_heartbeat_keys_are_checked(tmp_path: Path) -> None:
    """The consumer time must exceed the master's heartbeat period (CiA 301); the master's node
    id must not be a drive's."""
    with pytest.raises(ConfigError, match=r"^drives.cia402.heartbeat_consumer_ms: 40 ms needs"):
        _checked(tmp_path, "emulated_cia402.yaml", "drives: {cia402: {heartbeat_consumer_ms: 40}}")
    with pytest.raises(ConfigError, match=r"^drives.cia402.master_node_id: 2 is also joint 2"):
        _checked(tmp_path, "emulated_cia402.yaml", "drives: {cia402: {master_node_id: 2}}")
    with pytest.raises(ConfigError, match=r"^drives.cia402.master_heartbeat_ms: must be in"):
        _checked(tmp_path, "emulated_cia402.yaml", "drives: {cia402: {master_heartbeat_ms: -1}}")
