"""Tracking metrics on hand-made traces whose integrals are known in closed form."""

import json
import math
from collections.abc import Callable

import numpy as np
import pytest

from exohil.config import MetricsParams
from exohil.metrics import compute_metrics, convergence_time
from exohil.sim import FloatArray, SimTrace

TraceFactory = Callable[..., SimTrace]
WHOLE_RUN = MetricsParams(converge_threshold_rad=0.01)


def _ticks(n: int, dt_s: float) -> FloatArray:
    return np.asarray(np.arange(n) * dt_s, dtype=np.float64)


def _errors(n: int, joint1: np.ndarray | float, joint2: np.ndarray | float) -> np.ndarray:
    return np.column_stack([np.broadcast_to(joint1, n), np.broadcast_to(joint2, n)]).astype(float)


# ---------------------------------------------------------------- convergence time


def test_convergence_time_is_zero_if_the_error_never_leaves_the_threshold() -> None:
    """|e| below the threshold at every tick: converged from t = 0."""
    t = _ticks(100, 0.01)
    assert convergence_time(t, np.full(100, 0.009), 0.01) == 0.0


def test_convergence_time_is_none_if_above_at_the_end() -> None:
    """|e| at or above the threshold on the last tick: not converged."""
    t = _ticks(100, 0.01)
    e = np.zeros(100)
    e[-1] = 0.02
    assert convergence_time(t, e, 0.01) is None
    e[-1] = 0.01  # exactly at the threshold is not below it
    assert convergence_time(t, e, 0.01) is None


def test_convergence_time_is_the_tick_after_the_last_excursion() -> None:
    """An error that dips below, rises again at tick 60 and then stays below converges at
    tick 61, not at its first entry."""
    t = _ticks(100, 0.01)
    e = np.where(np.arange(100) < 30, 0.5, 0.001)
    e[60] = 0.011
    assert convergence_time(t, e, 0.01) == pytest.approx(t[61])


# ---------------------------------------------------------------- IAE / ISE


def test_iae_ise_of_constant_errors(synthetic_trace: TraceFactory) -> None:
    """e = +0.3 rad on joint 1 and −0.2 rad on joint 2 for 2 s: IAE = |e|·T, ISE = e²·T."""
    m = compute_metrics(synthetic_trace(0.001, _errors(2000, 0.3, -0.2)), WHOLE_RUN)
    assert m.joints[0].iae == pytest.approx(0.6, rel=1e-12)
    assert m.joints[0].ise == pytest.approx(0.18, rel=1e-12)
    assert m.joints[1].iae == pytest.approx(0.4, rel=1e-12)
    assert m.joints[1].ise == pytest.approx(0.08, rel=1e-12)
    assert m.joints[0].t_converge_s is None
    assert m.duration_s == pytest.approx(2.0)


def test_iae_ise_of_a_ramp_and_a_sine(synthetic_trace: TraceFactory) -> None:
    """e1 = t (rectangle rule: Δt² n(n−1)/2, → T²/2) and e2 = sin(2πt) over whole periods
    (ISE = T/2 exactly on the ticks, IAE → 2T/π)."""
    dt, n = 0.001, 3000
    t = np.arange(n) * dt
    m = compute_metrics(synthetic_trace(dt, _errors(n, t, np.sin(2 * np.pi * t))), WHOLE_RUN)
    assert m.joints[0].iae == pytest.approx(dt * dt * n * (n - 1) / 2, rel=1e-12)
    assert m.joints[0].ise == pytest.approx(dt**3 * (n - 1) * n * (2 * n - 1) / 6, rel=1e-12)
    assert m.joints[0].iae == pytest.approx(3.0**2 / 2, rel=1e-3)
    assert m.joints[1].ise == pytest.approx(1.5, rel=1e-12)
    assert m.joints[1].iae == pytest.approx(2 * 3.0 / math.pi, rel=1e-5)


