"""Velocity estimation (``daemon.velocity_estimate``, ``exohil.controllers.velocity``)."""

import math
from pathlib import Path

import numpy as np
import pytest

from exohil.arm_model import ArmParams, compile_arm
from exohil.config import load_config
from exohil.controllers.antsmc import Antsmc
from exohil.controllers.base import ControllerState, ControlOutput, Pair
from exohil.controllers.live import LiveRange, SetGain
from exohil.controllers.params import AntsmcParams
from exohil.controllers.velocity import (
    EstimatingController,
    VelocityEstimateParams,
    velocity_lag_s,
    with_velocity_estimate,
)
from exohil.errors import ConfigError
from exohil.references import RefSample

ARM = compile_arm(ArmParams())
REF = RefSample(0.0, 0.0, 0.0, 0.0, 0.0, 0.0)
KALMAN = VelocityEstimateParams(
    kind="kalman", acceleration_noise_rad_s2=0.05, bias_rate_rad_s3=0.05, filter_position=True
)


class _Probe:
    """A controller that returns zero torque and remembers the (q, q̇) it was given."""

    name = "probe"
    adaptive = False
    tracks_reference = True

    def __init__(self) -> None:
        self.seen: list[tuple[Pair, Pair]] = []

    def initial_state(self) -> ControllerState:
        return (7.0,)

    def retune(self, request: SetGain) -> tuple["_Probe", str]:
        return self, "x"

    def step(
        self, t_s: float, dt_s: float, q: Pair, qdot: Pair, ref: RefSample, state: ControllerState
    ) -> tuple[ControlOutput, ControllerState]:
        self.seen.append((q, qdot))
        return ControlOutput((0.0, 0.0), (0.0, 0.0), (0.0, 0.0), (0.0, 0.0), None), state


def _run(p: VelocityEstimateParams, q: np.ndarray, v: np.ndarray, dt: float) -> _Probe:
    probe = _Probe()
    ctl = with_velocity_estimate(probe, p, ARM)  # type: ignore[arg-type]
    state = ctl.initial_state()
    for i, (qi, vi) in enumerate(zip(q, v, strict=True)):
        _, state = ctl.step(i * dt, dt, (qi, qi), (vi, vi), REF, state)
    assert state[0] == 7.0  # the inner state comes first and is kept
    return probe


def test_drive_builds_no_wrapper() -> None:
    inner = Antsmc.create(ARM, AntsmcParams())
    assert with_velocity_estimate(inner, VelocityEstimateParams(), ARM) is inner


def test_low_pass_step_response_is_the_first_order_filter() -> None:
    """A unit velocity step after a zero start: v̂_n = 1 − (1 − k)^n, k = 1 − e^(−2π f_c Δt)."""
    p = VelocityEstimateParams(kind="low_pass", cutoff_hz=20.0)
    dt = 1e-3
    v = np.concatenate([[0.0], np.ones(50)])
    probe = _run(p, np.zeros(51), v, dt)
    k = 1.0 - math.exp(-2.0 * math.pi * 20.0 * dt)
    got = [qd[0] for _, qd in probe.seen]
    assert got[0] == 0.0
    for n in range(1, 51):
        assert got[n] == pytest.approx(1.0 - (1.0 - k) ** n, rel=1e-12)
    assert all(q == (0.0, 0.0) for q, _ in probe.seen)  # low_pass leaves the position alone


