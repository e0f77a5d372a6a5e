"""A Rerun recording with its sinks, its blueprint sent once, and batches sent as columns.

The recording stream is always passed explicitly (never Rerun's global or thread-local one).
Sinks are set together (``set_sinks``): files (:class:`rerun.FileSink`), running viewers and a
spawned native viewer (:class:`rerun.GrpcSink`), and a ``rerun --serve-web`` child bound to
127.0.0.1 (:mod:`exohil.telemetry.viewer`) that the stream connects to.
"""

import logging
import uuid
from collections.abc import Callable, Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import numpy.typing as npt
import rerun as rr
import rerun.blueprint as rrb

from exohil.sim import FloatArray
from exohil.telemetry.analytics import disable_rerun_analytics
from exohil.telemetry.columns import TICK, WALL_TIME, Batch, Rows
from exohil.telemetry.params import DEFAULT_SERVER_MEMORY_LIMIT
from exohil.telemetry.sinks import SinkKind, SinkSpec, TelemetryError
from exohil.telemetry.viewer import (
    ServedViewer,
    SpawnedViewer,
    optimize_rrd,
    serve_web,
    spawn_viewer,
    wait_for_sigint,
)

log = logging.getLogger(__name__)

APPLICATION_ID = "exohil"


@dataclass
class Recording:
    """An open Rerun recording.

    Attributes:
        stream: The recording stream (passed explicitly everywhere).
        sinks: Where it goes.
        served: The ``rerun --serve-web`` children this recording started.
        spawned: The native viewers it started (left running when it closes).
        rows_sent: Rows sent so far, all entities together.
    """

    stream: rr.RecordingStream
    sinks: tuple[SinkSpec, ...]
    served: list[ServedViewer] = field(default_factory=list)
    spawned: list[SpawnedViewer] = field(default_factory=list)
    rows_sent: int = 0
    _closed: bool = False

    def describe(self) -> list[str]:
        """One line per sink, for the operator."""
        lines = []
        for spec in self.sinks:
            if spec.kind is SinkKind.SERVE:
                served = next((s for s in self.served if s.grpc_port == spec.grpc_port), None)
                if served is not None:
                    lines.append(f"web viewer: {served.web_url} (gRPC {served.grpc_url})")
                    continue
            if spec.kind is SinkKind.SPAWN:
                spawned = next((v for v in self.spawned if v.grpc_port == spec.grpc_port), None)
                if spawned is not None:
                    lines.append(f"{spec.describe()} (viewer pid {spawned.pid})")
                    continue
            lines.append(spec.describe())
        return lines

    def log_static(self, styles: Mapping[str, rr.AsComponents]) -> None:
        """Log each series' legend name and colour, and the mode lane's colours (static:
        once, before any data)."""
        for path, style in styles.items():
            self.stream.log(path, style, static=True)

    def send(self, batch: Batch) -> None:
        """Send every column of ``batch`` with one ``send_columns`` per entity."""
        indexes: dict[int, list[rr.TimeColumn]] = {}

        def index(rows: Rows) -> list[rr.TimeColumn]:
            key = id(rows)
            found = indexes.get(key)
            if found is None:
                found = [rr.TimeColumn(batch.time_timeline, duration=_nanoseconds(rows.times_s))]
                if rows.ticks is not None:
                    found.append(rr.TimeColumn(TICK, sequence=rows.ticks))
                if rows.wall_s is not None:
                    wall = _nanoseconds(rows.wall_s).astype("datetime64[ns]")
                    found.append(rr.TimeColumn(WALL_TIME, timestamp=wall))
                indexes[key] = found
            return found

        stream = self.stream
        for column in batch.scalars:
            if len(column.values):
                stream.send_columns(
                    column.path,
                    indexes=index(column.rows),
                    columns=rr.Scalars.columns(scalars=column.values),
                )
                self.rows_sent += len(column.values)
        for text in batch.texts:
            stream.send_columns(
                text.path,
                indexes=index(text.rows),
                columns=rr.TextLog.columns(text=list(text.text), level=list(text.level)),
            )
            self.rows_sent += len(text.text)
        for clear in batch.clears:
            stream.send_columns(
                clear.path,
                indexes=index(clear.rows),
                columns=rr.Clear.columns(is_recursive=[False] * len(clear.rows)),
            )
        for state in batch.states:
            stream.send_columns(
                state.path,
                indexes=index(state.rows),
                columns=rr.StateChange.columns(state=list(state.states)),
            )
            self.rows_sent += len(state.states)

    def flush(self, timeout_s: float = 10.0) -> None:
        """Push what is batched down to the sinks (waits at most ``timeout_s``)."""
        self.stream.flush(timeout_sec=timeout_s)

    def close(self, timeout_s: float = 10.0, optimize: bool = True) -> None:
        """Flush, finalize files and disconnect; the served children stay until
        :meth:`stop_serving`. Safe to call twice.

        Args:
            timeout_s: How long to wait for the flush, s.
            optimize: Compact the saved ``.rrd`` files (``rerun rrd optimize``).
        """
        if self._closed:
            return
        self._closed = True
        try:
            self.stream.flush(timeout_sec=timeout_s)
        except Exception as exc:  # a stalled sink must not hide the run's result
            log.warning("rerun: flushing the recording failed: %s", exc)
        self.stream.disconnect()
        if optimize:
            for spec in self.sinks:
                if spec.kind is SinkKind.SAVE and spec.path is not None and spec.path.is_file():
                    optimize_rrd(spec.path)

    def stop_serving(self) -> None:
        """End the ``rerun --serve-web`` children this recording started."""
        while self.served:
            self.served.pop().close()

    def linger(self, out: Callable[[str], None]) -> None:
        """Keep the web viewer serving until Ctrl-C (if this recording serves one), then stop it.

        Only for the command line: it waits for SIGINT on the main thread.
        """
        if not self.served:
            return
        for served in self.served:
            out(f"web viewer serving at {served.web_url}; Ctrl-C to stop")
        try:
            wait_for_sigint(lambda: True)
        finally:
            self.stop_serving()


