"""The CAN log: every frame on the bus, python-can's readers parse it, replay reproduces the run."""

from collections.abc import Callable
from pathlib import Path

import can
import pytest
from telemetry_support import CONFIG_DIR, Run, assert_same_metrics, run_metrics

from exohil.app import build_core
from exohil.controllers.live import SetGain
from exohil.daemon.loop import ControlLoop
from exohil.daemon.requests import ExitRequest, Request
from exohil.daemon.runlog import JsonLinesFile, RunLog
from exohil.metrics import compute_metrics
from exohil.modes import Event
from exohil.telemetry.canlog import CAN_LOG_FORMATS, read_tick_index, tick_index_path
from exohil.telemetry.live import TelemetryOptions
from exohil.telemetry.replay import replay_can_log, requests_by_tick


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


def _operator_session(run: Run) -> dict[int, Request]:
    """Requests at fixed ticks: stop, re-arm, a live gain change, one out of its range
    (refused), estop, a refused arm, reset, arm, a signal."""
    plan: dict[int, Request] = {
        700: Event.STOP,
        1100: Event.ARM,
        1300: SetGain("beta[1]", 0.8),
        1400: SetGain("sigma", 500.0),  # refused: outside its declared range
        1500: Event.ESTOP,
        1520: Event.ARM,  # refused: the daemon is in FAULT
        2200: Event.RESET,
        2300: Event.ARM,
        2900: ExitRequest(),
    }

    def act(run: Run, loop: object) -> None:
        wanted = plan.get(run.loop.tick_index)
        if isinstance(wanted, ExitRequest):
            run.daemon.core.request_exit()
        elif wanted is not None:
            run.loop.request(wanted)

    run.extra = act
    return plan


@pytest.mark.slow
def test_a_run_with_operator_actions_replays_byte_for_byte(
    run_factory: Callable[..., Run], tmp_path: Path
) -> None:
    """Stop, re-arm, a live gain change and a refused one, estop, a refused arm, reset, arm
    and a signal's exit, each recorded with its tick in events.jsonl (as ``exohil run`` writes
    it) and re-delivered by the replay: every command and the shutdown frames reproduce, with
    the same mode changes (the gain change among them) and faults."""
    run = run_factory(TelemetryOptions(rrd=False), duration_s=None)
    _operator_session(run)
    events = JsonLinesFile(tmp_path / "events.jsonl")
    run_log = RunLog(record=events.write)
    session = run.extra
    assert session is not None

    def act_and_record(run: Run, loop: ControlLoop) -> None:
        session(run, loop)
        run_log(loop)

    run.extra = act_and_record
    run.run(max_ticks=4000)
    run_log.finish(run.loop)
    events.close()
    assert run.live is not None
    summary = run.live.close()
    assert summary.can_log is not None
    live = run.daemon.core
    assert len(live.delivered) == 9
    refused = [d.tick for d in live.delivered if not d.accepted]
    assert refused == [1401, 1521], refused
    assert any("gain antsmc.beta" in c.reason for c in live.changes)
    requests = requests_by_tick(tmp_path / "events.jsonl")
    assert [r for rs in requests.values() for r in rs] == [d.request for d in live.delivered]

    result = replay_can_log(
        Path(summary.can_log), build_core(run.daemon.cfg, CONFIG_DIR, None), None, requests
    )
    assert result.divergence is None, result.divergence
    assert result.matched == result.compared == len(run.ticks) - 1
    assert result.shutdown_matched and result.requests == 9
    replayed = result.core
    # the same mode changes, with the same reasons (the closing one says who closed)
    assert [(c.tick, c.new, c.reason) for c in replayed.changes[:-1]] == [
        (c.tick, c.new, c.reason) for c in live.changes[:-1]
    ]
    assert [(f.kind, f.tick) for f in replayed.faults] == [(f.kind, f.tick) for f in live.faults]
    assert [(d.tick, d.request, d.accepted) for d in replayed.delivered] == [
        (d.tick, d.request, d.accepted) for d in live.delivered
    ]


@pytest.mark.slow
def test_replay_without_the_record_stops_where_it_diverges(
    run_factory: Callable[..., Run],
) -> None:
    """Without the operator record the stop is not re-delivered: the replay reproduces the
    run up to it, stops at the first difference, says where and how, and keeps the metrics
    of the ticks before it only."""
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
    assert result.matched == stop_at + 2 == result.compared - 1
    assert result.ticks == stop_at + 3  # it stopped there
    assert result.divergence is not None
    assert f"diverged at tick {stop_at + 2}" in result.divergence
    assert "logged 0x" in result.divergence and "no operator record" in result.divergence
    trace = result.trace()
    assert trace is not None and len(trace.t_s) < stop_at + 2
    assert not result.shutdown_matched


def test_the_tick_index_keeps_send_times_and_reads_older_indexes(tmp_path: Path) -> None:
    """The index's fourth column is when each tick's frames went out (the slew limit is per
    second between command frames, so replay needs it), the fifth and sixth the late streak
    and stall the core was told; an empty cell is unknown, and an index written before the
    columns existed (three or four fields) still reads."""
    path = tmp_path / "bus.ticks.csv"
    path.write_text(
        "# log time = deadline_s + 100.0\ntick,deadline_s,frames,sent_s,overrun_s,stall_s\n"
        "0,1.0,4,1.00074,0.0,2e-05\n1,1.001,8,,0.002,0.0031\n2,1.002,9,1.002\n",
        encoding="ascii",
    )
    offset, entries = read_tick_index(path)
    assert offset == 100.0
    told = [(e.tick, e.deadline_s, e.frames, e.sent_s, e.overrun_s, e.stall_s) for e in entries]
    assert told == [
        (0, 1.0, 4, 1.00074, 0.0, 2e-05),
        (1, 1.001, 8, None, 0.002, 0.0031),
        (2, 1.002, 9, 1.002, None, None),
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
