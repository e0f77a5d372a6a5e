"""The telemetry process: everything a run records, outside the control loop's process.

The loop's process writes three shared-memory rings (:mod:`exohil.telemetry.layout`) and
starts this module as a child (``python -m exohil.telemetry.process``), handing it a
:class:`ProcessSpec` as the first line of its standard input. The child attaches the rings
and runs two worker threads, each draining its rings at ``batch_rate_hz``:

* the *dashboard* worker turns tick records back into
  :class:`~exohil.telemetry.sample.TickSample`, builds the dashboard's column
  :class:`~exohil.telemetry.columns.Batch` (with notices of ticks lost) and hands it to every
  :class:`BatchSink` (the Rerun recording: ``.rrd`` file, viewers, the served web viewer);
* the *CAN-log* worker writes the frames and the tick index.

They are separate so that a stalled viewer cannot stop the CAN log. After each batch both
flush their files, so a recording ends at most one batch period (0.5 s) before the moment
this process or the daemon was killed. Every ``segment_s`` of daemon time the files start a
new segment (``recording.001.rrd``, ``can.001.log`` …).

Protocol on the pipes (one JSON object per line): the child answers the spec with
``{"ready": [lines for the operator]}`` or ``{"error": "…"}``; the parent writes
``{"cmd": "finish"}`` at the end of the run (the child drains the rings, closes its files and
answers ``{"summary": {…}}``) and ``{"cmd": "exit"}`` (or closes the pipe) to end it, which
also stops a served web viewer. If the parent dies, standard input reaches end-of-file: the
child drains what the rings hold, closes its files and exits. SIGINT and SIGTERM are ignored
(a Ctrl-C at the terminal, or a service manager's stop, reaches the whole process group: the
daemon decides when telemetry ends, after its controlled stop); the served web viewer's
server ignores SIGINT too but ends on SIGTERM.
"""

import contextlib
import json
import logging
import queue
import select
import signal
import subprocess
import sys
import threading
import time
from collections.abc import Callable, Sequence
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import IO, Any, Protocol

from exohil.daemon.core import ModeChange
from exohil.safety import JointLimits
from exohil.telemetry.analytics import analytics_environment
from exohil.telemetry.canlog import CanLogWriter
from exohil.telemetry.columns import INFO, Batch, Note, SampleColumns
from exohil.telemetry.layout import (
    EVENT_DTYPE,
    FRAME_DTYPE,
    TICK_DTYPE,
    Event,
    events_from,
    frames_from,
    marks_from,
    samples_from,
)
from exohil.telemetry.params import DEFAULT_SERVER_MEMORY_LIMIT
from exohil.telemetry.ring import RingReader
from exohil.telemetry.sample import TappedFrame, TickMark
from exohil.telemetry.segments import segment_path
from exohil.telemetry.sinks import SinkKind, SinkSpec, TelemetryError
from exohil.telemetry.table import TickTableSink
from exohil.telemetry.viewer import optimize_rrd

log = logging.getLogger(__name__)

_FRAMES_PER_TAKE = 20_000
_TICKS_PER_TAKE = 5_000


class BatchSink(Protocol):
    """Where the dashboard worker sends column batches (a Rerun recording, a table, a test
    double)."""

    def send(self, batch: Batch) -> None:
        """Send one batch (may block; the loop never waits for it)."""
        ...

    def flush(self) -> None:
        """Make what was sent durable (written to its files) before returning."""
        ...

    def close(self) -> None:
        """Flush and close."""
        ...


