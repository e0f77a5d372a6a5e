"""Benchmark: ``exohil run`` as an operator runs it, against a bare loop, interleaved (numbers).

Each measurement is a separate process, ``--seconds`` long, at 1 kHz and at 2 kHz:

* ``bare`` — a loop that only sleeps to absolute deadlines at the same rate with the daemon's
  own sleep function and clock (the floor this machine gives a Python loop);
* ``no-telemetry`` — ``exohil run --no-telemetry``;
* ``default`` — ``exohil run`` with its default telemetry (``recording.rrd`` and ``can.log``);
* ``serve`` — ``exohil run --rerun serve`` (the live web viewer as well);
* ``spin`` — the default with ``daemon.spin: always`` (sleep to 200 µs before each deadline, then
  spin), and ``bare-spin`` the bare loop waiting the same way.

Each process's CPU time (user + system, ``os.times``) over its wall time is printed as its
share of one core (the daemon's own process: not its telemetry process).

The daemon runs ``config/emulated.yaml`` (the in-process emulator; at 2 kHz with
``daemon.rate_hz`` and ``emulator.physics_rate_hz`` 2000, ``--tolerant``: tracking-error
limit 0.5 rad, so that a starved loop does not end the run), with no control socket. Missed
ticks and lateness percentiles are the daemon's own loop line (``summary.json``); command gaps
(the time between two consecutive command batches, what the drives' watchdog sees) are
timed in the daemon's process by a wrapper around ``Transport.send_batch``; the bare loop
counts missed periods and gaps between its wake-ups the same way. With telemetry on, the
wrapper also times the loop-side telemetry per tick (``Telemetry.on_tick`` plus the bus
tap's calls during the tick).

Variants run interleaved in rounds (``--rounds``), so that a machine whose speed drifts
affects them alike; every daemon variant is compared with the bare loop of the same round
(``p99 / missed vs bare``). ``--baseline DIR`` also runs every daemon variant from another
checkout of exohil (``PYTHONPATH=DIR``, e.g. main), as "before".

Usage: python tools/bench_loop.py [--seconds 20] [--rounds 3] [--rates 1000,2000]
       [--variants bare,no-telemetry,default,serve] [--baseline /tmp/exohil-main]
"""

import argparse
import itertools
import json
import os
import shutil
import statistics
import subprocess
import sys
import tempfile
import threading
import time
from array import array
from pathlib import Path
from typing import Any

from exohil.histogram import LogHistogram
from exohil.telemetry.viewer import free_port

REPO = Path(__file__).resolve().parents[1]
VARIANTS = ("bare", "bare-spin", "no-telemetry", "default", "serve", "spin")
#: Variants this tree has and an older checkout may not (``daemon.spin``).
NEW = ("spin",)
GAPS_MS = (2.0, 5.0, 20.0)


def _gaps(times: "array[float]", period_s: float) -> dict[str, Any]:
    """Counts of intervals between consecutive times longer than each of GAPS_MS, the
    longest, and the count of periods they skipped."""
    counts = dict.fromkeys(GAPS_MS, 0)
    longest = 0.0
    for a, b in itertools.pairwise(times):
        gap = b - a
        longest = max(longest, gap)
        for limit in GAPS_MS:
            if gap > limit * 1e-3:
                counts[limit] += 1
    return {"gaps": [counts[g] for g in GAPS_MS], "gap_max_ms": longest * 1e3}


def _cpu_share(started_s: float) -> float:
    """This process's CPU time since it started, as a share of one core over ``started_s``."""
    times = os.times()
    return (times.user + times.system) / max(time.monotonic() - started_s, 1e-9)


