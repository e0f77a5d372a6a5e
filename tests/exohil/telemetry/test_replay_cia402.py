"""Replay of a CiA 402 run: the SDO start-up and NMT before the loop are skipped, the SYNC
each tick sends is a command like the RPDOs, and the log reproduces the run."""

from collections.abc import Callable
from pathlib import Path

import pytest
from telemetry_support import CONFIG_DIR, Run, assert_same_metrics, run_metrics

from exohil.app import build_core
from exohil.metrics import compute_metrics
from exohil.telemetry.canlog import tick_index_path
from exohil.telemetry.live import TelemetryOptions
from exohil.telemetry.replay import replay_can_log

CIA402 = {"extends": str(CONFIG_DIR / "emulated_cia402.yaml")}


@pytest.mark.slow
def test_a_cia402_log_replays_every_command_and_the_metrics(
    run_factory: Callable[..., Run],
) -> None:
    """A lockstep run of config/emulated_cia402.yaml, SDO start-up and NMT included, replays
    from its CAN log (with its tick index, then as a bare candump log): every tick's RPDO1s and
    SYNC byte for byte, the disable frames at the end, and the live metrics."""
    run = run_factory(TelemetryOptions(rrd=False), overrides=CIA402)
    assert run.daemon.cfg.drives.protocol == "cia402"
    report = run.daemon.start_drives()
    assert len(report) == 2 and all("CST configured" in line for line in report)
    run.run(max_ticks=3000)
    assert run.live is not None
    summary = run.live.close()
    assert summary.can_log is not None
    core = run.daemon.core
    assert core.armed_once and core.faults == []
    log_path = Path(summary.can_log)

    skipped = []
    for bare in (False, True):
        if bare:
            tick_index_path(log_path).unlink()
        result = replay_can_log(log_path, build_core(run.daemon.cfg, CONFIG_DIR, 1.0))
        assert result.skipped_frames > 0  # the SDO start-up and NMT before the first tick
        skipped.append(result.skipped_frames)
        assert result.ticks == len(run.ticks)
        assert result.matched == result.compared == len(run.ticks) - 1 > 0
        assert result.first_mismatch is None and result.shutdown_matched
        trace = result.trace()
        assert trace is not None
        assert_same_metrics(compute_metrics(trace, run.daemon.cfg.metrics), run_metrics(run))
        assert [c.new for c in result.core.changes] == [c.new for c in core.changes]
    assert skipped[0] == skipped[1]  # the same frames, found by index or by timing
