"""The dashboard's data model: entity paths, and batches of columns built from ticks or traces.

Plain numpy, no Rerun: :class:`Batch` is what a sink sends with one ``send_columns`` per entity.
Every scalar entity holds one value per row; rows are ticks, indexed on up to three timelines:

* ``tick`` — the loop's tick index (sequence);
* ``daemon_time`` — the daemon's monotonic clock, s since the loop started (the origin of the
  fault times the run prints); ``sim_time`` for the offline simulator;
* ``wall_time`` — wall-clock time of the tick: the monotonic time shifted by one offset taken
  when telemetry started (so it does not jump with NTP).

=====================================  ==========================================  =========
entity                                 what                                        unit
=====================================  ==========================================  =========
``joint{j}/position/q``, ``…/q_d``     measured position, reference                rad
``joint{j}/error/e``                   tracking error q − q_d                      rad
``joint{j}/velocity/qdot``, ``…_d``    measured velocity, reference                rad/s
``joint{j}/surface/S``                 sliding surface S (eq. 15)                  rad
``joint{j}/torque/commanded``          torque commanded after the supervisor       N·m
``joint{j}/torque/requested``          the controller's torque before it           N·m
``joint{j}/torque/drive``              torque the drive reports                    N·m
``adaptive/d_hat``                     adaptive estimates d̂0, d̂1, d̂2 (eq. 24)      —
``loop/timing``                        tick-to-tick period, start lateness and     µs
                                       the daemon's own work per tick
``bus/traffic``                        frames sent, received (running counts)      frames
``bus/errors``                         foreign frames, error frames, send and      frames
                                       receive errors, undecodable frames
``telemetry/dropped_samples``          samples dropped because a sink stalled      samples
``safety/mode``                        the daemon's mode (state lanes)
``events``                             every mode change, fault and telemetry      text
                                       notice, with its reason
=====================================  ==========================================  =========

``adaptive/d_hat``, ``loop/timing`` and the two ``bus`` entities hold several values per row
(one series each: :data:`LOOP_SERIES`, :data:`BUS_TRAFFIC_SERIES`, :data:`BUS_ERROR_SERIES`),
so a batch costs fewer ``send_columns`` calls.
"""

import math
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np
import numpy.typing as npt

from exohil.daemon.core import FaultRecord, ModeChange
from exohil.modes import Mode
from exohil.sim import FloatArray, SimTrace
from exohil.telemetry.sample import BUS_COUNTERS, TickSample

IntArray = npt.NDArray[np.int64]

TICK = "tick"
DAEMON_TIME = "daemon_time"
WALL_TIME = "wall_time"
SIM_TIME = "sim_time"

EVENTS = "events"
MODE = "safety/mode"
DROPPED = "telemetry/dropped_samples"
D_HAT = "adaptive/d_hat"
LOOP = "loop/timing"
LOOP_SERIES = ("period_us", "lateness_us", "compute_us")
BUS_TRAFFIC = "bus/traffic"
BUS_TRAFFIC_SERIES = BUS_COUNTERS[:2]
BUS_ERRORS = "bus/errors"
BUS_ERROR_SERIES = BUS_COUNTERS[2:]

INFO, WARN, ERROR = "INFO", "WARN", "ERROR"


def joint_paths(joint: int, prefix: str = "") -> dict[str, str]:
    """Entity paths of one joint (1-based), by short name."""
    base = f"{prefix}joint{joint}"
    return {
        "q": f"{base}/position/q",
        "q_d": f"{base}/position/q_d",
        "e": f"{base}/error/e",
        "qdot": f"{base}/velocity/qdot",
        "qdot_d": f"{base}/velocity/qdot_d",
        "S": f"{base}/surface/S",
        "commanded": f"{base}/torque/commanded",
        "requested": f"{base}/torque/requested",
        "drive": f"{base}/torque/drive",
    }


@dataclass(frozen=True, eq=False)
class Rows:
    """Index values of a set of rows, shared by the columns logged on them.

    Attributes:
        times_s: Seconds on the batch's time timeline (``daemon_time`` or ``sim_time``).
        ticks: Tick indices (None: no ``tick`` timeline).
        wall_s: Wall-clock time, s since the Unix epoch (None: no ``wall_time`` timeline).
    """

    times_s: FloatArray
    ticks: IntArray | None = None
    wall_s: FloatArray | None = None

    def __len__(self) -> int:
        return len(self.times_s)

    def subset(self, mask: npt.NDArray[np.bool_]) -> "Rows":
        """The rows where ``mask`` is True."""
        return Rows(
            self.times_s[mask],
            None if self.ticks is None else self.ticks[mask],
            None if self.wall_s is None else self.wall_s[mask],
        )


