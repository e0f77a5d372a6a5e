"""The ``exohil`` command line, in-process (``main([...])``) and once as ``python -m exohil``."""

import contextlib
import io
import json
import logging
import struct
import subprocess
import sys
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from exohil_support import skip_if_the_machine_stalled_the_loop

from exohil.cli import main
from exohil.config import ExohilConfig
from exohil.controllers.factory import CONTROLLER_NAMES
from exohil.metrics import RunMetrics, compute_metrics
from exohil.sim import SimTrace, simulate

PAPER_TABLE2 = {
    "antsmc": ("0.5324", "0.5186", "0.2159", "0.2846"),
    "mobayen": ("0.6017", "0.5725", "0.2932", "0.3057"),
}
FIGURES = ("position", "error", "velocity", "surface", "torque", "d_hat")
JOINT_KEYS = {"iae", "ise", "t_converge_s", "peak_torque_nm", "chatter_nm_per_s"}


@dataclass(frozen=True)
class CliRun:
    """Exit code and captured output of one in-process ``main`` call."""

    code: int
    stdout: str
    stderr: str


def _run(argv: list[str]) -> CliRun:
    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        code = main(argv)
    return CliRun(code, out.getvalue(), err.getvalue())


def _broken_config(tmp_path: Path, paper_config_path: Path) -> Path:
    path = tmp_path / "broken.yaml"
    text = paper_config_path.read_text(encoding="utf-8").replace("delta: 0.015", "delta: -1.0")
    path.write_text(text, encoding="utf-8")
    return path


def _check_metrics_doc(doc: dict[str, Any], controller: str, duration_s: float) -> None:
    """The documented ``sim --json`` schema, with types."""
    assert set(doc) == {"controller", "duration_s", "joints", "d_hat_final"}
    assert doc["controller"] == controller
    assert isinstance(doc["duration_s"], float)
    assert doc["duration_s"] == pytest.approx(duration_s)
    assert len(doc["joints"]) == 2
    for joint in doc["joints"]:
        assert set(joint) == JOINT_KEYS
        for key in JOINT_KEYS - {"t_converge_s"}:
            assert isinstance(joint[key], float), key
            assert joint[key] >= 0.0
        assert joint["t_converge_s"] is None or isinstance(joint["t_converge_s"], float)
    d_hat = doc["d_hat_final"]
    assert d_hat is None or (len(d_hat) == 3 and all(isinstance(d, float) for d in d_hat))


# ---------------------------------------------------------------- check


def test_check_accepts_the_paper_config(paper_config_path: Path) -> None:
    """``check`` exits 0 and prints the resolved configuration as JSON."""
    run = _run(["check", str(paper_config_path)])
    assert run.code == 0
    first, _, rest = run.stdout.partition("\n")
    assert first == f"{paper_config_path}: OK"
    resolved = json.loads(rest)
    assert resolved["controllers"]["antsmc"]["delta"] == 0.015
    assert resolved["plant"]["mismatch"]["mass_scale"] == 1.1


def test_check_rejects_a_broken_config_with_exit_2_and_the_key(
    tmp_path: Path, paper_config_path: Path
) -> None:
    """``check`` on an invalid file exits 2 and names the dotted key on stderr."""
    run = _run(["check", str(_broken_config(tmp_path, paper_config_path))])
    assert run.code == 2
    assert "controllers.antsmc.delta" in run.stderr
    assert run.stdout == ""


def test_check_prints_the_resolved_emulator_section(paper_config_path: Path) -> None:
    """The emulator section, validated by sim_bus, is printed with its defaults filled in."""
    resolved = json.loads(_run(["check", str(paper_config_path)]).stdout.partition("\n")[2])
    assert resolved["emulator"]["physics_rate_hz"] == 2000.0
    assert resolved["emulator"]["drive"]["encoder_counts_per_rev"] > 0


def _broken_emulator(tmp_path: Path, repo_root: Path) -> Path:
    path = tmp_path / "broken_emulator.yaml"
    emulated = repo_root / "config" / "emulated.yaml"
    path.write_text(
        f"extends: {emulated}\nemulator:\n  drive:\n    encoder_counts_per_rev: 3\n",
        encoding="utf-8",
    )
    return path


