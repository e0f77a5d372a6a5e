"""Benchmark: µs per controller step and the offline simulator's speed (numbers, not tests).

For every controller: median and p99 of ≥ 100 000 single ``step`` calls on varied states,
each timed with ``perf_counter_ns`` (the timer's own cost, measured and printed, is not
subtracted). The numpy form of ANTSMC is timed the same way and checked to agree with the
plain-float hot path to 1e-12. Then the 10 s paper scenario at 1 kHz with RK4 sub-steps is
run offline and its wall time reported as a multiple of real time.

Targets on the 2-core benchmark machine: ANTSMC step ≤ 10 µs median; paper scenario ≤ 1 s.

Usage: python tools/bench_control.py [--calls N] [--config config/paper.yaml]
"""

import argparse
import random
import statistics
import sys
import time
from pathlib import Path

import numpy as np

from exohil.arm_model import compile_arm
from exohil.config import load_config
from exohil.controllers.antsmc import Antsmc
from exohil.controllers.antsmc_reference import antsmc_step_numpy
from exohil.controllers.base import Controller
from exohil.controllers.factory import CONTROLLER_NAMES, build_controller
from exohil.controllers.velocity import VelocityEstimateParams, with_velocity_estimate
from exohil.references import RefSample
from exohil.sim import simulate

CASES = 1000


def _cases(seed: int) -> list[tuple[tuple[float, float], tuple[float, float], RefSample]]:
    rnd = random.Random(seed)
    out = []
    for _ in range(CASES):
        q = (rnd.uniform(-1.0, 2.0), rnd.uniform(0.0, 2.0))
        w = (rnd.uniform(-2.0, 2.0), rnd.uniform(-2.0, 2.0))
        ref = RefSample(*(rnd.uniform(-1.0, 1.5) for _ in range(6)))
        out.append((q, w, ref))
    return out


def _percentiles(samples_ns: list[int]) -> tuple[float, float]:
    ordered = sorted(samples_ns)
    p99 = ordered[min(len(ordered) - 1, int(0.99 * len(ordered)))]
    return statistics.median(ordered) / 1000.0, p99 / 1000.0


def _out(text: str) -> None:
    sys.stdout.write(text + "\n")


def main() -> int:
    """Run the benchmark and print its numbers."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--calls", type=int, default=100_000)
    parser.add_argument("--config", type=Path, default=Path("config/paper.yaml"))
    args = parser.parse_args()
    cfg = load_config(args.config)
    arm = compile_arm(cfg.arm)
    cases = _cases(1)
    clock = time.perf_counter_ns

    timer = [clock() - clock() for _ in range(10_000)]
    _out(f"timer overhead: median {-statistics.median(timer) / 1000:.3f} µs (not subtracted)")
    _out(f"{'controller':<16}{'median µs':>10}{'p99 µs':>10}   ({args.calls} calls)")
    kalman = VelocityEstimateParams(
        kind="kalman", acceleration_noise_rad_s2=0.05, bias_rate_rad_s3=0.05, filter_position=True
    )
    rows: list[tuple[str, Controller]] = [
        (name, build_controller(name, arm, cfg.controllers)) for name in CONTROLLER_NAMES
    ]
    antsmc_kalman = with_velocity_estimate(rows[0][1], kalman, arm)
    rows.append(("antsmc+kalman", antsmc_kalman))  # the shipped MIT estimator in front
    for name, ctrl in rows:
        state = ctrl.initial_state()
        step = ctrl.step
        samples = []
        for k in range(args.calls):
            q, w, ref = cases[k % CASES]
            t0 = clock()
            _, state = step(k * 0.001, 0.001, q, w, ref, state)
            samples.append(clock() - t0)
        med, p99 = _percentiles(samples)
        _out(f"{name:<16}{med:>10.2f}{p99:>10.2f}")

    antsmc = Antsmc.create(arm, cfg.controllers.antsmc)
    p = cfg.controllers.antsmc
    d_hat = (2.0, 5.0, 9.0)
    numpy_calls = max(args.calls // 10, 10_000)
    samples = []
    worst = 0.0
    for k in range(numpy_calls):
        q, w, ref = cases[k % CASES]
        qa, wa, da = np.array(q), np.array(w), np.array(d_hat)
        t0 = clock()
        tau_np, s_np, d_np = antsmc_step_numpy(arm, p, qa, wa, ref, da, 0.001)
        samples.append(clock() - t0)
        out, d_next = antsmc.step(0.0, 0.001, q, w, ref, d_hat)
        diffs = [*np.abs(tau_np - out.torque_nm), *np.abs(s_np - out.surface)]
        diffs += list(np.abs(d_np - np.array(d_next)))
        worst = max(worst, *diffs)
    med, p99 = _percentiles(samples)
    _out(f"{'antsmc (numpy)':<16}{med:>10.2f}{p99:>10.2f}   ({numpy_calls} calls)")
    _out(f"plain-float vs numpy ANTSMC: max |difference| = {worst:.3g} (torque, S, d̂)")

    sc = cfg.scenario
    for name in ("antsmc", "rntsmc"):
        start_s = time.perf_counter()
        simulate(cfg, name)
        wall = time.perf_counter() - start_s
        _out(
            f"offline {name} paper scenario: {sc.duration_s:g} s at {sc.control_rate_hz:g} Hz, "
            f"RK4 x{sc.rk4_substeps}: {wall:.3f} s wall = {sc.duration_s / wall:.1f}x real time"
        )
    return 0


if __name__ == "__main__":
    sys.exit(main())
