"""Takes the armed ticks of a run so the daemon can report the same metrics as ``sim``.

:class:`MetricsRecorder` feeds them to :class:`~exohil.metrics.StreamingMetrics` (constant
memory: what ``exohil run`` uses, for runs of hours); :class:`TraceRecorder` keeps every tick
as a row for a whole :class:`~exohil.sim.SimTrace` (replays and tests, which need the series).
"""

from dataclasses import dataclass, field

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


@dataclass
class MetricsRecorder:
    """Streams the armed ticks into :class:`StreamingMetrics` (call :meth:`record` after
    each tick); keeps no per-tick object.

    Args:
        metrics: The accumulator (its period is the loop's).
    """

    metrics: StreamingMetrics
    controller: str = ""

    def record(self, core: DaemonCore) -> None:
        """Take the core's last tick if it was a controlled (armed) tick.

        Real-time: a few attribute reads and :meth:`StreamingMetrics.add`.
        """
        taken = armed_tick(core)
        if taken is None:
            return
        last, ref, out = taken
        fb = last.feedback
        self.controller = core.controller.name
        self.metrics.add(
            last.t_s - core.reference_time_s,
            (fb[0].position_rad, fb[1].position_rad),
            (ref.q1_rad, ref.q2_rad),
            last.decision.torque_nm,
            out.d_hat,
        )

    def result(self) -> RunMetrics | None:
        """The armed ticks' metrics (None if nothing was armed)."""
        return self.metrics.result(self.controller)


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
