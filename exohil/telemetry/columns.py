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
``joint{j}/{position,velocity,         the safety limits (hard and soft position   rad, rad/s,
torque}/limits``                       limits, ±velocity, ±torque), constant       N·m
``joint{j}/temperature/drive``         drive temperature (where reported)          °C
``adaptive/d_hat``                     adaptive estimates d̂0, d̂1, d̂2 (eq. 24)      —
``loop/timing``                        tick-to-tick period, start lateness and     µs
                                       the daemon's own work per tick
``loop/per_second``                    max lateness, missed ticks in each second   ms, ticks
``bus/rate``                           frames sent, received per second            frames/s
``bus/errors/{kind}``                  errors of each kind per second: foreign,    frames/s
                                       error frames, send and receive errors,
                                       undecodable frames
``safety/clamps``                      ticks whose torque the supervisor clamped   ticks/s
                                       or soft-limited, per joint, per second
``telemetry/dropped_samples``          samples dropped because a sink stalled      samples
``safety/mode``                        the daemon's mode (state lanes)
``events``                             every request, mode change, fault and       text
                                       telemetry notice, with its reason
=====================================  ==========================================  =========

Series that exist only while the controller runs (q_d, e, q̇_d, S, the controller's torque,
d̂) get a ``Clear`` at the first tick after each controlled stretch (:attr:`Batch.clears`), so
the viewer breaks their lines across unarmed gaps instead of joining them. The per-second
entities get one row at the end of every whole second of ``daemon_time``.

``adaptive/d_hat``, ``loop/timing`` and the other multi-series entities hold several values
per row (one series each: :data:`LOOP_SERIES`, ...), so a batch costs fewer ``send_columns``
calls.

Every batch also carries the analysis table of its ticks (:attr:`Batch.table`, one row per
tick, units in the column names: :data:`TABLE_COLUMNS`), which the per-tick table sink writes
to Parquet (:mod:`exohil.telemetry.table`).
"""

import math
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np
import numpy.typing as npt

from exohil.daemon.core import FaultRecord, ModeChange
from exohil.daemon.requests import DeliveredRequest, request_name
from exohil.modes import Mode
from exohil.safety import JointLimits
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
LOOP_PER_SECOND = "loop/per_second"
LOOP_PER_SECOND_SERIES = ("max_lateness_ms", "missed_ticks")
BUS_TRAFFIC_SERIES = BUS_COUNTERS[:2]
BUS_RATE = "bus/rate"
BUS_ERRORS = "bus/errors"
BUS_ERROR_SERIES = BUS_COUNTERS[2:]
CLAMPS = "safety/clamps"
CLAMP_SERIES = ("joint1_clamped", "joint2_clamped", "joint1_soft_limited", "joint2_soft_limited")


def bus_error_path(kind: str) -> str:
    """Entity path of one kind of bus error's rate."""
    return f"{BUS_ERRORS}/{kind}"


#: The analysis table's columns (:attr:`Batch.table`), in order, with what each holds. Joint
#: columns repeat for ``j1`` and ``j2``; a value a tick does not have is NaN (floats), or the
#: tick's row is absent from nothing: every tick the loop ran is a row.
TABLE_COLUMNS: dict[str, str] = {
    "tick": "tick index",
    "t_s": "daemon time, s since the daemon started (run-relative; sim: simulated time)",
    "wall_time": "wall-clock time of the tick (UTC)",
    "mode": "the daemon's mode after the tick",
    **{
        f"j{j}_{name}": f"joint {j}: {what}"
        for j in (1, 2)
        for name, what in (
            ("q_rad", "measured position, rad"),
            ("q_d_rad", "reference position, rad (NaN when not controlled)"),
            ("e_rad", "tracking error q − q_d, rad"),
            ("qdot_rad_s", "measured velocity, rad/s"),
            ("qdot_d_rad_s", "reference velocity, rad/s"),
            ("s_rad", "sliding surface S (eq. 15), rad"),
            ("tau_controller_nm", "the controller's torque, N·m"),
            ("tau_commanded_nm", "torque commanded after the safety supervisor, N·m"),
            ("tau_drive_nm", "torque the drive reports, N·m"),
            ("temperature_c", "drive temperature, °C (NaN: not reported)"),
            ("fresh", "feedback updated by this tick's frames"),
            ("fault_code", "the drive's fault code (0: none)"),
            ("clamped", "the supervisor clamped or slew-limited the torque"),
            ("soft_limited", "a soft position limit shaped the torque"),
        )
    },
    "d_hat0": "adaptive estimate d̂0 (eq. 24; NaN when not controlled)",
    "d_hat1": "adaptive estimate d̂1",
    "d_hat2": "adaptive estimate d̂2",
    "lateness_us": "how late the tick started, µs",
    "compute_us": "the daemon's own work in the tick, µs",
    "missed_ticks": "periods skipped just before this tick",
    "trips": "faults the supervisor found this tick (comma-separated kinds; empty: none)",
    "samples_dropped": "telemetry samples dropped so far (a sink stalled)",
}

