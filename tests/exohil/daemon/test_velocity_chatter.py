"""The MIT chatter target on the emulated paper arm, in lockstep (``exohil.lockstep``).

Issue target: with the shipped estimator (config/vcan.yaml, inherited by emulated.yaml) the
daemon's torque total variation on the emulated MIT bus is within 2x the CiA 402 run's, and
its IAE no more than 5 % above the same run with the drive's velocity.
"""

import dataclasses
from pathlib import Path

import pytest

from exohil.config import load_config
from exohil.controllers.velocity import VelocityEstimateParams
from exohil.lockstep import run_lockstep
from exohil.metrics import RunMetrics, compute_metrics

CONFIG_DIR = Path(__file__).resolve().parents[3] / "config"


def _run(name: str, estimate: VelocityEstimateParams | None = None) -> RunMetrics:
    cfg = load_config(CONFIG_DIR / name)
    if estimate is not None:
        cfg = dataclasses.replace(
            cfg, daemon=dataclasses.replace(cfg.daemon, velocity_estimate=estimate)
        )
    run = run_lockstep(cfg, CONFIG_DIR, 10.0)
    assert run.faults == ()
    return compute_metrics(run.trace, cfg.metrics)


@pytest.mark.slow
def test_the_estimator_brings_mit_chatter_within_twice_cia402() -> None:
    filtered = _run("emulated.yaml")
    raw = _run("emulated.yaml", VelocityEstimateParams(kind="drive"))
    cia402 = _run("emulated_cia402.yaml")
    for f, r, c in zip(filtered.joints, raw.joints, cia402.joints, strict=True):
        assert r.chatter_nm_per_s > 5.0 * c.chatter_nm_per_s  # the problem is there without it
        assert f.chatter_nm_per_s <= 2.0 * c.chatter_nm_per_s
        assert f.iae <= 1.05 * r.iae
