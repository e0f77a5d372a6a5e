"""Benchmark: the daemon's 1 kHz loop against a bare sleep-to-deadline loop (numbers, not tests).

Runs, in one process and one after the other:

1. a bare loop that only sleeps to absolute deadlines at the same rate, with the same sleep
   function and clock as the daemon — the floor this machine gives a Python loop;
2. the daemon with the in-process emulator (``config/emulated.yaml`` by default) for the same
   time, armed and tracking.

Prints both lateness distributions (median, p99, p99.9, max), the ratio of the daemon's p99 to
the bare loop's, the daemon's tick compute time (transport + codecs + controller + supervisor,
without the sleep and without the emulator, which is reported apart), overruns and missed
ticks. Targets: compute ≤ 100 µs median; daemon p99 lateness within 1.5× the bare loop's.
Timing on shared machines is noisy: compare the two within one run.

3. where the compute goes: the same daemon in lockstep (simulated clock, no sleep, so caches
   stay warm), timing the transport's send and drain and the core's tick separately.

Usage: python tools/bench_loop.py [--seconds 30] [--config config/emulated.yaml]
"""

import argparse
import gc
import statistics
import sys
import threading
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

from exohil.app import build_daemon
from exohil.config import ExohilConfig, load_config
from exohil.daemon.loop import sleep_until
from exohil.histogram import LogHistogram


def _pcts(data: LogHistogram) -> str:
    return (
        f"median {data.median():7.1f}  p99 {data.percentile(0.99):7.1f}  "
        f"p99.9 {data.percentile(0.999):7.1f}  max {data.maximum:7.1f} µs"
    )


def bare_loop(seconds: float, rate_hz: float) -> LogHistogram:
    """Lateness (µs) of a loop that only sleeps to absolute deadlines (the daemon's
    histogram)."""
    period = 1.0 / rate_hz
    stop = threading.Event()
    clock = time.monotonic
    t0 = clock() + period
    lateness = LogHistogram()
    for k in range(round(seconds * rate_hz)):
        deadline = t0 + k * period
        sleep_until(deadline, clock, stop)
        lateness.add((clock() - deadline) * 1e6)
    return lateness


def breakdown(cfg: ExohilConfig, config_dir: Path, ticks: int) -> dict[str, list[float]]:
    """µs per tick of send, drain and core tick, in lockstep (no sleep: warm caches)."""
    now = [0.0]

    def wait(deadline: float, clock: object, stop: object) -> None:
        now[0] = deadline

    daemon = build_daemon(cfg, config_dir, None, lambda: now[0], wait)
    times: dict[str, list[float]] = {"send": [], "drain": [], "core tick": []}

    def timed(fn: Callable[..., Any], into: list[float]) -> Callable[..., Any]:
        def call(*args: Any) -> Any:
            start = time.perf_counter()
            result = fn(*args)
            into.append((time.perf_counter() - start) * 1e6)
            return result

        return call

    transport, core = daemon.loop.transport, daemon.core
    transport.send_batch = timed(transport.send_batch, times["send"])  # type: ignore[method-assign]
    transport.drain = timed(transport.drain, times["drain"])  # type: ignore[method-assign]
    core.tick = timed(core.tick, times["core tick"])  # type: ignore[method-assign]
    daemon.start_drives()
    try:
        daemon.loop.run(max_ticks=ticks)
    finally:
        daemon.close()
    return {name: data[len(data) // 10 :] for name, data in times.items()}  # after start-up


def main() -> int:
    """Run both loops and print the comparison."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seconds", type=float, default=30.0)
    parser.add_argument("--config", type=Path, default=Path("config/emulated.yaml"))
    parser.add_argument("--breakdown-ticks", type=int, default=5000)
    args = parser.parse_args()
    cfg = load_config(args.config)
    rate = cfg.daemon.rate_hz
    out = sys.stdout.write

    bare = bare_loop(args.seconds, rate)
    gc.collect()
    daemon = build_daemon(cfg, args.config.parent, args.seconds)
    daemon.start_drives()
    try:
        stats = daemon.loop.run()
    finally:
        daemon.close()
    core = daemon.core
    lateness = stats.lateness_us

    out(f"config {args.config}, {rate:g} Hz, {args.seconds:g} s each\n")
    out(f"bare loop lateness   {_pcts(bare)}  ({bare.count} ticks)\n")
    out(f"daemon loop lateness {_pcts(lateness)}  ({stats.ticks} ticks)\n")
    bare_p99 = bare.percentile(0.99)
    daemon_p99 = lateness.percentile(0.99)
    out(f"p99 lateness ratio daemon / bare = {daemon_p99 / bare_p99:.2f} (target <= 1.5)\n")
    out(f"daemon tick compute  {_pcts(stats.compute_us)}  (target median <= 100 µs)\n")
    if stats.emulator_us.count:
        out(f"in-process emulator  {_pcts(stats.emulator_us)}  (not part of the compute)\n")
    out(f"overruns {stats.overruns}, missed ticks {stats.missed_ticks}\n")
    faults = ", ".join(f"{f.kind.value} at tick {f.tick}" for f in core.faults) or "none"
    out(f"final mode {core.mode.value}; faults: {faults}\n")
    parts = breakdown(cfg, args.config.parent, args.breakdown_ticks)
    out(f"where the compute goes, lockstep ({args.breakdown_ticks} ticks, warm caches), median:\n")
    for name, data in parts.items():
        out(f"  {name:10s} {statistics.median(data):7.1f} µs\n")
    total = sum(statistics.median(data) for data in parts.values())
    out(f"  sum        {total:7.1f} µs (the real-time compute above includes cold caches)\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
