"""Live telemetry of a daemon run: the loop writes shared-memory rings, another process records.

On the loop thread :attr:`Telemetry.tap` (fed by
:class:`~exohil.telemetry.canlog.TappedBus`) packs each frame the daemon sent or received into
the frame ring; :meth:`Telemetry.on_tick` publishes them and packs one fixed-size record per
tick into the tick ring; mode changes, faults and the operator requests the core took go into
the event ring when there are new ones (:mod:`exohil.telemetry.layout` defines the records,
:mod:`exohil.telemetry.ring` the rings).
None of it blocks, calls Rerun, formats text or makes a system call.

Everything else happens in the telemetry process (:mod:`exohil.telemetry.process`): the
dashboard's column batches, the Rerun recording and viewers, the per-tick table, the CAN log.
When it falls
behind by more than a ring holds (``buffer_s`` of ticks), the oldest records are overwritten
and it counts them lost (a per-tick series of the dashboard, ``telemetry/dropped_samples``,
and a notice in its event log). Once a second the loop checks that the process is alive; when
it died, the loop carries on at its period, logs it once, and the summary says from which tick
on nothing was recorded and how many ticks and frames were lost.
"""

import logging
import time
from collections.abc import Callable, Sequence
from dataclasses import asdict, dataclass, field
from pathlib import Path

import can

from exohil.daemon.core import DaemonCore, FaultRecord, ModeChange
from exohil.daemon.loop import ControlLoop
from exohil.daemon.requests import DeliveredRequest
from exohil.telemetry.layout import (
    EVENT_DTYPE,
    FRAME_DTYPE,
    TICK_DTYPE,
    Event,
    event_values,
    frame_tap,
    write_tick,
)
from exohil.telemetry.params import DEFAULT_SERVER_MEMORY_LIMIT, TelemetryParams
from exohil.telemetry.process import ChildSummary, ProcessSpec, TelemetryChild
from exohil.telemetry.ring import RingWriter

log = logging.getLogger(__name__)


@dataclass(frozen=True, slots=True)
class TelemetrySettings:
    """How telemetry buffers and batches.

    Attributes:
        batch_rate_hz: How often the telemetry process drains the rings, Hz. Twice a second:
            a dashboard batch then carries about 500 ticks at 1 kHz, and the live dashboard
            is up to half a second behind (Rerun's native memory grows with the number of
            sends: ``tools/bench_memory.py``, docs/telemetry.md); the files are flushed after
            every batch.
        buffer_s: Ticks the tick ring holds, in seconds at the loop's rate: how far the
            telemetry process may fall behind before ticks are lost.
        frames_per_tick: Frame-ring slots per tick slot.
        events: Event-ring slots (mode changes and faults).
        max_batch: Ticks sent in one batch at most (a backlog goes in several).
        close_timeout_s: How long :meth:`Telemetry.close` waits for the process's summary, s.
        start_timeout_s: How long :meth:`Telemetry.start` waits for the process to open its
            sinks, s (a served web viewer takes a few seconds).
        check_s: How often the loop checks that the telemetry process is alive, s.
        segment_s: Daemon time after which the recording and the CAN log start a new file,
            s (None: one file each).
        server_memory_limit: What a served web viewer's gRPC server keeps for late browsers
            (:attr:`~exohil.telemetry.params.TelemetryParams.server_memory_limit`).
    """

    batch_rate_hz: float = 2.0
    buffer_s: float = 5.0
    frames_per_tick: int = 8
    events: int = 4096
    max_batch: int = 1000
    close_timeout_s: float = 30.0
    start_timeout_s: float = 60.0
    check_s: float = 1.0
    segment_s: float | None = 600.0
    server_memory_limit: str = DEFAULT_SERVER_MEMORY_LIMIT


def settings_from(params: TelemetryParams) -> TelemetrySettings:
    """The settings of a run from its config's ``telemetry:`` section."""
    minutes = params.segment_minutes
    return TelemetrySettings(
        batch_rate_hz=params.batch_rate_hz,
        buffer_s=params.buffer_s,
        segment_s=None if minutes is None else 60.0 * minutes,
        server_memory_limit=params.server_memory_limit,
    )


