"""Safety soak: hours of normal running in lockstep, counting false trips and the checks' headroom.

Each run builds the daemon of a shipped emulated config with its in-process emulator on a
private virtual bus and a simulated clock (``tools/campaign_rig.py``), lets it auto-arm and
runs it, unfaulted, for ``--duration-s`` of simulated time (faster than real time; no fault is
injected). Per run it prints:

* faults: every fault the daemon latched, with its time and the true joint state then; a
  fault is *genuine* when the truth bears it out (a position or velocity limit the true joint
  had passed: gravity compensation follows no reference, and on the paper's arm the model
  mismatch lets it drift into a limit), otherwise it is a **false trip** (nothing was
  injected);
* worst |q_true − q_believed|: the emulator's true joint angle against the daemon's feedback
  (quantisation and the one-tick reply latency), rad;
* worst |q_d − q| while armed with a controller that tracks a reference (the tracking-lost
  check's statistic) against ``safety.tracking_error_rad``;
* worst position-against-velocity CUSUM (the ``feedback_implausible`` statistic) against
  ``safety.feedback_mismatch_rad``;
* the stuck-encoder check's closest approach (the largest displacement bound the nominal model
  gives while a reading repeats, :mod:`exohil.reachable`) against
  ``safety.stuck_stop_distance_rad``;
* worst hard-limit margin of the true joints, rad (negative: past a limit);
* simulated seconds per wall-clock second.

Usage: python tools/safety_soak.py [--configs emulated.yaml,...] [--controllers antsmc,gravity]
[--duration-s 3600] [--jobs 2]
"""

import argparse
import math
import sys
import time
from collections.abc import Sequence
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass, field
from pathlib import Path

from campaign_rig import build_rig, scratch_folder

from exohil.daemon.loop import ControlLoop
from exohil.modes import Mode
from exohil.safety import FaultKind

CONFIGS = (
    "emulated.yaml",
    "emulated_cia402.yaml",
    "emulated_human_arm.yaml",
    "emulated_human_arm_cia402.yaml",
)
CONTROLLERS = ("antsmc", "gravity")


@dataclass(frozen=True, slots=True)
class SoakResult:
    """One soak run, measured (see the module docstring for each statistic)."""

    config: str
    controller: str
    duration_s: float
    faults: tuple[str, ...]
    false_trips: int
    worst_believed_rad: float
    worst_tracking_rad: float
    tracking_bound_rad: float
    worst_cusum_rad: float
    cusum_bound_rad: float
    worst_stuck_rad: float
    stuck_bound_rad: float
    margin_rad: float
    speed: float


@dataclass
class _Worst:
    believed: float = 0.0
    tracking: float = 0.0
    cusum: float = 0.0
    stuck: float = 0.0
    margin: float = math.inf
    seen_faults: int = 0
    genuine: list[bool] = field(default_factory=list)
    truth: list[str] = field(default_factory=list)