#: Series present only while the controller runs: cleared after each controlled stretch.
CONTROLLED_SERIES = ("q_d", "e", "qdot_d", "S", "requested")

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
        "position_limits": f"{base}/position/limits",
        "velocity_limits": f"{base}/velocity/limits",
        "torque_limits": f"{base}/torque/limits",
        "temperature": f"{base}/temperature/drive",
    }


#: Series of the ``…/position/limits`` entity, in order.
POSITION_LIMIT_SERIES = ("hard min", "soft min", "soft max", "hard max")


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


@dataclass(frozen=True, slots=True)
class ClearColumn:
    """Rows at which an entity is cleared (``Clear``: the viewer breaks its line there)."""

    path: str
    rows: Rows


#: The analysis table of a batch's ticks: column name (:data:`TABLE_COLUMNS`) → values.
TickTable = dict[str, npt.NDArray[np.generic]]


@dataclass(frozen=True)
class Batch:
    """Columns to send together.

    Attributes:
        time_timeline: Name of the seconds timeline (``daemon_time`` or ``sim_time``).
        scalars: Scalar columns, one per entity.
        texts: Text-log columns.
        states: State-change columns.
        clears: Where series end (the dashboard breaks their lines there).
        table: The analysis table of the batch's ticks (None: none), for the table sink.
    """

    time_timeline: str
    scalars: tuple[ScalarColumn, ...] = ()
    texts: tuple[TextColumn, ...] = ()
    states: tuple[StateColumn, ...] = ()
    clears: tuple[ClearColumn, ...] = ()
    table: TickTable | None = None

    @property
    def empty(self) -> bool:
        """Nothing to send."""
        return not (self.scalars or self.texts or self.states or self.clears)


@dataclass(frozen=True, slots=True)
class Note:
    """A telemetry notice for the event log (e.g. samples being dropped)."""

    t_s: float
    tick: int
    text: str
    level: str = WARN


Event = ModeChange | FaultRecord | DeliveredRequest


def describe_event(event: Event) -> tuple[str, str]:
    """The event-log text and level of a mode change, a fault or an operator request."""
    if isinstance(event, FaultRecord):
        where = f"joint {event.joint}" if event.joint else "system"
        return f"FAULT {event.kind.value} ({where}): {event.detail}", ERROR
    if isinstance(event, DeliveredRequest):
        verdict = "" if event.accepted else "REFUSED: "
        level = INFO if event.accepted else WARN
        return f"operator {request_name(event.request)}: {verdict}{event.message}", level
    level = ERROR if event.new is Mode.FAULT else INFO
    return f"mode {event.old.value} → {event.new.value}: {event.reason}", level


@dataclass
class _Second:
    """What one second of ticks adds up to (the per-second entities)."""

    index: int
    max_lateness_us: float = 0.0
    missed: int = 0
    clamps: list[int] = field(default_factory=lambda: [0, 0, 0, 0])