@dataclass
class TelemetrySummary:
    """What telemetry did in a run (the ``telemetry`` section of the run summary).

    Attributes:
        samples_offered: Ticks the loop wrote to the tick ring.
        samples_dropped: Ticks that did not reach the sinks: overwritten before the telemetry
            process read them (it fell behind), or never read (it died or stalled).
        samples_sent: Ticks sent to the recording.
        frames_offered: Frames the bus tap wrote to the frame ring.
        frames_dropped: Frames not in the CAN log.
        frames_logged: Frames written to the CAN log.
        batches: Batches sent to the recording.
        sink_errors: Batches a sink raised on (logged, their samples lost).
        stalled: The telemetry process did not answer in time when the run ended.
        died: The telemetry process ended during the run (``exit_code`` says how).
        died_at_tick: The loop's tick when it noticed (None: it did not die).
        exit_code: The process's exit status (negative: killed by that signal; None: it was
            still running when the summary was made).
        pid: The telemetry process's id.
        rrd: ``.rrd`` files written (every segment).
        can_log: The CAN log (None: none written); later segments in ``can_logs``.
        can_logs: Every CAN log segment.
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
    died: bool = False
    died_at_tick: int | None = None
    exit_code: int | None = None
    pid: int | None = None
    rrd: list[str] = field(default_factory=list)
    can_log: str | None = None
    can_logs: list[str] = field(default_factory=list)
    tick0_wall_s: float | None = None
    wall_offset_s: float = 0.0
    dashboard_busy_s: float = 0.0
    canlog_busy_s: float = 0.0

    def to_json(self) -> dict[str, object]:
        """The summary as JSON-ready data."""
        return asdict(self)

    def describe(self) -> str:
        """One line for the operator."""
        line = (
            f"{self.samples_sent} of {self.samples_offered} ticks sent, "
            f"{self.samples_dropped} dropped; {self.frames_logged} frames logged, "
            f"{self.frames_dropped} dropped"
        )
        if self.died:
            line += (
                f"; the telemetry process died (exit {self.exit_code}) and was noticed at "
                f"tick {self.died_at_tick}: nothing after it was recorded"
            )
        elif self.stalled:
            line += "; the telemetry process did not finish in time"
        return line


class Telemetry:
    """Live telemetry of one daemon run, loop side: the rings and the telemetry process.

    Args:
        core: The daemon core (its mode changes and faults become events).
        rate_hz: The loop's rate (sizes the rings), Hz.
        clock: The loop's monotonic clock, s.
        settings: Buffering and batching.
        frames: Keep a frame ring (the CAN log) at all.
        wall_offset_s: Wall-clock minus ``clock`` time, s (default: measured now).
    """

    def __init__(
        self,
        core: DaemonCore,
        rate_hz: float,
        clock: Callable[[], float],
        settings: TelemetrySettings = TelemetrySettings(),
        frames: bool = True,
        wall_offset_s: float | None = None,
    ) -> None:
        self._core = core
        self._rate_hz = rate_hz
        self._dt_s = 1.0 / rate_hz
        self._settings = settings
        capacity = max(2, round(settings.buffer_s * rate_hz))
        self.ticks = RingWriter(TICK_DTYPE, capacity)
        self.events = RingWriter(EVENT_DTYPE, settings.events)
        self.frames = (
            RingWriter(FRAME_DTYPE, capacity * settings.frames_per_tick) if frames else None
        )
        #: The bus tap's callback (a frame's time, the message, received?): stages the frame
        #: in the frame ring, published at the tick's end (real-time: one record packed).
        self.tap: Callable[[float, can.Message, bool], None] | None = (
            None if self.frames is None else frame_tap(self.frames)
        )
        self.wall_offset_s = time.time() - clock() if wall_offset_s is None else wall_offset_s
        self._origin_s: float | None = None
        self._seen_changes = 0
        self._seen_faults = 0
        self._seen_requests = 0
        self._check_every = max(1, round(settings.check_s * rate_hz))
        self._countdown = self._check_every
        self._child: TelemetryChild | None = None
        self._died_at_tick: int | None = None
        self._last_tick = -1
        self._summary: TelemetrySummary | None = None
        self.lines: list[str] = []

    def spec(
        self,
        folder: Path,
        name: str,
        sinks: Sequence[dict[str, object]],
        can_log: Path | None,
        channel: str,
        table: bool = False,
    ) -> ProcessSpec:
        """What the telemetry process is to record, with this telemetry's rings (``table``:
        the per-tick table in ``folder``, :mod:`exohil.telemetry.table`)."""
        s = self._settings
        return ProcessSpec(
            ticks=self.ticks.name,
            frames=None if self.frames is None else self.frames.name,
            events=self.events.name,
            folder=str(folder),
            name=name,
            rate_hz=self._rate_hz,
            wall_offset_s=self.wall_offset_s,
            sinks=tuple(dict(x) for x in sinks),
            can_log=None if can_log is None else str(can_log),
            channel=channel,
            batch_rate_hz=s.batch_rate_hz,
            max_batch=s.max_batch,
            segment_s=s.segment_s,
            server_memory_limit=s.server_memory_limit,
            table=table,
            limits=tuple(asdict(j) for j in self._core.safety.joints),
        )

    def start(self, spec: ProcessSpec) -> list[str]:
        """Start the telemetry process and wait until its sinks are open; its lines for the
        operator.

        Raises:
            TelemetryError: it could not open a sink or the CAN log, or did not start in time.
        """
        self._child, self.lines = TelemetryChild.spawn(spec, self._settings.start_timeout_s)
        return self.lines

    # -- loop thread --------------------------------------------------------------------

    def on_tick(self, loop: ControlLoop) -> None:
        """Write this tick's record (the loop's ``on_tick`` hook).

        Real-time: attribute reads, one record packed into the tick ring (and a mark into the
        frame ring); events only when there are new ones; once a second a non-blocking
        ``waitpid`` on the telemetry process. No Rerun call, no formatting, never blocks.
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
        if (
            len(changes) != self._seen_changes
            or len(faults) != self._seen_faults
            or len(delivered) != self._seen_requests
        ):
            self._offer_events(changes, faults, delivered)
        t_s = record.t_s if record is not None else self._origin_s + (tick + 1) * self._dt_s
        frames = self.frames
        frames_seq = 0
        if frames is not None:
            frames.publish()  # before the tick's record: its frames_seq counts them
            frames_seq = frames.next_seq
        write_tick(
            self.ticks,
            tick,
            t_s,
            core.mode,
            loop.stats,
            loop.sent_s,
            loop.overrun_s,
            loop.stall_s,
            frames_seq,
            loop.transport.stats,
            core.counters.decode_errors,
            core.feedback if record is None else record.feedback,
            record,
        )
        self._last_tick = tick
        self._countdown -= 1
        if self._countdown <= 0:
            self._countdown = self._check_every
            self._check_alive(tick)

    def _offer_events(
        self,
        changes: Sequence[ModeChange],
        faults: Sequence[FaultRecord],
        delivered: Sequence[DeliveredRequest],
    ) -> None:
        if len(faults) < self._seen_faults:  # an operator reset cleared them
            self._seen_faults = 0
        fresh: list[Event] = [*delivered[self._seen_requests :]]
        fresh += changes[self._seen_changes :]
        fresh += faults[self._seen_faults :]
        for event in fresh:
            self.events.write(*event_values(event))
        self._seen_changes = len(changes)
        self._seen_faults = len(faults)
        self._seen_requests = len(delivered)

    def _check_alive(self, tick: int) -> None:
        child = self._child
        if child is None or self._died_at_tick is not None or child.poll() is None:
            return
        self._died_at_tick = tick
        log.warning(
            "telemetry: the telemetry process ended (exit %s) at tick %d; the loop goes on, "
            "nothing from here on is recorded (counted as dropped)",
            child.returncode,
            tick,
        )

    def status(self) -> dict[str, object]:
        """Lag and losses now (for ``exohil ctl status``; any thread)."""
        child = self._child
        return {
            "pid": None if child is None else child.pid,
            "alive": child is not None and child.returncode is None,
            "ticks_lag": self.ticks.unread,
            "ticks_lost": self.ticks.lost,
            "frames_lag": 0 if self.frames is None else self.frames.unread,
            "frames_lost": 0 if self.frames is None else self.frames.lost,
            "died_at_tick": self._died_at_tick,
        }

    # -- end of run ---------------------------------------------------------------------

    def close(self) -> TelemetrySummary:
        """Ask the telemetry process to drain the rings and close its files; the summary.

        Safe to call twice. A process that does not answer within ``close_timeout_s`` is
        reported ``stalled`` (and killed at :meth:`stop`).
        """
        if self._summary is not None:
            return self._summary
        child = self._child
        if self.frames is not None:
            self.frames.publish()  # the frames after the last tick (disable frames)
        self._check_alive(self._last_tick)
        answer: ChildSummary | None = None
        if child is not None and self._died_at_tick is None:
            answer = child.finish(self._settings.close_timeout_s)
        s = TelemetrySummary(
            samples_offered=self.ticks.next_seq,
            frames_offered=0 if self.frames is None else self.frames.next_seq,
            wall_offset_s=self.wall_offset_s,
            pid=None if child is None else child.pid,
            died=self._died_at_tick is not None,
            died_at_tick=self._died_at_tick,
            stalled=child is not None and self._died_at_tick is None and answer is None,
        )
        if answer is not None:
            s.samples_sent = answer.samples_sent
            s.frames_logged = answer.frames_logged
            s.batches = answer.batches
            s.sink_errors = answer.sink_errors
            s.stalled = answer.stalled
            s.rrd = answer.rrd
            s.can_logs = answer.can_logs
            s.tick0_wall_s = answer.tick0_wall_s
            s.dashboard_busy_s = answer.dashboard_busy_s
            s.canlog_busy_s = answer.canlog_busy_s
        else:  # what it had taken when it died or stalled (its last batch may be unsent)
            s.samples_sent = self.ticks.read - self.ticks.lost
            if self.frames is not None:
                s.frames_logged = self.frames.read - self.frames.lost
        if self._origin_s is not None and s.tick0_wall_s is None:
            s.tick0_wall_s = self._origin_s + self._dt_s + self.wall_offset_s
        s.samples_dropped = s.samples_offered - s.samples_sent
        s.frames_dropped = max(0, s.frames_offered - s.frames_logged)
        s.can_log = s.can_logs[0] if s.can_logs else None
        if child is not None:
            s.exit_code = child.returncode
        self._summary = s
        return s

    @property
    def serving(self) -> bool:
        """The telemetry process is still up after :meth:`close` (a served web viewer)."""
        return self._child is not None and self._child.poll() is None

    def stop(self, timeout_s: float = 10.0) -> None:
        """End the telemetry process (and a served web viewer) and free the rings; safe to
        call twice."""
        if self._child is not None:
            self._child.exit(timeout_s)
        for ring in (self.ticks, self.events, self.frames):
            if ring is not None:
                ring.close()