@dataclass(frozen=True)
class ProcessSpec:
    """What the telemetry process records (JSON on its standard input).

    Attributes:
        ticks: Name of the tick ring's shared-memory block.
        frames: Name of the frame ring's block (None: no CAN log).
        events: Name of the event ring's block.
        folder: The run folder.
        name: The recording's name in the viewer.
        rate_hz: The loop's rate, Hz.
        wall_offset_s: Wall-clock minus the daemon's monotonic time, s.
        sinks: Rerun sinks (the run folder's ``.rrd`` first, when recorded).
        can_log: The CAN log's path (None: none).
        channel: Interface name written with each frame.
        batch_rate_hz: How often the workers drain the rings, Hz.
        max_batch: Ticks in one dashboard batch at most.
        segment_s: Daemon time after which the files start a new segment, s (None: never).
        server_memory_limit: What a served web viewer's gRPC server keeps for late browsers
            (Rerun's ``--server-memory-limit``).
        table: Write the per-tick table into ``folder`` (:mod:`exohil.telemetry.table`; one
            for the whole run, not segmented: it is a folder of files already).
        limits: The joints' safety limits (``JointLimits`` fields), drawn on the dashboard.
    """

    ticks: str
    frames: str | None
    events: str
    folder: str
    name: str
    rate_hz: float
    wall_offset_s: float
    sinks: tuple[dict[str, Any], ...] = ()
    can_log: str | None = None
    channel: str = ""
    batch_rate_hz: float = 2.0
    max_batch: int = 1000
    segment_s: float | None = None
    server_memory_limit: str = DEFAULT_SERVER_MEMORY_LIMIT
    table: bool = False
    limits: tuple[dict[str, Any], ...] = ()

    def to_json(self) -> str:
        """One line of JSON."""
        return json.dumps(asdict(self))

    @staticmethod
    def from_json(text: str) -> "ProcessSpec":
        """Parse :meth:`to_json`'s line."""
        data = json.loads(text)
        data["sinks"] = tuple(data["sinks"])
        data["limits"] = tuple(data["limits"])
        return ProcessSpec(**data)

    def joint_limits(self) -> tuple[JointLimits, ...] | None:
        """:attr:`limits` as ``JointLimits`` (None: none given)."""
        if not self.limits:
            return None
        fields: list[dict[str, Any]] = [
            {k: tuple(v) if isinstance(v, list) else v for k, v in d.items()} for d in self.limits
        ]
        return tuple(JointLimits(**f) for f in fields)


def sink_to_json(spec: SinkSpec) -> dict[str, Any]:
    """A Rerun sink as JSON data (:func:`sink_from_json` reads it back)."""
    return {
        "kind": spec.kind.value,
        "url": spec.url,
        "path": None if spec.path is None else str(spec.path),
        "grpc_port": spec.grpc_port,
        "web_port": spec.web_port,
    }


def sink_from_json(data: dict[str, Any]) -> SinkSpec:
    """Read :func:`sink_to_json`'s data."""
    path = data["path"]
    return SinkSpec(
        SinkKind(data["kind"]),
        data["url"],
        None if path is None else Path(path),
        int(data["grpc_port"]),
        int(data["web_port"]),
    )


@dataclass
class ChildSummary:
    """What the telemetry process did (merged into the run's telemetry summary).

    Attributes:
        samples_sent: Ticks sent to the sinks.
        samples_lost: Ticks the dashboard worker found overwritten in the ring (it fell
            behind by more than the ring holds).
        frames_logged: Frames written to the CAN log.
        frames_lost: Frames found overwritten before the CAN log took them.
        batches: Batches sent to the sinks.
        sink_errors: Batches a sink raised on (logged, their ticks lost).
        stalled: A worker was still blocked when the process was asked to finish.
        rrd: ``.rrd`` files written (every segment).
        can_logs: CAN logs written (every segment).
        tick0_wall_s: Wall-clock time of tick 0's deadline (the first record's), s.
        dashboard_busy_s: Time the dashboard worker spent converting and sending, s.
        canlog_busy_s: Time the CAN-log worker spent writing, s.
    """

    samples_sent: int = 0
    samples_lost: int = 0
    frames_logged: int = 0
    frames_lost: int = 0
    batches: int = 0
    sink_errors: int = 0
    stalled: bool = False
    rrd: list[str] = field(default_factory=list)
    can_logs: list[str] = field(default_factory=list)
    tick0_wall_s: float | None = None
    dashboard_busy_s: float = 0.0
    canlog_busy_s: float = 0.0