@dataclass(frozen=True, slots=True)
class ScalarColumn:
    """One scalar entity's values on some rows: shape (rows,) or (rows, series)."""

    path: str
    rows: Rows
    values: FloatArray


@dataclass(frozen=True, slots=True)
class TextColumn:
    """Text log entries (``TextLog``) on some rows."""

    path: str
    rows: Rows
    text: tuple[str, ...]
    level: tuple[str, ...]


@dataclass(frozen=True, slots=True)
class StateColumn:
    """State changes (``StateChange``) on some rows."""

    path: str
    rows: Rows
    states: tuple[str, ...]


@dataclass(frozen=True)
class Batch:
    """Columns to send together.

    Attributes:
        time_timeline: Name of the seconds timeline (``daemon_time`` or ``sim_time``).
        scalars: Scalar columns, one per entity.
        texts: Text-log columns.
        states: State-change columns.
    """

    time_timeline: str
    scalars: tuple[ScalarColumn, ...] = ()
    texts: tuple[TextColumn, ...] = ()
    states: tuple[StateColumn, ...] = ()

    @property
    def empty(self) -> bool:
        """Nothing to send."""
        return not (self.scalars or self.texts or self.states)


@dataclass(frozen=True, slots=True)
class Note:
    """A telemetry notice for the event log (e.g. samples being dropped)."""

    t_s: float
    tick: int
    text: str
    level: str = WARN


def describe_event(event: ModeChange | FaultRecord) -> tuple[str, str]:
    """The event-log text and level of a mode change or a fault."""
    if isinstance(event, FaultRecord):
        where = f"joint {event.joint}" if event.joint else "system"
        return f"FAULT {event.kind.value} ({where}): {event.detail}", ERROR
    level = ERROR if event.new is Mode.FAULT else INFO
    return f"mode {event.old.value} → {event.new.value}: {event.reason}", level


