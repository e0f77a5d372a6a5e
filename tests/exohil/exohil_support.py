"""Helpers of the exohil tests: repo paths, arm parameter sets, hand-made traces."""

from collections.abc import Mapping, Sequence
from pathlib import Path

import numpy as np
import pytest

from exohil.arm_model import ArmParams, LinkParams
from exohil.controllers.base import Pair
from exohil.references import RefSample
from exohil.sim import SimTrace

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


def make_ref(q: Pair, v: Pair = (0.0, 0.0), a: Pair = (0.0, 0.0)) -> RefSample:
    """A reference sample from desired position, velocity and acceleration pairs."""
    return RefSample(q[0], q[1], v[0], v[1], a[0], a[1])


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


#: The loop-timing faults a loaded machine causes on its own: a real-time test run on 2 shared
#: cores sees the daemon stalled for 20-400 ms now and then, and the daemon rightly faults.
TIMING_FAULTS = frozenset({"loop_stall", "loop_overrun"})


def skip_if_the_machine_stalled_the_loop(faults: Sequence[Mapping[str, object]], what: str) -> None:
    """Skip a real-time test meant to run without faults whose run faulted first on loop
    timing (``faults``: the run's fault records as JSON in latch order, each with ``kind`` and
    ``detail``; what follows a long stall, e.g. a position jump of a joint that moved while
    unheard, is its consequence): the machine stalled the daemon, which is not what the test
    judges. The timing checks themselves are asserted deterministically in lockstep
    (tests/exohil/daemon/test_faults_stall.py, test_faults_loop.py)."""
    if faults and faults[0]["kind"] in TIMING_FAULTS:
        details = "; ".join(f"{f['kind']}: {f['detail']}" for f in faults)
        pytest.skip(f"the machine stalled the daemon's loop ({what}): {details}")
