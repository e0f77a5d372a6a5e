"""Functional core, imperative shell: the pure modules must not load I/O libraries.

Each check imports modules in a fresh interpreter and reports which of the forbidden
libraries ended up in ``sys.modules`` (loaded directly or through any import chain); the
daemon's deterministic core is also read for its own imports (``time`` is loaded by every
interpreter, so only the source can show that a module does not use the clock).
"""

import ast
import importlib.util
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
    "exohil.histogram",
    "exohil.plant",
    "exohil.references",
    "exohil.calibration",
    "exohil.controllers",
    *CONTROLLER_MODULES,
]
#: The offline simulator, metrics and the paper verdicts: pure per STYLE.md and the issue.
SIM_AND_ANALYSIS = ["exohil.sim", "exohil.metrics", "exohil.paper"]
#: The daemon's deterministic core (frames, time and operator requests in; frames out) and the
#: supervisor, mode table and sessions it stands on.
DAEMON_CORE = [
    "exohil.safety",
    "exohil.plausibility",
    "exohil.reachable",
    "exohil.safe_stop",
    "exohil.modes",
    "exohil.daemon.core",
    "exohil.daemon.timing",
    "exohil.daemon.session",
]
#: What the daemon core may not load either: threads, futures, logging, the SDO client.
CORE_FORBIDDEN = (*IO_LIBRARIES, "threading", "concurrent", "logging", "canopen", "socket")
#: What the daemon core's own source may not import (the clock included).
CORE_FORBIDDEN_IMPORTS = {*CORE_FORBIDDEN, "time", "asyncio", "os", "select", "subprocess"}


def _loaded_after_import(
    modules: list[str], repo_root: Path, forbidden: tuple[str, ...] = IO_LIBRARIES
) -> list[str]:
    code = (
        "import importlib, json, sys\n"
        f"for name in {modules!r}:\n"
        "    importlib.import_module(name)\n"
        f"print(json.dumps(sorted(m for m in {forbidden!r} if m in sys.modules)))\n"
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


def test_daemon_core_loads_no_io_threads_or_logging(repo_root: Path) -> None:
    """The supervisor, the mode table, the daemon core and the sessions load none of the I/O
    libraries, no threads or futures (operator requests arrive as data), no logging."""
    assert _loaded_after_import(DAEMON_CORE, repo_root, CORE_FORBIDDEN) == []


@pytest.mark.parametrize("module", DAEMON_CORE)
def test_daemon_core_imports_no_clock(module: str) -> None:
    """Time is an argument: the daemon core's modules import no clock, thread or I/O module."""
    spec = importlib.util.find_spec(module)
    assert spec is not None and spec.origin is not None
    tree = ast.parse(Path(spec.origin).read_text(encoding="utf-8"))
    names: set[str] = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            names.update(alias.name.split(".")[0] for alias in node.names)
        elif isinstance(node, ast.ImportFrom) and node.module is not None:
            names.add(node.module.split(".")[0])
    assert not names & CORE_FORBIDDEN_IMPORTS, f"{module} imports {names & CORE_FORBIDDEN_IMPORTS}"