class _Worker:
    """A thread calling ``drain`` at a fixed rate until stopped (then once more)."""

    def __init__(self, name: str, drain: Callable[[], None], period_s: float) -> None:
        self._drain = drain
        self._period_s = period_s
        self._stop = threading.Event()
        self.errors = 0
        self.busy_s = 0.0
        self._thread = threading.Thread(target=self._run, name=name, daemon=True)

    def start(self) -> None:
        self._thread.start()

    def _run(self) -> None:
        while not self._stop.wait(self._period_s):
            self._once()
        self._once()

    def _once(self) -> None:
        started = time.perf_counter()
        try:
            self._drain()
        except Exception:  # a failing sink must not kill the worker
            self.errors += 1
            if self.errors == 1:
                log.exception("telemetry: %s failed (its items are lost)", self._thread.name)
        finally:
            self.busy_s += time.perf_counter() - started

    def stop(self, timeout_s: float) -> bool:
        """Ask the worker to finish after a last drain; False if it is still blocked."""
        self._stop.set()
        if self._thread.is_alive():
            self._thread.join(timeout_s)
        return not self._thread.is_alive()


#: Opens the batch sinks of segment ``index`` (0, 1, …): the sinks, and the files they write.
SinkFactory = Callable[[int], tuple[list[BatchSink], list[Path]]]


def all_of(*factories: SinkFactory) -> SinkFactory:
    """One factory opening the sinks of every one of ``factories`` (in this order)."""

    def open_segment(index: int) -> tuple[list[BatchSink], list[Path]]:
        sinks: list[BatchSink] = []
        paths: list[Path] = []
        for factory in factories:
            more, written = factory(index)
            sinks += more
            paths += written
        return sinks, paths

    return open_segment