@pytest.mark.parametrize("command", ["check", "run", "emulate"])
def test_a_broken_emulator_key_is_rejected_with_exit_2_and_the_key(
    tmp_path: Path, repo_root: Path, command: str
) -> None:
    """``check``, ``run`` and ``emulate`` reject a bad ``emulator.*`` key before doing
    anything: exit 2, the dotted key on stderr, nothing printed and no run folder."""
    broken = _broken_emulator(tmp_path, repo_root)
    out = tmp_path / "runs"
    argv = {
        "check": ["check", str(broken)],
        "run": ["run", "--config", str(broken), "--duration", "0.1", "--out", str(out)],
        "emulate": ["emulate", "--config", str(broken), "--duration", "0.1"],
    }[command]
    run = _run(argv)
    assert run.code == 2
    assert "emulator.drive.encoder_counts_per_rev" in run.stderr
    assert run.stdout == ""
    assert not out.exists()


def test_python_m_exohil_propagates_the_exit_code(
    tmp_path: Path, paper_config_path: Path, repo_root: Path
) -> None:
    """``python -m exohil check broken.yaml`` as a process: exit status 2, key on stderr."""
    broken = _broken_config(tmp_path, paper_config_path)
    proc = subprocess.run(
        [sys.executable, "-m", "exohil", "check", str(broken)],
        cwd=repo_root,
        capture_output=True,
        text=True,
        timeout=60,
        check=False,
    )
    assert proc.returncode == 2
    assert "controllers.antsmc.delta" in proc.stderr
    assert proc.stdout == ""


#: Configs ``run`` refuses, each as (id, base config, YAML added to it, the key named).
#: ``check`` must refuse every one the same way (before this, it said OK to the first six).
REFUSED: list[tuple[str, str, str, str]] = [
    (
        "unknown motor model",
        "emulated.yaml",
        "drives: {mit: {joints: [{driver_id: 1, model: AK99}, {driver_id: 2, model: AK80-9}]}}",
        "drives.mit.joints[0].model",
    ),
    (
        "driver id 0",
        "emulated.yaml",
        "drives: {mit: {joints: [{driver_id: 0, model: AK80-9}, {driver_id: 2, model: AK80-9}]}}",
        "drives.mit.joints[0].driver_id",
    ),
    (
        "driver id 256",
        "emulated.yaml",
        "drives: {mit: {joints: [{driver_id: 1, model: AK80-9}, {driver_id: 256, model: AK80-9}]}}",
        "drives.mit.joints[1].driver_id",
    ),
    (
        "duplicate driver ids",
        "emulated.yaml",
        "drives: {mit: {joints: [{driver_id: 3, model: AK80-9}, {driver_id: 3, model: AK80-9}]}}",
        "drives.mit.joints[1].driver_id",
    ),
    (
        "reply id out of range",
        "emulated.yaml",
        "drives: {mit: {reply_id: 2048}}",
        "drives.mit.reply_id",
    ),
    (
        "missing presets file",
        "emulated.yaml",
        "drives: {mit: {presets_file: no_such_presets.yaml}}",
        "drives.mit.presets_file",
    ),
    (
        "hard limit beyond the encoder range",
        "emulated.yaml",
        "safety: {joints: [{position_hard_rad: [-0.5, 13.0], position_soft_rad: [-0.3, 2.3]}, {}]}",
        "safety.joints[0].position_hard_rad",
    ),
    (
        "velocity limit above the drive's",
        "emulated.yaml",
        "safety: {joints: [{}, {velocity_max_rad_s: 50.0}]}",
        "safety.joints[1].velocity_max_rad_s",
    ),
    (
        "torque limit above the drive's",
        "emulated_cia402.yaml",
        "safety: {joints: [{torque_max_nm: 66.0}, {}]}",
        "safety.joints[0].torque_max_nm",
    ),
    (
        "slew 1e300",
        "emulated.yaml",
        "safety: {joints: [{torque_slew_nm_per_s: 1.0e+300}, {}]}",
        "safety.joints[0].torque_slew_nm_per_s",
    ),
    (
        "drive watchdog 0.5 s",
        "emulated.yaml",
        "emulator: {drive: {command_timeout_s: 0.5}}",
        "emulator.drive.command_timeout_s",
    ),
    (
        "drive watchdog off",
        "emulated.yaml",
        "emulator: {drive: {command_timeout_s: null}}",
        "emulator.drive.command_timeout_s",
    ),
    (
        "CiA 402 RPDO watchdog 0.5 s",
        "emulated_cia402.yaml",
        "drives: {cia402: {rpdo_timeout_ms: 500}}",
        "drives.cia402.rpdo_timeout_ms",
    ),
    (
        "stale_feedback_s 1e12",
        "emulated.yaml",
        "safety: {stale_feedback_s: 1.0e+12}",
        "safety.stale_feedback_s",
    ),
    ("jump_margin 1e12", "emulated.yaml", "safety: {jump_margin: 1.0e+12}", "safety.jump_margin"),
    ("jump_margin inf", "emulated.yaml", "safety: {jump_margin: .inf}", "safety.jump_margin"),
    ("d_hat_max 1e300", "emulated.yaml", "safety: {d_hat_max: 1.0e+300}", "safety.d_hat_max"),
    ("surface_max 1e300", "emulated.yaml", "safety: {surface_max: 1.0e+300}", "safety.surface_max"),
    (
        "damping above the Kd field",
        "emulated.yaml",
        "safety: {fault_damping_nm_s_per_rad: 5.5}",
        "safety.fault_damping_nm_s_per_rad",
    ),
    (
        "a 400-digit integer",
        "emulated.yaml",
        "safety: {d_hat_max: " + "9" * 400 + "}",
        "safety.d_hat_max",
    ),
    (
        "unknown override",
        "emulated.yaml",
        "safety: {overrides: [no_limits]}",
        "safety.overrides[0]",
    ),
]


