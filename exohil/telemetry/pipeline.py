"""Live telemetry of a daemon run: the loop offers, two worker threads send and write.

On the loop thread :meth:`Telemetry.on_tick` takes references and floats from the loop and
the core into a :class:`~exohil.telemetry.sample.TickSample` and offers it to a bounded
buffer; :meth:`Telemetry.tap` (fed by :class:`~exohil.telemetry.canlog.TappedBus`) offers each
frame to another. Neither blocks, calls Rerun or formats text.

A *dashboard* worker drains the samples twice a second into column batches
for the recording; a *CAN-log* worker writes the frames. They are separate so that a stalled
viewer connection cannot stop the CAN log. When a worker cannot keep up, its buffer fills and
further items are dropped and counted: the count of dropped samples is a per-tick series of
the dashboard (``telemetry/dropped_samples``), a notice in its event log and a field of
:class:`TelemetrySummary` (the run summary).

The workers run at normal scheduling priority even when the loop's thread was given
SCHED_FIFO (threads inherit it).
"""

import logging
import os
import threading
import time
from collections.abc import Callable, Sequence
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Generic, Protocol, TypeVar

from exohil.daemon.core import DaemonCore, FaultRecord, ModeChange
from exohil.daemon.loop import ControlLoop
from exohil.daemon.requests import DeliveredRequest
from exohil.telemetry.buffer import DropBuffer
from exohil.telemetry.canlog import CanLogWriter
from exohil.telemetry.columns import Batch, Event, Note, SampleColumns
from exohil.telemetry.sample import TappedFrame, TickMark, TickSample

log = logging.getLogger(__name__)

T = TypeVar("T")


class BatchSink(Protocol):
    """Where the dashboard worker sends column batches (a Rerun recording, or a test double)."""

    def send(self, batch: Batch) -> None:
        """Send one batch (may block; the loop never waits for it)."""
        ...

    def close(self) -> None:
        """Flush and close."""
        ...


@dataclass(frozen=True, slots=True)
class TelemetrySettings:
    """How telemetry buffers and batches.

    Attributes:
        batch_rate_hz: How often the workers drain their buffers, Hz. Twice a second: a
            dashboard batch then carries about 500 ticks at 1 kHz, and the live dashboard is
            up to half a second behind (Rerun's native memory grows with the number of sends:
            ``tools/bench_memory.py``, docs/telemetry.md).
        buffer_s: Samples held while a sink stalls before they are dropped, in seconds of
            ticks (the capacity is ``buffer_s`` × the loop rate).
        frames_per_tick: Frame-buffer capacity per buffered tick.
        max_batch: Samples sent in one batch at most (a backlog goes in several).
        close_timeout_s: How long :meth:`Telemetry.close` waits for each worker, s.
    """

    batch_rate_hz: float = 2.0
    buffer_s: float = 5.0
    frames_per_tick: int = 16
    max_batch: int = 1000
    close_timeout_s: float = 10.0


@dataclass
class TelemetrySummary:
    """What telemetry did in a run (the ``telemetry`` section of the run summary).

    Attributes:
        samples_offered: Ticks offered by the loop.
        samples_dropped: Ticks dropped because the dashboard sink stalled.
        samples_sent: Ticks sent to the recording.
        frames_offered: Frames offered by the bus tap.
        frames_dropped: Frames dropped because the CAN log could not keep up.
        frames_logged: Frames written to the CAN log.
        batches: Batches sent to the recording.
        sink_errors: Batches the sink raised on (logged, their samples lost).
        stalled: A worker was still blocked when telemetry closed.
        rrd: ``.rrd`` files written.
        can_log: The CAN log (None: none written).
        tick0_wall_s: Wall-clock time of the loop's first deadline (tick 0), s: with the
            period it places every tick in the CAN log (replay).
        wall_offset_s: Wall-clock minus the daemon's monotonic time, s.
        dashboard_busy_s: Time the dashboard worker spent converting and sending, s.
        canlog_busy_s: Time the CAN-log worker spent writing, s.
    """

    samples_offered: int = 0
    samples_dropped: int = 0
    samples_sent: int = 0
    frames_offered: int = 0
    frames_dropped: int = 0
    frames_logged: int = 0
    batches: int = 0
    sink_errors: int = 0
    stalled: bool = False
    rrd: list[str] = field(default_factory=list)
    can_log: str | None = None
    tick0_wall_s: float | None = None
    wall_offset_s: float = 0.0
    dashboard_busy_s: float = 0.0
    canlog_busy_s: float = 0.0

    def to_json(self) -> dict[str, object]:
        """The summary as JSON-ready data."""
        return asdict(self)