class Recorder:
    """The two workers and their sinks (the body of the telemetry process; also usable in
    one process, as tests do).

    Args:
        spec: What to record.
        sinks: Opens the batch sinks of one segment (0, 1, …); returns them and the files
            they write (:data:`SinkFactory`, :func:`all_of`).
        can_log: Opens the CAN log of one segment (None: no CAN log).
        other_process: The rings' writer is another process.
    """

    def __init__(
        self,
        spec: ProcessSpec,
        sinks: "SinkFactory",
        can_log: Callable[[int], CanLogWriter] | None,
        other_process: bool = True,
    ) -> None:
        self.spec = spec
        self.summary = ChildSummary()
        self._open_sinks = sinks
        self._open_can_log = can_log
        self._ticks = RingReader(spec.ticks, TICK_DTYPE, other_process)
        self._events = RingReader(spec.events, EVENT_DTYPE, other_process)
        self._frames = RingReader(spec.frames, FRAME_DTYPE, other_process) if spec.frames else None
        # the CAN log's own reader of the tick ring: where each tick's frames end
        self._marks = (
            RingReader(spec.ticks, TICK_DTYPE, other_process, publish=False)
            if spec.frames
            else None
        )
        self._unmarked: list[tuple[int, TappedFrame]] = []
        self._dt_s = 1.0 / spec.rate_hz
        self._columns: SampleColumns | None = None
        self._pending: list[Event] = []
        self._reported_lost = 0
        self._reported_frames_lost = 0
        self._sink_segment = -1
        self._sinks: list[BatchSink] = []
        self._log_segment = -1
        self._log: CanLogWriter | None = None
        self._frames_closed = 0
        self._origin_s: float | None = None
        period = 1.0 / spec.batch_rate_hz
        self._dashboard = _Worker("telemetry-dashboard", self._drain_ticks, period)
        self._canlog = _Worker("telemetry-canlog", self._drain_frames, period)

    def open(self) -> None:
        """Open segment 0's sinks and CAN log (raises TelemetryError when one cannot)."""
        self._segment_sinks(0)
        if self._frames is not None and self._open_can_log is not None:
            self._segment_log(0)

    def start(self) -> None:
        """Start the workers."""
        self._dashboard.start()
        self._canlog.start()

    def _segment(self, tick: int) -> int:
        """The segment tick ``tick`` belongs to (by tick index: skipped ticks count, so a
        segment is ``segment_s`` of the loop's time however late it ran)."""
        if self.spec.segment_s is None:
            return 0
        return max(0, tick) // max(1, round(self.spec.segment_s * self.spec.rate_hz))

    def _segment_sinks(self, index: int) -> None:
        for sink in self._sinks:
            sink.close()
        self._sinks, rrd = self._open_sinks(index)
        self.summary.rrd += [str(p) for p in rrd]
        self._sink_segment = index

    def _segment_log(self, index: int) -> None:
        if self._log is not None:
            self._log.close()
            self._frames_closed += self._log.frames
        assert self._open_can_log is not None
        self._log = self._open_can_log(index)
        self.summary.can_logs.append(str(self._log.path))
        self._log_segment = index

    # -- dashboard worker ---------------------------------------------------------------

    def _drain_ticks(self) -> None:
        while True:
            records, _ = self._ticks.take(self.spec.max_batch)
            events, _ = self._events.take(10_000)
            self._pending += events_from(events)
            if not len(records):
                return
            segments = [self._segment(t) for t in records["tick"].tolist()]
            start = 0
            for i in range(1, len(segments) + 1):  # a batch never straddles a segment's start
                if i == len(segments) or segments[i] != segments[start]:
                    self._send(records[start:i])
                    start = i
            if len(records) < self.spec.max_batch:
                return

    def _send(self, records: Any) -> None:
        if self._origin_s is None:
            changes = [e for e in self._pending if isinstance(e, ModeChange)]
            first_t = float(records["t_s"][0])
            self._origin_s = changes[0].t_s if changes else first_t
            first_tick = int(records["tick"][0])
            # tick k's deadline is origin + (k + 1) period (the loop starts one period later)
            self.summary.tick0_wall_s = first_t - first_tick * self._dt_s + self.spec.wall_offset_s
        if self._columns is None:
            self._columns = SampleColumns(
                self._origin_s, self.spec.wall_offset_s, self.spec.joint_limits()
            )
        segment = self._segment(int(records["tick"][0]))
        if segment != self._sink_segment:
            self._segment_sinks(segment)
            tick = int(records["tick"][0])
            text = f"telemetry: segment {segment} of the recording starts at tick {tick}"
            self._columns.extra.append(Note(float(records["t_s"][0]), tick, text, INFO))
        last_tick = int(records["tick"][-1])
        now = [e for e in self._pending if e.tick <= last_tick]
        self._pending = [e for e in self._pending if e.tick > last_tick]
        lost = self._ticks.lost
        samples = samples_from(records, now, lost)
        notes: list[Note] = []
        first = samples[0]
        if lost > self._reported_lost:
            notes.append(
                Note(
                    first.t_s,
                    first.tick,
                    f"telemetry: {lost - self._reported_lost} ticks lost before tick "
                    f"{first.tick} (the telemetry process fell behind); {lost} in total",
                )
            )
            self._reported_lost = lost
        frames_lost = self._frames.lost if self._frames is not None else 0
        if frames_lost > self._reported_frames_lost:
            notes.append(
                Note(
                    first.t_s,
                    first.tick,
                    f"telemetry: {frames_lost - self._reported_frames_lost} frames not "
                    f"logged (the CAN log could not keep up); {frames_lost} in total",
                )
            )
            self._reported_frames_lost = frames_lost
        batch = self._columns.batch(samples, notes)
        for sink in self._sinks:
            try:
                sink.send(batch)
                sink.flush()
            except Exception:
                self.summary.sink_errors += 1
                if self.summary.sink_errors == 1:
                    log.exception("telemetry: a sink failed (its batch is lost)")
        self.summary.batches += 1
        self.summary.samples_sent += len(samples)
        self.summary.samples_lost = lost

    # -- CAN-log worker -----------------------------------------------------------------

    def _drain_frames(self) -> None:
        if self._frames is None or self._marks is None or self._log is None:
            return
        while True:
            # ticks first: every frame a tick record counts was published before it
            marks, _ = self._marks.take(_TICKS_PER_TAKE)
            records, _ = self._frames.take(_FRAMES_PER_TAKE)
            if len(records):
                seqs = records["seq"].tolist()
                frames = frames_from(records, self.spec.wall_offset_s, self.spec.channel)
                self._unmarked += zip(seqs, frames, strict=True)
            self._write(marks_from(marks))
            if len(marks) < _TICKS_PER_TAKE and len(records) < _FRAMES_PER_TAKE:
                break
        self._log.flush()
        self.summary.frames_logged = self._frames_closed + self._log.frames
        self.summary.frames_lost = self._frames.lost

    def _write(self, marks: Sequence[tuple[int, TickMark]]) -> None:
        """Write the frames of each tick, then its mark; a new segment starts after the mark
        that ends one. Frames of ticks not read yet wait for their mark."""
        pending = self._unmarked
        taken = 0
        for end, mark in marks:
            upto = taken
            while upto < len(pending) and pending[upto][0] < end:
                upto += 1
            assert self._log is not None
            self._log.write([frame for _, frame in pending[taken:upto]] + [mark])
            taken = upto
            segment = self._segment(mark.tick + 1)
            if segment != self._log_segment:
                self._segment_log(segment)
        self._unmarked = pending[taken:]

    # -- end ----------------------------------------------------------------------------

    def finish(self, timeout_s: float) -> ChildSummary:
        """Drain the rings a last time, close the files and sinks; the summary."""
        dashboard_done = self._dashboard.stop(timeout_s)
        canlog_done = self._canlog.stop(timeout_s)
        if canlog_done and self._log is not None:
            # the worker has ended after its last drain, which took every tick's mark: what is
            # left came after the last tick (the loop's disable frames). Written here, not by
            # a drain that saw the finish request: a periodic drain in progress then may not
            # have taken the marks of the frames it holds yet.
            self._log.write([frame for _, frame in self._unmarked])
            self._unmarked = []
            self._log.close()
        if dashboard_done:
            for sink in self._sinks:
                sink.close()
        s = self.summary
        s.stalled = not (dashboard_done and canlog_done)
        s.sink_errors += self._dashboard.errors + self._canlog.errors
        s.dashboard_busy_s = self._dashboard.busy_s
        s.canlog_busy_s = self._canlog.busy_s
        if self._log is not None:
            s.frames_logged = self._frames_closed + self._log.frames
        s.samples_lost = self._ticks.lost
        if self._frames is not None:
            s.frames_lost = self._frames.lost
        return s

    def release(self) -> None:
        """Detach the rings."""
        self._ticks.close()
        self._events.close()
        if self._frames is not None:
            self._frames.close()
        if self._marks is not None:
            self._marks.close()