def test_kalman_smooths_quantised_readings_without_losing_the_motion() -> None:
    """A joint creeping at half a velocity step (12 mrad/s, with ±2 mrad/s of vibration):
    MIT-quantised readings (0.38 mrad, 24.4 mrad/s) flip between 0 and one step; the estimate
    stays within 0.3 of a step of the smooth motion with under 5 % of the readings' total
    variation (measured 2.5 %), and its position within 0.75 of the position step."""
    dt = 1e-3
    t = np.arange(0.0, 4.0, dt)
    q_lsb, v_lsb = 25.0 / 65535, 100.0 / 4095
    rng = np.random.default_rng(1)
    smooth_v = 0.5 * v_lsb + 0.002 * np.sin(2 * np.pi * 3.0 * t)
    true_v = smooth_v + 0.001 * rng.standard_normal(t.size)
    true_q = 0.3 + np.cumsum(true_v) * dt
    q_read = np.round(true_q / q_lsb) * q_lsb
    v_read = np.round(true_v / v_lsb) * v_lsb
    probe = _run(KALMAN, q_read, v_read, dt)
    v_hat = np.array([qd[0] for _, qd in probe.seen])
    q_hat = np.array([q[0] for q, _ in probe.seen])
    settled = t > 1.0
    assert np.abs(v_hat - smooth_v)[settled].max() < 0.3 * v_lsb  # measured 0.23
    assert np.abs(q_hat - true_q)[settled].max() < 0.75 * q_lsb  # measured 0.46
    tv_read = np.abs(np.diff(v_read[settled])).sum()
    tv_hat = np.abs(np.diff(v_hat[settled])).sum()
    assert tv_read > 10.0  # hundreds of flips
    assert tv_hat < 0.05 * tv_read


def test_a_rearm_restarts_the_filter_from_the_readings() -> None:
    """The reference's clock restarts at every arm: a kept state (``rearm_adaptation: keep``)
    does not carry a stale estimate into the new run; the first step passes the readings."""
    probe = _Probe()
    ctl = with_velocity_estimate(probe, KALMAN, ARM)  # type: ignore[arg-type]
    state = ctl.initial_state()
    for i in range(200):
        _, state = ctl.step(i * 1e-3, 1e-3, (0.1, 0.2), (0.0, 0.0), REF, state)
    _, state = ctl.step(0.0, 1e-3, (0.9, -0.4), (0.3, 0.1), REF, state)
    assert probe.seen[-1] == ((0.9, -0.4), (0.3, 0.1))
    _, state = ctl.step(1e-3, 1e-3, (0.9, -0.4), (0.3, 0.1), REF, state)
    assert probe.seen[-1] != ((0.9, -0.4), (0.3, 0.1))  # filtering again


def test_lag_low_pass_matches_its_formula_and_kalman_is_reported() -> None:
    p = VelocityEstimateParams(kind="low_pass", cutoff_hz=20.0)
    continuous = math.atan(1.0 / 20.0) / (2.0 * math.pi)
    assert velocity_lag_s(p, 1e-4, 1.0) == pytest.approx(continuous, rel=0.02)
    assert velocity_lag_s(VelocityEstimateParams(), 1e-3, 1.0) == 0.0
    lags = [velocity_lag_s(KALMAN, 1e-3, f) for f in (0.5, 2.0)]
    assert 0.0 < lags[0] < lags[1] < 0.05


def test_retune_reaches_the_inner_controller_and_keeps_the_estimator() -> None:
    inner = Antsmc.create(ARM, AntsmcParams(live=(LiveRange("beta", 0.2, 3.0),)))
    ctl = with_velocity_estimate(inner, KALMAN, ARM)
    new, change = ctl.retune(SetGain("beta", 1.0))
    assert change == "beta: [2, 2] → [1, 1]"
    assert isinstance(new, EstimatingController) and new.p is KALMAN
    assert isinstance(new.inner, Antsmc) and new.inner.p.beta == (1.0, 1.0)
    assert (new.name, new.adaptive, new.tracks_reference) == ("antsmc", True, True)
    assert len(new.initial_state()) == 3 + 24


def test_bad_estimator_settings_name_the_key(tmp_path: Path) -> None:
    path = tmp_path / "c.yaml"
    path.write_text("daemon:\n  velocity_estimate: {kind: kalman, bias_rate_rad_s3: 0}\n")
    with pytest.raises(ConfigError) as err:
        load_config(path)
    assert err.value.key == "daemon.velocity_estimate.bias_rate_rad_s3"
