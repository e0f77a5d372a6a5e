"""Telemetry test support: the lockstep run, and a recording read back with Rerun's own API
(``rerun.chunk.RrdReader``)."""

import itertools
import time
import uuid
from collections import defaultdict
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

import can
import numpy as np
import numpy.typing as npt
import pytest
import yaml
from rerun.chunk import RrdReader

from exohil.app import Daemon, build_daemon
from exohil.config import ExohilConfig, load_config
from exohil.daemon.core import TickRecord
from exohil.daemon.loop import ControlLoop
from exohil.daemon.recorder import TraceRecorder
from exohil.metrics import RunMetrics, compute_metrics
from exohil.telemetry.live import LiveTelemetry, TelemetryOptions, attach

REPO = Path(__file__).resolve().parents[3]
CONFIG_DIR = REPO / "config"
_ids = itertools.count()


class SimClock:
    """Simulated monotonic time; ``wait`` jumps to the deadline."""

    def __init__(self) -> None:
        self.now = 0.0

    def __call__(self) -> float:
        return self.now

    def wait(self, deadline: float, clock: Callable[[], float], stop: object) -> None:
        self.now = max(self.now, deadline)


def make_config(tmp: Path, overrides: dict[str, object] | None = None) -> tuple[ExohilConfig, Path]:
    """config/emulated.yaml on a fresh virtual channel (no control socket), ``overrides``
    merged at the top level; returns the config and its file."""
    channel = f"telemetry-{uuid.uuid4().hex[:8]}-{next(_ids)}"
    data: dict[str, object] = {
        "extends": str(CONFIG_DIR / "emulated.yaml"),
        "bus": {"interface": "virtual", "channel": channel},
        "daemon": {"control_socket": None},
    }
    data.update(overrides or {})
    path = tmp / f"{channel}.yaml"
    path.write_text(yaml.safe_dump(data), encoding="utf-8")
    return load_config(path), path


@dataclass
class Run:
    """A lockstep daemon run with telemetry."""

    daemon: Daemon
    clock: SimClock
    tap: can.BusABC
    folder: Path
    live: LiveTelemetry | None
    records: dict[int, TickRecord] = field(default_factory=dict)
    ticks: list[tuple[int, float]] = field(default_factory=list)
    bus: list[can.Message] = field(default_factory=list)
    recorder: TraceRecorder = field(default_factory=TraceRecorder)
    hook_us: list[float] = field(default_factory=list)
    lateness_us: list[float] = field(default_factory=list)
    compute_us: list[float] = field(default_factory=list)
    extra: Callable[["Run", ControlLoop], None] | None = None

    @property
    def loop(self) -> ControlLoop:
        return self.daemon.loop

    def _on_tick(self, loop: ControlLoop) -> None:
        self.recorder.record(loop.core)
        self.lateness_us.append(loop.stats.lateness_us.last)
        self.compute_us.append(loop.stats.compute_us.last)
        last = loop.core.last
        if last is not None and last.tick == loop.tick_index:
            self.records[last.tick] = last
        self.ticks.append((loop.tick_index, 0.0 if last is None else last.t_s))
        if self.live is not None:
            started = time.perf_counter()
            self.live.on_tick(loop)
            self.hook_us.append((time.perf_counter() - started) * 1e6)
        if self.extra is not None:
            self.extra(self, loop)
        self._drain_tap()

    def _drain_tap(self) -> None:
        while (msg := self.tap.recv(timeout=0.0)) is not None:
            self.bus.append(msg)

    def run(self, max_ticks: int, close: bool = True) -> None:
        """Run until the core finishes or for ``max_ticks``; then (``close``) close the daemon
        and keep the bus's last frames."""
        self.loop.on_tick = self._on_tick
        try:
            self.loop.run(max_ticks=max_ticks)
        finally:
            if close:
                self.daemon.close()
                self._drain_tap()


def run_metrics(run: Run) -> RunMetrics:
    """The tracking metrics of a recorded run."""
    trace = run.recorder.trace(run.daemon.core.dt_s)
    assert trace is not None
    return compute_metrics(trace, run.daemon.cfg.metrics)


def assert_same_metrics(replayed: RunMetrics, live: RunMetrics) -> None:
    """A replay's metrics equal the live run's (to float rounding; convergence time exactly)."""
    assert replayed.duration_s == pytest.approx(live.duration_s)
    for a, b in zip(replayed.joints, live.joints, strict=True):
        assert a.iae == pytest.approx(b.iae, rel=1e-9)
        assert a.ise == pytest.approx(b.ise, rel=1e-9)
        assert a.peak_torque_nm == pytest.approx(b.peak_torque_nm, rel=1e-9)
        assert a.chatter_nm_per_s == pytest.approx(b.chatter_nm_per_s, rel=1e-9)
        assert a.t_converge_s == b.t_converge_s
    assert replayed.d_hat_final == pytest.approx(live.d_hat_final, rel=1e-9)


