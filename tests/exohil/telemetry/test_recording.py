"""The .rrd of a lockstep run, read back with Rerun's own reader: entities, lengths, times."""

import itertools
from collections.abc import Callable, Iterator

import numpy as np
import pytest
from telemetry_support import Run, close_run, open_run, read_rrd

from exohil.modes import Event, Mode
from exohil.telemetry.columns import (
    BUS_ERROR_SERIES,
    BUS_RATE,
    CLAMPS,
    D_HAT,
    DROPPED,
    EVENTS,
    LOOP,
    LOOP_PER_SECOND,
    MODE,
    bus_error_path,
    describe_event,
)
from exohil.telemetry.live import RRD_NAME
from exohil.telemetry.recording import APPLICATION_ID


def _ns(seconds: float) -> int:
    return round(seconds * 1e9)


@pytest.fixture(scope="module")
def finished(tmp_path_factory: pytest.TempPathFactory) -> Iterator[Run]:
    """A 1 s armed lockstep run (discovery, arm, track, stop ramp), telemetry closed; run once
    for the module (the tests only read it)."""
    run = open_run(tmp_path_factory.mktemp("recording"), "run0", duration_s=1.0)
    try:
        run.run(max_ticks=3000)
        assert run.live is not None
        summary = run.live.close()
        assert summary.samples_dropped == 0 and summary.sink_errors == 0 and not summary.stalled
        yield run
    finally:
        close_run(run)


def test_every_entity_of_the_dashboard_is_recorded(finished: Run) -> None:
    """Joints, d̂, loop timing, bus counters, drops, mode lanes and the event log are there,
    with the blueprint and the series styles."""
    rrd = read_rrd(finished.folder / RRD_NAME)
    assert rrd.application_id == APPLICATION_ID
    assert rrd.blueprints == 1
    expected = {
        f"joint{j}/{name}"
        for j in (1, 2)
        for name in (
            "position/q",
            "position/q_d",
            "error/e",
            "velocity/qdot",
            "velocity/qdot_d",
            "surface/S",
            "torque/commanded",
            "torque/requested",
            "torque/drive",
            "position/limits",
            "velocity/limits",
            "torque/limits",
            "temperature/drive",
        )
    }
    expected |= {D_HAT, LOOP, LOOP_PER_SECOND, BUS_RATE, CLAMPS, DROPPED, MODE, EVENTS}
    expected |= {bus_error_path(k) for k in BUS_ERROR_SERIES}
    assert set(rrd.entities) == expected
    assert "SeriesLines:names" in rrd.static["joint1/position/q"]
    assert "StateConfiguration:colors" in rrd.static[MODE]  # fixed mode colours


def test_controlled_series_are_cleared_after_each_controlled_stretch(
    run_factory: Callable[..., Run],
) -> None:
    """An operator stop at tick 500 and a re-arm at 900: q_d, e, S, the controller's torque
    and d̂ get a Clear at the first tick after the controller stopped running (the viewer
    breaks their lines there, not joining READY to the next arm); the measured series none;
    the requests are in the event log."""
    run = run_factory(duration_s=None)
    plan = {500: Event.STOP, 900: Event.ARM}

    def act(run: Run, loop: object) -> None:
        if (wanted := plan.get(run.loop.tick_index)) is not None:
            run.loop.request(wanted)

    run.extra = act
    run.run(max_ticks=1400)
    assert run.live is not None
    run.live.close()
    rrd = read_rrd(run.folder / RRD_NAME)
    records = [run.records[k] for k in sorted(run.records)]
    ends = [
        b.tick
        for a, b in itertools.pairwise(records)
        if a.control is not None and b.control is None
    ]
    assert len(ends) == 1 and 500 < ends[0] < 900
    for path in ("joint1/position/q_d", "joint2/surface/S", "joint1/torque/requested", D_HAT):
        assert rrd.entities[path].cleared == ends, path
        assert max(rrd.entities[path].times("tick")) > 900  # and resumed after the re-arm
    assert rrd.entities["joint1/position/q"].cleared == []
    texts = rrd.entities[EVENTS].texts
    assert "operator stop: stopping" in texts and "operator arm: armed" in texts


