"""Soak: ``exohil run`` for N minutes with the dashboard served, watched from outside.

Runs ``exohil run`` on ``config/emulated.yaml`` (its default telemetry: ``recording.rrd`` and
``can.log`` in the run folder) with ``--rerun serve`` (gRPC and web viewer on 127.0.0.1, on
free ports) in a child process, with the control socket in a temporary folder, and stops it
with SIGINT (a controlled stop) after ``--minutes``; ``--rearm`` resets and re-arms it after
a fault (``exohil ctl reset --acknowledge``, ``arm``), counted. Every
``--every-min`` minutes it prints, from ``/proc`` and ``exohil ctl status``:

* resident memory of the daemon (the loop's process), of its telemetry process and of the
  served web viewer's server (``rerun --serve-web``, the telemetry process's child), MB;
* the loop's ticks, missed ticks and overruns (in total and since the last line), and its
  lateness percentiles over the whole run so far (median, p99, p99.9, max, µs);
* telemetry: ticks and frames written but not yet recorded (lag), lost so far, and whether
  the telemetry process is alive;
* the size of every file in the run folder, MB, and MB per minute;
* the CPU time each process used so far, as a share of one core.

At the end: the memory slope of each process after the first minute (least squares, MB/min)
and the growth over that span, the run's own summary lines, the counts and the exit code.

Usage: python tools/soak.py --minutes 30 [--every-min 3] [--config config/emulated.yaml]
       [--tolerant] [--rearm] [-- extra exohil run arguments]
"""

import argparse
import json
import os
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

from bench_memory import _rss_mb, _slope_mb_per_min, _telemetry_pid

from exohil.jsonline import request
from exohil.telemetry.viewer import free_port

#: ``--tolerant``: on a machine too loaded to hold a 1 kHz loop, the run should not end on
#: the faults a starved loop trips (tracking lost, a long late streak, a stall beyond the
#: emulated drives' watchdog): this is a memory and telemetry soak, not a safety test. The
#: drives' watchdog goes to 3 s (emulated and declared), the stall limit to 2.5 s, the late
#: streak to 30 s, the tracking-error limit to 0.5 rad.
TOLERANT = """drives:
  mit:
    command_timeout_s: 3.0
emulator:
  drive:
    command_timeout_s: 3.0
safety:
  tracking_error_rad: 0.5
  overrun_streak_s: 30.0
  max_stall_s: 2.5
  overrides: [long_overrun_streak, drive_watchdog_above_100ms]
"""


def _cpu_s(pid: int | None) -> float:
    """CPU time ``pid`` used so far (user + system), s; NaN once it has gone."""
    if pid is None:
        return float("nan")
    try:
        fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    except OSError:
        return float("nan")
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")  # utime + stime


def _served_pid(telemetry_pid: int | None) -> int | None:
    """The ``rerun --serve-web`` child of the telemetry process (None: none, or gone)."""
    if telemetry_pid is None:
        return None
    try:
        for task in Path(f"/proc/{telemetry_pid}/task").iterdir():
            for child in (task / "children").read_text().split():
                if b"--serve-web" in Path(f"/proc/{child}/cmdline").read_bytes():
                    return int(child)
    except OSError:
        return None
    return None


def _status(socket: Path) -> dict[str, Any] | None:
    try:
        reply = request(socket, {"cmd": "status"}, timeout_s=5.0)
    except (OSError, ValueError):
        return None
    status = reply.get("status")
    return status if isinstance(status, dict) else None


def _sizes(folder: Path | None) -> dict[str, float]:
    if folder is None:
        return {}
    return {p.name: p.stat().st_size / 1e6 for p in sorted(folder.iterdir()) if p.is_file()}


