"""Closed-loop runs in the offline simulator: finite-time convergence, chatter, the paper."""

import dataclasses
from pathlib import Path

import numpy as np
import pytest

from exohil.config import ExohilConfig, MetricsParams, load_config
from exohil.controllers.base import ControllerState, ControlOutput, Pair
from exohil.errors import SimulationError
from exohil.metrics import RunMetrics, compute_metrics, convergence_time
from exohil.references import RefSample
from exohil.sim import SimTrace, simulate

SMC = ("antsmc", "rntsmc", "mobayen")
PerfectRuns = dict[str, SimTrace]


@pytest.fixture(scope="module")
def perfect_runs(perfect_model_cfg: ExohilConfig) -> PerfectRuns:
    """6.5 s of each sliding-mode controller on a plant identical to its nominal model."""
    return {name: simulate(perfect_model_cfg, name, 6.5) for name in SMC}


@pytest.mark.parametrize("name", SMC)
@pytest.mark.slow
def test_smc_converges_in_finite_time_on_a_perfect_model(
    perfect_runs: PerfectRuns, name: str
) -> None:
    """Perfect model (no mismatch, no τ_d, no friction): |e| and S go from 0.6 rad to below
    5e-5 rad after 6 s and stay there; the error is still large during the first second.

    The sliding phase of eq. 15 with β = 2, a/b = 7/5 from e1(0) = 0.6 rad lasts ≈5 s
    (docs/paper.md), so the last 0.5 s must be converged."""
    trace = perfect_runs[name]
    err = np.abs(trace.q_rad - trace.q_ref_rad)
    late = trace.t_s >= 6.0
    assert np.all(err[trace.t_s < 1.0].max(axis=0) > 0.3)
    assert np.max(err[late]) < 5e-5
    assert np.max(np.abs(trace.surface[late])) < 2e-4
    for j in range(2):
        t_conv = convergence_time(trace.t_s, err[:, j], 1e-3)
        assert t_conv is not None
        assert 3.0 < t_conv < 6.0


@pytest.mark.parametrize("name", SMC)
@pytest.mark.slow
def test_convergence_accelerates_as_in_finite_time(perfect_runs: PerfectRuns, name: str) -> None:
    """Finite-time (not exponential) convergence: the error shrinks far faster during its last
    second than during the second before (an exponential would shrink by the same factor)."""
    trace = perfect_runs[name]
    err = np.max(np.abs(trace.q_rad - trace.q_ref_rad), axis=1)
    at = {t: float(err[round(t / trace.dt_s)]) for t in (3.0, 4.0, 5.0)}
    assert at[4.0] / at[5.0] > 3.0 * at[3.0] / at[4.0]


@pytest.mark.slow
def test_antsmc_chatter_is_far_below_rntsmc_on_the_paper_scenario(
    paper_runs: dict[str, tuple[SimTrace, RunMetrics]],
) -> None:
    """The boundary layer of eq. 27/30 removes RNTSMC's chatter: ANTSMC's torque total
    variation is below 1/20 of RNTSMC's on both joints (paper scenario, 10 s)."""
    antsmc, rntsmc = paper_runs["antsmc"][1], paper_runs["rntsmc"][1]
    for a, r in zip(antsmc.joints, rntsmc.joints, strict=True):
        assert r.chatter_nm_per_s > 1000.0
        assert a.chatter_nm_per_s < r.chatter_nm_per_s / 20.0


@pytest.mark.slow
def test_paper_scenario_iae_is_bounded_below_by_the_printed_surface(
    paper_runs: dict[str, tuple[SimTrace, RunMetrics]],
) -> None:
    """With β = 2 and a/b = 7/5 an error approaching S = 0 from above cannot beat
    IAE ≥ β^(b/a) e0^(2−b/a) / (2 − b/a) (docs/paper.md): 0.661 / 0.592 for e0 = 0.6 / 0.55,
    above Table 2's values; no controller does better on the printed scenario."""
    k = 5 / 7
    bound = [2.0**k * e0 ** (2 - k) / (2 - k) for e0 in (0.6, 0.55)]
    assert bound == pytest.approx([0.661, 0.592], abs=1e-3)
    for _, metrics in paper_runs.values():
        for j in range(2):
            assert metrics.joints[j].iae >= bound[j]


@pytest.mark.slow
def test_printed_antsmc_adapts_monotonically_but_too_slowly(
    paper_runs: dict[str, tuple[SimTrace, RunMetrics]],
) -> None:
    """Printed ANTSMC (d̂(0) = 0, σ = 0.1): d̂ rises monotonically but stays far below the
    bounds (2, 5, 9), so the error is not driven to zero within 10 s (why Table 2 is not
    reproduced with the printed parameters)."""
    trace, metrics = paper_runs["antsmc"]
    assert trace.d_hat is not None
    assert np.all(np.diff(trace.d_hat, axis=0) >= 0.0)
    assert np.all(trace.d_hat[-1] > 0.0)
    assert np.all(trace.d_hat[-1] < np.array([2.0, 5.0, 9.0]) / 2)
    assert all(j.t_converge_s is None for j in metrics.joints)


