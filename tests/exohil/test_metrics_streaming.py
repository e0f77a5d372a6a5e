"""Streaming metrics (constant memory, the daemon's) against the batch computation on traces."""

import math
from pathlib import Path

import numpy as np
import pytest

from exohil.config import MetricsParams, load_config
from exohil.controllers.factory import CONTROLLER_NAMES
from exohil.metrics import RunMetrics, StreamingMetrics, compute_metrics
from exohil.report import format_metrics
from exohil.sim import SimTrace, simulate

CONFIG_DIR = Path(__file__).resolve().parents[2] / "config"


def stream(trace: SimTrace, params: MetricsParams) -> RunMetrics | None:
    """Feed ``trace`` tick by tick (as Python floats, as the daemon has them)."""
    metrics = StreamingMetrics(trace.dt_s, params)
    for k in range(len(trace.t_s)):
        q = trace.q_rad[k].tolist()
        ref = trace.q_ref_rad[k].tolist()
        tau = trace.torque_nm[k].tolist()
        d_hat = None if trace.d_hat is None else tuple(trace.d_hat[k].tolist())
        metrics.add(float(trace.t_s[k]), (q[0], q[1]), (ref[0], ref[1]), (tau[0], tau[1]), d_hat)  # type: ignore[arg-type]
    return metrics.result(trace.controller)


def assert_same(streamed: RunMetrics | None, batch: RunMetrics, threshold_rad: float) -> None:
    """The same printed table, the same JSON to rounding, the exact times, peaks and d̂."""
    assert streamed is not None
    assert format_metrics(streamed, threshold_rad) == format_metrics(batch, threshold_rad)
    assert streamed.controller == batch.controller
    assert streamed.duration_s == batch.duration_s
    assert streamed.d_hat_final == batch.d_hat_final
    for s, b in zip(streamed.joints, batch.joints, strict=True):
        assert s.t_converge_s == b.t_converge_s
        assert s.peak_torque_nm == b.peak_torque_nm
        for name in ("iae", "ise", "chatter_nm_per_s"):
            assert math.isclose(getattr(s, name), getattr(b, name), rel_tol=1e-12), name


@pytest.mark.parametrize("controller", CONTROLLER_NAMES)
@pytest.mark.parametrize("config", ["paper.yaml", "paper_calibrated.yaml", "human_arm.yaml"])
def test_streaming_metrics_equal_the_batch_metrics(config: str, controller: str) -> None:
    """Every controller on the paper's arm (printed and calibrated gains) and the human arm:
    the whole scenario, the convergence threshold of the config and a tight one (never
    converged, or converged late), and a horizon shorter than the run."""
    cfg = load_config(CONFIG_DIR / config)
    trace = simulate(cfg, controller)
    for params in (
        cfg.metrics,
        MetricsParams(converge_threshold_rad=1e-4),
        MetricsParams(converge_threshold_rad=0.05, horizon_s=trace.duration_s / 3),
    ):
        batch = compute_metrics(trace, params)
        assert_same(stream(trace, params), batch, params.converge_threshold_rad)


def _trace(e1: list[float], torque: list[float], dt_s: float = 0.01) -> SimTrace:
    n = len(e1)
    zeros = np.zeros((n, 2))
    q = np.column_stack([np.asarray(e1), np.zeros(n)])
    tau = np.column_stack([np.asarray(torque), -np.asarray(torque)])
    return SimTrace(
        "test", dt_s, np.arange(n) * dt_s, q, zeros, zeros, zeros, tau, zeros, zeros, zeros, None
    )


@pytest.mark.parametrize(
    "e1",
    [
        [0.001] * 6,  # never above: converged from 0
        [0.02, 0.001, 0.001, 0.02, 0.001, 0.001],  # left twice: the tick after the last time
        [0.001, 0.001, 0.02, 0.001, 0.001, 0.01],  # at the threshold on the last tick: never
        [0.05, 0.04, 0.03, 0.02, 0.011, 0.0],  # converged on the last tick
    ],
)
def test_convergence_and_totals_on_hand_made_traces(e1: list[float]) -> None:
    """Convergence time, peak and total variation on traces that exercise each rule."""
    trace = _trace(e1, [0.0, 3.0, -2.0, 5.0, 5.0, 1.0])
    params = MetricsParams(converge_threshold_rad=0.01)
    assert_same(stream(trace, params), compute_metrics(trace, params), 0.01)


def test_no_tick_no_metrics() -> None:
    """Nothing fed: no metrics (the daemon then prints none, as with an empty trace)."""
    assert StreamingMetrics(0.001, MetricsParams()).result("antsmc") is None


def test_the_accumulator_holds_no_per_tick_state() -> None:
    """100 000 ticks later the accumulator still holds the same handful of floats."""
    metrics = StreamingMetrics(0.001, MetricsParams())
    size = len(vars(metrics))
    for k in range(100_000):
        e = 0.1 * math.exp(-k * 1e-3)
        metrics.add(k * 1e-3, (e, -e), (0.0, 0.0), (e, e), (e, e, e))
    assert len(vars(metrics)) == size
    assert all(not isinstance(v, list) or len(v) == 2 for v in vars(metrics).values())