@dataclass
class SampleColumns:
    """Turns tick samples into batches (worker side; keeps what spans batches).

    Args:
        origin_s: Monotonic time that ``daemon_time`` counts from (the daemon's start), s.
        wall_offset_s: Wall-clock minus monotonic time, s.
        limits: The joints' safety limits (drawn as constant lines; None: none drawn).
    """

    origin_s: float
    wall_offset_s: float
    limits: Sequence[JointLimits] | None = None
    _last_start_s: float = math.nan
    _last_tick: int | None = None
    _mode: Mode | None = None
    _controlled: bool = False
    _second: _Second | None = None
    _bus_at_second: tuple[int, ...] | None = None
    _last_bus: tuple[int, ...] | None = None
    _last_second_tick: int = 0
    extra: list[Note] = field(default_factory=list)

    def _rows(self, ticks: Sequence[int], times: Sequence[float]) -> Rows:
        t = np.asarray(times, dtype=np.float64)
        return Rows(t - self.origin_s, np.asarray(ticks, dtype=np.int64), t + self.wall_offset_s)

    def batch(self, samples: Sequence[TickSample], notes: Sequence[Note] = ()) -> Batch:
        """Columns of ``samples`` (in tick order) and of the events and notes they carry."""
        scalars: list[ScalarColumn] = []
        clears: tuple[ClearColumn, ...] = ()
        table = None
        if samples:
            missed = self._missed(samples)
            table = self._table(samples, missed)
            scalars += self._per_tick(samples)
            scalars += self._per_record(samples)
            scalars += self._per_second(samples, missed)
            scalars += self._limits(samples)
            clears = self._clears(samples)
        texts, states = self._events(samples, notes)
        return Batch(DAEMON_TIME, tuple(scalars), texts, states, clears, table)

    def _missed(self, samples: Sequence[TickSample]) -> list[int]:
        """Periods skipped before each sample's tick."""
        missed = []
        last = self._last_tick
        for s in samples:
            missed.append(0 if last is None else max(0, s.tick - last - 1))
            last = s.tick
        self._last_tick = last
        return missed

    def _table(self, samples: Sequence[TickSample], missed: Sequence[int]) -> TickTable:
        nan = math.nan
        n = len(samples)
        records = [s.record for s in samples]
        table: TickTable = {
            "tick": np.asarray([s.tick for s in samples], dtype=np.int64),
            "t_s": np.asarray([s.t_s - self.origin_s for s in samples], dtype=np.float64),
            "wall_time": np.asarray([s.t_s + self.wall_offset_s for s in samples]),
            "mode": np.asarray([s.mode.value for s in samples], dtype=object),
        }
        for j in range(2):
            fb = [
                s.feedback[j] if r is None else r.feedback[j]
                for s, r in zip(samples, records, strict=True)
            ]
            refs = [None if r is None else r.reference for r in records]
            outs = [None if r is None else r.control for r in records]
            q = np.asarray([f.position_rad for f in fb], dtype=np.float64)
            q_d = np.asarray([nan if x is None else (x.q1_rad, x.q2_rad)[j] for x in refs])
            p = f"j{j + 1}_"
            table |= {
                p + "q_rad": q,
                p + "q_d_rad": q_d,
                p + "e_rad": q - q_d,
                p + "qdot_rad_s": np.asarray([f.velocity_rad_s for f in fb], dtype=np.float64),
                p + "qdot_d_rad_s": np.asarray(
                    [nan if x is None else (x.v1_rad_s, x.v2_rad_s)[j] for x in refs]
                ),
                p + "s_rad": np.asarray([nan if o is None else o.surface[j] for o in outs]),
                p + "tau_controller_nm": np.asarray(
                    [nan if o is None else o.torque_nm[j] for o in outs]
                ),
                p + "tau_commanded_nm": np.asarray(
                    [nan if r is None else r.decision.torque_nm[j] for r in records]
                ),
                p + "tau_drive_nm": np.asarray([f.torque_nm for f in fb], dtype=np.float64),
                p + "temperature_c": np.asarray(
                    [nan if f.temperature_c is None else f.temperature_c for f in fb],
                    dtype=np.float64,
                ),
                p + "fresh": np.asarray([f.fresh for f in fb], dtype=np.bool_),
                p + "fault_code": np.asarray([f.fault_code for f in fb], dtype=np.int64),
                p + "clamped": np.asarray(
                    [r is not None and j + 1 in r.decision.clamped for r in records], dtype=np.bool_
                ),
                p + "soft_limited": np.asarray(
                    [r is not None and j + 1 in r.decision.soft_limited for r in records],
                    dtype=np.bool_,
                ),
            }
        d_hat = np.full((n, 3), nan)
        for i, r in enumerate(records):
            if r is not None and r.control is not None and r.control.d_hat is not None:
                d_hat[i] = r.control.d_hat
        for k in range(3):
            table[f"d_hat{k}"] = d_hat[:, k].copy()
        table["lateness_us"] = np.asarray([s.lateness_us for s in samples], dtype=np.float64)
        table["compute_us"] = np.asarray([s.compute_us for s in samples], dtype=np.float64)
        table["missed_ticks"] = np.asarray(missed, dtype=np.int64)
        table["trips"] = np.asarray(
            [
                "" if r is None else ",".join(t.kind.value for t in r.decision.trips)
                for r in records
            ],
            dtype=object,
        )
        table["samples_dropped"] = np.asarray([s.dropped for s in samples], dtype=np.int64)
        return table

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
        dropped = np.asarray([s.dropped for s in samples], dtype=np.float64)
        return [ScalarColumn(LOOP, rows, loop), ScalarColumn(DROPPED, rows, dropped)]

    def _per_second(
        self, samples: Sequence[TickSample], missed: Sequence[int]
    ) -> list[ScalarColumn]:
        """One row per whole second completed in this batch: max lateness, missed ticks,
        frames and errors per second, supervisor clamps per joint."""
        ended: list[tuple[_Second, tuple[int, ...], int]] = []
        second = self._second
        bus_before = self._bus_at_second
        last_bus: tuple[int, ...] | None = self._last_bus
        last_tick = self._last_second_tick
        for s, skipped in zip(samples, missed, strict=True):
            index = math.floor(s.t_s - self.origin_s)
            if second is None:
                second = _Second(index)
            elif index != second.index:
                if last_bus is not None:
                    ended.append((second, last_bus, last_tick))
                second = _Second(index)
            second.max_lateness_us = max(second.max_lateness_us, s.lateness_us)
            second.missed += skipped
            r = s.record
            if r is not None:
                for j in (1, 2):
                    second.clamps[j - 1] += j in r.decision.clamped
                    second.clamps[j + 1] += j in r.decision.soft_limited
            last_bus, last_tick = s.bus, s.tick
        self._second, self._last_bus, self._last_second_tick = second, last_bus, last_tick
        if not ended:
            return []
        rows_s, ticks, per_second, rates = [], [], [], []
        clamps = []
        for sec, bus, tick in ended:
            ticks.append(tick)
            before = bus_before if bus_before is not None else tuple(0 for _ in bus)
            rows_s.append(self.origin_s + sec.index + 1.0)
            per_second.append((sec.max_lateness_us * 1e-3, float(sec.missed)))
            rates.append([b - a for a, b in zip(before, bus, strict=True)])
            clamps.append(sec.clamps)
            bus_before = bus
        self._bus_at_second = bus_before
        rows = self._rows(ticks, rows_s)
        rate = np.asarray(rates, dtype=np.float64)
        traffic = len(BUS_TRAFFIC_SERIES)
        columns = [
            ScalarColumn(LOOP_PER_SECOND, rows, np.asarray(per_second, dtype=np.float64)),
            ScalarColumn(BUS_RATE, rows, np.ascontiguousarray(rate[:, :traffic])),
            ScalarColumn(CLAMPS, rows, np.asarray(clamps, dtype=np.float64)),
        ]
        columns += [
            ScalarColumn(bus_error_path(kind), rows, rate[:, traffic + i].copy())
            for i, kind in enumerate(BUS_ERROR_SERIES)
        ]
        return columns

    def _limits(self, samples: Sequence[TickSample]) -> list[ScalarColumn]:
        """The safety limits as constant lines (two rows per batch: its first and last tick)."""
        if self.limits is None:
            return []
        first, last = samples[0], samples[-1]
        rows = self._rows([first.tick, last.tick], [first.t_s, last.t_s])
        columns = []
        for j, lim in enumerate(self.limits):
            paths = joint_paths(j + 1)
            hard, soft = lim.position_hard_rad, lim.position_soft_rad
            position = [hard[0], soft[0], soft[1], hard[1]]
            velocity = [-lim.velocity_max_rad_s, lim.velocity_max_rad_s]
            torque = [-lim.torque_max_nm, lim.torque_max_nm]
            columns += [
                ScalarColumn(paths["position_limits"], rows, np.asarray([position, position])),
                ScalarColumn(paths["velocity_limits"], rows, np.asarray([velocity, velocity])),
                ScalarColumn(paths["torque_limits"], rows, np.asarray([torque, torque])),
            ]
        return columns

    def _clears(self, samples: Sequence[TickSample]) -> tuple[ClearColumn, ...]:
        """A clear of the controlled-only series at the first record after each controlled
        stretch."""
        ends: list[tuple[int, float]] = []
        controlled = self._controlled
        for s in samples:
            r = s.record
            if r is None:
                continue
            now = r.control is not None
            if controlled and not now:
                ends.append((r.tick, r.t_s))
            controlled = now
        self._controlled = controlled
        if not ends:
            return ()
        rows = self._rows([e[0] for e in ends], [e[1] for e in ends])
        paths = [joint_paths(j)[name] for j in (1, 2) for name in CONTROLLED_SERIES]
        return tuple(ClearColumn(p, rows) for p in (*paths, D_HAT))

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
            hot = [(r, f.temperature_c) for r, f in zip(records, fb, strict=True)]
            hot = [(r, c) for r, c in hot if c is not None]
            if hot:
                hot_rows = self._rows([r.tick for r, _ in hot], [r.t_s for r, _ in hot])
                temperature = np.asarray([c for _, c in hot], dtype=np.float64)
                columns.append(ScalarColumn(paths["temperature"], hot_rows, temperature))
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