# -- the parent's handle ---------------------------------------------------------------------


class TelemetryChild:
    """The running telemetry process, seen from the daemon (made by :meth:`spawn`)."""

    def __init__(self, process: "subprocess.Popen[str]") -> None:
        self._process = process

    @staticmethod
    def spawn(spec: ProcessSpec, timeout_s: float) -> "tuple[TelemetryChild, list[str]]":
        """Start ``python -m exohil.telemetry.process`` with ``spec`` and wait until it has
        opened its sinks; the handle and the child's lines for the operator.

        Raises:
            TelemetryError: the child reported an error or did not start within ``timeout_s``.
        """
        env = analytics_environment()
        # Rerun warns about every footerless file the run writes (on purpose: RerunSegments)
        env.setdefault("RUST_LOG", "warn,re_log_encoding::rrd::file_sink=error")
        process = subprocess.Popen(
            [sys.executable, "-m", "exohil.telemetry.process"],
            stdin=subprocess.PIPE,
            stdout=subprocess.PIPE,
            text=True,
            encoding="utf-8",
            env=env,
        )
        child = TelemetryChild(process)
        assert process.stdin is not None
        process.stdin.write(spec.to_json() + "\n")
        process.stdin.flush()
        answer = child._answer(timeout_s)
        if answer is None or "ready" not in answer:
            child.exit(1.0)
            why = "did not start" if answer is None else answer.get("error", answer)
            raise TelemetryError(f"the telemetry process {why}")
        return child, [str(x) for x in answer["ready"]]

    @property
    def pid(self) -> int:
        """Its process id."""
        return self._process.pid

    @property
    def returncode(self) -> int | None:
        """Its exit status once it ended (negative: the signal that killed it)."""
        return self._process.returncode

    def poll(self) -> int | None:
        """Its exit status if it ended, else None (a non-blocking ``waitpid``)."""
        return self._process.poll()

    def _send(self, command: str) -> bool:
        stdin = self._process.stdin
        if stdin is None or stdin.closed:
            return False
        try:
            stdin.write(json.dumps({"cmd": command}) + "\n")
            stdin.flush()
        except (BrokenPipeError, OSError):
            return False
        return True

    def _answer(self, timeout_s: float) -> dict[str, Any] | None:
        stdout = self._process.stdout
        if stdout is None:
            return None
        ready, _, _ = select.select([stdout], [], [], timeout_s)
        if not ready:
            return None
        line = stdout.readline()
        if not line:
            return None
        answer: dict[str, Any] = json.loads(line)
        return answer

    def finish(self, timeout_s: float) -> ChildSummary | None:
        """Ask it to drain the rings and close its files; its summary (None: it did not
        answer within ``timeout_s``, or is gone)."""
        if self.poll() is not None or not self._send("finish"):
            return None
        answer = self._answer(timeout_s)
        if answer is None or "summary" not in answer:
            return None
        return ChildSummary(**answer["summary"])

    def exit(self, timeout_s: float) -> None:
        """End it (a served web viewer with it): ask, then SIGKILL after ``timeout_s``; safe
        to call twice."""
        if self.poll() is None:
            self._send("exit")
            if self._process.stdin is not None:
                with contextlib.suppress(OSError):
                    self._process.stdin.close()
            try:
                self._process.wait(timeout_s)
            except subprocess.TimeoutExpired:
                log.warning("telemetry process %d did not exit: killing it", self.pid)
                self._process.kill()
                self._process.wait(timeout_s)
        for pipe in (self._process.stdin, self._process.stdout):
            if pipe is not None and not pipe.closed:
                with contextlib.suppress(OSError):
                    pipe.close()


