"""Tracking metrics of a run (Table 2 and beyond), computed from the per-tick trace.

With e = q − q_d sampled at the control ticks (period Δt) and held over each period:

* IAE = ∫|e| dt ≈ Σ |e_k| Δt and ISE = ∫e² dt ≈ Σ e_k² Δt, over [0, horizon] (the whole run
  by default; the paper never states its horizon, and calls ISE "ISV", misprint 6).
* Convergence time = the first tick time after which |e| stays below the threshold to the
  end of the run (0 if it never leaves it; None if it is above it at the end).
* Peak torque = max |τ|.
* Chatter = total variation of the commanded torque per second, Σ|τ_k − τ_k−1| / T, N·m/s.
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
