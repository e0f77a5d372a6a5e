"""The loop never waits for telemetry: a consumer stalled on its sink costs the loop nothing;
the ticks it could not read in time are overwritten, counted and shown on the dashboard."""

import statistics
import threading
from collections.abc import Callable

import pytest
from telemetry_support import Run

from exohil.telemetry.columns import DROPPED, EVENTS, Batch
from exohil.telemetry.live import LiveTelemetry, TelemetryOptions
from exohil.telemetry.pipeline import Telemetry, TelemetrySettings
from exohil.telemetry.process import BatchSink, ChildSummary, Recorder


class RecordingSink:
    """Keeps every batch; blocks in :meth:`send` while ``gate`` is closed."""

    def __init__(self, blocked: bool) -> None:
        self.gate = threading.Event()
        if not blocked:
            self.gate.set()
        self.entered = threading.Event()
        self.batches: list[Batch] = []
        self.flushes = 0
        self.closed = False

    def send(self, batch: Batch) -> None:
        self.entered.set()
        self.gate.wait()
        self.batches.append(batch)

    def flush(self) -> None:
        self.flushes += 1

    def close(self) -> None:
        self.closed = True

    def column(self, path: str) -> list[float]:
        return [v for b in self.batches for c in b.scalars if c.path == path for v in c.values]

    def texts(self) -> list[str]:
        return [t for b in self.batches for c in b.texts if c.path == EVENTS for t in c.text]


SETTINGS = TelemetrySettings(batch_rate_hz=100.0, buffer_s=0.2, max_batch=1000)
#: The free sink's run: a ring that holds every tick of the run, so that no loss can come from
#: the lockstep loop outrunning the consumer's 10 ms period on a loaded machine (the test is
#: about a stalled sink, not about the consumer's speed).
FREE_SETTINGS = TelemetrySettings(batch_rate_hz=100.0, buffer_s=5.0, max_batch=1000)


def _attach(
    run: Run, sink: RecordingSink, settings: TelemetrySettings
) -> tuple[Telemetry, Recorder]:
    """The loop side as ``exohil run`` has it, and the telemetry process's recorder in this
    process (the same code, with ``sink`` as its only sink)."""
    core = run.daemon.core
    telemetry = Telemetry(core, core.daemon.rate_hz, run.loop.clock, settings, frames=False)
    spec = telemetry.spec(run.folder, "test", [], None, "")
    sinks: list[BatchSink] = [sink]
    recorder = Recorder(spec, lambda index: (sinks, []), None, other_process=False)
    recorder.open()
    recorder.start()
    run.live = LiveTelemetry(telemetry, [], False)
    return telemetry, recorder


def _run_with(
    run_factory: Callable[..., Run], sink: RecordingSink, settings: TelemetrySettings = SETTINGS
) -> tuple[Run, Telemetry, Recorder]:
    run = run_factory(TelemetryOptions(enabled=False), duration_s=1.0)
    telemetry, recorder = _attach(run, sink, settings)
    if not sink.gate.is_set():  # let the worker take its first batch and block on it
        run.run(max_ticks=20, close=False)
        assert sink.entered.wait(5.0)
    run.run(max_ticks=3000)
    return run, telemetry, recorder


def _finish(recorder: Recorder) -> ChildSummary:
    summary = recorder.finish(timeout_s=5.0)
    recorder.release()
    return summary


@pytest.mark.slow
def test_a_stalled_sink_costs_the_loop_nothing_and_its_losses_are_counted(
    run_factory: Callable[..., Run],
) -> None:
    """On the loop thread the hook costs the same with a sink blocked as with a free one
    (well under 10 µs median); the ticks overwritten while it was blocked are counted, and the
    count reaches the dashboard (per tick and as a notice) once the sink recovers."""
    free_sink = RecordingSink(blocked=False)
    free, free_telemetry, free_recorder = _run_with(run_factory, free_sink, FREE_SETTINGS)
    free_summary = _finish(free_recorder)
    assert free_summary.samples_lost == 0
    assert free_summary.samples_sent == free_telemetry.ticks.next_seq == len(free.ticks)
    assert free_sink.flushes == free_summary.batches > 0

    sink = RecordingSink(blocked=True)
    stalled, telemetry, recorder = _run_with(run_factory, sink)
    offered = telemetry.ticks.next_seq
    assert offered == len(stalled.ticks)
    capacity = telemetry.ticks.capacity
    # the loop wrote every tick; the ring holds the newest `capacity`; the rest, bar the
    # batch the sink is stuck on, is lost once the consumer looks again
    free_median = statistics.median(free.hook_us)
    stalled_median = statistics.median(stalled.hook_us)
    assert stalled_median < 50.0, stalled.hook_us
    assert stalled_median <= 2.0 * free_median + 10.0, (stalled_median, free_median)

    sink.gate.set()
    summary = _finish(recorder)
    assert not summary.stalled and sink.closed
    in_flight = len(sink.batches[0].scalars[0].values)
    assert 0 < in_flight <= SETTINGS.max_batch
    # after the stuck batch, the consumer reads what the ring still holds: its newest
    # `capacity` ticks less the oldest slot, which a write in progress could be overwriting
    assert summary.samples_sent == in_flight + capacity - 1
    assert summary.samples_lost == offered - summary.samples_sent > 0
    assert telemetry.ticks.lost == summary.samples_lost  # the producer sees the count too
    shown = sink.column(DROPPED)
    assert len(shown) == summary.samples_sent
    assert shown[0] == 0.0 and max(shown) == summary.samples_lost
    notes = [t for t in sink.texts() if "ticks lost" in t]
    assert notes and f"{summary.samples_lost} in total" in notes[-1]


@pytest.mark.slow
def test_finishing_while_the_sink_is_still_stuck_reports_a_stall(
    run_factory: Callable[..., Run],
) -> None:
    """``finish`` waits a bounded time, says the sink stalled and leaves it unclosed."""
    sink = RecordingSink(blocked=True)
    _, _, recorder = _run_with(run_factory, sink)
    summary = recorder.finish(timeout_s=0.3)
    assert summary.stalled and not sink.closed
    sink.gate.set()
    recorder.release()