# -- the child process -----------------------------------------------------------------------


class _RecordingSink:
    """A Rerun recording as a :class:`BatchSink` (flushes to its files after each batch).

    Args:
        recording: The recording.
        compact: Takes the saved ``.rrd`` files when the recording has closed (None: the
            recording compacts them itself as it closes).
    """

    def __init__(self, recording: Any, compact: "Callable[[list[Path]], None] | None" = None):
        self.recording = recording
        self._compact = compact

    def send(self, batch: Batch) -> None:
        self.recording.send(batch)

    def flush(self) -> None:
        self.recording.flush()

    def close(self) -> None:
        if self._compact is None:
            self.recording.close()
            return
        self.recording.close(optimize=False)
        saved = [s.path for s in self.recording.sinks if s.kind is SinkKind.SAVE and s.path]
        self._compact(saved)


class _Compactor:
    """Compacts closed ``.rrd`` files (:func:`~exohil.telemetry.viewer.optimize_rrd`, which
    also writes the footer the live files lack) one after the other, on a thread of its own:
    at a segment's end the dashboard worker goes on while the segment's file is compacted."""

    def __init__(self) -> None:
        self._queue: queue.Queue[Path | None] = queue.Queue()
        self._ending = False
        self._thread = threading.Thread(target=self._run, name="telemetry-compactor", daemon=True)
        self._thread.start()

    def submit(self, paths: list[Path]) -> None:
        """Compact ``paths`` after the files submitted before."""
        for path in paths:
            self._queue.put(path)

    def _run(self) -> None:
        while (path := self._queue.get()) is not None:
            if path.is_file():
                optimize_rrd(path)

    def finish(self, timeout_s: float) -> bool:
        """Compact what was submitted, then end; False if still compacting after
        ``timeout_s`` (call again to wait more)."""
        if not self._ending:
            self._ending = True
            self._queue.put(None)
        self._thread.join(timeout_s)
        return not self._thread.is_alive()