@dataclass
class Entity:
    """Every temporal row of one entity, in time order.

    Attributes:
        timelines: Timeline name → index values (ns for ``daemon_time``/``sim_time``/
            ``wall_time``, ticks for ``tick``).
        scalars: ``Scalars`` values, one row each (the first value of a row).
        rows: ``Scalars`` rows, every value of each (several series per entity).
        texts: ``TextLog`` texts.
        levels: ``TextLog`` levels.
        states: ``StateChange`` states.
        cleared: Ticks at which the entity was cleared (``Clear``; not in ``timelines``).
    """

    timelines: dict[str, list[int]] = field(default_factory=lambda: defaultdict(list))
    scalars: list[float] = field(default_factory=list)
    rows: list[list[float]] = field(default_factory=list)
    texts: list[str] = field(default_factory=list)
    levels: list[str] = field(default_factory=list)
    states: list[str] = field(default_factory=list)
    cleared: list[int] = field(default_factory=list)

    def times(self, timeline: str) -> npt.NDArray[np.int64]:
        return np.asarray(self.timelines[timeline], dtype=np.int64)

    def __len__(self) -> int:
        return max(len(self.scalars), len(self.texts), len(self.states))


@dataclass
class Rrd:
    """A recording read back."""

    entities: dict[str, Entity]
    static: dict[str, list[str]]
    blueprints: int
    application_id: str


def _cell(component: str, values: object) -> object:
    if component == "Scalars:scalars":
        return values
    if isinstance(values, list):
        return values[0] if values else None
    return values


def read_rrd(path: Path) -> Rrd:
    """Every chunk of the recording in ``path``, per entity; rows sorted by time."""
    reader = RrdReader(path)
    recordings = reader.recordings()
    assert len(recordings) == 1, recordings
    rows: dict[str, list[tuple[tuple[int, ...], dict[str, int], dict[str, object]]]] = defaultdict(
        list
    )
    static: dict[str, list[str]] = defaultdict(list)
    for chunk in reader.stream():
        batch = chunk.to_record_batch()
        names = [n for n in batch.schema.names if n != "rerun.controls.RowId"]
        if chunk.is_static:
            static[chunk.entity_path] += names
            continue
        timelines = list(chunk.timeline_names)
        columns = {n: batch.column(n) for n in names}
        n = chunk.num_rows
        as_int = {t: columns[t].cast("int64").to_pylist() for t in timelines}
        components = {c: columns[c].to_pylist() for c in names if c not in timelines}
        for i in range(n):
            index = {t: as_int[t][i] for t in timelines}
            key = tuple(index[t] for t in sorted(index))
            rows[chunk.entity_path].append(
                (key, index, {c: _cell(c, v[i]) for c, v in components.items()})
            )
    entities: dict[str, Entity] = {}
    for path_, entries in rows.items():
        entity = Entity()
        for _, index, values in sorted(entries, key=lambda e: e[0]):
            if "Clear:is_recursive" in values:
                entity.cleared.append(index["tick"])
                continue
            for t, v in index.items():
                entity.timelines[t].append(v)
            for component, value in values.items():
                if component == "Scalars:scalars" and isinstance(value, list):
                    entity.rows.append([float(x) for x in value])
                    entity.scalars.append(float(value[0]))
                elif component == "TextLog:text":
                    entity.texts.append(str(value))
                elif component == "TextLog:level":
                    entity.levels.append(str(value))
                elif component == "StateChange:state":
                    entity.states.append(str(value))
        entities[path_.lstrip("/")] = entity
    return Rrd(
        entities,
        {k.lstrip("/"): v for k, v in static.items()},
        len(reader.blueprints()),
        recordings[0].application_id,
    )


def open_run(
    tmp: Path,
    name: str,
    options: TelemetryOptions | None = None,
    duration_s: float | None = 1.0,
    overrides: dict[str, object] | None = None,
) -> Run:
    """A lockstep run with telemetry attached as ``exohil run`` attaches it: its config file in
    ``tmp``, its run folder ``tmp / name``; close it with :func:`close_run`."""
    cfg, _ = make_config(tmp, overrides)
    folder = tmp / name
    folder.mkdir()
    clock = SimClock()
    daemon = build_daemon(cfg, CONFIG_DIR, duration_s, clock, clock.wait)
    tap = can.Bus(interface="virtual", channel=cfg.bus.channel, ignore_config=True)
    try:
        live = attach(daemon, folder, options or TelemetryOptions())
    except BaseException:
        daemon.close()
        tap.shutdown()
        raise
    return Run(daemon, clock, tap, folder, live)


def close_run(run: Run) -> None:
    """Close the run's daemon, telemetry and tap (each may already be closed)."""
    run.daemon.close()
    if run.live is not None:
        run.live.close()
    run.tap.shutdown()
