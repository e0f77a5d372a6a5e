"""Telemetry's cost to the 1 kHz loop: the same real-time run with every signal streaming, and off.

    python tools/bench_telemetry.py                      # 30 s each, recording + CAN log + table
    python tools/bench_telemetry.py --duration 60 --rerun serve
    python tools/bench_telemetry.py --no-table           # the per-tick table's share

Runs the daemon against its in-process emulator (``config/emulated.yaml``) in real time, first
with telemetry as ``exohil run`` attaches it (``recording.rrd``, ``can.log``, tick index, and
any ``--rerun`` sinks), then without, and prints the telemetry hook's cost on the loop thread
(median, p99; target ≤ 50 µs median) and the loop's compute time and lateness for both.
The same measurement is :func:`exohil.telemetry.bench.measure`.
"""

import argparse
import statistics
import sys
from collections.abc import Sequence
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))

from exohil.telemetry.analytics import disable_rerun_analytics  # noqa: E402
from exohil.telemetry.bench import EMULATED, measure  # noqa: E402
from exohil.telemetry.sinks import add_rerun_argument  # noqa: E402

TARGET_US = 50.0


def main(argv: Sequence[str] | None = None) -> int:
    """Command line of the benchmark; 1 if the median on-tick cost misses the target."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--duration", type=float, default=30.0, metavar="S", help="per run")
    parser.add_argument("--config", type=Path, default=EMULATED)
    parser.add_argument("--no-table", action="store_true", help="without the per-tick table")
    add_rerun_argument(parser, "the benchmarked run")
    args = parser.parse_args(argv)
    disable_rerun_analytics()
    on = measure(args.duration, True, args.config, args.rerun, table=not args.no_table)
    off = measure(args.duration, False, args.config)
    for line in (*on.lines(), *off.lines()):
        sys.stdout.write(line + "\n")
    median = statistics.median(on.hook_us)
    verdict = "meets" if median <= TARGET_US else "MISSES"
    sys.stdout.write(f"on-tick median {median:.1f} µs {verdict} the {TARGET_US:g} µs target\n")
    return 0 if median <= TARGET_US else 1


if __name__ == "__main__":
    sys.exit(main())