class RerunSegments:
    """Opens the Rerun recordings of each segment: the segment's ``.rrd`` files in a
    recording of their own, and the live sinks (viewers, the served web viewer) once, in a
    recording kept across segments; all with one recording id, so a viewer shows one run.

    Args:
        spec: The process spec (its ``sinks``).
        lines: Where the operator's lines about the sinks go.
    """

    def __init__(self, spec: ProcessSpec, lines: list[str]) -> None:
        specs = [sink_from_json(s) for s in spec.sinks]
        self._files = [s.path for s in specs if s.kind is SinkKind.SAVE and s.path is not None]
        self._live = [s for s in specs if s.kind is not SinkKind.SAVE]
        self._name = spec.name
        self._server_memory_limit = spec.server_memory_limit
        self._lines = lines
        self._id: str | None = None
        self.live: _LiveSink | None = None
        self._compactor: _Compactor | None = None

    def __call__(self, index: int) -> tuple[list[BatchSink], list[Path]]:
        """The sinks of segment ``index`` and the ``.rrd`` files it writes."""
        if not (self._files or self._live):
            return [], []
        try:
            from exohil.telemetry import dashboard  # noqa: PLC0415 - needs rerun-sdk
            from exohil.telemetry.recording import open_recording  # noqa: PLC0415
        except ImportError as exc:
            if index == 0:
                log.warning("no dashboard and no .rrd: rerun-sdk is not installed (%s)", exc)
            return [], []

        blueprint, styles = dashboard.daemon_blueprint(), dashboard.daemon_styles()
        sinks: list[BatchSink] = []
        paths = [segment_path(p, index) for p in self._files]
        if paths:
            specs = [SinkSpec(SinkKind.SAVE, path=p) for p in paths]
            # no footer while the run writes (memory per chunk); compacted with one at close
            recording = open_recording(
                specs, blueprint, self._name, styles, self._id, write_footer=False
            )
            self._id = recording.stream.get_recording_id()
            if self._compactor is None:
                self._compactor = _Compactor()
            sinks.append(_RecordingSink(recording, self._compactor.submit))
            if index == 0:
                self._lines += recording.describe()
        if self._live and self.live is None:
            recording = open_recording(
                self._live,
                blueprint,
                self._name,
                styles,
                self._id,
                server_memory_limit=self._server_memory_limit,
            )
            self._id = recording.stream.get_recording_id()
            self.live = _LiveSink(recording)
            self._lines += recording.describe()
        if self.live is not None:
            sinks.append(self.live)
        return sinks, paths

    def wait_compacted(self, timeout_s: float) -> None:
        """Wait until the closed segments' files are compacted, at most ``timeout_s`` (a
        file whose compaction the end of this process interrupts stays as written: footerless
        and readable)."""
        if self._compactor is not None and not self._compactor.finish(timeout_s):
            log.warning("telemetry: .rrd compaction still running after %g s", timeout_s)

    def close_live(self) -> None:
        """Close the live recording and stop a served web viewer."""
        if self.live is not None:
            self.live.recording.close()
            self.live.recording.stop_serving()
            self.live = None


class TableSegments:
    """Opens the per-tick table once, for the whole run (:class:`TickTableSink` is a folder
    of complete Parquet files already, compacted as the run goes): every segment gets the same
    sink, whose :meth:`close` at a segment's end does nothing; :meth:`close_table` closes it.

    Args:
        folder: The run folder (the table goes into ``ticks/`` there).
        lines: Where the operator's line about the table goes.
    """

    def __init__(self, folder: Path, lines: list[str]) -> None:
        self._folder = folder
        self._lines = lines
        self.table: TickTableSink | None = None

    def __call__(self, index: int) -> tuple[list[BatchSink], list[Path]]:
        """The table's sink (opened with segment 0); it writes no ``.rrd``."""
        if self.table is None:
            self.table = TickTableSink(self._folder)
            self._lines.append(f"tick table: {self.table.path}/")
        return [_RunLongSink(self.table)], []

    def close_table(self) -> None:
        """Merge and close the table (the end of the run)."""
        if self.table is not None:
            self.table.close()
            self.table = None


