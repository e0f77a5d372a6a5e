"""Shared fixtures of the sim_bus tests: lockstep rigs on private virtual channels.

The helpers they use live in ``sim_bus_support`` (importable by the test modules too).
"""

from collections.abc import Iterator
from pathlib import Path

import pytest
from sim_bus_support import Rig, RigFactory, load_rig_config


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