def soak(config: str, controller: str, duration_s: float) -> SoakResult:
    """Run ``config`` with ``controller`` for ``duration_s`` simulated seconds."""
    overrides: dict[str, object] = {
        "scenario": {"controller": controller},
        "daemon": {"auto_arm": True},
    }
    with scratch_folder() as folder:
        rig = build_rig(config, overrides, Path(folder))
        rig.tap.shutdown()  # nothing reads the bus here: a tap would only queue every frame
        daemon = rig.daemon
        core = daemon.core
        limits = core.safety.joints
        worst = _Worst()

        def on_tick(loop: ControlLoop) -> None:
            state = rig.emulator.state
            true_q = (state.q1_rad, state.q2_rad)
            for j in range(2):
                believed = core.feedback[j].position_rad
                if math.isfinite(believed):
                    worst.believed = max(worst.believed, abs(true_q[j] - believed))
                lo, hi = limits[j].position_hard_rad
                worst.margin = min(worst.margin, true_q[j] - lo, hi - true_q[j])
                supervisor = core.supervisor_state
                sums = supervisor.plausibility.joints[j]
                worst.cusum = max(worst.cusum, sums.up_rad, sums.down_rad)
                reach = supervisor.reach.joints[j]
                if not math.isnan(reach.anchor_rad) and reach.frozen_ticks > 0:
                    worst.stuck = max(worst.stuck, reach.d_lo_rad, -reach.d_hi_rad)
            for fault in core.faults[worst.seen_faults :]:
                j = 0 if fault.joint is None else fault.joint - 1
                lo, hi = limits[j].position_hard_rad
                w = (state.w1_rad_s, state.w2_rad_s)[j]
                worst.genuine.append(
                    (fault.kind is FaultKind.POSITION_HARD_LIMIT and not lo <= true_q[j] <= hi)
                    or (
                        fault.kind is FaultKind.VELOCITY_LIMIT
                        and abs(w) > limits[j].velocity_max_rad_s
                    )
                )
                worst.truth.append(f"true q = {true_q[j]:.4f} rad, q̇ = {w:.3f} rad/s")
            worst.seen_faults = len(core.faults)
            last = core.last
            if (
                core.controller.tracks_reference
                and last is not None
                and last.mode is Mode.ARMED
                and last.reference is not None
            ):
                ref = (last.reference.q1_rad, last.reference.q2_rad)
                for j in range(2):
                    error = abs(ref[j] - last.feedback[j].position_rad)
                    worst.tracking = max(worst.tracking, error)

        rate_hz = daemon.cfg.daemon.rate_hz
        daemon.loop.on_tick = on_tick
        started = time.monotonic()
        try:
            daemon.loop.run(max_ticks=round(duration_s * rate_hz))
        finally:
            daemon.close()
        wall_s = time.monotonic() - started
    faults = tuple(
        f"{'genuine' if genuine else 'FALSE TRIP'}: {f.kind.value} (joint {f.joint}) at tick "
        f"{f.tick} ({f.tick / rate_hz:.3f} s): {f.detail}; {truth}"
        for f, genuine, truth in zip(core.faults, worst.genuine, worst.truth, strict=True)
    )
    return SoakResult(
        config,
        controller,
        duration_s,
        faults,
        worst.genuine.count(False),
        worst.believed,
        worst.tracking,
        core.safety.tracking_error_rad,
        worst.cusum,
        core.safety.feedback_mismatch_rad,
        worst.stuck,
        core.safety.stuck_stop_distance_rad,
        worst.margin,
        duration_s / wall_s,
    )


def _soak_args(args: tuple[str, str, float]) -> SoakResult:
    return soak(*args)


def format_table(results: Sequence[SoakResult]) -> str:
    """One line per run, the faults indented below it."""
    head = (
        f"{'config':30} {'controller':10} {'sim s':>7} {'faults':>6} {'false':>5} "
        f"{'|q-qb| max':>10} {'|e| max / bound':>16} {'CUSUM max / bound':>18} "
        f"{'stuck max / bound':>18} "
        f"{'margin':>7} {'speed':>6}"
    )
    lines = [head, "-" * len(head)]
    for r in results:
        lines.append(
            f"{r.config:30} {r.controller:10} {r.duration_s:7.0f} {len(r.faults):6d} "
            f"{r.false_trips:5d} {r.worst_believed_rad:10.4f} "
            f"{r.worst_tracking_rad:7.4f} / {r.tracking_bound_rad:<6g} "
            f"{r.worst_cusum_rad:8.4f} / {r.cusum_bound_rad:<7g} "
            f"{r.worst_stuck_rad:8.4f} / {r.stuck_bound_rad:<7g} {r.margin_rad:+7.3f} "
            f"{r.speed:5.1f}x"
        )
        lines.extend(f"    {f}" for f in r.faults)
    return "\n".join(lines) + "\n"


def main(argv: Sequence[str] | None = None) -> int:
    """The command line; exit 1 if any run had a false trip."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--configs", default=",".join(CONFIGS))
    parser.add_argument("--controllers", default=",".join(CONTROLLERS))
    parser.add_argument("--duration-s", type=float, default=3600.0)
    parser.add_argument("--jobs", type=int, default=2)
    args = parser.parse_args(argv)
    work = [
        (cfg.strip(), ctl.strip(), args.duration_s)
        for cfg in args.configs.split(",")
        for ctl in args.controllers.split(",")
    ]
    if args.jobs <= 1:
        results = [_soak_args(w) for w in work]
    else:
        with ProcessPoolExecutor(args.jobs) as pool:
            results = list(pool.map(_soak_args, work))
    sys.stdout.write(format_table(results))
    return 1 if any(r.false_trips for r in results) else 0


if __name__ == "__main__":
    raise SystemExit(main())