def lower_thread_priority() -> None:
    """Put the calling thread back on normal (SCHED_OTHER) scheduling if it inherited a
    real-time policy; best effort (non-Linux: nothing)."""
    try:
        if os.sched_getscheduler(0) in (os.SCHED_FIFO, os.SCHED_RR):
            os.sched_setscheduler(0, os.SCHED_OTHER, os.sched_param(0))
    except (AttributeError, OSError) as exc:
        log.debug("telemetry worker keeps its scheduling policy: %s", exc)


class _Worker(Generic[T]):
    """A thread draining one buffer into a consumer at a fixed rate."""

    def __init__(
        self,
        name: str,
        buffer: DropBuffer[T],
        consume: Callable[[list[T]], None],
        period_s: float,
        max_batch: int | None,
    ) -> None:
        self.buffer = buffer
        self._consume = consume
        self._period_s = period_s
        self._max_batch = max_batch
        self._stop = threading.Event()
        self.errors = 0
        self.consumed = 0
        self.busy_s = 0.0
        self._thread = threading.Thread(target=self._run, name=name, daemon=True)

    def start(self) -> None:
        self._thread.start()

    def _run(self) -> None:
        lower_thread_priority()
        while not self._stop.wait(self._period_s):
            self.drain()
        self.drain()

    def drain(self) -> None:
        """Consume what is queued, ``max_batch`` at a time (on the worker thread, or once it
        is stopped)."""
        while True:
            items = self.buffer.take(self._max_batch)
            if not items:
                return
            started = time.perf_counter()
            try:
                self._consume(items)
            except Exception:  # a failing sink must not kill the worker
                self.errors += 1
                if self.errors == 1:
                    log.exception("telemetry: %s failed (its items are lost)", self._thread.name)
            else:
                self.consumed += len(items)
            finally:
                self.busy_s += time.perf_counter() - started
            if self._max_batch is None or len(items) < self._max_batch:
                return

    def stop(self, timeout_s: float) -> bool:
        """Ask the worker to finish (after a last drain); False if it is still blocked."""
        self._stop.set()
        if self._thread.is_alive():
            self._thread.join(timeout_s)
        return not self._thread.is_alive()


