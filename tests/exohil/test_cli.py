"""The ``exohil`` command line, in-process (``main([...])``) and once as ``python -m exohil``."""

import contextlib
import io
import json
import struct
import subprocess
import sys
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import pytest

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
    if controller in ("antsmc", "rntsmc"):
        assert doc["d_hat_final"] is not None
    else:
        assert doc["d_hat_final"] is None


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
def test_paper_prints_verdicts(paper_run: PaperRun) -> None:
    """Each set ends with REPRODUCED / NOT REPRODUCED verdicts: the chatter claim holds in
    both sets, the printed ANTSMC does not converge."""
    text = paper_run.run.stdout
    verdicts = [line.strip() for line in text.splitlines() if "REPRODUCED]" in line]
    assert len(verdicts) == 8
    chatter = [v for v in verdicts if "chattering" in v]
    assert len(chatter) == 2
    assert all(v.startswith("[REPRODUCED]") for v in chatter)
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
    assert set(summary) == {"printed", "calibrated"}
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
    run = _run(
        ["paper", "--out", str(out), "--config", str(configs[0]), "--calibrated", str(configs[1])]
    )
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
