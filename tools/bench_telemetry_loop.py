"""Microbenchmark: what the default telemetry costs the control loop per tick (µs, instructions).

The path timed is exactly what ``tools/bench_loop.py`` reports as "telemetry on the loop
µs/tick" for the default telemetry (``recording.rrd`` and ``can.log``; ``--rerun serve`` adds
nothing on the loop's side): :meth:`Telemetry.on_tick` (the tick record packed into the tick
ring, the frame ring published) plus the bus tap's call for each frame of the tick
(:attr:`Telemetry.tap`: the frame packed into the frame ring). No telemetry process is
started (the loop's side does not wait for it; its once-a-second ``waitpid`` is left out).

Setup: ``config/emulated.yaml``'s daemon and in-process emulator on a private virtual
channel and a simulated clock (deterministic) run until the core is armed and 200 ticks
beyond, with the bus tapped and telemetry attached; the last tick's loop state and its frames
(two commands sent, two replies received) are kept. Then the tick is replayed ``--ticks``
times: the tap for each of the tick's frames, then ``on_tick``. An armed tick is the dearest
one (a record with reference, controller output and estimates).

Output, two ways to read it:

* ``µs/tick``: the median over ``--repeats`` passes of ``--ticks`` ticks each, minus the same
  loop with nothing in it, in this thread's CPU time (``time.thread_time``: time the process
  was preempted is left out, but a loaded machine still slows it through shared caches and
  clock speed): compare before and after in the same session.
* ``--callgrind``: the script runs itself twice (at once) under ``valgrind --tool=callgrind``,
  a short and a long pass of one repeat each with the hash seed fixed, and prints the
  difference of the instructions executed ("Collected") divided by the difference of ticks:
  instructions per tick, start-up excluded, the same on a loaded and an idle machine. At roughly one
  instruction per cycle on this machine's Python, instructions / clock rate approximate the
  time on an unloaded core.

Usage: python tools/bench_telemetry_loop.py [--ticks 20000] [--repeats 7] [--callgrind]
"""

import argparse
import dataclasses
import os
import re
import statistics
import subprocess
import sys
import tempfile
import time
import uuid
from pathlib import Path

import can

from exohil.app import Daemon, build_daemon
from exohil.config import load_config
from exohil.daemon.loop import ControlLoop
from exohil.lockstep import SimulatedClock
from exohil.modes import Mode
from exohil.telemetry.canlog import TappedBus
from exohil.telemetry.pipeline import Telemetry

REPO = Path(__file__).resolve().parents[1]
ARMED_TICKS = 200


def _armed_daemon() -> tuple[Daemon, Telemetry, list[tuple[float, can.Message, bool]]]:
    """The daemon after its first ARMED_TICKS armed ticks with telemetry attached (no
    telemetry process), and the last tick's frames as the tap saw them."""
    config = REPO / "config" / "emulated.yaml"
    cfg = load_config(config)
    cfg = dataclasses.replace(
        cfg,
        bus=dataclasses.replace(cfg.bus, interface="virtual", channel=f"bench-{uuid.uuid4().hex}"),
        daemon=dataclasses.replace(cfg.daemon, control_socket=None, auto_arm=True),
    )
    clock = SimulatedClock()
    daemon = build_daemon(cfg, config.parent, None, clock, clock.wait)
    telemetry = Telemetry(daemon.core, cfg.daemon.rate_hz, clock)
    tap = telemetry.tap
    assert tap is not None
    tick_frames: list[tuple[float, can.Message, bool]] = []

    def capture(t_s: float, msg: can.Message, rx: bool) -> None:
        tick_frames.append((t_s, msg, rx))
        tap(t_s, msg, rx)

    transport = daemon.loop.transport
    transport.bus = TappedBus(transport.bus, capture, clock)
    armed = [0]
    kept: list[tuple[float, can.Message, bool]] = []

    def on_tick(loop: ControlLoop) -> None:
        telemetry.on_tick(loop)
        kept[:] = tick_frames
        tick_frames.clear()
        if loop.core.mode is Mode.ARMED:
            armed[0] += 1
            if armed[0] >= ARMED_TICKS:
                loop.stop.set()

    daemon.loop.on_tick = on_tick
    daemon.start_drives()
    daemon.loop.run(max_ticks=20_000)
    daemon.close()
    if armed[0] < ARMED_TICKS:
        raise RuntimeError("the daemon did not arm")
    return daemon, telemetry, kept