def child_bare(seconds: float, rate_hz: float, result: Path, spin: bool) -> int:
    """The bare loop: sleep to each deadline (``spin``: sleep, then spin the last 200 µs, as
    ``daemon.spin: always``), count missed periods as the daemon does."""
    from exohil.daemon.loop import sleep_until, spin_waiter  # noqa: PLC0415

    wait = spin_waiter(200e-6) if spin else sleep_until
    started = time.monotonic()
    period = 1.0 / rate_hz
    stop = threading.Event()
    clock = time.monotonic
    lateness = LogHistogram()
    woke: array[float] = array("d")
    t0 = clock() + period
    k = missed = ticks = 0
    end = t0 + seconds
    while True:
        deadline = t0 + k * period
        if deadline >= end:
            break
        wait(deadline, clock, stop)
        now = clock()
        late = now - deadline
        skipped = int(late / period) if late >= period else 0
        missed += skipped
        k += skipped + 1
        ticks += 1
        lateness.add(late * 1e6)
        woke.append(now)
    result.write_text(
        json.dumps(
            {
                "ticks": ticks,
                "missed": missed,
                "p99_us": lateness.percentile(0.99),
                "median_us": lateness.median(),
                "max_us": lateness.maximum,
                "cpu_share": _cpu_share(started),
                **_gaps(woke, period),
            }
        )
    )
    return 0


def child_daemon(argv: list[str], result: Path, period_s: float) -> int:
    """``exohil <argv>`` in this process, its command sends and loop-side telemetry timed."""
    from exohil.cli import main as exohil_main  # noqa: PLC0415
    from exohil.transport import Transport  # noqa: PLC0415

    started = time.monotonic()
    sent: array[float] = array("d")
    clock = time.monotonic
    send_batch = Transport.send_batch

    def timed_send(self: Transport, frames: Any) -> Any:
        sent.append(clock())
        return send_batch(self, frames)

    Transport.send_batch = timed_send  # type: ignore[method-assign]
    hook = LogHistogram(low=0.01)
    in_tick = [0.0]
    perf = time.perf_counter

    def timed(fn: Any) -> Any:
        def tap(*args: Any) -> None:
            started = perf()
            fn(*args)
            in_tick[0] += perf() - started

        return tap

    try:  # a layout module: the bus tap is made by frame_tap (or is write_frame, bound by
        # the pipeline at import): wrapped before the pipeline imports it
        from exohil.telemetry import layout  # noqa: PLC0415

        if hasattr(layout, "frame_tap"):
            make_tap = layout.frame_tap
            layout.frame_tap = lambda ring: timed(make_tap(ring))
        else:
            layout.write_frame = timed(layout.write_frame)  # type: ignore[attr-defined]
    except ImportError:  # an older tree: the tap is Telemetry.tap
        layout = None  # type: ignore[assignment]
    from exohil.telemetry.pipeline import Telemetry  # noqa: PLC0415

    if layout is None:
        Telemetry.tap = timed(Telemetry.tap)
    on_tick = Telemetry.on_tick

    def timed_tick(self: Any, loop: Any) -> None:
        started = perf()
        on_tick(self, loop)
        hook.add((perf() - started + in_tick[0]) * 1e6)
        in_tick[0] = 0.0

    Telemetry.on_tick = timed_tick  # type: ignore[method-assign]
    code = exohil_main(argv)
    data: dict[str, Any] = {"exit": code, "cpu_share": _cpu_share(started), **_gaps(sent, period_s)}
    if hook.count:
        data["hook_us"] = {
            "median": hook.median(),
            "p99": hook.percentile(0.99),
            "max": hook.maximum,
            "count": hook.count,
        }
    result.write_text(json.dumps(data))
    return 0


def _config(tmp: Path, rate_hz: float, spin: bool) -> Path:
    path = tmp / f"bench_{rate_hz:g}{'_spin' if spin else ''}.yaml"
    path.write_text(
        f"extends: {json.dumps(str(REPO / 'config' / 'emulated.yaml'))}\n"
        f"daemon:\n  rate_hz: {rate_hz:g}\n  control_socket: null\n"
        + ("  spin: always\n" if spin else "")
        + f"emulator:\n  physics_rate_hz: {rate_hz:g}\n"
        "safety:\n  tracking_error_rad: 0.5\n"
    )
    return path


