"""``exohil run``: the daemon process — signals, control socket, real-time settings, summary.

SIGINT/SIGTERM ask for a controlled stop (ramp down, disable, exit); a second signal stops at
once through the safe-exit path. Any unexpected exception ends in safe stop and a clean bus
shutdown (the loop's own exception path), then exit code 1 with the reason. Each run has a
folder ``<out>/<UTC start time>/``: from the start the resolved config (``config.json``) and
the drives' resolved calibration (``calibration.json``: each joint's drive parameters after
its preset, as the codec uses them); during the run the daemon's log (``daemon.log``, what
stderr shows), the record of every operator request, mode change and fault with its tick
(``events.jsonl``, :mod:`exohil.daemon.runlog`), and what telemetry writes
(:mod:`exohil.telemetry`: the recording, the CAN log, the per-tick table); at the end
``summary.json``: how the run ended (``outcome``: completed / stopped_by_operator / faulted /
error, and the exit code), the tracking metrics of the whole run and of each armed segment,
loop statistics, garbage collections, faults and what telemetry recorded (also printed). Every
time in it is run-relative: seconds since the daemon started (its first mode change).

Nothing per tick is kept: the tracking metrics stream (:class:`~exohil.metrics.StreamingMetrics`),
the loop's timing goes into fixed-size histograms, and the garbage collector runs only in the
loop's slack once start-up is over (:class:`~exohil.daemon.gcpolicy.GcPolicy`).
"""

import dataclasses
import json
import logging
import logging.handlers
import math
import queue
import signal
import threading
import time
from collections.abc import Callable
from pathlib import Path
from types import FrameType

from exohil.app import build_daemon, resolved_config
from exohil.config import ExohilConfig
from exohil.config_lookup import shipped_config_dir
from exohil.daemon.core import FaultRecord
from exohil.daemon.ctl import handle
from exohil.daemon.gcpolicy import GcPolicy
from exohil.daemon.instance_lock import acquire_daemon_locks
from exohil.daemon.loop import ControlLoop
from exohil.daemon.realtime import apply_realtime, require_granted
from exohil.daemon.recorder import MetricsRecorder
from exohil.daemon.runlog import JsonLinesFile, RunLog
from exohil.errors import ExohilError
from exohil.jsonline import JsonLineServer
from exohil.metrics import StreamingMetrics
from exohil.report import format_fault, format_loop_stats, format_metrics
from exohil.telemetry.live import TelemetryOptions, attach
from exohil.telemetry.pipeline import settings_from

log = logging.getLogger(__name__)

#: The daemon log's line format (the command line's, so the file reads like stderr).
LOG_FORMAT = "%(asctime)s %(levelname)s %(name)s: %(message)s"

COMPLETED, STOPPED_BY_OPERATOR, FAULTED, ERROR = (
    "completed",
    "stopped_by_operator",
    "faulted",
    "error",
)


def run_outcome(
    error: str | None, faulted: bool, stop_reasons: list[str], exit_requested: bool
) -> str:
    """How a run ended: an error, a latched fault at the end, an operator's stop (a signal or
    ``exohil ctl stop``: the last stop was not the run duration's, or an exit was asked for
    before the run was timed out), or completed."""
    if error is not None:
        return ERROR
    if faulted:
        return FAULTED
    timed_out = bool(stop_reasons) and stop_reasons[-1].startswith("run duration")
    if not timed_out and (stop_reasons or exit_requested):
        return STOPPED_BY_OPERATOR
    return COMPLETED


class _DaemonLogFile:
    """The run folder's ``daemon.log``: every log record, written by a listener thread (the
    loop thread only queues: :class:`logging.handlers.QueueHandler`)."""

    def __init__(self, path: Path) -> None:
        self._file = logging.FileHandler(path, encoding="utf-8")
        self._file.setFormatter(logging.Formatter(LOG_FORMAT))
        records: queue.SimpleQueue[logging.LogRecord] = queue.SimpleQueue()
        self._queued = logging.handlers.QueueHandler(records)
        self._listener = logging.handlers.QueueListener(records, self._file)
        self._listener.start()
        logging.getLogger().addHandler(self._queued)

    def close(self) -> None:
        logging.getLogger().removeHandler(self._queued)
        self._listener.stop()
        self._file.close()


def _fault_json(f: FaultRecord, origin_s: float) -> dict[str, object]:
    """A latched fault for the summary, its time run-relative (``position_rad`` null: a
    system fault)."""
    q = f.position_rad
    return dataclasses.asdict(f) | {
        "kind": f.kind.value,
        "t_s": f.t_s - origin_s,
        "position_rad": q if math.isfinite(q) else None,
    }


def _calibration(daemon_codec: object) -> list[dict[str, object]]:
    """Each joint's drive as its codec was built (the preset's values resolved)."""
    drives = getattr(daemon_codec, "drives", ())
    return [
        dataclasses.asdict(d) if dataclasses.is_dataclass(d) and not isinstance(d, type) else {}
        for d in drives
    ]


