"""Benchmark: µs per call of the drive codecs' per-tick operations (numbers, not tests).

Each operation is timed call by call with ``perf_counter_ns`` over ``--calls`` calls (default
50 000, at least 20 000) after a warm-up; the median and p99 are printed, together with the
mean of a ``timeit`` run of the same number of calls (less timer overhead, no percentiles).
The timer's own cost is measured and printed, not subtracted.

With ``--baseline REV`` the same benchmark is also run on the ``drives`` package as of git
revision ``REV`` (extracted with ``git archive`` into a temporary directory, so the work tree is
untouched), each version in its own interpreter, alternating ``--rounds`` times; the table
shows, per operation, the best median (and its round's p99) of each version side by side.

Targets (2-core benchmark machine, median): MIT encode_torques (2 joints) ≤ 12 µs; MIT
collect_feedback (2 replies) ≤ 15 µs; MIT decode_request and encode_reply ≤ 4 µs each; CiA 402
encode_torques (2 RPDO1 + SYNC) ≤ 12 µs; CiA 402 collect_feedback (2 × TPDO1 + TPDO2) ≤ 25 µs.
The two "tick" rows are one daemon tick's codec work (encode, then fold the replies).

Usage: python tools/bench_codecs.py [--calls N] [--baseline REV [--rounds K]]
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import tarfile
import tempfile
import time
import timeit
from collections.abc import Callable
from pathlib import Path

import drives
from drives import cia402, mit
from drives.codec import JointFeedback, collect_feedback
from drives.frame import CanFrame

REPO = Path(__file__).resolve().parent.parent
MIN_CALLS = 20_000
WARMUP = 2_000

MIT_RANGES = mit.MitRanges(
    position_rad=mit.ValueRange(-12.5, 12.5),
    velocity_rad_s=mit.ValueRange(-50.0, 50.0),
    kp_nm_per_rad=mit.ValueRange(0.0, 500.0),
    kd_nm_s_per_rad=mit.ValueRange(0.0, 5.0),
    command_torque_nm=mit.ValueRange(-18.0, 18.0),
    reply_torque_nm=mit.ValueRange(-18.0, 18.0),
)
CIA402_SCALING = cia402.Cia402Scaling(
    rated_torque_nm=1.0, counts_per_rev=4096, gear_ratio=50.0, max_torque_permille=1000
)
TARGETS_US = {
    "mit encode_torques (2 joints)": 12.0,
    "mit collect_feedback (2 replies)": 15.0,
    "mit decode_request (command)": 4.0,
    "mit encode_reply (8 bytes)": 4.0,
    "cia402 encode_torques (2 RPDO1 + SYNC)": 12.0,
    "cia402 collect_feedback (2 x TPDO1+TPDO2)": 25.0,
}


def _out(text: str) -> None:
    sys.stdout.write(text + "\n")


def _operations() -> list[tuple[str, Callable[[], object]]]:
    """Build the codecs and the ``(name, zero-argument call)`` pairs to time."""
    mit_codec = mit.MitCodec([mit.MitDrive(1, MIT_RANGES), mit.MitDrive(2, MIT_RANGES)])
    cia_codec = cia402.Cia402Codec(
        [cia402.Cia402Drive(1, CIA402_SCALING), cia402.Cia402Drive(2, CIA402_SCALING)]
    )
    start = (JointFeedback(), JointFeedback())
    reply = mit.MitReply(1, 0.5, -1.25, 2.0, temperature_c=31.0, error=mit.MitError.NONE)
    replies = [
        mit_codec.encode_reply(reply).frame,
        mit_codec.encode_reply(
            mit.MitReply(2, -0.75, 0.5, -3.0, temperature_c=29.0, error=mit.MitError.NONE)
        ).frame,
    ]
    command = mit_codec.encode_command(0, mit.MitCommand(0.1, 0.2, 10.0, 0.5, 1.5)).frame
    feedback = JointFeedback(0.5, -1.25, 2.0, temperature_c=31.0, fresh=True)
    cia_feedback = JointFeedback(0.5, -1.25, 2.0, fresh=True)
    tpdos = [
        frame for joint in (0, 1) for frame in cia_codec.encode_feedback(joint, cia_feedback).frames
    ]
    rpdo = cia_codec.encode_torques((1.0, 2.0)).frames[0]
    torques = (1.0, 2.0)

    def mit_tick() -> object:
        return mit_codec.encode_torques(torques), collect_feedback(mit_codec, replies, start)

    def cia_tick() -> object:
        return cia_codec.encode_torques(torques), collect_feedback(cia_codec, tpdos, start)

    return [
        ("CanFrame(1, b'12345678')", lambda: CanFrame(1, b"12345678")),
        ("mit encode_torques (2 joints)", lambda: mit_codec.encode_torques(torques)),
        ("mit collect_feedback (2 replies)", lambda: collect_feedback(mit_codec, replies, start)),
        ("mit decode_feedback (1 reply)", lambda: mit_codec.decode_feedback(replies[0])),
        ("mit decode_request (command)", lambda: mit_codec.decode_request(command)),
        ("mit encode_reply (8 bytes)", lambda: mit_codec.encode_reply(reply)),
        ("mit decode_command (command)", lambda: mit_codec.decode_command(command)),
        ("mit encode_feedback (1 joint)", lambda: mit_codec.encode_feedback(0, feedback)),
        ("cia402 encode_torques (2 RPDO1 + SYNC)", lambda: cia_codec.encode_torques(torques)),
        (
            "cia402 collect_feedback (2 x TPDO1+TPDO2)",
            lambda: collect_feedback(cia_codec, tpdos, start),
        ),
        ("cia402 decode_tpdo1 (state + torque)", lambda: cia_codec.decode_tpdo1(tpdos[0])),
        ("cia402 decode_command (RPDO1)", lambda: cia_codec.decode_command(rpdo)),
        ("cia402 encode_feedback (1 joint)", lambda: cia_codec.encode_feedback(0, cia_feedback)),
        ("mit tick (encode_torques + collect_feedback)", mit_tick),
        ("cia402 tick (encode_torques + collect_feedback)", cia_tick),
    ]


def _measure(call: Callable[[], object], calls: int) -> dict[str, float]:
    clock = time.perf_counter_ns
    for _ in range(WARMUP):
        call()
    samples = [0] * calls
    for k in range(calls):
        t0 = clock()
        call()
        samples[k] = clock() - t0
    samples.sort()
    p99 = samples[min(calls - 1, int(0.99 * calls))]
    mean = timeit.timeit(call, number=calls) / calls
    return {
        "median_us": statistics.median(samples) / 1000.0,
        "p99_us": p99 / 1000.0,
        "timeit_us": mean * 1e6,
    }


def _worker(calls: int) -> dict[str, object]:
    clock = time.perf_counter_ns
    timer = [clock() - clock() for _ in range(10_000)]
    results = {name: _measure(call, calls) for name, call in _operations()}
    return {
        "drives": str(Path(drives.__file__).resolve().parent),
        "timer_us": -statistics.median(timer) / 1000.0,
        "results": results,
    }


def _run_worker(calls: int, pythonpath: Path | None) -> dict[str, object]:
    env = dict(os.environ)
    if pythonpath is not None:
        env["PYTHONPATH"] = os.pathsep.join(
            [str(pythonpath), *filter(None, [env.get("PYTHONPATH")])]
        )
    result = subprocess.run(
        [sys.executable, str(Path(__file__).resolve()), "--worker", "--calls", str(calls)],
        capture_output=True,
        text=True,
        check=True,
        env=env,
        cwd=REPO / "tools",
    )
    data: dict[str, object] = json.loads(result.stdout)
    return data


def _extract(rev: str, into: Path) -> None:
    archive = subprocess.run(
        ["git", "-C", str(REPO), "archive", "--format=tar", rev, "drives"],
        capture_output=True,
        check=True,
    ).stdout
    archive_path = into / "drives.tar"
    archive_path.write_bytes(archive)
    with tarfile.open(archive_path) as tar:
        tar.extractall(into, filter="data")


def _best(runs: list[dict[str, object]]) -> dict[str, dict[str, float]]:
    """Per operation, the round with the lowest median."""
    best: dict[str, dict[str, float]] = {}
    for run in runs:
        results = run["results"]
        assert isinstance(results, dict)
        for name, numbers in results.items():
            if name not in best or numbers["median_us"] < best[name]["median_us"]:
                best[name] = numbers
    return best


def _target(name: str, median: float) -> str:
    target = TARGETS_US.get(name)
    if target is None:
        return ""
    return f"  target ≤ {target:g}: {'ok' if median <= target else 'MISSED'}"


def main() -> int:
    """Run the benchmark and print its numbers."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--calls", type=int, default=50_000)
    parser.add_argument("--baseline", metavar="REV", help="also time drives/ at git REV")
    parser.add_argument("--rounds", type=int, default=1, help="alternating rounds per version")
    parser.add_argument("--worker", action="store_true", help=argparse.SUPPRESS)
    args = parser.parse_args()
    calls = max(args.calls, MIN_CALLS)
    if args.worker:
        _out(json.dumps(_worker(calls)))
        return 0

    current_runs: list[dict[str, object]] = []
    baseline_runs: list[dict[str, object]] = []
    with tempfile.TemporaryDirectory() as tmp:
        baseline_path = Path(tmp).resolve() if args.baseline else None
        if baseline_path is not None:
            _extract(args.baseline, baseline_path)
        for _ in range(max(args.rounds, 1)):
            if baseline_path is not None:
                run = _run_worker(calls, baseline_path)
                if run["drives"] != str(baseline_path / "drives"):
                    raise SystemExit(f"baseline worker imported {run['drives']}")
                baseline_runs.append(run)
            current_runs.append(_run_worker(calls, None))

    current = _best(current_runs)
    _out(f"python {sys.version.split()[0]}, {os.cpu_count()} CPUs, {calls} calls per operation")
    _out(f"timer overhead: median {current_runs[0]['timer_us']:.3f} µs (not subtracted)")
    _out(f"current drives: {current_runs[0]['drives']}")
    width = max(len(name) for name in current) + 2
    if not baseline_runs:
        _out(f"{'operation':<{width}}{'median µs':>10}{'p99 µs':>10}{'timeit µs':>11}")
        for name, r in current.items():
            line = f"{name:<{width}}{r['median_us']:>10.2f}{r['p99_us']:>10.2f}"
            _out(line + f"{r['timeit_us']:>11.2f}" + _target(name, r["median_us"]))
        return 0
    baseline = _best(baseline_runs)
    _out(f"baseline: drives at {args.baseline}; best of {len(current_runs)} round(s) each")
    _out(
        f"{'operation':<{width}}{'before med':>11}{'p99':>8}"
        f"{'after med':>11}{'p99':>8}{'speed-up':>10}"
    )
    for name, after in current.items():
        before = baseline.get(name)
        if before is None:
            continue
        ratio = before["median_us"] / after["median_us"]
        _out(
            f"{name:<{width}}{before['median_us']:>11.2f}{before['p99_us']:>8.2f}"
            f"{after['median_us']:>11.2f}{after['p99_us']:>8.2f}{ratio:>9.1f}x"
            + _target(name, after["median_us"])
        )
    return 0


if __name__ == "__main__":
    sys.exit(main())