def _measure(
    variant: str,
    rate_hz: float,
    seconds: float,
    tmp: Path,
    pythonpath: Path | None,
) -> dict[str, Any]:
    result = tmp / "result.json"
    result.unlink(missing_ok=True)
    env = dict(os.environ)
    if pythonpath is not None:
        env["PYTHONPATH"] = str(pythonpath)
    if variant.startswith("bare"):
        spin = "spin" if variant == "bare-spin" else "sleep"
        cmd = [sys.executable, __file__, "--child-bare", str(result), f"{seconds}", f"{rate_hz}"]
        cmd.append(spin)
    else:
        runs = tmp / "runs"
        serve = f"serve={free_port()}:{free_port()}"  # ports no earlier run still holds
        extra = {
            "no-telemetry": ["--no-telemetry"],
            "default": [],
            "serve": ["--rerun", serve],
            "spin": [],
        }
        config = _config(tmp, rate_hz, spin=variant == "spin")
        argv = ["run", "--config", str(config), "--duration", f"{seconds:g}"]
        argv += ["--out", str(runs), *extra[variant]]
        cmd = [sys.executable, __file__, "--child-daemon", str(result), f"{1 / rate_hz}", *argv]
    process = subprocess.Popen(
        cmd, env=env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, cwd=tmp
    )
    output = ""
    # a run that does not end (a hung daemon) is killed, so the rounds go on
    watchdog = threading.Timer(seconds + 180.0, process.kill)
    watchdog.start()
    assert process.stdout is not None
    for line in process.stdout:  # a served viewer lingers after the run: Ctrl-C ends it
        output += line
        if "Ctrl-C" in line:
            time.sleep(1.0)  # the handler goes in just after that line is printed
            process.send_signal(2)
    watchdog.cancel()
    process.wait()
    runs = tmp / "runs"
    folders = sorted(runs.iterdir()) if runs.exists() else []
    daemon = not variant.startswith("bare")
    if not result.exists() or (daemon and not (folders[-1] / "summary.json").exists()):
        raise RuntimeError(f"{variant} at {rate_hz:g} Hz failed:\n{output}")
    data: dict[str, Any] = json.loads(result.read_text())
    if daemon:
        folder = folders[-1]
        summary = json.loads((folder / "summary.json").read_text())
        loop = summary["loop"]
        data.update(
            ticks=loop["ticks"],
            missed=loop["missed_ticks"],
            p99_us=loop["lateness_us_p99"],
            median_us=loop["lateness_us_median"],
            max_us=loop["lateness_us_max"],
            faults=[f["kind"] for f in summary["faults"]],
            dropped=(summary.get("telemetry") or {}).get("samples_dropped"),
        )
        for old in (tmp / "runs").iterdir():
            shutil.rmtree(old)
    return data


def _row(label: str, results: list[dict[str, Any]], bares: list[dict[str, Any]]) -> str:
    missed = [r["missed"] for r in results]
    expected = [r["ticks"] + r["missed"] for r in results]
    p99 = [r["p99_us"] for r in results]
    gaps = [r["gaps"] for r in results]
    ratio_p99 = [r["p99_us"] / max(b["p99_us"], 1e-9) for r, b in zip(results, bares, strict=True)]
    ratio_missed = [r["missed"] / max(b["missed"], 1) for r, b in zip(results, bares, strict=True)]
    per = statistics.median(e for e in expected)
    gap_text = " / ".join(str(int(statistics.median(g[i] for g in gaps))) for i in range(3))
    hook = [r["hook_us"] for r in results if "hook_us" in r]
    hook_text = (
        f"{statistics.median(h['median'] for h in hook):.1f} / "
        f"{statistics.median(h['p99'] for h in hook):.1f}"
        if hook
        else "–"
    )
    faults = sorted({f for r in results for f in r.get("faults", [])})
    cpu = statistics.median(r["cpu_share"] for r in results)
    dropped = [int(r["dropped"]) for r in results if r.get("dropped") is not None]
    return (
        f"| {label} | {statistics.median(missed):.0f} ({min(missed)}-{max(missed)}) / "
        f"{per:.0f} | {statistics.median(p99):.0f} µs ({min(p99):.0f}-{max(p99):.0f}) | "
        f"{gap_text} (max {max(r['gap_max_ms'] for r in results):.1f} ms) | "
        f"{statistics.median(ratio_p99):.2f} / {statistics.median(ratio_missed):.2f} | "
        f"{hook_text} | {sum(dropped) if dropped else '–'} | {100 * cpu:.0f} % | "
        f"{', '.join(faults) or '–'} |"
    )


