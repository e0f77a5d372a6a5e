"""COB-ID classification (CiA 301 predefined connection set)."""

from __future__ import annotations

import pytest

from drives.canopen_ids import CobFunction, CobId, classify, cob_id
from drives.errors import DecodeError, EncodeError

# (arbitration id, function, node id): base + node, function code = id >> 7.
VECTORS = [
    (0x000, CobFunction.NMT, 0),
    (0x080, CobFunction.SYNC, 0),
    (0x100, CobFunction.TIME, 0),
    (0x081, CobFunction.EMCY, 1),
    (0x0FF, CobFunction.EMCY, 127),
    (0x181, CobFunction.TPDO1, 1),
    (0x202, CobFunction.RPDO1, 2),
    (0x283, CobFunction.TPDO2, 3),
    (0x304, CobFunction.RPDO2, 4),
    (0x385, CobFunction.TPDO3, 5),
    (0x406, CobFunction.RPDO3, 6),
    (0x487, CobFunction.TPDO4, 7),
    (0x508, CobFunction.RPDO4, 8),
    (0x5A0, CobFunction.SDO_TX, 0x20),
    (0x67F, CobFunction.SDO_RX, 127),
    (0x701, CobFunction.HEARTBEAT, 1),
    (0x77F, CobFunction.HEARTBEAT, 127),
]


@pytest.mark.parametrize(("arbitration_id", "function", "node_id"), VECTORS)
def test_classify_golden(arbitration_id: int, function: CobFunction, node_id: int) -> None:
    assert classify(arbitration_id) == CobId(function, node_id)
    assert cob_id(function, node_id) == arbitration_id


def test_classify_every_node_of_every_function() -> None:
    for function in CobFunction:
        nodes = [0] if function.broadcast else range(1, 128)
        for node in nodes:
            assert classify(cob_id(function, node)) == CobId(function, node)


@pytest.mark.parametrize(
    "arbitration_id",
    [
        0x001,
        0x07F,
        0x101,
        0x17F,
        0x180,
        0x200,
        0x580,
        0x600,
        0x680,
        0x6FF,
        0x700,
        0x7E4,
        0x7E5,
        0x7FF,
        0x800,
        -1,
    ],
)
def test_classify_rejects_ids_outside_the_connection_set(arbitration_id: int) -> None:
    with pytest.raises(DecodeError) as info:
        classify(arbitration_id)
    assert info.value.field == "arbitration_id"
    assert info.value.value == arbitration_id


def test_classify_rejects_extended_ids() -> None:
    with pytest.raises(DecodeError) as info:
        classify(0x181, is_extended_id=True)
    assert info.value.field == "arbitration_id"


@pytest.mark.parametrize(
    ("function", "node_id"),
    [(CobFunction.NMT, 1), (CobFunction.SYNC, 5), (CobFunction.TPDO1, 0), (CobFunction.EMCY, 128)],
)
def test_cob_id_rejects_bad_nodes(function: CobFunction, node_id: int) -> None:
    with pytest.raises(EncodeError) as info:
        cob_id(function, node_id)
    assert info.value.field == "node_id"
