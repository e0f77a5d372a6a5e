"""Start-up SDO sequence for CST: content, order, and argument validation."""

from __future__ import annotations

import pytest

from drives.cia402 import AbortConnectionOption, ObjectIndex, OperationMode
from drives.cia402_startup import SdoRead, SdoWrite, cst_startup_sequence, pdo_mapping_entry
from drives.errors import DecodeError, EncodeError


def writes_to(sequence: tuple[SdoWrite | SdoRead, ...], index: int) -> list[tuple[int, int]]:
    return [(a.subindex, a.value) for a in sequence if isinstance(a, SdoWrite) and a.index == index]


def test_mapping_entries() -> None:
    # index << 16 | subindex << 8 | bits: 0x6040:00, 16 bit → 0x60400010.
    assert pdo_mapping_entry(0x6040, 0, 16) == 0x60400010
    assert pdo_mapping_entry(0x6064, 0, 32) == 0x60640020


def test_pdo_remapping_follows_the_cia301_procedure() -> None:
    sequence = cst_startup_sequence(5, rpdo_timeout_ms=20)
    assert writes_to(sequence, ObjectIndex.RPDO1_COMMUNICATION) == [
        (1, 0x8000_0205),  # invalidate
        (2, 1),  # transmission type 1: every SYNC
        (5, 20),  # RPDO deadline (event timer), ms
        (1, 0x205),  # validate
    ]
    assert writes_to(sequence, ObjectIndex.RPDO1_MAPPING) == [
        (0, 0),
        (1, 0x60400010),
        (2, 0x60710010),
        (0, 2),
    ]
    assert writes_to(sequence, ObjectIndex.TPDO1_MAPPING)[1:3] == [(1, 0x60410010), (2, 0x60770010)]
    assert writes_to(sequence, ObjectIndex.TPDO2_MAPPING)[1:3] == [(1, 0x60640020), (2, 0x606C0020)]
    assert writes_to(sequence, ObjectIndex.TPDO1_COMMUNICATION)[-1] == (1, 0x185)
    assert writes_to(sequence, ObjectIndex.TPDO2_COMMUNICATION)[-1] == (1, 0x285)


def test_the_temperature_pdo_maps_0x2100_on_every_nth_sync() -> None:
    """TPDO3 carries the emulated drive's winding temperature, 0x2100:00 INTEGER16 (mapping
    entry 0x21000010), with transmission type 100 (every 100th SYNC); not mapped by default."""
    sequence = cst_startup_sequence(5, temperature_pdo_syncs=100)
    assert writes_to(sequence, ObjectIndex.TPDO3_COMMUNICATION) == [
        (1, 0x8000_0385),  # invalidate
        (2, 100),  # every 100th SYNC
        (1, 0x385),  # validate
    ]
    assert writes_to(sequence, ObjectIndex.TPDO3_MAPPING) == [(0, 0), (1, 0x21000010), (0, 1)]
    assert ObjectIndex.TPDO3_MAPPING not in {a.index for a in cst_startup_sequence(5)}
    with pytest.raises(EncodeError) as info:
        cst_startup_sequence(5, temperature_pdo_syncs=241)
    assert info.value.field == "temperature_pdo_syncs"


def test_mode_watchdogs_and_reads() -> None:
    sequence = cst_startup_sequence(
        1,
        heartbeat_producer_ms=50,
        master_node_id=0x7F,
        master_heartbeat_timeout_ms=300,
        abort_connection_option=AbortConnectionOption.QUICK_STOP,
        sync_period_us=1000,
        max_torque_permille=1500,
    )
    assert writes_to(sequence, ObjectIndex.MODES_OF_OPERATION) == [
        (0, OperationMode.CYCLIC_SYNCHRONOUS_TORQUE)
    ]
    assert writes_to(sequence, ObjectIndex.PRODUCER_HEARTBEAT_TIME) == [(0, 50)]
    # 0x1016:01 = node id << 16 | time ms = 0x007F012C.
    assert writes_to(sequence, ObjectIndex.CONSUMER_HEARTBEAT_TIME) == [(1, 0x007F_012C)]
    assert writes_to(sequence, ObjectIndex.ABORT_CONNECTION_OPTION_CODE) == [(0, 3)]
    assert writes_to(sequence, ObjectIndex.COMMUNICATION_CYCLE_PERIOD) == [(0, 1000)]
    assert writes_to(sequence, ObjectIndex.MAX_TORQUE) == [(0, 1500)]
    reads = [a for a in sequence if isinstance(a, SdoRead)]
    assert [(r.index, r.size, r.signed) for r in reads] == [(0x6061, 1, True), (0x6076, 4, False)]
    mode = next(a for a in sequence if isinstance(a, SdoWrite) and a.index == 0x6060)
    assert mode.data == b"\x0a"
    assert type(mode.value) is int


def test_defaults_write_no_optional_objects() -> None:
    sequence = cst_startup_sequence(1)
    indices = {a.index for a in sequence}
    assert ObjectIndex.CONSUMER_HEARTBEAT_TIME not in indices
    assert ObjectIndex.COMMUNICATION_CYCLE_PERIOD not in indices
    assert ObjectIndex.MAX_TORQUE not in indices
    assert writes_to(sequence, ObjectIndex.ABORT_CONNECTION_OPTION_CODE) == [(0, 1)]  # FAULT


@pytest.mark.parametrize(
    ("kwargs", "field"),
    [
        ({"node_id": 0}, "node_id"),
        ({"heartbeat_producer_ms": 70000}, "heartbeat_producer_ms"),
        ({"rpdo_timeout_ms": -1}, "rpdo_timeout_ms"),
        ({"sync_period_us": 2**32}, "sync_period_us"),
        ({"master_node_id": 128, "master_heartbeat_timeout_ms": 300}, "master_node_id"),
        ({"master_node_id": 127}, "master_heartbeat_timeout_ms"),
        ({"master_heartbeat_timeout_ms": 300}, "master_heartbeat_timeout_ms"),
        ({"max_torque_permille": 0}, "max_torque_permille"),
    ],
)
def test_startup_rejects(kwargs: dict[str, int], field: str) -> None:
    node_id = kwargs.pop("node_id", 1)
    with pytest.raises(EncodeError) as info:
        cst_startup_sequence(node_id, **kwargs)  # type: ignore[arg-type]
    assert info.value.field == field


@pytest.mark.parametrize(
    ("kwargs", "field"),
    [
        ({"index": 0x10000}, "index"),
        ({"subindex": 256}, "subindex"),
        ({"size": 3}, "size"),
        ({"value": 256}, "value"),
        ({"value": -1}, "value"),
        ({"value": 128, "signed": True}, "value"),
    ],
)
def test_sdo_write_validates(kwargs: dict[str, int], field: str) -> None:
    values = {"index": 0x6060, "subindex": 0, "value": 10, "size": 1, **kwargs}
    with pytest.raises(EncodeError) as info:
        SdoWrite(**values)  # type: ignore[arg-type]
    assert info.value.field == field


def test_sdo_read_decode() -> None:
    read = SdoRead(0x6076, 0, 4)
    assert read.decode(bytes.fromhex("E8 03 00 00")) == 1000
    assert SdoRead(0x6061, 0, 1, signed=True).decode(b"\xff") == -1
    with pytest.raises(DecodeError) as info:
        read.decode(b"\x00\x00")
    assert info.value.field == "length"
    with pytest.raises(EncodeError):
        SdoRead(0x6076, 0, 8)
