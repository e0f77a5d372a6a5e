"""Wires telemetry into a daemon run: the rings, the bus tap, the telemetry process.

Used by ``exohil run`` (:func:`exohil.daemon.runner.run_daemon`). By default a run writes
``recording.rrd``, ``can.log`` and the per-tick table ``ticks/`` into its run folder;
``--rerun`` adds live sinks. Everything but the rings and the tap runs in the telemetry
process (:mod:`exohil.telemetry.process`): the loop's process does not even import Rerun.
"""

import logging
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

from exohil.app import Daemon
from exohil.daemon.loop import ControlLoop
from exohil.telemetry.analytics import disable_rerun_analytics
from exohil.telemetry.canlog import CAN_LOG_FORMATS, TappedBus
from exohil.telemetry.pipeline import Telemetry, TelemetrySettings, TelemetrySummary
from exohil.telemetry.process import sink_to_json
from exohil.telemetry.sinks import SinkKind, SinkSpec, TelemetryError
from exohil.telemetry.viewer import wait_for_sigint

log = logging.getLogger(__name__)

RRD_NAME = "recording.rrd"
CAN_LOG_NAME = "can.log"


@dataclass(frozen=True)
class TelemetryOptions:
    """What ``exohil run`` records (from its command line and the config's ``telemetry``).

    Attributes:
        enabled: Any telemetry at all (off: no rings, no tap, no hook, no telemetry process).
        sinks: Extra Rerun sinks (``--rerun``).
        rrd: Save ``recording.rrd`` in the run folder.
        can_log: The CAN log's path (None: ``can.log`` in the run folder); its extension picks
            the format.
        write_can_log: Write a CAN log at all.
        table: Write the per-tick table (``ticks/``, :mod:`exohil.telemetry.table`).
        settings: Buffering, batching and segments.
    """

    enabled: bool = True
    sinks: tuple[SinkSpec, ...] = ()
    rrd: bool = True
    can_log: Path | None = None
    write_can_log: bool = True
    table: bool = True
    settings: TelemetrySettings = field(default_factory=TelemetrySettings)


class LiveTelemetry:
    """Telemetry attached to one daemon (made by :func:`attach`).

    Attributes:
        telemetry: The hook, the tap, the rings and the telemetry process.
        lines: What the operator is told about the sinks.
    """

    def __init__(self, telemetry: Telemetry, lines: list[str], serves: bool) -> None:
        self.telemetry = telemetry
        self.lines = lines
        self._serves = serves

    def on_tick(self, loop: ControlLoop) -> None:
        """The loop's hook: write this tick's record (:meth:`Telemetry.on_tick`)."""
        self.telemetry.on_tick(loop)

    def status(self) -> dict[str, object]:
        """Lag and losses now (``exohil ctl status``)."""
        return self.telemetry.status()

    def close(self) -> TelemetrySummary:
        """Have the telemetry process drain the rings and close its files (a served web viewer
        keeps serving until :meth:`linger` or :meth:`stop`)."""
        summary = self.telemetry.close()
        if not self._serves:
            self.telemetry.stop()
        return summary

    def stop(self) -> None:
        """End the telemetry process and free the rings; safe to call twice."""
        self.telemetry.stop()

    def linger(self, out: Callable[[str], None]) -> None:
        """Keep the web viewer serving until Ctrl-C, if ``serve`` was asked for; then stop."""
        if not (self._serves and self.telemetry.serving):
            self.stop()
            return
        try:
            for line in self.lines:
                if line.startswith("web viewer:"):
                    out(f"{line}; serving until Ctrl-C")
            wait_for_sigint(lambda: self.telemetry.serving)
        finally:
            self.stop()


def attach(daemon: Daemon, folder: Path, options: TelemetryOptions) -> LiveTelemetry | None:
    """Attach telemetry to ``daemon`` before it starts: create the rings, start the telemetry
    process (it opens the sinks and the CAN log), tap the bus.

    Returns None when telemetry is off. Without rerun-sdk the telemetry process writes the
    CAN log only (it says so).

    Raises:
        TelemetryError: a sink or the CAN log could not be opened.
    """
    if not options.enabled:
        return None
    disable_rerun_analytics()
    cfg = daemon.cfg
    loop = daemon.loop
    specs = list(options.sinks)
    if options.rrd:
        specs.insert(0, SinkSpec(SinkKind.SAVE, path=folder / RRD_NAME))
    can_log = None
    if options.write_can_log:
        can_log = options.can_log if options.can_log is not None else folder / CAN_LOG_NAME
        if can_log.suffix.lower() not in CAN_LOG_FORMATS:
            raise TelemetryError(
                f"CAN log {can_log}: unsupported format {can_log.suffix!r} "
                f"(use one of {', '.join(CAN_LOG_FORMATS)})"
            )
        try:
            can_log.parent.mkdir(parents=True, exist_ok=True)
        except OSError as exc:
            raise TelemetryError(f"cannot create the CAN log's folder: {exc}") from exc
    telemetry = Telemetry(
        daemon.core, cfg.daemon.rate_hz, loop.clock, options.settings, frames=can_log is not None
    )
    spec = telemetry.spec(
        folder,
        f"exohil run {folder.name}",
        [sink_to_json(s) for s in specs],
        can_log,
        cfg.bus.channel,
        options.table,
    )
    try:
        lines = telemetry.start(spec)
    except BaseException:
        telemetry.stop()
        raise
    if telemetry.tap is not None:
        transport = loop.transport
        transport.bus = TappedBus(transport.bus, telemetry.tap, loop.clock)
    serves = any(s.kind is SinkKind.SERVE for s in specs)
    return LiveTelemetry(telemetry, lines, serves)
