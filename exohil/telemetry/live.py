"""Wires telemetry into a daemon run: the bus tap, the recording, the CAN log, the tick
table, the workers.

Used by ``exohil run`` (:func:`exohil.daemon.runner.run_daemon`). By default a run writes
``recording.rrd``, ``can.log`` and the per-tick table ``ticks/`` into its run folder;
``--rerun`` adds live sinks. The dashboard worker's batches go to the recording and to the
table (:class:`FanOut`).
"""

import logging
import sys
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING

from exohil.app import Daemon
from exohil.daemon.loop import ControlLoop
from exohil.telemetry.analytics import disable_rerun_analytics
from exohil.telemetry.canlog import CanLogWriter, TappedBus
from exohil.telemetry.columns import Batch
from exohil.telemetry.pipeline import BatchSink, Telemetry, TelemetrySettings, TelemetrySummary
from exohil.telemetry.sinks import SinkKind, SinkSpec, TelemetryError
from exohil.telemetry.table import TickTableSink

if TYPE_CHECKING:
    from exohil.telemetry.recording import Recording

log = logging.getLogger(__name__)

RRD_NAME = "recording.rrd"
CAN_LOG_NAME = "can.log"


@dataclass(frozen=True)
class TelemetryOptions:
    """What ``exohil run`` records (from its command line).

    Attributes:
        enabled: Any telemetry at all (off: no tap, no hook, no files).
        sinks: Extra Rerun sinks (``--rerun``).
        rrd: Save ``recording.rrd`` in the run folder.
        can_log: The CAN log's path (None: ``can.log`` in the run folder); its extension picks
            the format.
        write_can_log: Write a CAN log at all.
        table: Write the per-tick table (``ticks/``, :mod:`exohil.telemetry.table`).
        switch_interval_s: The interpreter's thread switch interval during the run, s (None:
            CPython's 5 ms). Measured with ``tools/bench_telemetry.py``: a short interval
            (0.05–0.2 ms) makes the loop hand the GIL to a worker mid-tick and doubles its p99
            compute time, while the workers already get the GIL whenever the loop sleeps or
            waits for the bus; so the default leaves it alone.
        settings: Buffering and batching.
    """

    enabled: bool = True
    sinks: tuple[SinkSpec, ...] = ()
    rrd: bool = True
    can_log: Path | None = None
    write_can_log: bool = True
    table: bool = True
    switch_interval_s: float | None = None
    settings: TelemetrySettings = field(default_factory=TelemetrySettings)


class FanOut:
    """Sends every batch to several sinks (the recording and the tick table): a sink that
    raises does not keep the batch from the others (the first error is raised after all were
    tried, so the worker counts it)."""

    def __init__(self, sinks: list[BatchSink]) -> None:
        self.sinks = sinks

    def send(self, batch: Batch) -> None:
        """Send ``batch`` to each sink."""
        error: Exception | None = None
        for sink in self.sinks:
            try:
                sink.send(batch)
            except Exception as exc:  # the other sinks still get the batch
                error = error or exc
        if error is not None:
            raise error

    def close(self) -> None:
        """Close each sink (each tried)."""
        for sink in self.sinks:
            try:
                sink.close()
            except Exception:  # the other sinks still close
                log.exception("telemetry: closing %s failed", type(sink).__name__)


class LiveTelemetry:
    """Telemetry attached to one daemon (made by :func:`attach`).

    Attributes:
        telemetry: The hook, the tap and the workers.
        recording: The Rerun recording (None: rerun-sdk missing, or no Rerun sink).
        lines: What the operator is told about the sinks.
    """

    def __init__(
        self,
        telemetry: Telemetry,
        recording: "Recording | None",
        lines: list[str],
        switch_interval_s: float | None,
    ) -> None:
        self.telemetry = telemetry
        self.recording = recording
        self.lines = lines
        self._previous_interval_s: float | None = None
        if switch_interval_s is not None:
            self._previous_interval_s = sys.getswitchinterval()
            sys.setswitchinterval(min(self._previous_interval_s, switch_interval_s))

    def on_tick(self, loop: ControlLoop) -> None:
        """The loop's hook: offer this tick's sample (:meth:`Telemetry.on_tick`)."""
        self.telemetry.on_tick(loop)

    def close(self) -> TelemetrySummary:
        """Drain and close all but the served web viewers; restore the switch interval."""
        summary = self.telemetry.close()
        if self._previous_interval_s is not None:
            sys.setswitchinterval(self._previous_interval_s)
            self._previous_interval_s = None
        return summary

    def linger(self, out: Callable[[str], None]) -> None:
        """Keep serving the web viewer until Ctrl-C, if ``serve`` was asked for."""
        if self.recording is not None:
            self.recording.linger(out)


def attach(daemon: Daemon, folder: Path, options: TelemetryOptions) -> LiveTelemetry | None:
    """Attach telemetry to ``daemon`` before it starts: tap its bus, open the sinks.

    Returns None when telemetry is off. A missing rerun-sdk costs only the dashboard and the
    ``.rrd`` (logged); the CAN log is still written.

    Raises:
        TelemetryError: a sink or the CAN log could not be opened.
    """
    if not options.enabled:
        return None
    disable_rerun_analytics()
    cfg = daemon.cfg
    loop = daemon.loop
    wall_offset_s = time.time() - loop.clock()
    lines: list[str] = []
    specs = list(options.sinks)
    if options.rrd:
        specs.insert(0, SinkSpec(SinkKind.SAVE, path=folder / RRD_NAME))
    recording = _open_recording(specs, folder) if specs else None
    if recording is not None:
        lines += recording.describe()
    can_log = None
    if options.write_can_log:
        path = options.can_log if options.can_log is not None else folder / CAN_LOG_NAME
        try:
            path.parent.mkdir(parents=True, exist_ok=True)
            can_log = CanLogWriter(path, cfg.bus.channel, wall_offset_s)
        except (TelemetryError, OSError):
            if recording is not None:
                recording.close()
                recording.stop_serving()
            raise
        lines.append(f"CAN log: {path}")
    rrd = [s.path for s in specs if s.kind is SinkKind.SAVE and s.path is not None]
    sinks: list[BatchSink] = [] if recording is None else [recording]
    if options.table:
        try:
            table = TickTableSink(folder)
        except TelemetryError:
            if recording is not None:
                recording.close()
                recording.stop_serving()
            if can_log is not None:
                can_log.close()
            raise
        sinks.append(table)
        lines.append(f"tick table: {table.path}/")
    telemetry = Telemetry(
        daemon.core,
        cfg.daemon.rate_hz,
        loop.clock,
        FanOut(sinks) if sinks else None,
        can_log,
        options.settings,
        rrd if recording is not None else (),
        wall_offset_s,
    )
    if can_log is not None:
        transport = loop.transport
        transport.bus = TappedBus(transport.bus, telemetry.tap, loop.clock)
    telemetry.start()
    return LiveTelemetry(telemetry, recording, lines, options.switch_interval_s)


def _open_recording(specs: list[SinkSpec], folder: Path) -> "Recording | None":
    try:
        from exohil.telemetry import dashboard  # noqa: PLC0415 - needs rerun-sdk
        from exohil.telemetry.recording import open_recording  # noqa: PLC0415
    except ImportError as exc:
        log.warning("no dashboard and no .rrd: rerun-sdk is not installed (%s)", exc)
        return None
    return open_recording(
        specs, dashboard.daemon_blueprint(), f"exohil run {folder.name}", dashboard.daemon_styles()
    )