def main() -> int:
    """Run the soak and print its report."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--minutes", type=float, default=30.0)
    parser.add_argument("--every-min", type=float, default=3.0)
    parser.add_argument("--sample-s", type=float, default=5.0)
    parser.add_argument("--config", type=Path, default=Path("config/emulated.yaml"))
    parser.add_argument(
        "--tolerant", action="store_true", help="relax the loop-timing faults (see TOLERANT)"
    )
    parser.add_argument("--out", type=Path, default=None, help="runs folder (default: temp)")
    parser.add_argument(
        "--rearm", action="store_true", help="after a fault: ctl reset (acknowledged) and arm"
    )
    args, extra = parser.parse_known_args()
    extra = [a for a in extra if a != "--"]
    out = sys.stdout.write
    with tempfile.TemporaryDirectory() as tmp:
        runs = args.out or Path(tmp) / "runs"
        socket = Path(tmp) / "exohil.sock"
        safety = TOLERANT if args.tolerant else ""
        config = Path(tmp) / "soak.yaml"
        config.write_text(
            f"extends: {json.dumps(str(args.config.resolve()))}\n"
            f"daemon:\n  control_socket: {json.dumps(str(socket))}\n{safety}"
        )
        serve = f"serve={free_port()}:{free_port()}"
        cmd = [
            sys.executable,
            "-m",
            "exohil",
            "run",
            "--config",
            str(config),
            "--out",
            str(runs),
            "--rerun",
            serve,
            *extra,
        ]
        out(
            f"soak: exohil run --config {args.config}"
            f"{' (tolerant: ' + ' '.join(TOLERANT.split()) + ')' if args.tolerant else ''} "
            f"--rerun {serve} {' '.join(extra)}, SIGINT after {args.minutes:g} min\n"
        )
        sys.stdout.flush()
        log_path = Path(tmp) / "daemon.log"
        with log_path.open("w") as log_file:
            proc = subprocess.Popen(cmd, stdout=log_file, stderr=subprocess.STDOUT, text=True)
            report = _watch(proc, socket, runs, args, out)
            proc.send_signal(signal.SIGINT)  # a controlled stop
            # the served viewer keeps serving after the run until Ctrl-C: SIGINT ends it
            deadline = time.monotonic() + 600.0
            while proc.poll() is None and time.monotonic() < deadline:
                if "serving until Ctrl-C" in log_path.read_text():
                    time.sleep(1.0)
                    proc.send_signal(signal.SIGINT)
                    proc.wait(60)
                    break
                time.sleep(1.0)
        lines = log_path.read_text().splitlines()
        out("".join(f"  | {line}\n" for line in lines if " INFO " not in line))
        _final(report, out)
        out(f"exit code {proc.returncode}\n")
    return 0


def _watch(
    proc: "subprocess.Popen[str]",
    socket: Path,
    runs: Path,
    args: argparse.Namespace,
    out: Any,
) -> dict[str, Any]:
    t0 = time.monotonic()
    daemon_mem: list[tuple[float, float]] = []
    telemetry_mem: list[tuple[float, float]] = []
    served_mem: list[tuple[float, float]] = []
    next_line = args.every_min * 60.0
    last: dict[str, Any] = {"missed": 0, "overruns": 0, "ticks": 0}
    status: dict[str, Any] | None = None
    folder: Path | None = None
    rearmed = 0
    while proc.poll() is None:
        time.sleep(args.sample_s)
        t = time.monotonic() - t0
        if t >= args.minutes * 60.0:
            break
        rss = _rss_mb(proc.pid)
        tpid = _telemetry_pid(proc.pid)
        trss = _rss_mb(tpid) if tpid is not None else None
        spid = _served_pid(tpid)
        srss = _rss_mb(spid) if spid is not None else None
        fresh = _status(socket)
        if rss is None or fresh is None:
            if proc.poll() is not None or (t > 120.0 and fresh is None and status is not None):
                break
            continue
        status = fresh
        if args.rearm and status["mode"] in ("fault", "ready"):
            # a starved loop trips timing checks: note it, reset and re-arm (counted)
            if status["mode"] == "fault":
                kinds = [f["kind"] for f in status["faults"]]
                out(f"{t / 60.0:5.1f} min  fault {kinds}: reset and re-arm\n")
                request(socket, {"cmd": "reset", "acknowledge": True}, timeout_s=5.0)
            if request(socket, {"cmd": "arm"}, timeout_s=5.0).get("ok"):
                rearmed += 1
        daemon_mem.append((t, rss))
        if trss is not None:
            telemetry_mem.append((t, trss))
        if srss is not None:
            served_mem.append((t, srss))
        if folder is None and runs.exists():
            folders = sorted(runs.iterdir())
            folder = folders[-1] if folders else None
        if t >= next_line:
            next_line += args.every_min * 60.0
            loop = status["loop"]
            tel = status.get("telemetry", {})
            sizes = _sizes(folder)
            files = ", ".join(
                f"{k} {v:.1f} MB ({v / (t / 60.0):.2f}/min)" for k, v in sizes.items()
            )
            cpu, tcpu = _cpu_s(proc.pid), _cpu_s(tpid)
            out(
                f"{t / 60.0:5.1f} min  RSS daemon {rss:6.1f} MB, telemetry "
                f"{trss if trss is not None else float('nan'):6.1f} MB, served viewer "
                f"{srss if srss is not None else float('nan'):6.1f} MB | CPU daemon "
                f"{100 * cpu / t:.0f} %, telemetry {100 * tcpu / t:.0f} % of a core | "
                f"ticks {loop['ticks']} "
                f"(+{loop['ticks'] - last['ticks']}), missed {loop['missed_ticks']} "
                f"(+{loop['missed_ticks'] - last['missed']}), overruns {loop['overruns']} "
                f"(+{loop['overruns'] - last['overruns']}) | lateness median "
                f"{loop['lateness_us_median']:.0f} p99 {loop['lateness_us_p99']:.0f} p99.9 "
                f"{loop['lateness_us_p999']:.0f} max {loop['lateness_us_max']:.0f} µs | "
                f"telemetry lag {tel.get('ticks_lag')} ticks / {tel.get('frames_lag')} frames, "
                f"lost {tel.get('ticks_lost')} ticks / {tel.get('frames_lost')} frames, "
                f"alive {tel.get('alive')} | mode {status['mode']}, faults "
                f"{len(status['faults'])}\n       files: {files}\n"
            )
            sys.stdout.flush()
            last = {
                "missed": loop["missed_ticks"],
                "overruns": loop["overruns"],
                "ticks": loop["ticks"],
            }
    return {
        "daemon": daemon_mem,
        "telemetry": telemetry_mem,
        "served viewer": served_mem,
        "status": status,
        "folder": folder,
        "rearmed": rearmed,
    }


def _final(report: dict[str, Any], out: Any) -> None:
    for name in ("daemon", "telemetry", "served viewer"):
        samples = report[name]
        after = [(t, m) for t, m in samples if t >= 60.0]
        if len(after) >= 2:
            out(
                f"{name} resident after the first minute: {after[0][1]:.1f} -> "
                f"{after[-1][1]:.1f} MB, growth {after[-1][1] - after[0][1]:+.1f} MB over "
                f"{(after[-1][0] - after[0][0]) / 60.0:.1f} min, slope "
                f"{_slope_mb_per_min(after):+.3f} MB/min, peak {max(m for _, m in after):.1f} MB\n"
            )
    status = report["status"]
    if status is not None:
        loop = status["loop"]
        tel = status.get("telemetry", {})
        out(
            f"last status: ticks {loop['ticks']}, missed {loop['missed_ticks']}, overruns "
            f"{loop['overruns']}, lateness p99 {loop['lateness_us_p99']:.0f} µs, max "
            f"{loop['lateness_us_max']:.0f} µs; telemetry lost {tel.get('ticks_lost')} ticks, "
            f"{tel.get('frames_lost')} frames; faults "
            f"{[f['kind'] for f in status['faults']]}; re-armed {report['rearmed']} times\n"
        )
    folder = report["folder"]
    if folder is not None:
        summary = folder / "summary.json"
        if summary.exists():
            data = json.loads(summary.read_text())
            out(f"summary telemetry: {json.dumps(data.get('telemetry'))}\n")
            out(f"summary gc: {json.dumps(data.get('gc'))}\n")
        for name, mb in _sizes(folder).items():
            out(f"file {name}: {mb:.1f} MB\n")


if __name__ == "__main__":
    sys.exit(main())