def _refused_config(tmp_path: Path, repo_root: Path, base: str, added: str) -> Path:
    path = tmp_path / "refused.yaml"
    path.write_text(f"extends: {repo_root / 'config' / base}\n{added}\n", encoding="utf-8")
    return path


@pytest.mark.parametrize(
    ("base", "added", "key"), [c[1:] for c in REFUSED], ids=[c[0] for c in REFUSED]
)
def test_check_and_run_refuse_the_same_configs_with_the_same_key(
    tmp_path: Path, repo_root: Path, base: str, added: str, key: str
) -> None:
    """``check`` builds everything ``run`` builds but the bus: on each broken config both exit 2
    naming the same key, ``check`` in one line starting with it, ``run`` before opening
    anything (no run folder)."""
    config = _refused_config(tmp_path, repo_root, base, added)
    check = _run(["check", str(config)])
    assert (check.code, check.stdout) == (2, "")
    assert check.stderr.count("\n") == 1 and check.stderr.startswith(f"{key}: "), check.stderr
    out = tmp_path / "runs"
    run = _run(["run", "--config", str(config), "--duration", "0.1", "--out", str(out)])
    assert (run.code, run.stdout) == (2, "")
    assert run.stderr == f"exohil: config error: {check.stderr}"
    assert not out.exists()


def test_a_relaxation_is_named_printed_by_check_and_logged_by_run(
    tmp_path: Path, repo_root: Path, caplog: pytest.LogCaptureFixture
) -> None:
    """A drive watchdog of 0.2 s passes only with ``safety.overrides:
    [drive_watchdog_above_100ms]``; ``check`` prints the override on stderr (one line, the
    key and the value) and exits 0, ``run`` logs it at WARNING."""
    added = (
        "emulator: {drive: {command_timeout_s: 0.2}}\n"
        "safety: {overrides: [drive_watchdog_above_100ms, long_overrun_streak]}\n"
        # its own socket: another daemon's runs/exohil.sock would refuse this one
        "daemon: {control_socket: null}"
    )
    config = _refused_config(tmp_path, repo_root, "emulated.yaml", added)
    check = _run(["check", str(config)])
    assert check.code == 0
    lines = check.stderr.splitlines()
    assert lines == [
        f"{config}: safety override drive_watchdog_above_100ms: emulator.drive.command_timeout_s:"
        " the drive watchdog 200 ms is longer than 100 ms",
        f"{config}: safety override long_overrun_streak is listed but nothing needs it",
    ]
    with caplog.at_level(logging.WARNING, logger="exohil.cli"):
        run = _run(["run", "--config", str(config), "--duration", "0.05", "--out", str(tmp_path)])
    (folder,) = [p for p in tmp_path.iterdir() if p.is_dir()]
    summary = json.loads((folder / "summary.json").read_text(encoding="utf-8"))
    skip_if_the_machine_stalled_the_loop(summary["faults"], "a 0.05 s run")
    assert run.code == 0
    warnings = [r for r in caplog.records if r.levelno == logging.WARNING and r.name == "exohil"]
    assert [r.getMessage() for r in warnings][:1] == [lines[0].removeprefix(f"{config}: ")]


def test_check_reports_a_yaml_syntax_error_as_file_line_col(tmp_path: Path) -> None:
    """A YAML syntax error is one line, ``file:line:col: invalid YAML: ...`` (1-based)."""
    path = tmp_path / "syntax.yaml"
    path.write_text("safety:\n  joints: [\n    {a: 1\n", encoding="utf-8")
    check = _run(["check", str(path)])
    assert check.code == 2
    assert check.stderr.startswith(f"{path}:4:1: invalid YAML: ")
    assert check.stderr.count("\n") == 1


