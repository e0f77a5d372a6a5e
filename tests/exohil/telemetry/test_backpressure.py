"""A sink that blocks forever never slows the loop: samples are dropped, counted and shown."""

import statistics
import threading
from collections.abc import Callable

import pytest
from telemetry_support import Run

from exohil.telemetry.columns import DROPPED, EVENTS, Batch
from exohil.telemetry.live import LiveTelemetry, TelemetryOptions
from exohil.telemetry.pipeline import Telemetry, TelemetrySettings


class RecordingSink:
    """Keeps every batch; blocks in :meth:`send` while ``gate`` is closed."""

    def __init__(self, blocked: bool) -> None:
        self.gate = threading.Event()
        if not blocked:
            self.gate.set()
        self.entered = threading.Event()
        self.batches: list[Batch] = []
        self.closed = False

    def send(self, batch: Batch) -> None:
        self.entered.set()
        self.gate.wait()
        self.batches.append(batch)

    def close(self) -> None:
        self.closed = True

    def column(self, path: str) -> list[float]:
        return [v for b in self.batches for c in b.scalars if c.path == path for v in c.values]

    def texts(self) -> list[str]:
        return [t for b in self.batches for c in b.texts if c.path == EVENTS for t in c.text]


SETTINGS = TelemetrySettings(batch_rate_hz=100.0, buffer_s=0.2, close_timeout_s=0.5)


def _attach(run: Run, sink: RecordingSink) -> Telemetry:
    core = run.daemon.core
    telemetry = Telemetry(core, core.daemon.rate_hz, run.loop.clock, sink, None, SETTINGS)
    run.live = LiveTelemetry(telemetry, None, [], None)
    telemetry.start()
    return telemetry


def _run_with(run_factory: Callable[..., Run], sink: RecordingSink) -> tuple[Run, Telemetry]:
    run = run_factory(TelemetryOptions(enabled=False), duration_s=1.0)
    telemetry = _attach(run, sink)
    if not sink.gate.is_set():  # let the worker take its first batch and block on it
        run.run(max_ticks=20, close=False)
        assert sink.entered.wait(5.0)
    run.run(max_ticks=3000)
    return run, telemetry


@pytest.mark.slow
def test_a_stalled_sink_costs_the_loop_nothing_and_its_drops_are_counted(
    run_factory: Callable[..., Run],
) -> None:
    """On the loop thread the hook costs the same with a sink blocked forever as with a free
    one (well under the 50 µs budget); what does not fit the buffer is dropped and counted,
    and the count reaches the dashboard (per tick and as a notice) once the sink recovers."""
    free_sink = RecordingSink(blocked=False)
    free, free_telemetry = _run_with(run_factory, free_sink)
    free_summary = free_telemetry.close()
    assert free_summary.samples_dropped == 0

    sink = RecordingSink(blocked=True)
    stalled, telemetry = _run_with(run_factory, sink)
    offered = telemetry.samples.offered
    assert offered == len(stalled.ticks)
    capacity = telemetry.samples.capacity
    dropped = telemetry.samples.dropped
    assert dropped > 0
    # all the loop offered is dropped, queued, or the one batch the sink is stuck on
    in_flight = offered - dropped - len(telemetry.samples)
    assert len(telemetry.samples) == capacity and 0 < in_flight <= SETTINGS.max_batch

    free_median = statistics.median(free.hook_us)
    stalled_median = statistics.median(stalled.hook_us)
    assert stalled_median < 50.0, stalled.hook_us
    assert stalled_median <= 2.0 * free_median + 10.0, (stalled_median, free_median)
    assert sorted(stalled.hook_us)[int(0.99 * len(stalled.hook_us))] < 1000.0

    sink.gate.set()
    summary = telemetry.close()
    assert not summary.stalled and sink.closed
    assert summary.samples_dropped == dropped
    assert summary.samples_sent == offered - dropped
    shown = sink.column(DROPPED)
    assert len(shown) == offered - dropped
    assert shown[0] == 0.0 and max(shown) == dropped
    notes = [t for t in sink.texts() if "samples dropped" in t]
    assert notes and f"{dropped} in total" in notes[-1]


@pytest.mark.slow
def test_closing_while_the_sink_is_still_stuck_reports_a_stall(
    run_factory: Callable[..., Run],
) -> None:
    """``close`` waits a bounded time, says the sink stalled and leaves it unclosed."""
    sink = RecordingSink(blocked=True)
    _, telemetry = _run_with(run_factory, sink)
    summary = telemetry.close()
    assert summary.stalled and not sink.closed
    assert summary.samples_dropped == telemetry.samples.dropped > 0
    sink.gate.set()
    assert telemetry.wait_stopped(5.0)