def test_limits_are_constant_lines_and_rates_are_per_second(finished: Run) -> None:
    """The configured limits at every batch's first and last tick; bus frames per second that
    add up to the counters; no errors, no clamps of the default run beyond the counters."""
    rrd = read_rrd(finished.folder / RRD_NAME)
    joint = finished.daemon.cfg.safety.joints[0]
    limits = rrd.entities["joint1/position/limits"].rows
    hard, soft = joint.position_hard_rad, joint.position_soft_rad
    assert {tuple(r) for r in limits} == {(hard[0], soft[0], soft[1], hard[1])}
    torque = rrd.entities["joint2/torque/limits"].rows
    limit = finished.daemon.cfg.safety.joints[1].torque_max_nm
    assert {tuple(r) for r in torque} == {(-limit, limit)}
    rate = rrd.entities[BUS_RATE]
    seconds = [round(t * 1e-9, 6) for t in rate.times("daemon_time")]
    assert seconds == [float(k) for k in range(1, len(seconds) + 1)]
    assert len(seconds) >= 1
    assert all(row[0] > 900 for row in rate.rows)  # two commands per tick at 1 kHz
    for kind in BUS_ERROR_SERIES:
        assert set(rrd.entities[bus_error_path(kind)].scalars) == {0.0}
    per_second = rrd.entities[LOOP_PER_SECOND].rows
    assert all(missed == 0.0 for _, missed in per_second)  # lockstep: nothing missed
    clamps = np.asarray(rrd.entities[CLAMPS].rows)
    assert clamps.sum() <= finished.daemon.core.counters.supervisor_clamps


def test_lengths_and_timestamps_match_the_run(finished: Run) -> None:
    """One row per tick (per tick with a record for joint data, per controlled tick for the
    reference and S), on the daemon's ticks, monotonic times and wall-clock times."""
    rrd = read_rrd(finished.folder / RRD_NAME)
    core = finished.daemon.core
    origin = core.changes[0].t_s
    records = [finished.records[k] for k in sorted(finished.records)]
    all_ticks = [k for k, _ in finished.ticks]

    q = rrd.entities["joint1/position/q"]
    assert len(q) == len(records)
    assert list(q.times("tick")) == [r.tick for r in records]
    assert list(q.times("daemon_time")) == [_ns(r.t_s - origin) for r in records]
    assert q.scalars == [r.feedback[0].position_rad for r in records]
    assert finished.live is not None
    offset = finished.live.telemetry.wall_offset_s
    wall = q.times("wall_time")
    assert np.all(np.abs(wall - np.asarray([_ns(r.t_s + offset) for r in records])) <= 1000)

    controlled = [r for r in records if r.control is not None]
    for path in ("joint2/surface/S", "joint2/torque/requested"):
        assert list(rrd.entities[path].times("tick")) == [r.tick for r in controlled]
    surface = rrd.entities["joint2/surface/S"].scalars
    assert surface == [r.control.surface[1] for r in controlled if r.control is not None]
    referenced = [r for r in records if r.reference is not None]
    error = rrd.entities["joint1/error/e"]
    assert len(error) == len(referenced)
    e = [r.feedback[0].position_rad - r.reference.q1_rad for r in referenced if r.reference]
    assert error.scalars == pytest.approx(e, abs=1e-15)
    d_hat = rrd.entities[D_HAT]
    assert d_hat.rows == [
        list(r.control.d_hat) for r in controlled if r.control and r.control.d_hat
    ]

    for path in (LOOP, DROPPED):
        assert list(rrd.entities[path].times("tick")) == all_ticks, path
    timing = rrd.entities[LOOP].rows
    assert [row[2] for row in timing] == finished.compute_us
    assert [row[1] for row in timing] == finished.lateness_us
    assert set(rrd.entities[DROPPED].scalars) == {0.0}


def test_every_mode_change_is_an_event_with_its_reason(finished: Run) -> None:
    """The event log holds each mode change (reason included) at its own time; the mode lanes
    hold each new mode."""
    rrd = read_rrd(finished.folder / RRD_NAME)
    core = finished.daemon.core
    origin = core.changes[0].t_s
    # the shutdown change happens after the last tick: it is in the core, not in a sample
    changes = [c for c in core.changes if c.new is not Mode.STOPPED]
    events = rrd.entities[EVENTS]
    assert events.texts == [describe_event(c)[0] for c in changes]
    assert "every drive answered" in events.texts[1]
    assert list(events.times("daemon_time")) == [_ns(c.t_s - origin) for c in changes]
    modes = rrd.entities[MODE]
    assert modes.states == [c.new.value for c in changes]
    assert modes.states[:3] == ["discovering", "ready", "armed"]
