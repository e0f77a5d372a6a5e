"""Fixtures of the daemon tests: lockstep rigs (helpers in ``daemon_support``)."""

from collections.abc import Callable, Iterator
from pathlib import Path

import can
import pytest
from daemon_support import (
    CONFIG_DIR,
    UNDISTURBED_TICKS,
    Rig,
    SimClock,
    build_rig,
    close_rig,
    make_config,
)

from drives.mit import MitCodec
from exohil.app import build_daemon


@pytest.fixture
def rig_factory(tmp_path: Path) -> Iterator[Callable[..., Rig]]:
    """Builds rigs; shuts every bus down at the end of the test."""
    made: list[Rig] = []

    def factory(overrides: dict[str, object] | None = None, duration_s: float | None = None) -> Rig:
        cfg = make_config(tmp_path, dict(overrides or {}))
        clock = SimClock()
        daemon = build_daemon(cfg, CONFIG_DIR, duration_s, clock, clock.wait)
        tap = can.Bus(interface="virtual", channel=cfg.bus.channel, ignore_config=True)
        codec = daemon.core.session.codec
        assert isinstance(codec, MitCodec)
        rig = Rig(daemon, clock, tap, codec)
        made.append(rig)
        return rig

    yield factory
    for rig in made:
        rig.daemon.close()
        rig.tap.shutdown()


@pytest.fixture(scope="session")
def undisturbed(tmp_path_factory: pytest.TempPathFactory) -> Rig:
    """The paper scenario with no fault for ``UNDISTURBED_TICKS`` ticks (run once, then closed)."""
    rig = build_rig(tmp_path_factory.mktemp("undisturbed"), None, None)
    try:
        rig.run(UNDISTURBED_TICKS)
    finally:
        close_rig(rig)
    assert rig.daemon.core.faults == []
    return rig
