"""Takes the armed ticks of a run so the daemon can report the same metrics as ``sim``.

:class:`MetricsRecorder` feeds them to :class:`~exohil.metrics.StreamingMetrics` (constant
memory: what ``exohil run`` uses, for runs of hours); :class:`TraceRecorder` keeps every tick
as a row for a whole :class:`~exohil.sim.SimTrace` (replays and tests, which need the series).
"""

from dataclasses import dataclass, field
from typing import NamedTuple

from exohil.controllers.base import ControlOutput
from exohil.daemon.core import DaemonCore, TickRecord
from exohil.metrics import RunMetrics, StreamingMetrics
from exohil.modes import Mode
from exohil.references import RefSample
from exohil.sim import SimTrace, trace_from_rows


def armed_tick(core: DaemonCore) -> tuple[TickRecord, RefSample, ControlOutput] | None:
    """The core's last tick, its reference and its controller output, if it was a controlled
    (armed) tick; None otherwise."""
    last = core.last
    if (
        last is None
        or last.control is None
        or last.reference is None
        or last.mode is not Mode.ARMED
    ):
        return None
    return last, last.reference, last.control


class Segment(NamedTuple):
    """One armed segment's metrics.

    Attributes:
        number: 1, 2, … in the order of the arms.
        first_tick: Its first controlled tick.
        last_tick: Its last controlled tick.
        start_s: The first tick's time, s (the loop's clock).
        end_s: The last tick's time, s.
        metrics: Its metrics (times from the segment's own reference start).
    """

    number: int
    first_tick: int
    last_tick: int
    start_s: float
    end_s: float
    metrics: RunMetrics

    def to_json(self, origin_s: float) -> dict[str, object]:
        """JSON-ready, its times run-relative (``origin_s``: the run's first mode change, s)."""
        return {
            "segment": self.number,
            "first_tick": self.first_tick,
            "last_tick": self.last_tick,
            "start_s": self.start_s - origin_s,
            "end_s": self.end_s - origin_s,
            **self.metrics.to_json(),
        }


@dataclass
class MetricsRecorder:
    """Streams the armed ticks into :class:`StreamingMetrics` (call :meth:`record` after
    each tick), for the whole run and per armed segment; keeps no per-tick object.

    Args:
        metrics: The whole run's accumulator (its period is the loop's).
    """

    metrics: StreamingMetrics
    controller: str = ""
    segments: list[Segment] = field(default_factory=list)
    _segment: StreamingMetrics | None = None
    _reference_s: float | None = None
    _first: tuple[int, float] = (0, 0.0)
    _last: tuple[int, float] = (0, 0.0)

    def record(self, core: DaemonCore) -> None:
        """Take the core's last tick if it was a controlled (armed) tick.

        Real-time: a few attribute reads and two :meth:`StreamingMetrics.add`.
        """
        taken = armed_tick(core)
        if taken is None:
            if self._segment is not None and core.mode is not Mode.ARMED:
                self._close_segment()
            return
        last, ref, out = taken
        fb = last.feedback
        self.controller = core.controller.name
        if self._segment is not None and core.reference_time_s != self._reference_s:
            self._close_segment()  # re-armed within one call: a new reference
        if self._segment is None:
            self._segment = StreamingMetrics(self.metrics.dt_s, self.metrics.params)
            self._reference_s = core.reference_time_s
            self._first = (last.tick, last.t_s)
        self._last = (last.tick, last.t_s)
        sample = (
            last.t_s - core.reference_time_s,
            (fb[0].position_rad, fb[1].position_rad),
            (ref.q1_rad, ref.q2_rad),
            last.decision.torque_nm,
            out.d_hat,
        )
        self.metrics.add(*sample)
        self._segment.add(*sample)

    def _close_segment(self) -> None:
        segment, self._segment = self._segment, None
        result = None if segment is None else segment.result(self.controller)
        if result is not None:
            index = len(self.segments) + 1
            (first, start_s), (final, end_s) = self._first, self._last
            self.segments.append(Segment(index, first, final, start_s, end_s, result))

    def result(self) -> RunMetrics | None:
        """The armed ticks' metrics (None if nothing was armed)."""
        return self.metrics.result(self.controller)

    def finish(self) -> list[Segment]:
        """Close the open segment; every armed segment."""
        self._close_segment()
        return self.segments


@dataclass
class TraceRecorder:
    """Appends one row per armed tick (call :meth:`record` after each tick)."""

    rows: list[tuple[float, ...]] = field(default_factory=list)
    d_hat: list[tuple[float, float, float]] = field(default_factory=list)
    controller: str = ""

    def record(self, core: DaemonCore) -> None:
        """Take the core's last tick if it was a controlled (armed) tick."""
        taken = armed_tick(core)
        if taken is None:
            return
        last, ref, out = taken
        fb = last.feedback
        self.controller = core.controller.name
        self.rows.append(
            (
                last.t_s - core.reference_time_s,
                fb[0].position_rad,
                fb[1].position_rad,
                ref.q1_rad,
                ref.q2_rad,
                fb[0].velocity_rad_s,
                fb[1].velocity_rad_s,
                ref.v1_rad_s,
                ref.v2_rad_s,
                *last.decision.torque_nm,
                *out.surface,
                *out.equivalent_nm,
                *out.switching_nm,
            )
        )
        if out.d_hat is not None:
            self.d_hat.append(out.d_hat)

    def trace(self, dt_s: float) -> SimTrace | None:
        """The recorded run as a :class:`SimTrace` (None if nothing was armed)."""
        if not self.rows:
            return None
        return trace_from_rows(self.controller, dt_s, self.rows, self.d_hat)
