"""Shared fixtures of the sim_bus tests: lockstep rigs on private virtual channels, leak check.

The helpers they use live in ``sim_bus_support`` (importable by the test modules too).
"""

from collections.abc import Iterator
from pathlib import Path

import pytest
from can.interfaces import virtual
from sim_bus_support import CHANNEL_PREFIX, Rig, RigFactory, load_rig_config


@pytest.fixture
def make_rig(tmp_path: Path) -> Iterator[RigFactory]:
    """``make_rig(emulator={...}, **sections)``: a lockstep rig; every one is closed after."""
    rigs: list[Rig] = []

    def make(emulator: dict[str, object] | None = None, **sections: object) -> Rig:
        cfg, codec = load_rig_config(tmp_path, emulator, **sections)
        rig = Rig(cfg, codec)
        rigs.append(rig)
        return rig

    yield make
    for rig in rigs:
        rig.close()


@pytest.fixture
def rig(make_rig: RigFactory) -> Rig:
    """A rig with the shipped emulator settings."""
    return make_rig()


def _open_channels() -> set[str]:
    with virtual.channels_lock:
        return {str(c) for c in virtual.channels if str(c).startswith(CHANNEL_PREFIX)}


@pytest.fixture(autouse=True)
def _no_virtual_channel_left_open() -> Iterator[None]:
    """Fail any test that leaves a virtual channel it opened still open (python-can's own
    check); channels of module-scoped fixtures are opened before and closed with the module."""
    before = _open_channels()
    yield
    leaked = sorted(_open_channels() - before)
    assert not leaked, f"virtual channels left open: {leaked}"


@pytest.fixture(autouse=True, scope="session")
def _no_virtual_channel_left_open_at_the_end() -> Iterator[None]:
    """After the whole run, no channel of these tests is open."""
    yield
    leaked = sorted(_open_channels())
    assert not leaked, f"virtual channels left open: {leaked}"
