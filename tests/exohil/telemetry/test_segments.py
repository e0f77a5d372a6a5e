"""Long runs segment their files: every segment of the recording and of the CAN log holds its
share of the ticks and frames, readable on its own, with nothing lost or repeated."""

from collections.abc import Callable
from dataclasses import replace
from pathlib import Path

import pytest
from telemetry_support import CONFIG_DIR, Run, assert_same_metrics, read_rrd, run_metrics

from exohil.app import build_core
from exohil.metrics import compute_metrics
from exohil.telemetry.canlog import read_can_log, read_tick_index, tick_index_path
from exohil.telemetry.columns import EVENTS, LOOP, TICK
from exohil.telemetry.live import TelemetryOptions
from exohil.telemetry.pipeline import TelemetrySettings
from exohil.telemetry.replay import replay_can_log
from exohil.telemetry.sinks import TelemetryError


def test_a_run_in_three_segments_splits_its_ticks_and_frames_exactly(
    run_factory: Callable[..., Run],
) -> None:
    """0.5 s segments of a 1.2 s lockstep run at 1 kHz: recording.rrd, recording.001.rrd and
    recording.002.rrd hold ticks [0, 500), [500, 1000), [1000, …); the CAN logs the frames of
    those ticks, each tick index starting at its segment's first tick."""
    options = TelemetryOptions(settings=replace(TelemetrySettings(), segment_s=0.5))
    run = run_factory(options, duration_s=1.0)
    run.run(max_ticks=1200)
    assert run.live is not None
    summary = run.live.close()
    folder = run.folder
    names = ["recording.rrd", "recording.001.rrd", "recording.002.rrd"]
    assert summary.rrd == [str(folder / n) for n in names]
    logs = ["can.log", "can.001.log", "can.002.log"]
    assert summary.can_logs == [str(folder / n) for n in logs]
    assert summary.samples_dropped == 0 and summary.frames_dropped == 0

    ticks: list[int] = []
    for i, name in enumerate(names):
        rrd = read_rrd(folder / name)
        assert rrd.blueprints == 1  # every segment opens with the layout
        seen = rrd.entities[LOOP].times(TICK).tolist()
        assert seen and all(500 * i <= t < 500 * (i + 1) for t in seen), (name, seen[:3])
        ticks += seen
        if i:
            assert any(
                f"segment {i} of the recording starts" in t for t in rrd.entities[EVENTS].texts
            )
    assert ticks == sorted(set(ticks)) and len(ticks) == summary.samples_sent

    frames = 0
    for i, name in enumerate(logs):
        path = folder / name
        _, entries = read_tick_index(tick_index_path(path))
        assert entries[0].tick == 500 * i or (i == 0 and entries[0].tick >= 0)
        assert all(500 * i <= e.tick < 500 * (i + 1) for e in entries)
        logged = list(read_can_log(path))
        assert entries[-1].frames <= len(logged)
        frames += len(logged)
    assert frames == summary.frames_logged == len(run.bus)


def test_replay_reads_every_segment_of_the_log_in_order(
    run_factory: Callable[..., Run],
) -> None:
    """Replaying ``can.log`` of a run in three 0.5 s segments replays ``can.001.log`` and
    ``can.002.log`` after it: every tick, every command reproduced byte for byte, the
    shutdown frames at the end of the last segment, the live run's metrics. A later segment on
    its own is refused, naming the first."""
    options = TelemetryOptions(rrd=False, settings=replace(TelemetrySettings(), segment_s=0.5))
    run = run_factory(options, duration_s=1.0)
    run.run(max_ticks=1200)
    assert run.live is not None
    summary = run.live.close()
    logs = [Path(p) for p in summary.can_logs]
    assert len(logs) == 3

    result = replay_can_log(logs[0], build_core(run.daemon.cfg, CONFIG_DIR, 1.0))
    assert result.segments == tuple(logs)
    assert result.frames == summary.frames_logged
    assert result.ticks == len(run.ticks)
    assert result.matched == result.compared == len(run.ticks) - 1
    assert result.first_mismatch is None and result.shutdown_matched
    trace = result.trace()
    assert trace is not None
    assert_same_metrics(compute_metrics(trace, run.daemon.cfg.metrics), run_metrics(run))

    with pytest.raises(TelemetryError, match=r"later segment.*can\.log"):
        replay_can_log(logs[2], build_core(run.daemon.cfg, CONFIG_DIR, 1.0))