def _pass(
    telemetry: Telemetry, loop: ControlLoop, frames: list[tuple[float, can.Message, bool]], n: int
) -> float:
    """Seconds for ``n`` ticks of the loop-side path."""
    on_tick = telemetry.on_tick
    tap = telemetry.tap
    assert tap is not None
    cpu = time.thread_time
    started = cpu()
    for _ in range(n):
        for t_s, msg, rx in frames:
            tap(t_s, msg, rx)
        on_tick(loop)
    return cpu() - started


def _empty(frames: list[tuple[float, can.Message, bool]], n: int) -> float:
    """Seconds for the same loop with nothing in it."""

    def nothing(*args: object) -> None:
        pass

    cpu = time.thread_time
    started = cpu()
    for _ in range(n):
        for t_s, msg, rx in frames:
            nothing(t_s, msg, rx)
        nothing(None)
    return cpu() - started


def measure(ticks: int, repeats: int, empty_loop: bool = True) -> dict[str, float]:
    """Median µs per tick over ``repeats`` passes (net of the empty loop, unless
    ``empty_loop`` is False), and the frames per tick."""
    daemon, telemetry, frames = _armed_daemon()
    try:
        loop = daemon.loop
        _pass(telemetry, loop, frames, min(ticks, 2000))  # warm the specialising interpreter
        gross = [_pass(telemetry, loop, frames, ticks) for _ in range(repeats)]
        empty = [_empty(frames, ticks) if empty_loop else 0.0 for _ in range(repeats)]
    finally:
        telemetry.stop()
    per = 1e6 / ticks
    return {
        "us_per_tick": (statistics.median(gross) - statistics.median(empty)) * per,
        "gross_us": statistics.median(gross) * per,
        "min_us": (min(gross) - min(empty)) * per,
        "max_us": (max(gross) - statistics.median(empty)) * per,
        "empty_us": statistics.median(empty) * per,
        "frames_per_tick": len(frames),
    }


def _valgrind(ticks: int, work: Path) -> "subprocess.Popen[str]":
    """This script with ``ticks`` ticks under callgrind (hash seed fixed: the same dict
    layouts, hence the same instructions, in every run)."""
    out = work / f"callgrind.{ticks}"
    cmd = ["valgrind", "--tool=callgrind", f"--callgrind-out-file={out}", sys.executable]
    cmd += [__file__, "--ticks", str(ticks), "--repeats", "1", "--no-empty-loop"]
    env = {**os.environ, "PYTHONHASHSEED": "0"}
    return subprocess.Popen(
        cmd, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True, env=env
    )


def _collected(run: "subprocess.Popen[str]") -> int:
    """The instructions valgrind counted for a run of :func:`_valgrind`."""
    _, err = run.communicate()
    found = re.search(r"Collected : (\d+)", err)
    if run.returncode != 0 or found is None:
        raise RuntimeError(f"no instruction count in valgrind's output:\n{err}")
    return int(found.group(1))


def main() -> int:
    """Print µs per tick, or (``--callgrind``) instructions per tick."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--ticks", type=int, default=20_000)
    parser.add_argument("--repeats", type=int, default=7)
    parser.add_argument("--callgrind", action="store_true", help="instructions per tick")
    parser.add_argument("--no-empty-loop", action="store_true", help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.callgrind:
        short, long = 2000, 2000 + args.ticks
        with tempfile.TemporaryDirectory() as work:
            runs = [_valgrind(ticks, Path(work)) for ticks in (short, long)]  # two at once
            low, high = (_collected(run) for run in runs)
        per = (high - low) / (long - short)  # the same warm-up pass in both runs
        sys.stdout.write(
            f"loop-side telemetry: {per:.0f} instructions/tick (callgrind; {long - short} "
            "ticks' difference, the replay loop's own few included)\n"
        )
        return 0
    result = measure(args.ticks, args.repeats, not args.no_empty_loop)
    sys.stdout.write(
        f"loop-side telemetry: {result['us_per_tick']:.2f} µs/tick median of {args.repeats} "
        f"passes of {args.ticks} ticks ({result['frames_per_tick']} frames per tick; range "
        f"{result['min_us']:.2f}-{result['max_us']:.2f}; empty loop "
        f"{result['empty_us']:.2f} µs subtracted)\n"
    )
    return 0


if __name__ == "__main__":
    sys.exit(main())
