"""Telemetry rigs: the daemon and its in-process emulator on a fresh virtual bus, in lockstep.

The loop runs on a simulated clock (each wait jumps to the deadline), with telemetry attached
as ``exohil run`` attaches it; a passive tap on the same virtual channel records every frame
that went onto the bus, and the test's own hook keeps the core's record of every tick.
"""

import os
from collections.abc import Callable, Iterator
from pathlib import Path

import can
import pytest
from telemetry_support import CONFIG_DIR, Run, SimClock, make_config

from exohil.daemon.app import build_daemon
from exohil.telemetry.analytics import disable_rerun_analytics
from exohil.telemetry.live import TelemetryOptions, attach

# Rerun must record no usage analytics in tests either (CI sets CI=true anyway).
disable_rerun_analytics()


@pytest.fixture
def run_factory(tmp_path: Path) -> Iterator[Callable[..., Run]]:
    """Builds lockstep runs with telemetry; closes telemetry, daemons and taps at the end."""
    made: list[Run] = []

    def factory(
        options: TelemetryOptions | None = None,
        duration_s: float | None = 1.0,
        overrides: dict[str, object] | None = None,
    ) -> Run:
        cfg, _ = make_config(tmp_path, overrides)
        clock = SimClock()
        daemon = build_daemon(cfg, CONFIG_DIR, duration_s, clock, clock.wait)
        tap = can.Bus(interface="virtual", channel=cfg.bus.channel, ignore_config=True)
        folder = tmp_path / f"run{len(made)}"
        folder.mkdir()
        try:
            live = attach(daemon, folder, options or TelemetryOptions())
        except BaseException:
            daemon.close()
            tap.shutdown()
            raise
        run = Run(daemon, clock, tap, folder, live)
        made.append(run)
        return run

    yield factory
    for run in made:
        run.daemon.close()
        if run.live is not None:
            run.live.close()
        run.tap.shutdown()


@pytest.fixture(autouse=True)
def _no_analytics() -> None:
    """Every telemetry test runs with Rerun's analytics off."""
    assert "CI" in os.environ
    assert "FORCE_RERUN_ANALYTICS" not in os.environ
