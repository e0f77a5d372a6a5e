"""Shared fixtures of the exohil tests: shipped configs, arm parameter sets, scenario runs."""

import dataclasses
from collections.abc import Callable
from pathlib import Path

import pytest
from exohil_support import (
    CONFIG_DIR,
    HUMAN_LINKS,
    REPO_ROOT,
    VALID_ARMS,
    build_trace,
    make_ref,
)

from exohil.arm_model import ArmParams, LinkParams
from exohil.config import ExohilConfig, load_config
from exohil.metrics import RunMetrics, compute_metrics
from exohil.plant import PlantParams
from exohil.references import RefSample
from exohil.sim import SimTrace, simulate


@pytest.fixture(scope="session")
def repo_root() -> Path:
    """The repository root (the CLI and the shipped configs live there)."""
    return REPO_ROOT


@pytest.fixture(scope="session")
def paper_config_path() -> Path:
    """``config/paper.yaml``: section 5 as printed."""
    return CONFIG_DIR / "paper.yaml"


@pytest.fixture(scope="session")
def calibrated_config_path() -> Path:
    """``config/paper_calibrated.yaml``: section 5 with three ANTSMC gains calibrated."""
    return CONFIG_DIR / "paper_calibrated.yaml"


@pytest.fixture(scope="session")
def paper_cfg(paper_config_path: Path) -> ExohilConfig:
    """The printed paper scenario, loaded once."""
    return load_config(paper_config_path)


@pytest.fixture(scope="session", params=sorted(VALID_ARMS), ids=sorted(VALID_ARMS))
def valid_arm(request: pytest.FixtureRequest) -> ArmParams:
    """Each arm parameter set whose inertia matrix is positive definite (session scope, so
    hypothesis tests may use it)."""
    arm: ArmParams = VALID_ARMS[request.param]
    return arm


@pytest.fixture(scope="session", params=["table1-textbook", "human-textbook"])
def textbook_arm(request: pytest.FixtureRequest) -> ArmParams:
    """Each valid arm in the textbook (Lagrangian, energy-conserving) form."""
    arm: ArmParams = VALID_ARMS[request.param]
    return arm


@pytest.fixture(scope="session")
def human_links() -> tuple[LinkParams, LinkParams]:
    """(upper arm, forearm) of a realistic adult arm: m1=2.0, L1=0.3, J1=0.05, m2=1.5,
    L2=0.35, J2=0.02."""
    return HUMAN_LINKS


@pytest.fixture(scope="session")
def perfect_model_cfg(paper_cfg: ExohilConfig) -> ExohilConfig:
    """The paper scenario with plant = nominal model: no mass mismatch, same dynamics form,
    no disturbance, no friction; ANTSMC starts from the printed bounds d̂(0) = (2, 5, 9)."""
    antsmc = dataclasses.replace(paper_cfg.controllers.antsmc, d_hat_initial=(2.0, 5.0, 9.0))
    return dataclasses.replace(
        paper_cfg,
        plant=PlantParams(dynamics_form=paper_cfg.arm.dynamics_form),
        controllers=dataclasses.replace(paper_cfg.controllers, antsmc=antsmc),
    )


@pytest.fixture(scope="session")
def paper_runs(paper_cfg: ExohilConfig) -> dict[str, tuple[SimTrace, RunMetrics]]:
    """The full 10 s printed paper scenario for RNTSMC, ANTSMC and Mobayen (run once)."""
    runs = {}
    for name in ("rntsmc", "antsmc", "mobayen"):
        trace = simulate(paper_cfg, name)
        runs[name] = (trace, compute_metrics(trace, paper_cfg.metrics))
    return runs


@pytest.fixture(scope="session")
def ref_sample() -> Callable[..., RefSample]:
    """Factory ``ref_sample(q, v=(0, 0), a=(0, 0))`` building a :class:`RefSample`."""
    return make_ref


@pytest.fixture(scope="session")
def synthetic_trace() -> Callable[..., SimTrace]:
    """Factory ``synthetic_trace(dt_s, error_rad, torque_nm=None, d_hat=None)``."""
    return build_trace