class _RunLongSink:
    """A sink kept across segments: a segment's end does not close it."""

    def __init__(self, inner: BatchSink) -> None:
        self.inner = inner

    def send(self, batch: Batch) -> None:
        self.inner.send(batch)

    def flush(self) -> None:
        self.inner.flush()

    def close(self) -> None:
        """Closed at the end of the run by its owner, not at a segment's end."""


class _LiveSink(_RecordingSink):
    """The live viewers' recording: kept open across segments, closed by
    :meth:`RerunSegments.close_live`."""

    def flush(self) -> None:
        """Nothing to make durable (the viewers have it)."""

    def close(self) -> None:
        """Closed at the end of the process, not at a segment's end."""


def _reply(out: IO[str], data: dict[str, Any]) -> None:
    out.write(json.dumps(data, default=str) + "\n")
    out.flush()


def _ignore(signum: int, frame: object) -> None:
    """A signal handler that does nothing."""


def ignore_stop_signals() -> None:
    """Let SIGINT and SIGTERM not end this process: the daemon decides when telemetry ends.

    SIGINT is ignored outright, and so stays ignored in the served web viewer's server (an
    ignored signal stays ignored across ``exec``: a Ctrl-C at the terminal must not end the
    viewer the daemon lingers with). SIGTERM is caught and dropped instead: a caught signal is
    reset to its default across ``exec``, so that server still ends on the SIGTERM that
    :meth:`~exohil.telemetry.viewer.ServedViewer.close` sends it (ignored, it cost every
    served run the 5 s wait before the SIGKILL).
    """
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    signal.signal(signal.SIGTERM, _ignore)


def main(argv: Sequence[str] | None = None) -> int:
    """The telemetry process: read the spec, record until told to finish (or orphaned)."""
    ignore_stop_signals()
    logging.basicConfig(level=logging.WARNING, format="telemetry: %(levelname)s %(message)s")
    stdin, stdout = sys.stdin, sys.stdout
    spec = ProcessSpec.from_json(stdin.readline())
    lines: list[str] = []
    rerun = RerunSegments(spec, lines)
    # every BatchSink of a segment (another one is one more factory)
    table = TableSegments(Path(spec.folder), lines) if spec.table else None
    open_sinks = all_of(rerun, table) if table is not None else all_of(rerun)
    can_log_factory: Callable[[int], CanLogWriter] | None = None
    if spec.can_log is not None:
        base = Path(spec.can_log)

        def can_log_factory(index: int) -> CanLogWriter:
            return CanLogWriter(segment_path(base, index), spec.channel, spec.wall_offset_s)

        lines.append(f"CAN log: {base}")
    recorder = Recorder(spec, open_sinks, can_log_factory)
    try:
        recorder.open()
    except (TelemetryError, OSError, ImportError) as exc:
        _reply(stdout, {"error": str(exc)})
        return 2
    recorder.start()
    _reply(stdout, {"ready": lines})
    finished = False
    for line in stdin:
        command = json.loads(line).get("cmd")
        if command == "finish" and not finished:
            finished = True
            summary = recorder.finish(timeout_s=10.0)
            rerun.wait_compacted(timeout_s=15.0)
            if table is not None:
                table.close_table()
            _reply(stdout, {"summary": asdict(summary)})
        elif command == "exit":
            break
    if not finished:  # orphaned: the daemon died
        recorder.finish(timeout_s=10.0)
        rerun.wait_compacted(timeout_s=60.0)
        if table is not None:
            table.close_table()
    rerun.close_live()
    rerun.wait_compacted(timeout_s=8.0)  # the daemon kills this process 10 s after "exit"
    recorder.release()
    return 0


if __name__ == "__main__":
    sys.exit(main())
