"""Benchmark: resident memory and garbage-collection pauses of ``exohil run`` (numbers, not tests).

Runs ``exohil run`` (``config/emulated.yaml`` by default, with its default telemetry: the
``.rrd`` recording and the CAN log) for ``--minutes`` in a child process, reads the resident
memory (``VmRSS`` in ``/proc/<pid>/status``) of the daemon and of its telemetry process every
``--sample-s`` seconds, and prints both each minute and, at the end, the slope of a
least-squares line through the samples after the first minute (MB/min) and the growth over
that span (MB). The child installs a
``gc.callbacks`` hook before the daemon starts, so the benchmark also prints how many
collections ran per generation and the longest pause each generation caused (ms), whoever
triggered it (the automatic collector or the daemon's own policy), apart for start-up (before
``ControlLoop.run``) and for the loop's run.

``--tolerant`` runs the config with ``safety.tracking_error_rad: 0.5``: on a saturated machine
missed ticks can make the arm lag its reference long enough for the tracking-lost fault, which
ends the run; memory is what this benchmark measures.

Timing and memory on shared machines are noisy: compare runs made one after the other.

Usage: python tools/bench_memory.py [--minutes 5] [--config config/emulated.yaml]
       [--tolerant] [-- extra exohil run arguments such as --rerun serve]
"""

import argparse
import gc
import json
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any


def _rss_mb(pid: int) -> float | None:
    """Resident memory of ``pid``, MB (None once it has gone)."""
    try:
        text = Path(f"/proc/{pid}/status").read_text()
    except OSError:
        return None
    for line in text.splitlines():
        if line.startswith("VmRSS:"):
            return int(line.split()[1]) / 1024.0
    return None


def _telemetry_pid(pid: int) -> int | None:
    """The telemetry process among ``pid``'s children (None: none, or telemetry is off)."""
    try:
        for task in Path(f"/proc/{pid}/task").iterdir():
            for child in (task / "children").read_text().split():
                if b"exohil.telemetry.process" in Path(f"/proc/{child}/cmdline").read_bytes():
                    return int(child)
    except OSError:
        return None
    return None


def _slope_mb_per_min(samples: list[tuple[float, float]]) -> float:
    """Least-squares slope of (s, MB) samples, MB/min."""
    n = len(samples)
    if n < 2:
        return 0.0
    mean_t = sum(t for t, _ in samples) / n
    mean_m = sum(m for _, m in samples) / n
    num = sum((t - mean_t) * (m - mean_m) for t, m in samples)
    den = sum((t - mean_t) ** 2 for t, _ in samples)
    return 60.0 * num / den if den > 0 else 0.0


def child(argv: list[str], gc_json: Path) -> int:
    """Run ``exohil <argv>`` in this process with a ``gc.callbacks`` pause recorder that
    tells the collections before the control loop runs (start-up) from those while it runs."""
    from exohil.cli import main as exohil_main  # noqa: PLC0415  (after the hook is set)
    from exohil.daemon.loop import ControlLoop  # noqa: PLC0415

    started: list[float] = [0.0]
    phase = ["start-up"]
    pauses: dict[str, dict[int, list[float]]] = {
        p: {0: [], 1: [], 2: []} for p in ("start-up", "loop", "after")
    }

    def hook(stage: str, info: dict[str, Any]) -> None:
        if stage == "start":
            started[0] = time.perf_counter()
        else:
            pause_ms = (time.perf_counter() - started[0]) * 1e3
            pauses[phase[0]][int(info["generation"])].append(pause_ms)

    run = ControlLoop.run

    def timed_run(self: ControlLoop, max_ticks: int | None = None) -> Any:
        phase[0] = "loop"
        try:
            return run(self, max_ticks)
        finally:
            phase[0] = "after"

    ControlLoop.run = timed_run  # type: ignore[method-assign]
    gc.callbacks.append(hook)
    try:
        return exohil_main(argv)
    finally:
        gc.callbacks.remove(hook)
        summary = {
            p: {
                str(g): {"count": len(v), "max_ms": max(v, default=0.0), "total_ms": sum(v)}
                for g, v in gens.items()
            }
            for p, gens in pauses.items()
        }
        gc_json.write_text(json.dumps(summary))


