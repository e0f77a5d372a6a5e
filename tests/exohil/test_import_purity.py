"""Functional core, imperative shell: the pure modules must not load I/O libraries.

Each check imports modules in a fresh interpreter and reports which of the forbidden
libraries ended up in ``sys.modules`` (loaded directly or through any import chain).
"""

import json
import pkgutil
import subprocess
import sys
from pathlib import Path

import pytest

import exohil.controllers

IO_LIBRARIES = ("can", "yaml", "matplotlib", "rerun")
CONTROLLER_MODULES = sorted(
    f"exohil.controllers.{m.name}" for m in pkgutil.iter_modules(exohil.controllers.__path__)
)
#: Modules that may not import exohil.config (which reads YAML) at all.
STRICTLY_PURE = [
    "exohil.errors",
    "exohil.config_loader",
    "exohil.arm_model",
    "exohil.signals",
    "exohil.plant",
    "exohil.references",
    "exohil.controllers",
    *CONTROLLER_MODULES,
]
#: The offline simulator, metrics and the paper verdicts: pure per STYLE.md and the issue.
SIM_AND_ANALYSIS = ["exohil.sim", "exohil.metrics", "exohil.paper"]


def _loaded_after_import(modules: list[str], repo_root: Path) -> list[str]:
    code = (
        "import importlib, json, sys\n"
        f"for name in {modules!r}:\n"
        "    importlib.import_module(name)\n"
        f"print(json.dumps(sorted(m for m in {IO_LIBRARIES!r} if m in sys.modules)))\n"
    )
    proc = subprocess.run(
        [sys.executable, "-c", code],
        cwd=repo_root,
        capture_output=True,
        text=True,
        timeout=60,
        check=True,
    )
    loaded: list[str] = json.loads(proc.stdout)
    return loaded


def test_controllers_package_is_walked() -> None:
    """The walk finds every controller module (so a new one is covered automatically)."""
    assert {"exohil.controllers.antsmc", "exohil.controllers.rntsmc"} <= set(CONTROLLER_MODULES)
    assert "exohil.controllers.mobayen" in CONTROLLER_MODULES


def test_model_plant_references_controllers_load_no_io_library(repo_root: Path) -> None:
    """arm model, plant, signals, references and every controller import none of can, yaml,
    matplotlib, rerun."""
    assert _loaded_after_import(STRICTLY_PURE, repo_root) == []


def test_sim_metrics_paper_load_no_can_matplotlib_or_rerun(repo_root: Path) -> None:
    """The simulator, metrics and paper verdicts never load the bus, plotting or dashboard
    libraries (figures are drawn only by the CLI, on request)."""
    loaded = _loaded_after_import([*SIM_AND_ANALYSIS, "exohil.figures", "exohil.cli"], repo_root)
    assert set(loaded) <= {"yaml"}


@pytest.mark.parametrize("module", SIM_AND_ANALYSIS)
def test_sim_metrics_paper_do_not_pull_in_yaml(module: str, repo_root: Path) -> None:
    """STYLE.md §1: the pure core has no yaml import. exohil.sim/metrics (and paper through
    metrics) only need config *dataclasses*, so importing them must not load the YAML reader."""
    assert _loaded_after_import([module], repo_root) == []
