"""A long lockstep run keeps no per-tick Python objects: flat memory, streaming metrics."""

import gc
import tracemalloc
from collections.abc import Callable
from pathlib import Path

import pytest
from daemon_support import CONFIG_DIR, Rig, SimClock, make_config

from exohil.app import build_daemon
from exohil.daemon.gcpolicy import GcPolicy
from exohil.daemon.loop import ControlLoop
from exohil.daemon.recorder import MetricsRecorder, TraceRecorder
from exohil.daemon.runlog import RunLog
from exohil.metrics import StreamingMetrics, compute_metrics
from exohil.modes import Mode
from exohil.report import format_metrics

WARM_UP_TICKS = 5000
MEASURED_TICKS = 15_000


def test_streaming_metrics_equal_the_recorded_trace_in_lockstep(
    rig_factory: Callable[..., Rig],
) -> None:
    """The daemon's streaming metrics print what the batch metrics of its recorded trace do."""
    rig = rig_factory(duration_s=3.0)
    core = rig.daemon.core
    cfg = rig.daemon.cfg
    traced = TraceRecorder()
    streamed = MetricsRecorder(StreamingMetrics(core.dt_s, cfg.metrics))

    def on_tick(loop: ControlLoop) -> None:
        traced.record(loop.core)
        streamed.record(loop.core)

    rig.loop.on_tick = on_tick
    rig.loop.run(max_ticks=6000)
    trace = traced.trace(core.dt_s)
    assert trace is not None and len(trace.t_s) > 2500
    batch = compute_metrics(trace, cfg.metrics)
    result = streamed.result()
    assert result is not None
    threshold = cfg.metrics.converge_threshold_rad
    assert format_metrics(result, threshold) == format_metrics(batch, threshold)
    assert [j.t_converge_s for j in result.joints] == [j.t_converge_s for j in batch.joints]


@pytest.mark.slow
def test_the_loop_retains_no_per_tick_objects(tmp_path: Path) -> None:
    """15 000 armed ticks after a warm-up: allocated memory and the number of objects the
    collector tracks stay flat (a per-tick float alone would be 360 kB, a row 2 MB)."""
    cfg = make_config(tmp_path)
    clock = SimClock()
    daemon = build_daemon(cfg, CONFIG_DIR, 60.0, clock, clock.wait)
    recorder = MetricsRecorder(StreamingMetrics(daemon.core.dt_s, cfg.metrics))
    run_log = RunLog()
    collector = GcPolicy(clock=clock)

    def on_tick(loop: ControlLoop) -> None:
        recorder.record(loop.core)
        run_log(loop)
        collector.after_tick(loop.next_deadline_s - loop.clock())

    daemon.loop.on_tick = on_tick
    try:
        daemon.loop.run(max_ticks=WARM_UP_TICKS)
        assert daemon.core.mode is Mode.ARMED
        gc.collect()
        tracemalloc.start()
        try:
            before_bytes = tracemalloc.get_traced_memory()[0]
            before_objects = len(gc.get_objects())
            daemon.loop.run(max_ticks=MEASURED_TICKS)
            gc.collect()
            grown_bytes = tracemalloc.get_traced_memory()[0] - before_bytes
            grown_objects = len(gc.get_objects()) - before_objects
        finally:
            tracemalloc.stop()
        assert daemon.core.mode is Mode.ARMED and daemon.core.faults == []
    finally:
        daemon.close()
    assert daemon.loop.stats.ticks == WARM_UP_TICKS + MEASURED_TICKS
    assert grown_bytes < 64_000, grown_bytes
    assert grown_objects < 200, grown_objects
