"""The CAN log: every frame on the bus, python-can's readers parse it, replay reproduces the run."""

from collections.abc import Callable
from pathlib import Path

import can
import pytest
from telemetry_support import CONFIG_DIR, Run, assert_same_metrics, run_metrics

from exohil.app import build_core
from exohil.metrics import compute_metrics
from exohil.telemetry.canlog import CAN_LOG_FORMATS, read_tick_index, tick_index_path
from exohil.telemetry.live import TelemetryOptions
from exohil.telemetry.replay import replay_can_log


def _frames(messages: list[can.Message]) -> list[tuple[int, bytes, bool]]:
    return [(m.arbitration_id, bytes(m.data), m.is_error_frame) for m in messages]


@pytest.mark.slow
@pytest.mark.parametrize("suffix", CAN_LOG_FORMATS)
def test_the_log_holds_every_frame_and_replays_to_the_same_metrics(
    run_factory: Callable[..., Run], tmp_path: Path, suffix: str
) -> None:
    """Each format parses with python-can's reader into exactly the frames a passive tap saw
    on the bus, in order; replaying it through the core reproduces every command and the
    live metrics."""
    log_path = tmp_path / f"bus{suffix}"
    run = run_factory(TelemetryOptions(rrd=False, can_log=log_path))
    run.run(max_ticks=3000)
    assert run.live is not None
    summary = run.live.close()

    with can.LogReader(log_path) as reader:
        logged = list(reader)
    assert len(logged) == summary.frames_logged == summary.frames_offered
    assert _frames(logged) == _frames(run.bus)
    times = [m.timestamp for m in logged]
    assert times == sorted(times)
    if suffix != ".csv":  # the other formats record who sent each frame
        command_ids = run.daemon.core.session.codec.command_ids
        assert all(m.is_rx == (m.arbitration_id not in command_ids) for m in logged)

    offset, entries = read_tick_index(tick_index_path(log_path))
    assert offset == pytest.approx(run.live.telemetry.wall_offset_s)
    assert [e.tick for e in entries] == [k for k, _ in run.ticks]
    assert entries[-1].frames < len(logged)  # the shutdown frames follow the last tick

    result = replay_can_log(log_path, build_core(run.daemon.cfg, CONFIG_DIR, 1.0))
    assert result.ticks == len(run.ticks)
    assert result.matched == result.compared == len(run.ticks) - 1
    assert result.first_mismatch is None and result.shutdown_matched
    trace = result.trace()
    assert trace is not None
    assert_same_metrics(compute_metrics(trace, run.daemon.cfg.metrics), run_metrics(run))
    assert [c.new for c in result.core.changes] == [c.new for c in run.daemon.core.changes]


@pytest.mark.slow
def test_without_its_tick_index_a_log_replays_from_its_timestamps(
    run_factory: Callable[..., Run],
) -> None:
    """A bare candump log (no tick index beside it) still replays the lockstep run exactly."""
    run = run_factory(TelemetryOptions(rrd=False))
    run.run(max_ticks=3000)
    assert run.live is not None
    summary = run.live.close()
    assert summary.can_log is not None
    log_path = Path(summary.can_log)
    tick_index_path(log_path).unlink()
    result = replay_can_log(log_path, build_core(run.daemon.cfg, CONFIG_DIR, 1.0))
    assert result.matched == result.compared == len(run.ticks) - 1
    trace = result.trace()
    assert trace is not None
    assert_same_metrics(compute_metrics(trace, run.daemon.cfg.metrics), run_metrics(run))


@pytest.mark.slow
def test_replay_reports_where_it_diverges(run_factory: Callable[..., Run]) -> None:
    """An operator stop is not in a CAN log: the replay reproduces the run up to it, then
    says where the logged commands and the replayed ones part."""
    run = run_factory(TelemetryOptions(rrd=False), duration_s=None)
    stop_at = 700

    def stop(run: Run, loop: object) -> None:
        if run.loop.tick_index == stop_at:
            run.daemon.core.request_exit()

    run.extra = stop
    run.run(max_ticks=3000)
    assert run.live is not None
    summary = run.live.close()
    assert summary.can_log is not None
    result = replay_can_log(Path(summary.can_log), build_core(run.daemon.cfg, CONFIG_DIR, None))
    # the request is taken at the next tick, whose stop ramp starts at full torque: the
    # commands part one tick later
    assert result.first_mismatch == stop_at + 2
    assert result.matched == stop_at + 2


def test_the_tick_index_keeps_send_times_and_reads_older_indexes(tmp_path: Path) -> None:
    """The index's fourth column is when each tick's frames went out (the slew limit is per
    second between command frames, so replay needs it); an empty cell is unknown, and an
    index written before the column existed (three fields) still reads."""
    path = tmp_path / "bus.ticks.csv"
    path.write_text(
        "# log time = deadline_s + 100.0\ntick,deadline_s,frames,sent_s\n"
        "0,1.0,4,1.00074\n1,1.001,8,\n",
        encoding="ascii",
    )
    offset, entries = read_tick_index(path)
    assert offset == 100.0
    assert [(e.tick, e.deadline_s, e.frames, e.sent_s) for e in entries] == [
        (0, 1.0, 4, 1.00074),
        (1, 1.001, 8, None),
    ]
    path.write_text(
        "# log time = deadline_s + 100.0\ntick,deadline_s,frames\n0,1.0,4\n", encoding="ascii"
    )
    assert [e.sent_s for e in read_tick_index(path)[1]] == [None]


@pytest.mark.slow
def test_a_run_with_a_loop_stall_replays_exactly(run_factory: Callable[..., Run]) -> None:
    """A 150 ms stall after tick 500 (the loop's wait returns late; the loop sends the safe
    stop in place of the stale command): the replay recovers the stall from the log's
    timestamps, latches loop_stall at the same tick and reproduces every command, the safe
    frames after the stall included."""
    run = run_factory(TelemetryOptions(rrd=False))
    clock = run.clock
    pending = [0.15]

    def stalled_wait(deadline: float, now: Callable[[], float], stop: object) -> None:
        extra = pending.pop() if pending and run.loop.tick_index == 500 else 0.0
        clock.now = max(clock.now, deadline) + extra

    run.loop.wait = stalled_wait
    run.run(max_ticks=3000)
    assert run.live is not None
    summary = run.live.close()
    assert summary.can_log is not None
    (fault,) = [f for f in run.daemon.core.faults if f.kind.value == "loop_stall"]
    assert fault.tick > 600
    result = replay_can_log(Path(summary.can_log), build_core(run.daemon.cfg, CONFIG_DIR, 1.0))
    assert result.first_mismatch is None
    assert result.matched == result.compared == len(run.ticks) - 1
    replayed = [(f.kind, f.tick) for f in result.core.faults]
    assert (fault.kind, fault.tick) in replayed