def test_misprint6_horizon_limits_the_integrals(synthetic_trace: TraceFactory) -> None:
    """``metrics.horizon_s`` integrates IAE/ISE over [0, horizon] only: an error that only
    appears after the horizon does not count; a horizon beyond the run means the whole run."""
    dt, n = 0.001, 2000
    e1 = np.where(np.arange(n) < 1000, 0.1, 5.0)  # 0.1 rad for 1 s, then 5 rad
    trace = synthetic_trace(dt, _errors(n, e1, 0.2))
    limited = compute_metrics(trace, MetricsParams(horizon_s=1.0))
    assert limited.joints[0].iae == pytest.approx(0.1, rel=1e-12)
    assert limited.joints[0].ise == pytest.approx(0.01, rel=1e-12)
    assert limited.joints[1].iae == pytest.approx(0.2, rel=1e-12)
    half_tick = compute_metrics(trace, MetricsParams(horizon_s=0.0105))  # 11 ticks
    assert half_tick.joints[1].iae == pytest.approx(11 * dt * 0.2, rel=1e-12)
    beyond = compute_metrics(trace, MetricsParams(horizon_s=50.0))
    whole = compute_metrics(trace, WHOLE_RUN)
    assert beyond.joints[0].iae == whole.joints[0].iae == pytest.approx(0.1 + 5.0, rel=1e-12)


# ---------------------------------------------------------------- torque metrics


def test_peak_torque_and_chatter(synthetic_trace: TraceFactory) -> None:
    """Peak = max|τ| (negative peaks count); chatter = Σ|Δτ| / T: a ±1 N·m square wave at
    every tick has total variation 2(n − 1), a constant torque none."""
    dt, n = 0.001, 1000
    tau = np.column_stack([np.where(np.arange(n) % 2 == 0, 1.0, -1.0), np.full(n, -7.5)])
    m = compute_metrics(synthetic_trace(dt, _errors(n, 0.0, 0.0), tau), WHOLE_RUN)
    assert m.joints[0].peak_torque_nm == 1.0
    assert m.joints[1].peak_torque_nm == 7.5
    assert m.joints[0].chatter_nm_per_s == pytest.approx(2 * (n - 1) / (n * dt), rel=1e-12)
    assert m.joints[1].chatter_nm_per_s == 0.0
    assert m.joints[0].t_converge_s == 0.0


def test_d_hat_final_is_the_last_row(synthetic_trace: TraceFactory) -> None:
    """``d_hat_final`` is the last recorded d̂; None for controllers without one."""
    n = 10
    d_hat = np.column_stack([np.arange(n), 2 * np.arange(n), 3 * np.arange(n)]).astype(float)
    with_d = compute_metrics(synthetic_trace(0.01, _errors(n, 0, 0), d_hat=d_hat), WHOLE_RUN)
    assert with_d.d_hat_final == (9.0, 18.0, 27.0)
    assert compute_metrics(synthetic_trace(0.01, _errors(n, 0, 0)), WHOLE_RUN).d_hat_final is None


def test_to_json_document(synthetic_trace: TraceFactory) -> None:
    """The ``exohil sim --json`` document: the documented keys, JSON-serialisable, null for
    a missing convergence time or d̂."""
    m = compute_metrics(synthetic_trace(0.01, _errors(50, 0.5, 0.0)), WHOLE_RUN)
    doc = json.loads(json.dumps(m.to_json()))
    assert set(doc) == {"controller", "duration_s", "joints", "d_hat_final"}
    assert doc["controller"] == "synthetic"
    assert doc["duration_s"] == pytest.approx(0.5)
    assert [set(j) for j in doc["joints"]] == [
        {"iae", "ise", "t_converge_s", "peak_torque_nm", "chatter_nm_per_s"}
    ] * 2
    assert doc["joints"][0]["t_converge_s"] is None
    assert doc["joints"][1]["t_converge_s"] == 0.0
    assert doc["joints"][0]["iae"] == pytest.approx(0.25)
    assert doc["d_hat_final"] is None
