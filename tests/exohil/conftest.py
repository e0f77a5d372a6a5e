"""Shared fixtures of the core tests: shipped configs, arm parameter sets, scenario runs."""

import dataclasses
from collections.abc import Callable
from pathlib import Path

import numpy as np
import pytest

from exohil.arm_model import ArmParams, LinkParams
from exohil.config import ExohilConfig, load_config
from exohil.controllers.base import Pair
from exohil.metrics import RunMetrics, compute_metrics
from exohil.plant import PlantParams
from exohil.references import RefSample
from exohil.sim import SimTrace, simulate

REPO_ROOT = Path(__file__).resolve().parents[2]
CONFIG_DIR = REPO_ROOT / "config"

#: Table 1 of the paper: (m, L, J) of link 1 and link 2.
TABLE1_LINKS = (LinkParams(0.4, 1.0, 5.0), LinkParams(1.2, 0.8, 5.0))
#: A realistic adult arm (upper arm, forearm + hand) with small joint inertias.
HUMAN_LINKS = (LinkParams(2.0, 0.3, 0.05), LinkParams(1.5, 0.35, 0.02))

#: Every (parameter set, dynamics form) pair for which M(q) is positive definite.
VALID_ARMS = {
    "table1-paper": ArmParams(*TABLE1_LINKS, dynamics_form="paper"),
    "table1-textbook": ArmParams(*TABLE1_LINKS, dynamics_form="textbook"),
    "human-textbook": ArmParams(*HUMAN_LINKS, dynamics_form="textbook"),
}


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


def make_ref(q: Pair, v: Pair = (0.0, 0.0), a: Pair = (0.0, 0.0)) -> RefSample:
    """A reference sample from desired position, velocity and acceleration pairs."""
    return RefSample(q[0], q[1], v[0], v[1], a[0], a[1])


@pytest.fixture(scope="session")
def ref_sample() -> Callable[..., RefSample]:
    """Factory ``ref_sample(q, v=(0, 0), a=(0, 0))`` building a :class:`RefSample`."""
    return make_ref


def build_trace(
    dt_s: float,
    error_rad: np.ndarray,
    torque_nm: np.ndarray | None = None,
    d_hat: np.ndarray | None = None,
) -> SimTrace:
    """A hand-made :class:`SimTrace` whose tracking error is exactly ``error_rad`` (n, 2)."""
    n = error_rad.shape[0]
    zeros = np.zeros((n, 2))
    return SimTrace(
        controller="synthetic",
        dt_s=dt_s,
        t_s=np.arange(n, dtype=np.float64) * dt_s,
        q_rad=np.asarray(error_rad, dtype=np.float64),
        q_ref_rad=zeros,
        qdot_rad_s=zeros,
        qdot_ref_rad_s=zeros,
        torque_nm=zeros.copy() if torque_nm is None else torque_nm,
        surface=zeros,
        equivalent_nm=zeros,
        switching_nm=zeros,
        d_hat=d_hat,
    )


@pytest.fixture(scope="session")
def synthetic_trace() -> Callable[..., SimTrace]:
    """Factory ``synthetic_trace(dt_s, error_rad, torque_nm=None, d_hat=None)``."""
    return build_trace