class Telemetry:
    """Live telemetry of one daemon run (the loop's ``on_tick`` hook and the bus tap).

    Args:
        core: The daemon core (its mode changes and faults become events).
        rate_hz: The loop's rate (sizes the buffers), Hz.
        clock: The loop's monotonic clock, s.
        sink: Where dashboard batches go (None: no dashboard).
        can_log: The CAN-log writer (None: no CAN log).
        settings: Buffering and batching.
        rrd: The ``.rrd`` files the sink writes (for the summary).
        wall_offset_s: Wall-clock minus ``clock`` time, s (default: measured now).
    """

    def __init__(
        self,
        core: DaemonCore,
        rate_hz: float,
        clock: Callable[[], float],
        sink: BatchSink | None,
        can_log: CanLogWriter | None,
        settings: TelemetrySettings = TelemetrySettings(),
        rrd: Sequence[Path] = (),
        wall_offset_s: float | None = None,
    ) -> None:
        self._core = core
        self._dt_s = 1.0 / rate_hz
        self._sink = sink
        self._can_log = can_log
        self._settings = settings
        self._rrd = [str(p) for p in rrd]
        capacity = max(1, round(settings.buffer_s * rate_hz))
        self._samples: DropBuffer[TickSample] = DropBuffer(capacity)
        self._frames: DropBuffer[TappedFrame | TickMark] = DropBuffer(
            capacity * settings.frames_per_tick
        )
        self.wall_offset_s = time.time() - clock() if wall_offset_s is None else wall_offset_s
        self._origin_s: float | None = None
        self._columns: SampleColumns | None = None
        self._seen_changes = 0
        self._seen_faults = 0
        self._seen_requests = 0
        self._reported_drops = 0
        self._reported_frame_drops = 0
        self._batches = 0
        self._marks = 0
        period = 1.0 / settings.batch_rate_hz
        self._dashboard = _Worker(
            "telemetry-dashboard", self._samples, self._send, period, settings.max_batch
        )
        self._canlog = _Worker("telemetry-canlog", self._frames, self._write, period, None)
        self._started = False
        self._summary: TelemetrySummary | None = None

    # -- loop thread --------------------------------------------------------------------

    def tap(self, frame: TappedFrame) -> None:
        """Offer one frame the daemon sent or received (the bus tap's callback).

        Real-time: one deque append; never blocks.
        """
        self._frames.offer(frame)

    def on_tick(self, loop: ControlLoop) -> None:
        """Offer this tick's sample (the loop's ``on_tick`` hook).

        Real-time: reads references and counters, builds one tuple, one deque append; no
        Rerun call, no formatting, never blocks (a full buffer drops the sample, counted).
        """
        core = loop.core
        tick = loop.tick_index
        last = core.last
        record = last if last is not None and last.tick == tick else None
        changes = core.changes
        faults = core.faults
        delivered = core.delivered
        if self._origin_s is None:
            self._origin_s = changes[0].t_s if changes else loop.clock()
        events: tuple[Event, ...] = ()
        if (
            len(changes) != self._seen_changes
            or len(faults) != self._seen_faults
            or len(delivered) != self._seen_requests
        ):
            events = self._new_events(changes, faults, delivered)
        stats = loop.stats
        bus = loop.transport.stats
        samples = self._samples
        t_s = record.t_s if record is not None else self._origin_s + (tick + 1) * self._dt_s
        if self._can_log is not None:
            self._marks += 1
            self._frames.offer(TickMark(tick, t_s, loop.sent_s, loop.overrun_s, loop.stall_s))
        samples.offer(
            TickSample(
                tick,
                t_s,
                core.mode,
                core.feedback,
                record,
                stats.lateness_us.last,
                stats.compute_us.last,
                (
                    bus.tx,
                    bus.rx,
                    bus.unknown_id + bus.malformed,
                    bus.error_frames,
                    bus.send_errors,
                    bus.receive_errors,
                    core.counters.decode_errors,
                ),
                events,
                samples.dropped + (len(samples) >= samples.capacity),  # with this offer's drop
            )
        )

    def _new_events(
        self,
        changes: Sequence[ModeChange],
        faults: Sequence[FaultRecord],
        delivered: Sequence[DeliveredRequest],
    ) -> tuple[Event, ...]:
        if len(faults) < self._seen_faults:  # an operator reset cleared them
            self._seen_faults = 0
        fresh: list[Event] = [*delivered[self._seen_requests :]]
        fresh += changes[self._seen_changes :]
        fresh += faults[self._seen_faults :]
        self._seen_changes = len(changes)
        self._seen_faults = len(faults)
        self._seen_requests = len(delivered)
        return tuple(fresh)

    # -- workers ------------------------------------------------------------------------

    def start(self) -> None:
        """Start the workers."""
        if not self._started:
            self._started = True
            self._dashboard.start()
            self._canlog.start()

    def _send(self, samples: list[TickSample]) -> None:
        if self._sink is None:
            return
        if self._columns is None:
            origin = self._origin_s if self._origin_s is not None else samples[0].t_s
            self._columns = SampleColumns(origin, self.wall_offset_s, self._core.safety.joints)
        notes: list[Note] = []
        dropped = samples[-1].dropped
        if dropped > self._reported_drops:
            notes.append(
                Note(
                    samples[0].t_s,
                    samples[0].tick,
                    f"telemetry: {dropped - self._reported_drops} samples dropped before tick "
                    f"{samples[0].tick} (the dashboard sink stalled); {dropped} in total",
                )
            )
            self._reported_drops = dropped
        frames_dropped = self._frames.dropped
        if frames_dropped > self._reported_frame_drops:
            notes.append(
                Note(
                    samples[0].t_s,
                    samples[0].tick,
                    f"telemetry: {frames_dropped - self._reported_frame_drops} frames not "
                    f"logged (the CAN log could not keep up); {frames_dropped} in total",
                )
            )
            self._reported_frame_drops = frames_dropped
        self._sink.send(self._columns.batch(samples, notes))
        self._batches += 1

    def _write(self, frames: list[TappedFrame | TickMark]) -> None:
        if self._can_log is not None:
            self._can_log.write(frames)

    # -- end of run ---------------------------------------------------------------------

    def close(self) -> TelemetrySummary:
        """Drain and stop the workers, close the CAN log and the sink; safe to call twice.

        A worker still blocked after ``close_timeout_s`` is left behind (a daemon thread) and
        the summary says ``stalled``; its sink or file is then not closed.
        """
        if self._summary is not None:
            return self._summary
        timeout = self._settings.close_timeout_s
        dashboard_done = self._dashboard.stop(timeout) if self._started else True
        canlog_done = self._canlog.stop(timeout) if self._started else True
        if not self._started:  # never started: drain here
            self._dashboard.drain()
            self._canlog.drain()
        if canlog_done and self._can_log is not None:
            self._can_log.close()
        if dashboard_done and self._sink is not None:
            self._sink.close()
        if not (dashboard_done and canlog_done):
            log.warning(
                "telemetry: a worker is still blocked after %.1f s (%s); %d samples dropped",
                timeout,
                "dashboard sink" if not dashboard_done else "CAN log",
                self._samples.dropped,
            )
        self._summary = TelemetrySummary(
            samples_offered=self._samples.offered,
            samples_dropped=self._samples.dropped,
            samples_sent=self._dashboard.consumed,
            frames_offered=self._frames.offered - self._marks,
            frames_dropped=self._frames.dropped,
            frames_logged=self._can_log.frames if self._can_log is not None else 0,
            batches=self._batches,
            sink_errors=self._dashboard.errors,
            stalled=not (dashboard_done and canlog_done),
            rrd=self._rrd,
            can_log=str(self._can_log.path) if self._can_log is not None else None,
            tick0_wall_s=(
                None if self._origin_s is None else self._origin_s + self._dt_s + self.wall_offset_s
            ),
            wall_offset_s=self.wall_offset_s,
            dashboard_busy_s=self._dashboard.busy_s,
            canlog_busy_s=self._canlog.busy_s,
        )
        return self._summary

    def wait_stopped(self, timeout_s: float) -> bool:
        """After :meth:`close`, wait for workers it left blocked; True once none is alive."""
        return self._dashboard.stop(timeout_s) and self._canlog.stop(timeout_s)

    @property
    def samples(self) -> DropBuffer[TickSample]:
        """The sample buffer (its ``offered`` and ``dropped`` counters)."""
        return self._samples

    @property
    def frames(self) -> DropBuffer[TappedFrame | TickMark]:
        """The frame buffer (its ``offered`` and ``dropped`` counters)."""
        return self._frames
