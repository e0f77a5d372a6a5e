"""``exohil run``: the daemon process — signals, control socket, real-time settings, summary.

SIGINT/SIGTERM ask for a controlled stop (ramp down, disable, exit); a second signal stops at
once through the safe-exit path. Any unexpected exception ends in safe stop and a clean bus
shutdown (the loop's own exception path), then exit code 1 with the reason. Each run has a
folder ``<out>/<UTC start time>/``: the resolved config (``config.json``) from the start, the
recording (``recording.rrd``) and CAN log (``can.log``) written during the run by telemetry
(:mod:`exohil.telemetry`), and at the end ``summary.json`` with the tracking metrics, loop
statistics, garbage collections, faults and what telemetry recorded (also printed).

Nothing per tick is kept: the tracking metrics stream (:class:`~exohil.metrics.StreamingMetrics`),
the loop's timing goes into fixed-size histograms, and the garbage collector runs only in the
loop's slack once start-up is over (:class:`~exohil.daemon.gcpolicy.GcPolicy`).
"""

import dataclasses
import json
import logging
import signal
import time
from collections.abc import Callable
from pathlib import Path
from types import FrameType

from exohil.app import build_daemon, resolved_config
from exohil.config import ExohilConfig
from exohil.daemon.ctl import handle
from exohil.daemon.gcpolicy import GcPolicy
from exohil.daemon.loop import ControlLoop
from exohil.daemon.realtime import apply_realtime
from exohil.daemon.recorder import MetricsRecorder
from exohil.daemon.runlog import RunLog
from exohil.errors import ExohilError
from exohil.jsonline import JsonLineServer
from exohil.metrics import StreamingMetrics
from exohil.report import format_fault, format_loop_stats, format_metrics
from exohil.telemetry.live import TelemetryOptions, attach
from exohil.telemetry.pipeline import settings_from

log = logging.getLogger(__name__)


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
    daemon = build_daemon(cfg, config_path.parent, duration_s)
    folder = out_dir / time.strftime("%Y%m%dT%H%M%SZ", time.gmtime())
    try:
        folder.mkdir(parents=True, exist_ok=True)
        (folder / "config.json").write_text(json.dumps(resolved, indent=2, default=str) + "\n")
        options = telemetry or TelemetryOptions(settings=settings_from(cfg.telemetry))
        live = attach(daemon, folder, options)
    except BaseException:
        daemon.close()
        raise
    # after attach: telemetry's threads (and Rerun's) must not inherit a real-time policy
    for line in apply_realtime(cfg.daemon.realtime):
        log.info("real-time: %s", line)
    recorder = MetricsRecorder(StreamingMetrics(daemon.core.dt_s, cfg.metrics))
    run_log = RunLog()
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

    def on_signal(signum: int, frame: FrameType | None) -> None:
        signals["count"] += 1
        if signals["count"] == 1:
            log.info("signal %d: controlled stop", signum)
            daemon.core.request_exit()
        else:
            log.warning("second signal %d: stopping now (safe stop)", signum)
            daemon.loop.stop.set()

    previous = {s: signal.signal(s, on_signal) for s in (signal.SIGINT, signal.SIGTERM)}
    where = "in-process emulator" if cfg.daemon.in_process_emulator else "external drives"
    out(
        f"exohil run: {cfg.scenario.controller} at {cfg.daemon.rate_hz:g} Hz on "
        f"{cfg.bus.interface}:{cfg.bus.channel} ({cfg.drives.protocol} drives, {where}); "
        f"control socket {cfg.daemon.control_socket or 'off'}"
    )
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
        if server is not None:
            server.close()
        try:
            daemon.close()
            run_log.finish(daemon.loop)
        finally:
            recorded = live.close() if live is not None else None

    core = daemon.core
    summary: dict[str, object] = {"mode": core.mode.value, "error": error}
    metrics = recorder.result()
    if metrics is not None:
        out(format_metrics(metrics, cfg.metrics.converge_threshold_rad))
        summary["metrics"] = metrics.to_json()
    stats = daemon.loop.stats.summary()
    out("loop: " + format_loop_stats(stats))
    out("gc: " + collector.describe())
    bus = dataclasses.asdict(daemon.loop.transport.stats)
    c = core.counters
    out(
        f"frames: {bus}; codec clamps {c.codec_clamps}, supervisor clamps "
        f"{c.supervisor_clamps}, decode errors {c.decode_errors}"
    )
    t0 = core.changes[0].t_s if core.changes else 0.0
    for f in core.faults:
        out(format_fault(f, t0))
    summary.update(
        loop=stats,
        gc={"collections": collector.collections, "worst_pause_s": collector.worst_pause_s},
        bus=bus,
        faults=[dataclasses.asdict(f) | {"kind": f.kind.value} for f in core.faults],
        duration_s=duration_s,
        config_dir=str(config_path.parent.resolve()),
    )
    if recorded is not None:
        summary["telemetry"] = recorded.to_json()
        out(f"telemetry: {recorded.describe()}")
        for path in recorded.rrd:
            out(f"recording: {path}")
        for path in recorded.can_logs:
            out(f"CAN log: {path}")
    (folder / "summary.json").write_text(json.dumps(summary, indent=2, default=str) + "\n")
    out(f"run folder: {folder}")
    if live is not None:
        live.linger(out)
    if error is not None:
        out(f"exohil run: stopped by an error after a safe stop: {error}")
        return 1
    return 1 if core.faults else 0