# ---------------------------------------------------------------- sim


@pytest.mark.parametrize("controller", CONTROLLER_NAMES)
def test_sim_writes_the_documented_json(
    tmp_path: Path, paper_config_path: Path, paper_cfg: ExohilConfig, controller: str
) -> None:
    """``sim --controller X --duration 1 --json PATH`` writes the documented schema, with the
    same numbers as the library's own run (the CLI adds nothing of its own)."""
    out = tmp_path / "nested" / "metrics.json"
    argv = ["sim", "--config", str(paper_config_path), "--controller", controller]
    run = _run([*argv, "--duration", "1", "--json", str(out)])
    assert run.code == 0
    assert f"controller {controller}, 1 s" in run.stdout
    doc = json.loads(out.read_text(encoding="utf-8"))
    _check_metrics_doc(doc, controller, 1.0)
    expected = compute_metrics(simulate(paper_cfg, controller, 1.0), paper_cfg.metrics)
    assert doc == json.loads(json.dumps(expected.to_json()))
    if controller == "rntsmc":
        assert doc["d_hat_final"] == [2.0, 5.0, 9.0]
    if controller in ("antsmc", "rntsmc", "assist"):
        assert doc["d_hat_final"] is not None
    else:
        assert doc["d_hat_final"] is None


def test_sim_limits_caps_the_peak_torque(paper_config_path: Path) -> None:
    """``sim --limits``: CTC's 568 N·m peak on the paper's arm is held at the supervisor's
    60 N·m, and the output says which limits applied and how often."""
    argv = ["sim", "--config", str(paper_config_path), "--controller", "ctc", "--duration", "1"]
    free, limited = _run(argv), _run([*argv, "--limits"])
    assert free.code == limited.code == 0
    assert "567.66" in free.stdout and "limits" not in free.stdout
    assert "60.00" in limited.stdout and "567.66" not in limited.stdout
    assert "joint 1 ±60 N·m, 20000 N·m/s" in limited.stdout
    assert "the limits changed the torque on" in limited.stdout


@pytest.mark.parametrize(
    "argv", [["--duration", "0"], ["--duration", "-1"], ["--controller", "pid"]]
)
def test_sim_usage_errors_exit_2(argv: list[str]) -> None:
    """A non-positive duration or an unknown controller is a usage error (exit 2)."""
    with pytest.raises(SystemExit) as info, contextlib.redirect_stderr(io.StringIO()):
        main(["sim", *argv])
    assert info.value.code == 2


# ---------------------------------------------------------------- paper


@dataclass(frozen=True)
class PaperRun:
    """One ``exohil paper`` run and its output directory."""

    run: CliRun
    out: Path


@pytest.fixture(scope="module")
def paper_run(tmp_path_factory: pytest.TempPathFactory) -> PaperRun:
    """``exohil paper --out DIR --no-figures`` on the shipped configs (run once)."""
    out = tmp_path_factory.mktemp("paper")
    return PaperRun(_run(["paper", "--out", str(out), "--no-figures"]), out)


@pytest.mark.slow
def test_paper_prints_table2_with_the_papers_numbers(paper_run: PaperRun) -> None:
    """Table 2 is printed beside the paper's values for ANTSMC and Mobayen, in both sets."""
    assert paper_run.run.code == 0
    text = paper_run.run.stdout
    assert "== printed:" in text
    assert "== calibrated:" in text
    for values in PAPER_TABLE2.values():
        paper_lines = [line for line in text.splitlines() if line.strip().startswith("paper")]
        assert any(line.split()[1:] == list(values) for line in paper_lines), values
    ratio_lines = [line for line in text.splitlines() if line.strip().startswith("ours/paper")]
    assert len(ratio_lines) == 4  # ANTSMC and Mobayen, printed and calibrated


@pytest.mark.slow
def test_paper_states_the_shared_parameters_and_the_on_bus_chatter(paper_run: PaperRun) -> None:
    """Both sets say the parameters all three controllers share and what each has of its own;
    the report ends with ANTSMC's torque chatter offline and on the emulated buses, the
    shipped MIT estimate within 2x CiA 402's, the drive's raw velocity far above it."""
    text = paper_run.run.stdout
    assert text.count("shared: a/b = 7/5, β = ") == 2
    assert text.count("(all three controllers)") == 2
    rows = {}
    for line in text.splitlines():
        for label in (
            "emulated MIT bus, drive velocity",
            "emulated MIT bus, kalman estimate (shipped)",
            "emulated CiA 402 bus, drive velocity",
        ):
            if line.startswith(label):
                rows[label] = [float(x) for x in line[len(label) :].split()]
    assert len(rows) == 3
    raw, est, cia = rows.values()
    for j in range(2):
        assert est[j] <= 2.0 * cia[j] < raw[j]


