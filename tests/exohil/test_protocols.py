"""The protocol table: a row for every protocol the config accepts, the ids each side listens
to, and a clear error for a protocol without a row."""

import dataclasses
import typing

import pytest
from exohil_support import CONFIG_DIR

from drives.canopen_ids import CobFunction, cob_id
from exohil.config import load_config
from exohil.config_loader import build
from exohil.daemon.session import Cia402Session, MitSession
from exohil.drive_setup import (
    Cia402BusParams,
    Cia402Joint,
    DrivesParams,
    MitBusParams,
    MitJoint,
)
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
    the SDO responses of the start-up), the emulator to their commands (and SDO requests and
    the master's heartbeat, 0x77F)."""
    cfg = load_config(CONFIG_DIR / config)
    drives = configure_drives(cfg.drives, CONFIG_DIR)
    codec = drives.codec
    assert isinstance(drives.session(cfg.safety), session_type)
    sdo_tx = sdo_rx = frozenset[int]()
    if cfg.drives.protocol == "cia402":
        sdo_tx = frozenset(cob_id(CobFunction.SDO_TX, n) for n in codec.drive_ids)
        sdo_rx = frozenset(cob_id(CobFunction.SDO_RX, n) for n in codec.drive_ids) | {0x77F}
    assert drives.daemon_ids == codec.feedback_ids | sdo_tx
    assert drives.emulator_ids == codec.command_ids | sdo_rx
    assert (drives.protocol.start_up is None) is (cfg.drives.protocol == "mit")


def test_a_protocol_without_a_row_is_a_config_error() -> None:
    params = dataclasses.replace(DrivesParams(), protocol="odrive")  # type: ignore[arg-type]
    with pytest.raises(ConfigError) as info:
        configure_drives(params, CONFIG_DIR)
    assert info.value.key == "drives.protocol"


_MIT = "AK10-9-v1.1"
_CST = "emulated-cst"


@pytest.mark.parametrize(
    ("params", "key"),
    [
        (
            DrivesParams(mit=MitBusParams(joints=(MitJoint(1, _MIT), MitJoint(0, _MIT)))),
            "drives.mit.joints[1].driver_id",
        ),
        (
            DrivesParams(mit=MitBusParams(joints=(MitJoint(256, _MIT), MitJoint(2, _MIT)))),
            "drives.mit.joints[0].driver_id",
        ),
        (
            DrivesParams(mit=MitBusParams(joints=(MitJoint(1, _MIT), MitJoint(1, _MIT)))),
            "drives.mit.joints[1].driver_id",
        ),
        (DrivesParams(mit=MitBusParams(reply_id=2)), "drives.mit.reply_id"),
        (DrivesParams(mit=MitBusParams(reply_id=0x800)), "drives.mit.reply_id"),
        (
            DrivesParams(
                protocol="cia402",
                cia402=Cia402BusParams(joints=(Cia402Joint(1, _CST), Cia402Joint(128, _CST))),
            ),
            "drives.cia402.joints[1].node_id",
        ),
        (
            DrivesParams(
                protocol="cia402",
                cia402=Cia402BusParams(joints=(Cia402Joint(3, _CST), Cia402Joint(3, _CST))),
            ),
            "drives.cia402.joints[1].node_id",
        ),
    ],
)
def test_an_invalid_drive_id_is_a_config_error_naming_the_joint(
    params: DrivesParams, key: str
) -> None:
    """The codecs' own id checks reach the user as the dotted key of the joint."""
    with pytest.raises(ConfigError) as info:
        configure_drives(params, CONFIG_DIR)
    assert info.value.key == key


@pytest.mark.parametrize("section", ["mit", "cia402"])
@pytest.mark.parametrize("bad", ["saturate", "CLAMP", 1, None])
def test_on_out_of_range_is_clamp_or_raise(section: str, bad: object) -> None:
    with pytest.raises(ConfigError) as info:
        build(DrivesParams, {section: {"on_out_of_range": bad}}, "drives")
    assert info.value.key == f"drives.{section}.on_out_of_range"
    for policy in ("clamp", "raise"):
        built = build(DrivesParams, {section: {"on_out_of_range": policy}}, "drives")
        assert getattr(built, section).on_out_of_range == policy