@pytest.mark.slow
def test_calibrated_antsmc_is_close_to_table2(calibrated_config_path: Path) -> None:
    """The calibrated configuration brings ANTSMC within 25 % (mean) of Table 2's row and
    converges below 0.01 rad in about 2 s."""
    cfg = load_config(calibrated_config_path)
    m = compute_metrics(simulate(cfg, "antsmc"), cfg.metrics)
    ours = (m.joints[0].iae, m.joints[1].iae, m.joints[0].ise, m.joints[1].ise)
    paper = (0.5324, 0.5186, 0.2159, 0.2846)
    assert sum(abs(o / p - 1) for o, p in zip(ours, paper, strict=True)) / 4 < 0.25
    for j in m.joints:
        assert j.t_converge_s is not None
        assert j.t_converge_s < 2.5


def test_trace_timing_and_initial_state(paper_cfg: ExohilConfig) -> None:
    """One row per control tick t_k = k/rate, starting from q(0) = (0.8, 0.9) at rest, with
    the torque split τ = τ_eq + τ_sw recorded at every tick."""
    trace = simulate(paper_cfg, "antsmc", 0.25)
    assert len(trace.t_s) == 250
    np.testing.assert_allclose(trace.t_s, np.arange(250) * 1e-3, atol=1e-15)
    assert trace.duration_s == pytest.approx(0.25)
    np.testing.assert_array_equal(trace.q_rad[0], [0.8, 0.9])
    np.testing.assert_array_equal(trace.qdot_rad_s[0], [0.0, 0.0])
    np.testing.assert_allclose(trace.q_ref_rad[0], [0.2, 0.35])
    np.testing.assert_allclose(
        trace.torque_nm, trace.equivalent_nm + trace.switching_nm, rtol=1e-12, atol=1e-12
    )


def test_simulation_is_deterministic(paper_cfg: ExohilConfig) -> None:
    """Same config, same run: bit-identical traces (no clock, no hidden state)."""
    a = simulate(paper_cfg, "antsmc", 0.3)
    b = simulate(paper_cfg, "antsmc", 0.3)
    np.testing.assert_array_equal(a.q_rad, b.q_rad)
    np.testing.assert_array_equal(a.torque_nm, b.torque_nm)


@dataclasses.dataclass(frozen=True)
class _HugeTorque:
    """A broken controller commanding 1e300 N·m."""

    name: str = "huge"

    def initial_state(self) -> ControllerState:
        return ()

    def step(
        self, t_s: float, dt_s: float, q: Pair, qdot: Pair, ref: RefSample, state: ControllerState
    ) -> tuple[ControlOutput, ControllerState]:
        tau = (1e300, -1e300)
        return ControlOutput(tau, (0.0, 0.0), (0.0, 0.0), tau, None), state


def test_diverging_run_raises_simulation_error(paper_cfg: ExohilConfig) -> None:
    """A non-finite plant state stops the run with SimulationError naming the controller."""
    with pytest.raises(SimulationError, match="huge"):
        simulate(paper_cfg, duration_s=0.1, controller=_HugeTorque())


@pytest.mark.slow
def test_metrics_threshold_controls_convergence_time(perfect_runs: PerfectRuns) -> None:
    """A tighter threshold can only make the convergence time later."""
    trace = perfect_runs["antsmc"]
    times = []
    for thr in (1e-1, 1e-2, 1e-3, 1e-4):
        t_conv = compute_metrics(trace, MetricsParams(thr)).joints[0].t_converge_s
        assert t_conv is not None
        times.append(t_conv)
    assert times == sorted(times)
    assert times[0] < times[-1] - 1.0


def test_sim_with_limits_shapes_the_torque_as_the_supervisor(paper_cfg: ExohilConfig) -> None:
    """``exohil sim --limits``: no torque beyond torque_max_nm, no step beyond the slew per
    tick (from zero at the start), and the same trace without limits exceeds both."""
    lim = {"torque_max_nm": 40.0, "torque_slew_nm_per_s": 5000.0}
    joints = tuple(dataclasses.replace(j, **lim) for j in paper_cfg.safety.joints)  # type: ignore[arg-type]
    safety = dataclasses.replace(paper_cfg.safety, joints=joints)
    free = simulate(paper_cfg, "ctc", 1.0)
    shaped = simulate(paper_cfg, "ctc", 1.0, limits=safety)
    dt = shaped.dt_s
    steps = np.abs(np.diff(np.vstack([np.zeros(2), shaped.torque_nm]), axis=0))
    assert np.abs(shaped.torque_nm).max() <= 40.0
    assert steps.max() <= 5000.0 * dt + 1e-9
    assert np.abs(free.torque_nm).max() > 40.0 and free.limited_ticks == 0
    assert shaped.limited_ticks > 0
