"""Tracking metrics of a run (Table 2 and beyond), computed from the per-tick trace.

With e = q − q_d sampled at the control ticks (period Δt) and held over each period:

* IAE = ∫|e| dt ≈ Σ |e_k| Δt and ISE = ∫e² dt ≈ Σ e_k² Δt, over [0, horizon] (the whole run
  by default; the paper never states its horizon, and calls ISE "ISV", misprint 6).
* Convergence time = the first tick time after which |e| stays below the threshold to the
  end of the run (0 if it never leaves it; None if it is above it at the end).
* Peak torque = max |τ|.
* Chatter = total variation of the commanded torque per second, Σ|τ_k − τ_k−1| / T, N·m/s.

:func:`compute_metrics` computes them from a whole :class:`~exohil.sim.SimTrace`;
:class:`StreamingMetrics` computes the same sums one tick at a time in constant memory (the
daemon's long runs), with compensated summation so that both agree to rounding (~1e-15
relative), far below the digits :func:`exohil.report.format_metrics` prints.
"""

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from exohil.sim import FloatArray, SimTrace

if TYPE_CHECKING:
    from exohil.config import MetricsParams


@dataclass(frozen=True, slots=True)
class JointMetrics:
    """Metrics of one joint; field names are the keys of ``exohil sim --json``."""

    iae: float
    ise: float
    t_converge_s: float | None
    peak_torque_nm: float
    chatter_nm_per_s: float


@dataclass(frozen=True, slots=True)
class RunMetrics:
    """Metrics of a whole run."""

    controller: str
    duration_s: float
    joints: tuple[JointMetrics, JointMetrics]
    d_hat_final: tuple[float, float, float] | None

    def to_json(self) -> dict[str, object]:
        """The ``exohil sim --json`` document."""
        return {
            "controller": self.controller,
            "duration_s": self.duration_s,
            "joints": [
                {
                    "iae": j.iae,
                    "ise": j.ise,
                    "t_converge_s": j.t_converge_s,
                    "peak_torque_nm": j.peak_torque_nm,
                    "chatter_nm_per_s": j.chatter_nm_per_s,
                }
                for j in self.joints
            ],
            "d_hat_final": list(self.d_hat_final) if self.d_hat_final is not None else None,
        }


def convergence_time(t_s: FloatArray, abs_error: FloatArray, threshold: float) -> float | None:
    """First time after which ``abs_error`` stays below ``threshold`` (None: never)."""
    above = np.flatnonzero(abs_error >= threshold)
    if above.size == 0:
        return 0.0
    last = int(above[-1])
    if last == len(t_s) - 1:
        return None
    return float(t_s[last + 1])


def compute_metrics(trace: SimTrace, params: "MetricsParams") -> RunMetrics:
    """Compute :class:`RunMetrics` for ``trace``."""
    dt = trace.dt_s
    n = len(trace.t_s)
    if params.horizon_s is not None:
        n = min(n, math.ceil(params.horizon_s / dt - 1e-9))
    error = trace.q_rad - trace.q_ref_rad
    joints = []
    for j in range(2):
        e = np.abs(error[:, j])
        tau = trace.torque_nm[:, j]
        joints.append(
            JointMetrics(
                iae=float(np.sum(e[:n]) * dt),
                ise=float(np.sum(e[:n] ** 2) * dt),
                t_converge_s=convergence_time(trace.t_s, e, params.converge_threshold_rad),
                peak_torque_nm=float(np.max(np.abs(tau))) if len(tau) else 0.0,
                chatter_nm_per_s=float(np.sum(np.abs(np.diff(tau))) / trace.duration_s),
            )
        )
    d_hat_final = None
    if trace.d_hat is not None and len(trace.d_hat):
        last = trace.d_hat[-1]
        d_hat_final = (float(last[0]), float(last[1]), float(last[2]))
    return RunMetrics(trace.controller, trace.duration_s, (joints[0], joints[1]), d_hat_final)


class _CompensatedSum:
    """A running float sum with Neumaier's compensation (error O(ε), independent of n).

    Real-time: a few float operations per :meth:`add`, no allocation beyond the float results.
    """

    __slots__ = ("_carry", "_total")

    def __init__(self) -> None:
        self._total = 0.0
        self._carry = 0.0

    def add(self, x: float) -> None:
        """Add ``x``."""
        total = self._total
        t = total + x
        if abs(total) >= abs(x):
            self._carry += (total - t) + x
        else:
            self._carry += (x - t) + total
        self._total = t

    @property
    def value(self) -> float:
        """The sum so far."""
        return self._total + self._carry