def run_daemon(
    cfg: ExohilConfig,
    config_path: Path,
    duration_s: float | None,
    out_dir: Path,
    out: Callable[[str], None],
    telemetry: TelemetryOptions | None = None,
) -> int:
    """Run the daemon until it finishes or is signalled; return the process exit code.

    Raises:
        ConfigError: an invalid ``emulator:`` section (before anything is opened).
        TelemetryError: a telemetry sink or the CAN log could not be opened (before the run).
    """
    resolved = resolved_config(cfg)  # checks the emulator section before anything opens
    socket = cfg.daemon.control_socket
    locks = acquire_daemon_locks(  # before the bus opens: a second daemon touches nothing
        config_path=config_path,
        control_socket=None if socket is None else Path(socket),
        interface=cfg.bus.interface,
        channel=cfg.bus.channel,
        lock_dir=None if cfg.daemon.lock_dir is None else Path(cfg.daemon.lock_dir),
    )
    try:
        return _run_locked(cfg, config_path, duration_s, out_dir, out, telemetry, resolved)
    finally:
        locks.release()


def _run_locked(
    cfg: ExohilConfig,
    config_path: Path,
    duration_s: float | None,
    out_dir: Path,
    out: Callable[[str], None],
    telemetry: TelemetryOptions | None,
    resolved: dict[str, object],
) -> int:
    daemon = build_daemon(cfg, config_path.parent, duration_s)
    folder = out_dir / time.strftime("%Y%m%dT%H%M%SZ", time.gmtime())
    try:
        folder.mkdir(parents=True, exist_ok=True)
        (folder / "config.json").write_text(json.dumps(resolved, indent=2, default=str) + "\n")
        joints = daemon.drives.calibration.calibration
        calibration = {
            "protocol": cfg.drives.protocol,
            "drives": _calibration(daemon.core.session.codec),
            "joint_calibration": {
                "source": joints.source,
                "joints": [dataclasses.asdict(j) for j in joints.joints],
            },
        }
        (folder / "calibration.json").write_text(
            json.dumps(calibration, indent=2, default=str) + "\n"
        )
        daemon_log = _DaemonLogFile(folder / "daemon.log")
    except BaseException:
        daemon.close()
        raise
    try:
        events = JsonLinesFile(folder / "events.jsonl")
        options = telemetry or TelemetryOptions(settings=settings_from(cfg.telemetry))
        live = attach(daemon, folder, options)
    except BaseException:
        daemon.close()
        daemon_log.close()
        raise
    # after attach: telemetry's threads (and Rerun's) must not inherit a real-time policy
    settings = apply_realtime(cfg.daemon.realtime)
    for setting in settings:
        if setting.granted:
            log.info("real-time: %s", setting.describe())
        else:
            log.warning("real-time: %s", setting.describe())
    try:
        require_granted(cfg.daemon.realtime, settings)
    except BaseException:
        daemon.close()
        events.close()
        if live is not None:
            live.close()
        daemon_log.close()
        raise
    recorder = MetricsRecorder(StreamingMetrics(daemon.core.dt_s, cfg.metrics))
    run_log = RunLog(record=events.write)
    collector = GcPolicy()

    def on_tick(loop: ControlLoop) -> None:
        recorder.record(loop.core)
        run_log(loop)
        if live is not None:
            live.on_tick(loop)
        collector.after_tick(loop.next_deadline_s - loop.clock())

    daemon.loop.on_tick = on_tick
    server = None
    if cfg.daemon.control_socket is not None:

        def answer(message: object) -> dict[str, object]:
            reply = handle(daemon, message)
            status = reply.get("status")
            if live is not None and isinstance(status, dict):
                status["telemetry"] = live.status()
            return reply

        server = JsonLineServer(Path(cfg.daemon.control_socket), answer, "exohil-ctl")
    signals = {"count": 0}
    # The second signal's stop is set by a thread of its own, which the handler wakes by
    # releasing a lock (never blocks): an Event.set() in the handler can deadlock the loop
    # thread it interrupts, when that thread holds the event's lock inside the Event.wait of
    # its sleep to the deadline (viewer.wait_for_sigint says how that was seen).
    stop_now = threading.Lock()
    stop_now.acquire()

    def stop_when_told() -> None:
        stop_now.acquire()
        daemon.loop.stop.set()

    stopper = threading.Thread(target=stop_when_told, name="exohil-stop-now", daemon=True)
    stopper.start()

    def on_signal(signum: int, frame: FrameType | None) -> None:
        signals["count"] += 1
        if signals["count"] == 1:
            log.info("signal %d: controlled stop", signum)
            daemon.core.request_exit()
        elif signals["count"] == 2:
            log.warning("second signal %d: stopping now (safe stop)", signum)
            stop_now.release()

    previous = {s: signal.signal(s, on_signal) for s in (signal.SIGINT, signal.SIGTERM)}
    where = "in-process emulator" if cfg.daemon.in_process_emulator else "external drives"
    out(
        f"exohil run: {cfg.scenario.controller} at {cfg.daemon.rate_hz:g} Hz on "
        f"{cfg.bus.interface}:{cfg.bus.channel} ({cfg.drives.protocol} drives, {where}); "
        f"control socket {cfg.daemon.control_socket or 'off'}"
    )
    out(f"config: {config_path.resolve()}")
    out(f"calibration: {daemon.drives.calibration.calibration.source}")
    for line in live.lines if live is not None else ["telemetry off"]:
        out(f"telemetry: {line}")
    error: str | None = None
    try:
        for line in daemon.start_drives():
            out(f"start-up: {line}")
        collector.start()
        daemon.loop.run()
    except ExohilError as exc:
        error = str(exc)
    except Exception as exc:  # any failure: reported after the safe exit
        error = f"unexpected {type(exc).__name__}: {exc}"
    finally:
        collector.stop()
        for s, handler in previous.items():
            signal.signal(s, handler)
        if signals["count"] < 2:
            stop_now.release()  # the loop has ended: the stopper's stop changes nothing
        stopper.join()
        if server is not None:
            server.close()
        try:
            daemon.close()
            run_log.finish(daemon.loop)
        finally:
            events.close()
            recorded = live.close() if live is not None else None

    core = daemon.core
    origin_s = run_log.origin_s if run_log.origin_s is not None else 0.0
    stops = [c.reason for c in core.changes if c.new.value == "stopping"]
    outcome = run_outcome(error, bool(core.faults), stops, core.exit_requested)
    code = 1 if outcome in (ERROR, FAULTED) else 0
    summary: dict[str, object] = {
        "outcome": outcome,
        "exit_code": code,
        "mode": core.mode.value,
        "error": error,
        "times": "run-relative: s since the daemon started (its first mode change)",
    }
    metrics = recorder.result()
    segments = recorder.finish()
    if metrics is not None:
        out(format_metrics(metrics, cfg.metrics.converge_threshold_rad))
        summary["metrics"] = metrics.to_json()
        if len(segments) > 1:
            for seg in segments:
                out(
                    f"armed segment {seg.number}: t = {seg.start_s - origin_s:.3f}–"
                    f"{seg.end_s - origin_s:.3f} s (ticks {seg.first_tick}–{seg.last_tick})"
                )
                out(format_metrics(seg.metrics, cfg.metrics.converge_threshold_rad))
    summary["segments"] = [seg.to_json(origin_s) for seg in segments]
    stats = daemon.loop.stats.summary()
    out("loop: " + format_loop_stats(stats))
    out("gc: " + collector.describe())
    bus = dataclasses.asdict(daemon.loop.transport.stats)
    c = core.counters
    out(
        f"frames: {bus}; codec clamps {c.codec_clamps}, supervisor clamps "
        f"{c.supervisor_clamps}, decode errors {c.decode_errors}"
    )
    thermal = core.safety.thermal
    peaks = c.peak_temperature_c
    out(
        "thermal: "
        + ", ".join(
            f"joint {j + 1} peak " + ("not reported" if p is None else f"{p:.0f} °C")
            for j, p in enumerate(peaks)
        )
        + f"; derated {c.thermal_derate_ticks} ticks (warning {thermal.warning_c:g} °C, "
        f"limit {thermal.limit_c:g} °C)"
    )
    for f in core.faults:
        out(format_fault(f, origin_s))
    summary.update(
        loop=stats,
        gc={"collections": collector.collections, "worst_pause_s": collector.worst_pause_s},
        thermal={
            "peak_temperature_c": list(peaks),
            "derated_ticks": c.thermal_derate_ticks,
            "warning_c": thermal.warning_c,
            "limit_c": thermal.limit_c,
        },
        bus=bus,
        faults=[_fault_json(f, origin_s) for f in core.faults],
        requests=len(core.delivered),
        duration_s=duration_s,
        config_file=str(config_path.resolve()),
        config_shipped=config_path.resolve().is_relative_to(shipped_config_dir().resolve()),
        config_dir=str(config_path.parent.resolve()),
        calibration=daemon.drives.calibration.calibration.source,
    )
    if recorded is not None:
        summary["telemetry"] = recorded.to_json()
        out(f"telemetry: {recorded.describe()}")
        for path in recorded.rrd:
            out(f"recording: {path}")
        for path in recorded.can_logs:
            out(f"CAN log: {path}")
    (folder / "summary.json").write_text(json.dumps(summary, indent=2, default=str) + "\n")
    out(f"outcome: {outcome.replace('_', ' ')} (exit {code})")
    out(f"run folder: {folder}")
    daemon_log.close()
    if live is not None:
        live.linger(out)
    if error is not None:
        out(f"exohil run: stopped by an error after a safe stop: {error}")
    return code
