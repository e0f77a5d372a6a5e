"""The run's log: mode changes as they happen (FAULT at ERROR), bus events rate limited."""

import logging
from collections.abc import Callable

import can
import pytest
from daemon_support import Rig

from exohil.daemon.runlog import RunLog
from sim_bus.faults import DriveFault


def test_mode_changes_and_the_fault_reason_are_logged_when_they_happen(
    rig_factory: Callable[..., Rig], caplog: pytest.LogCaptureFixture
) -> None:
    rig = rig_factory(duration_s=1.0)
    run_log = RunLog()
    logged_at: dict[str, int] = {}

    def on_tick(loop):  # type: ignore[no-untyped-def]
        run_log(loop)
        for record in caplog.records:
            logged_at.setdefault(record.getMessage(), loop.tick_index)

    rig.loop.on_tick = on_tick
    rig.loop.run(max_ticks=100)
    rig.emulator.set_drive_fault(1, DriveFault.OVER_CURRENT)
    with caplog.at_level(logging.INFO, logger="exohil.daemon"):
        rig.loop.run(max_ticks=200)
    errors = [r for r in caplog.records if r.levelno == logging.ERROR]
    assert len(errors) == 1
    message = errors[0].getMessage()
    assert "armed -> fault" in message and "drive_fault" in message
    assert "drive fault error 2 (over-current)" in message  # the code, by name
    fault_tick = rig.daemon.core.faults[0].tick
    assert logged_at[message] == fault_tick


def _foreign_frame_every_tick(
    rig_factory: Callable[..., Rig], interval_s: float
) -> tuple[Rig, RunLog]:
    """A rig whose tap sends a frame on an unknown id every tick, logged by a RunLog."""
    rig = rig_factory({"safety": {"malformed_per_window": 100000}})
    run_log = RunLog(interval_s=interval_s)

    def on_tick(loop):  # type: ignore[no-untyped-def]
        rig.tap.send(can.Message(arbitration_id=0x555, data=b"\x01", is_extended_id=False))
        run_log(loop)

    rig.loop.on_tick = on_tick
    return rig, run_log


@pytest.mark.slow
def test_bus_events_are_rate_limited_per_kind(
    rig_factory: Callable[..., Rig], caplog: pytest.LogCaptureFixture
) -> None:
    """A foreign id every tick for 2.5 s of loop time: one line per second, counting the rest."""
    rig, _ = _foreign_frame_every_tick(rig_factory, interval_s=1.0)
    with caplog.at_level(logging.WARNING, logger="exohil.daemon"):
        rig.loop.run(max_ticks=2500)
    lines = [r.getMessage() for r in caplog.records if r.getMessage().startswith("bus: ")]
    assert len(lines) == 3, lines
    assert all(line.startswith("bus: unknown_id: id 0x555") for line in lines)
    assert "(999 more since the last unknown_id line)" in lines[1]
    assert rig.daemon.core.faults == []


def test_finish_logs_the_closing_change_and_the_folded_counts(
    rig_factory: Callable[..., Rig], caplog: pytest.LogCaptureFixture
) -> None:
    rig, run_log = _foreign_frame_every_tick(rig_factory, interval_s=10.0)
    with caplog.at_level(logging.INFO, logger="exohil.daemon"):
        rig.loop.run(max_ticks=50)
        rig.loop.close()
        run_log.finish(rig.loop)
    messages = [r.getMessage() for r in caplog.records]
    assert any("-> stopped (loop ended)" in m for m in messages)
    # 50 sent, each drained the tick after: 49 seen, the first logged, 48 folded into the end
    assert "bus: 48 more unknown_id events since the last unknown_id line" in messages