@dataclass
class SampleColumns:
    """Turns tick samples into batches (worker side; keeps what spans batches).

    Args:
        origin_s: Monotonic time that ``daemon_time`` counts from (the loop's start), s.
        wall_offset_s: Wall-clock minus monotonic time, s.
    """

    origin_s: float
    wall_offset_s: float
    _last_start_s: float = math.nan
    _mode: Mode | None = None
    extra: list[Note] = field(default_factory=list)

    def _rows(self, ticks: list[int], times: list[float]) -> Rows:
        t = np.asarray(times, dtype=np.float64)
        return Rows(t - self.origin_s, np.asarray(ticks, dtype=np.int64), t + self.wall_offset_s)

    def batch(self, samples: Sequence[TickSample], notes: Sequence[Note] = ()) -> Batch:
        """Columns of ``samples`` (in tick order) and of the events and notes they carry."""
        scalars: list[ScalarColumn] = []
        if samples:
            scalars += self._per_tick(samples)
            scalars += self._per_record(samples)
        texts, states = self._events(samples, notes)
        return Batch(DAEMON_TIME, tuple(scalars), texts, states)

    def _per_tick(self, samples: Sequence[TickSample]) -> list[ScalarColumn]:
        rows = self._rows([s.tick for s in samples], [s.t_s for s in samples])
        starts = np.asarray([s.t_s + s.lateness_us * 1e-6 for s in samples])
        previous = np.concatenate(([self._last_start_s], starts[:-1]))
        self._last_start_s = float(starts[-1])
        loop = np.column_stack(
            (
                (starts - previous) * 1e6,
                [s.lateness_us for s in samples],
                [s.compute_us for s in samples],
            )
        )
        bus = np.asarray([s.bus for s in samples], dtype=np.float64).reshape(len(samples), -1)
        dropped = np.asarray([s.dropped for s in samples], dtype=np.float64)
        traffic = len(BUS_TRAFFIC_SERIES)
        return [
            ScalarColumn(LOOP, rows, loop),
            ScalarColumn(BUS_TRAFFIC, rows, np.ascontiguousarray(bus[:, :traffic])),
            ScalarColumn(BUS_ERRORS, rows, np.ascontiguousarray(bus[:, traffic:])),
            ScalarColumn(DROPPED, rows, dropped),
        ]

    def _per_record(self, samples: Sequence[TickSample]) -> list[ScalarColumn]:
        records = [s.record for s in samples if s.record is not None]
        if not records:
            return []
        rows = self._rows([r.tick for r in records], [r.t_s for r in records])
        refs = [(r, r.reference) for r in records if r.reference is not None]
        outs = [(r, r.control) for r in records if r.control is not None]
        columns: list[ScalarColumn] = []
        for j in range(2):
            paths = joint_paths(j + 1)
            fb = [r.feedback[j] for r in records]
            columns += [
                ScalarColumn(paths["q"], rows, np.asarray([f.position_rad for f in fb])),
                ScalarColumn(paths["qdot"], rows, np.asarray([f.velocity_rad_s for f in fb])),
                ScalarColumn(paths["drive"], rows, np.asarray([f.torque_nm for f in fb])),
                ScalarColumn(
                    paths["commanded"], rows, np.asarray([r.decision.torque_nm[j] for r in records])
                ),
            ]
        if refs:
            ref_rows = self._rows([r.tick for r, _ in refs], [r.t_s for r, _ in refs])
            measured = np.asarray(
                [[r.feedback[0].position_rad, r.feedback[1].position_rad] for r, _ in refs]
            )
            q_d = np.asarray([(ref.q1_rad, ref.q2_rad) for _, ref in refs])
            qdot_d = np.asarray([(ref.v1_rad_s, ref.v2_rad_s) for _, ref in refs])
            for j in range(2):
                paths = joint_paths(j + 1)
                columns += [
                    ScalarColumn(paths["q_d"], ref_rows, q_d[:, j].copy()),
                    ScalarColumn(paths["e"], ref_rows, measured[:, j] - q_d[:, j]),
                    ScalarColumn(paths["qdot_d"], ref_rows, qdot_d[:, j].copy()),
                ]
        if outs:
            out_rows = self._rows([r.tick for r, _ in outs], [r.t_s for r, _ in outs])
            surface = np.asarray([out.surface for _, out in outs])
            requested = np.asarray([out.torque_nm for _, out in outs])
            for j in range(2):
                paths = joint_paths(j + 1)
                columns += [
                    ScalarColumn(paths["S"], out_rows, surface[:, j].copy()),
                    ScalarColumn(paths["requested"], out_rows, requested[:, j].copy()),
                ]
            with_d = [(r, out.d_hat) for r, out in outs if out.d_hat is not None]
            if with_d:
                d_rows = self._rows([r.tick for r, _ in with_d], [r.t_s for r, _ in with_d])
                d = np.asarray([d_hat for _, d_hat in with_d], dtype=np.float64)
                columns.append(ScalarColumn(D_HAT, d_rows, d))
        return columns

    def _events(
        self, samples: Sequence[TickSample], notes: Sequence[Note]
    ) -> tuple[tuple[TextColumn, ...], tuple[StateColumn, ...]]:
        entries: list[tuple[int, float, str, str]] = []
        state_rows: list[tuple[int, float, str]] = []
        for s in samples:
            for event in s.events:
                text, level = describe_event(event)
                entries.append((event.tick, event.t_s, text, level))
                if isinstance(event, ModeChange) and event.new is not self._mode:
                    self._mode = event.new
                    state_rows.append((event.tick, event.t_s, event.new.value))
        entries += [(n.tick, n.t_s, n.text, n.level) for n in (*self.extra, *notes)]
        self.extra.clear()
        texts: tuple[TextColumn, ...] = ()
        if entries:
            entries.sort(key=lambda e: (e[1], e[0]))
            rows = self._rows([e[0] for e in entries], [e[1] for e in entries])
            texts = (
                TextColumn(
                    EVENTS, rows, tuple(e[2] for e in entries), tuple(e[3] for e in entries)
                ),
            )
        states: tuple[StateColumn, ...] = ()
        if state_rows:
            rows = self._rows([s[0] for s in state_rows], [s[1] for s in state_rows])
            states = (StateColumn(MODE, rows, tuple(s[2] for s in state_rows)),)
        return texts, states


def batch_from_trace(trace: SimTrace, prefix: str = "", timeline: str = SIM_TIME) -> Batch:
    """Columns of an offline run (every tick a row), under ``prefix`` (``""`` or ``"a/b/"``).

    The torque the simulator commands is the controller's (there is no supervisor and no
    drive), logged as ``torque/commanded``.
    """
    n = len(trace.t_s)
    rows = Rows(trace.t_s.astype(np.float64), np.arange(n, dtype=np.int64))
    columns: list[ScalarColumn] = []
    for j in range(2):
        paths = joint_paths(j + 1, prefix)
        series = {
            "q": trace.q_rad[:, j],
            "q_d": trace.q_ref_rad[:, j],
            "e": trace.q_rad[:, j] - trace.q_ref_rad[:, j],
            "qdot": trace.qdot_rad_s[:, j],
            "qdot_d": trace.qdot_ref_rad_s[:, j],
            "S": trace.surface[:, j],
            "commanded": trace.torque_nm[:, j],
        }
        columns += [
            ScalarColumn(paths[name], rows, np.ascontiguousarray(values, dtype=np.float64))
            for name, values in series.items()
        ]
    if trace.d_hat is not None:
        d_hat = np.ascontiguousarray(trace.d_hat, dtype=np.float64)
        columns.append(ScalarColumn(f"{prefix}{D_HAT}", rows, d_hat))
    return Batch(timeline, tuple(columns))