@pytest.mark.slow
def test_paper_prints_verdicts(paper_run: PaperRun) -> None:
    """Each set ends with its verdicts: the chatter claim is not tested with the printed
    parameters (‖S‖ never enters the layer) and holds in the calibrated set; the printed
    ANTSMC does not converge."""
    text = paper_run.run.stdout
    tags = ("[REPRODUCED]", "[NOT REPRODUCED]", "[NOT TESTED]")
    verdicts = [line.strip() for line in text.splitlines() if line.strip().startswith(tags)]
    assert len(verdicts) == 8
    chatter = [v for v in verdicts if "chattering" in v]
    assert len(chatter) == 2
    assert chatter[0].startswith("[NOT TESTED]") and "never entered" in chatter[0]
    assert chatter[1].startswith("[REPRODUCED]") and "‖S‖ < δ on" in chatter[1]
    printed_antsmc = verdicts[1]
    assert printed_antsmc.startswith("[NOT REPRODUCED] ANTSMC converges in finite time")
    assert "never" in printed_antsmc


@pytest.mark.slow
def test_paper_writes_report_and_summary(
    paper_run: PaperRun, paper_runs: dict[str, tuple[SimTrace, RunMetrics]]
) -> None:
    """report.txt holds the printed report; summary.json the metrics of every run, equal to
    the library's own runs of the printed scenario; no figures with ``--no-figures``."""
    report = (paper_run.out / "report.txt").read_text(encoding="utf-8")
    assert report.strip() in paper_run.run.stdout
    assert "REPRODUCED" in report
    summary = json.loads((paper_run.out / "summary.json").read_text(encoding="utf-8"))
    assert set(summary) == {"printed", "calibrated", "bus"}
    bus = {row["label"]: row for row in summary["bus"]}
    assert len(bus) == 4 and bus["offline (no bus, emulated.yaml's gains)"]["chatter_nm_per_s"]
    for label in ("printed", "calibrated"):
        assert set(summary[label]) == {"rntsmc", "antsmc", "mobayen"}
        for name, doc in summary[label].items():
            _check_metrics_doc(doc, name, 10.0)
    for name, (_, metrics) in paper_runs.items():
        assert summary["printed"][name] == json.loads(json.dumps(metrics.to_json()))
    assert not list(paper_run.out.rglob("*.png"))


def _png_size(path: Path) -> tuple[int, int]:
    data = path.read_bytes()
    assert data[:8] == b"\x89PNG\r\n\x1a\n"
    assert data[12:16] == b"IHDR"
    width, height = struct.unpack(">II", data[16:24])
    return width, height


@pytest.mark.slow
def test_paper_writes_six_figures_per_set(
    tmp_path: Path, paper_config_path: Path, calibrated_config_path: Path
) -> None:
    """With figures: position, error, velocity, surface, torque and d_hat PNGs in both
    ``printed/`` and ``calibrated/``, each a real picture (not blank). Shortened to 1 s runs."""
    import matplotlib.image

    configs = []
    for src in (paper_config_path, calibrated_config_path):
        dst = tmp_path / src.name
        text = src.read_text(encoding="utf-8")
        assert "duration_s: 10.0" in text
        dst.write_text(text.replace("duration_s: 10.0", "duration_s: 1.0"), encoding="utf-8")
        configs.append(dst)
    out = tmp_path / "out"
    argv = ["--config", str(configs[0]), "--calibrated", str(configs[1]), "--no-bus"]
    run = _run(["paper", "--out", str(out), *argv])
    assert run.code == 0
    for label in ("printed", "calibrated"):
        pngs = sorted(p.stem for p in (out / label).glob("*.png"))
        assert pngs == sorted(FIGURES)
        for stem in FIGURES:
            path = out / label / f"{stem}.png"
            width, height = _png_size(path)
            assert width >= 400
            assert height >= 300
            assert path.stat().st_size > 10_000
            pixels = np.asarray(matplotlib.image.imread(path))
            assert pixels.std() > 0.05  # lines and text, not a blank canvas
            assert str(path) in run.stdout
    assert (out / "report.txt").is_file()
    assert (out / "summary.json").is_file()