def _nanoseconds(seconds: FloatArray) -> npt.NDArray[np.timedelta64]:
    """Seconds as rounded nanoseconds (Rerun's own float conversion truncates)."""
    return np.round(seconds * 1e9).astype(np.int64).astype("timedelta64[ns]")


def open_recording(
    sinks: Sequence[SinkSpec],
    blueprint: rrb.Blueprint,
    name: str,
    styles: Mapping[str, rr.AsComponents] | None = None,
    recording_id: str | None = None,
    server_memory_limit: str = DEFAULT_SERVER_MEMORY_LIMIT,
    write_footer: bool = True,
) -> Recording:
    """Open a recording streaming to ``sinks``, send its blueprint and series styles.

    Args:
        sinks: Where the recording goes (at least one).
        blueprint: The layout, sent once now.
        name: The recording's name in the viewer.
        styles: Legend names and colours per entity path (logged static).
        recording_id: Rerun recording id (default: a new UUID).
        server_memory_limit: What a served web viewer's gRPC server (``serve`` sinks) keeps
            for browsers that connect later (Rerun's ``--server-memory-limit``).
        write_footer: Saved files get Rerun's footer (a manifest of every chunk) when they
            close. False for a live run's files: the file sink keeps that manifest in memory
            until the file closes, about 0.5 kB per chunk, i.e. megabytes per minute of
            dashboard (``tools/soak.py``, docs/telemetry.md); :meth:`Recording.close` then
            has ``rerun rrd optimize`` write the compacted file with its footer.

    Raises:
        TelemetryError: a sink could not be opened (a viewer did not start, a bad path).
    """
    if not sinks:
        raise TelemetryError("a recording needs at least one sink")
    disable_rerun_analytics()
    stream = rr.RecordingStream(
        APPLICATION_ID, recording_id=recording_id or uuid.uuid4().hex, send_properties=True
    )
    recording = Recording(stream, tuple(sinks))
    rerun_sinks: list[Any] = []
    try:
        for spec in sinks:
            rerun_sinks.append(_open_sink(spec, recording, server_memory_limit, write_footer))
        stream.set_sinks(*rerun_sinks)
    except TelemetryError:
        recording.close()
        recording.stop_serving()
        raise
    except (OSError, ValueError, RuntimeError) as exc:
        recording.close()
        recording.stop_serving()
        raise TelemetryError(f"cannot open the Rerun sinks: {exc}") from exc
    stream.send_recording_name(name)
    stream.send_blueprint(blueprint, make_active=True, make_default=True)
    if styles:
        recording.log_static(styles)
    return recording


def _open_sink(
    spec: SinkSpec, recording: Recording, server_memory_limit: str, write_footer: bool
) -> Any:
    if spec.kind is SinkKind.SAVE:
        if spec.path is None:
            raise TelemetryError("a save sink needs a path")
        spec.path.parent.mkdir(parents=True, exist_ok=True)
        return rr.FileSink(spec.path, write_footer=write_footer)
    if spec.kind is SinkKind.CONNECT:
        return rr.GrpcSink(spec.url)
    if spec.kind is SinkKind.SPAWN:
        viewer = spawn_viewer(spec.grpc_port)
        recording.spawned.append(viewer)
        return rr.GrpcSink(viewer.grpc_url)
    served = serve_web(spec.grpc_port, spec.web_port, server_memory_limit=server_memory_limit)
    recording.served.append(served)
    return rr.GrpcSink(served.grpc_url)


def record(
    sinks: Sequence[SinkSpec],
    blueprint: rrb.Blueprint,
    name: str,
    styles: Mapping[str, rr.AsComponents],
    batches: Iterable[Batch],
) -> Recording:
    """Open a recording, send ``batches``, close it (an offline run: sim, paper, replay).

    The returned recording is closed; its served web viewers (``serve``) keep running until
    :meth:`Recording.linger` or :meth:`Recording.stop_serving`.

    Raises:
        TelemetryError: a sink could not be opened.
    """
    recording = open_recording(sinks, blueprint, name, styles)
    try:
        for batch in batches:
            recording.send(batch)
    finally:
        recording.close()
    return recording