def table_from_trace(trace: SimTrace) -> TickTable:
    """The analysis table of an offline run (every tick controlled; what a simulation has no
    notion of — wall time, temperature, lateness, clamps — is NaN, false or zero)."""
    n = len(trace.t_s)
    nan = np.full(n, math.nan)
    false = np.zeros(n, dtype=np.bool_)
    zero = np.zeros(n, dtype=np.int64)
    table: TickTable = {
        "tick": np.arange(n, dtype=np.int64),
        "t_s": trace.t_s.astype(np.float64),
        "wall_time": nan.copy(),
        "mode": np.asarray([Mode.ARMED.value] * n, dtype=object),
    }
    for j in range(2):
        p = f"j{j + 1}_"
        table |= {
            p + "q_rad": trace.q_rad[:, j].copy(),
            p + "q_d_rad": trace.q_ref_rad[:, j].copy(),
            p + "e_rad": trace.q_rad[:, j] - trace.q_ref_rad[:, j],
            p + "qdot_rad_s": trace.qdot_rad_s[:, j].copy(),
            p + "qdot_d_rad_s": trace.qdot_ref_rad_s[:, j].copy(),
            p + "s_rad": trace.surface[:, j].copy(),
            p + "tau_controller_nm": trace.torque_nm[:, j].copy(),
            p + "tau_commanded_nm": trace.torque_nm[:, j].copy(),
            p + "tau_drive_nm": nan.copy(),
            p + "temperature_c": nan.copy(),
            p + "fresh": np.ones(n, dtype=np.bool_),
            p + "fault_code": zero.copy(),
            p + "clamped": false.copy(),
            p + "soft_limited": false.copy(),
        }
    for k in range(3):
        table[f"d_hat{k}"] = nan.copy() if trace.d_hat is None else trace.d_hat[:, k].copy()
    table |= {
        "lateness_us": nan.copy(),
        "compute_us": nan.copy(),
        "missed_ticks": zero.copy(),
        "trips": np.asarray([""] * n, dtype=object),
        "samples_dropped": zero.copy(),
    }
    return table