class StreamingMetrics:
    """:func:`compute_metrics` one tick at a time, in constant memory.

    Feed every control tick in order with :meth:`add`; :meth:`result` gives the
    :class:`RunMetrics` that :func:`compute_metrics` gives for the trace of the same ticks:
    the same rectangle rule (Σ|e_k|·Δt and Σe_k²·Δt over the first ``ceil(horizon/Δt)``
    ticks), the same convergence rule (the time of the tick after the last one with
    |e| ≥ threshold), the same peak and total variation over the whole run. The sums are
    compensated, so they differ from numpy's pairwise sums by rounding only.

    Pure: no clock, no I/O; the state is a fixed set of floats (nothing per tick is kept),
    so a telemetry process could run it on the records it reads as well.

    Args:
        dt_s: Control period, s.
        params: Threshold and horizon.
    """

    def __init__(self, dt_s: float, params: "MetricsParams") -> None:
        self.dt_s = dt_s
        self.params = params
        self._threshold = params.converge_threshold_rad
        self._horizon_ticks = (
            None if params.horizon_s is None else math.ceil(params.horizon_s / dt_s - 1e-9)
        )
        self.ticks = 0
        self._abs = (_CompensatedSum(), _CompensatedSum())
        self._sq = (_CompensatedSum(), _CompensatedSum())
        self._variation = (_CompensatedSum(), _CompensatedSum())
        self._peak = [0.0, 0.0]
        self._last_torque: tuple[float, float] | None = None
        self._above = [False, False]  # was |e| ≥ threshold at the previous tick
        self._ever_above = [False, False]
        self._t_converge = [0.0, 0.0]
        self._d_hat_ticks = 0
        self._d_hat_last: tuple[float, float, float] | None = None

    def add(
        self,
        t_s: float,
        q_rad: tuple[float, float],
        q_ref_rad: tuple[float, float],
        torque_nm: tuple[float, float],
        d_hat: tuple[float, float, float] | None,
    ) -> None:
        """Take one control tick.

        Args:
            t_s: The tick's time (as in ``SimTrace.t_s``), s.
            q_rad: Measured positions, rad.
            q_ref_rad: Desired positions, rad.
            torque_nm: Commanded torque, N·m.
            d_hat: d̂ (or fixed d) at this tick, or None.

        Real-time: about 60 float operations, no allocation that outlives the call.
        """
        in_horizon = self._horizon_ticks is None or self.ticks < self._horizon_ticks
        last = self._last_torque
        for j in range(2):
            e = abs(q_rad[j] - q_ref_rad[j])
            if in_horizon:
                self._abs[j].add(e)
                self._sq[j].add(e * e)
            tau = torque_nm[j]
            self._peak[j] = max(self._peak[j], abs(tau))
            if last is not None:
                self._variation[j].add(abs(tau - last[j]))
            if self._above[j] and e < self._threshold:
                self._t_converge[j] = t_s
            self._above[j] = e >= self._threshold
            self._ever_above[j] = self._ever_above[j] or self._above[j]
        self._last_torque = torque_nm
        if d_hat is not None:
            self._d_hat_ticks += 1
            self._d_hat_last = d_hat
        self.ticks += 1

    def result(self, controller: str) -> RunMetrics | None:
        """The run's metrics so far (None before the first tick)."""
        if self.ticks == 0:
            return None
        dt = self.dt_s
        duration = self.ticks * dt
        joints = tuple(
            JointMetrics(
                iae=self._abs[j].value * dt,
                ise=self._sq[j].value * dt,
                t_converge_s=(
                    None
                    if self._above[j]
                    else (self._t_converge[j] if self._ever_above[j] else 0.0)
                ),
                peak_torque_nm=self._peak[j],
                chatter_nm_per_s=self._variation[j].value / duration,
            )
            for j in range(2)
        )
        d_hat_final = self._d_hat_last if self._d_hat_ticks == self.ticks else None
        return RunMetrics(controller, duration, (joints[0], joints[1]), d_hat_final)
