"""The protocol table: a row for every protocol the config accepts, the ids each side listens
to, and a clear error for a protocol without a row."""

import dataclasses
import typing

import pytest
from exohil_support import CONFIG_DIR

from drives.canopen_ids import CobFunction, cob_id
from exohil.config import load_config
from exohil.daemon.session import Cia402Session, MitSession
from exohil.drive_setup import DrivesParams
from exohil.errors import ConfigError
from exohil.protocols import PROTOCOLS, configure_drives


def test_every_configurable_protocol_has_a_row() -> None:
    """``drives.protocol`` accepts exactly the table's names."""
    accepted = typing.get_args(typing.get_type_hints(DrivesParams)["protocol"])
    assert set(accepted) == set(PROTOCOLS)


@pytest.mark.parametrize(
    ("config", "session_type"),
    [("emulated.yaml", MitSession), ("emulated_cia402.yaml", Cia402Session)],
)
def test_rows_build_the_session_and_the_bus_filters(config: str, session_type: type) -> None:
    """Each row builds its session; the daemon listens to the drives' feedback (and, CiA 402,
    the SDO responses of the start-up), the emulator to their commands (and SDO requests)."""
    cfg = load_config(CONFIG_DIR / config)
    drives = configure_drives(cfg.drives, CONFIG_DIR)
    codec = drives.codec
    assert isinstance(drives.session(cfg.safety), session_type)
    sdo_tx = sdo_rx = frozenset[int]()
    if cfg.drives.protocol == "cia402":
        sdo_tx = frozenset(cob_id(CobFunction.SDO_TX, n) for n in codec.drive_ids)
        sdo_rx = frozenset(cob_id(CobFunction.SDO_RX, n) for n in codec.drive_ids)
    assert drives.daemon_ids == codec.feedback_ids | sdo_tx
    assert drives.emulator_ids == codec.command_ids | sdo_rx
    assert (drives.protocol.start_up is None) is (cfg.drives.protocol == "mit")


def test_a_protocol_without_a_row_is_a_config_error() -> None:
    params = dataclasses.replace(DrivesParams(), protocol="odrive")  # type: ignore[arg-type]
    with pytest.raises(ConfigError) as info:
        configure_drives(params, CONFIG_DIR)
    assert info.value.key == "drives.protocol"
