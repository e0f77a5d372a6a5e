"""Telemetry rigs: the daemon and its in-process emulator on a fresh virtual bus, in lockstep.

The loop runs on a simulated clock (each wait jumps to the deadline), with telemetry attached
as ``exohil run`` attaches it; a passive tap on the same virtual channel records every frame
that went onto the bus, and the test's own hook keeps the core's record of every tick.
"""

import os
from collections.abc import Callable, Iterator
from pathlib import Path

import pytest
from telemetry_support import Run, close_run, open_run

from exohil.telemetry.analytics import disable_rerun_analytics
from exohil.telemetry.live import TelemetryOptions

# Rerun must record no usage analytics in tests either (CI sets CI=true anyway).
disable_rerun_analytics()


@pytest.fixture
def run_factory(tmp_path: Path) -> Iterator[Callable[..., Run]]:
    """Builds lockstep runs with telemetry (:func:`telemetry_support.open_run`); closes
    telemetry, daemons and taps at the end."""
    made: list[Run] = []

    def factory(
        options: TelemetryOptions | None = None,
        duration_s: float | None = 1.0,
        overrides: dict[str, object] | None = None,
    ) -> Run:
        run = open_run(tmp_path, f"run{len(made)}", options, duration_s, overrides)
        made.append(run)
        return run

    yield factory
    for run in made:
        close_run(run)


@pytest.fixture(autouse=True)
def _no_analytics() -> None:
    """Every telemetry test runs with Rerun's analytics off."""
    assert "CI" in os.environ
    assert "FORCE_RERUN_ANALYTICS" not in os.environ