def main() -> int:
    """Run the daemon in a child process and print its memory and GC pauses."""
    if sys.argv[1:2] == ["--child"]:  # the child: everything after its path is exohil's
        return child(sys.argv[3:], Path(sys.argv[2]))
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--minutes", type=float, default=5.0)
    parser.add_argument("--config", type=Path, default=Path("config/emulated.yaml"))
    parser.add_argument("--sample-s", type=float, default=5.0)
    parser.add_argument("--tolerant", action="store_true", help="tracking_error_rad: 0.5")
    parser.add_argument("--out", type=Path, default=None, help="runs folder (default: a temp dir)")
    args, extra = parser.parse_known_args()
    extra = [a for a in extra if a != "--"]
    out = sys.stdout.write
    seconds = args.minutes * 60.0
    with tempfile.TemporaryDirectory() as tmp:
        runs = args.out or Path(tmp) / "runs"
        gc_json = Path(tmp) / "gc.json"
        config = args.config
        if args.tolerant:
            config = Path(tmp) / "tolerant.yaml"
            config.write_text(
                f"extends: {json.dumps(str(args.config.resolve()))}\n"
                "safety:\n  tracking_error_rad: 0.5\n"
            )
        cmd = [
            sys.executable,
            __file__,
            "--child",
            str(gc_json),
            "run",
            "--config",
            str(config),
            "--duration",
            f"{seconds:g}",
            "--out",
            str(runs),
            *extra,
        ]
        tolerant = " (safety.tracking_error_rad: 0.5)" if args.tolerant else ""
        out(
            f"exohil run --config {args.config}{tolerant} --duration {seconds:g} "
            f"{' '.join(extra)}\n"
        )
        proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
        t0 = time.monotonic()
        samples: list[tuple[float, float]] = []
        child_samples: list[tuple[float, float]] = []
        next_minute = 60.0
        while proc.poll() is None:
            time.sleep(args.sample_s)
            t = time.monotonic() - t0
            rss = _rss_mb(proc.pid)
            if rss is None or proc.poll() is not None:
                break
            samples.append((t, rss))
            telemetry = _telemetry_pid(proc.pid)
            child_rss = _rss_mb(telemetry) if telemetry is not None else None
            if child_rss is not None:
                child_samples.append((t, child_rss))
            if t >= next_minute:
                also = "" if child_rss is None else f", telemetry process {child_rss:8.1f} MB"
                out(f"  {t / 60.0:5.1f} min  resident {rss:8.1f} MB{also}\n")
                sys.stdout.flush()
                next_minute += 60.0
        output, _ = proc.communicate()
        lines = output.splitlines()
        out("".join(f"  | {line}\n" for line in lines if " INFO " not in line))
        for name, series in (("daemon", samples), ("telemetry process", child_samples)):
            after = [(t, m) for t, m in series if t >= 60.0]
            if after:
                growth = after[-1][1] - after[0][1]
                out(
                    f"{name} resident after the first minute: {after[0][1]:.1f} -> "
                    f"{after[-1][1]:.1f} MB, growth {growth:+.1f} MB over "
                    f"{(after[-1][0] - after[0][0]) / 60.0:.1f} min, "
                    f"slope {_slope_mb_per_min(after):+.2f} MB/min\n"
                )
        if gc_json.exists():
            pauses = json.loads(gc_json.read_text())
            for phase in ("start-up", "loop"):
                for g in ("0", "1", "2"):
                    p = pauses[phase][g]
                    out(
                        f"gc {phase:8s} generation {g}: {p['count']:5d} collections, worst "
                        f"pause {p['max_ms']:7.2f} ms, total {p['total_ms']:8.1f} ms\n"
                    )
        out(f"exit code {proc.returncode}\n")
        return 0


if __name__ == "__main__":
    sys.exit(main())