def main() -> int:
    """Run the rounds and print the table."""
    if sys.argv[1:2] == ["--child-bare"]:
        spin = sys.argv[5] == "spin"
        return child_bare(float(sys.argv[3]), float(sys.argv[4]), Path(sys.argv[2]), spin)
    if sys.argv[1:2] == ["--child-daemon"]:
        return child_daemon(sys.argv[4:], Path(sys.argv[2]), float(sys.argv[3]))
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seconds", type=float, default=20.0)
    parser.add_argument("--rounds", type=int, default=3)
    parser.add_argument("--rates", default="1000,2000")
    parser.add_argument("--variants", default=",".join(VARIANTS))
    parser.add_argument("--baseline", type=Path, default=None, help="a checkout to run as before")
    args = parser.parse_args()
    rates = [float(r) for r in args.rates.split(",")]
    variants = args.variants.split(",")
    versions: list[tuple[str, Path | None]] = [("after", None)]
    if args.baseline is not None:
        versions.insert(0, ("before", args.baseline.resolve()))
    out = sys.stdout.write
    results: dict[tuple[float, str, str], list[dict[str, Any]]] = {}
    with tempfile.TemporaryDirectory() as tmp_name:
        tmp = Path(tmp_name)
        for round_ in range(args.rounds):
            for rate in rates:
                for version, path in versions:
                    for variant in variants:
                        bare = variant.startswith("bare")
                        if bare and version != versions[-1][0]:
                            continue  # one bare loop per round and rate serves both
                        if variant in NEW and version == "before":
                            continue
                        data = _measure(variant, rate, args.seconds, tmp, path)
                        key = (rate, "" if bare else version, variant)
                        results.setdefault(key, []).append(data)
                        out(
                            f"round {round_ + 1} {rate:g} Hz {version:6s} {variant:12s} "
                            f"missed {data['missed']:6d} p99 {data['p99_us']:7.0f} µs gaps "
                            f"{data['gaps']} max {data['gap_max_ms']:.1f} ms"
                            + (f" hook {data['hook_us']}" if "hook_us" in data else "")
                            + (f" faults {data['faults']}" if data.get("faults") else "")
                            + "\n"
                        )
                        sys.stdout.flush()
    out(
        f"\n{args.rounds} rounds of {args.seconds:g} s, interleaved; medians (range) over the "
        "rounds; ratios against the bare loop of the same round, then their median\n"
    )
    for rate in rates:
        bares = results.get((rate, "", "bare"), [])
        out(f"\n{rate:g} Hz\n\n")
        out(
            "| loop | missed ticks / expected | lateness p99 | command gaps > 2 / 5 / 20 ms "
            "| p99 / missed vs bare | telemetry on the loop µs/tick median / p99 "
            "| ticks dropped | CPU of the loop's process | faults |\n"
            "|---|---|---|---|---|---|---|---|---|\n"
        )
        if bares:
            out(_row("bare sleep-to-deadline loop", bares, bares) + "\n")
        spun = results.get((rate, "", "bare-spin"))
        if spun and bares:
            out(_row("bare loop, sleep then spin 200 µs", spun, bares) + "\n")
        for version, _ in versions:
            for variant in variants:
                found = results.get((rate, version, variant))
                if variant.startswith("bare") or not found:
                    continue
                label = f"{version}: daemon, {variant}"
                out(_row(label, found, bares if bares else found) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
