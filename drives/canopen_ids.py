"""CiA 301 predefined connection set: COB-IDs by function code and node id.

An 11-bit COB-ID is ``function code (4 bits) << 7 | node id (7 bits)``. SYNC and EMCY share
function code 0b0001 and are told apart by the node id (0 is SYNC). Sources: CANopenNode
``CO_Default_CAN_ID_t``; python-canopen. Pure, stdlib only.
"""

from __future__ import annotations

import enum
from dataclasses import dataclass
from types import MappingProxyType
from typing import Final

from drives.errors import DecodeError, EncodeError
from drives.frame import CanFrame

__all__ = [
    "MAX_NODE_ID",
    "NMT_ID",
    "SYNC_ID",
    "TIME_ID",
    "CobFunction",
    "CobId",
    "classify",
    "cob_id",
    "require_function",
    "require_length",
]

MAX_NODE_ID: Final = 127
NMT_ID: Final = 0x000
SYNC_ID: Final = 0x080
TIME_ID: Final = 0x100


class CobFunction(enum.Enum):
    """Communication objects of the predefined connection set."""

    NMT = "nmt"
    SYNC = "sync"
    TIME = "time"
    EMCY = "emcy"
    TPDO1 = "tpdo1"
    RPDO1 = "rpdo1"
    TPDO2 = "tpdo2"
    RPDO2 = "rpdo2"
    TPDO3 = "tpdo3"
    RPDO3 = "rpdo3"
    TPDO4 = "tpdo4"
    RPDO4 = "rpdo4"
    SDO_TX = "sdo_tx"
    """SDO server → client (drive answers), 0x580 + node."""
    SDO_RX = "sdo_rx"
    """SDO client → server (master requests), 0x600 + node."""
    HEARTBEAT = "heartbeat"
    """NMT error control (heartbeat, boot-up), 0x700 + node."""

    @property
    def broadcast(self) -> bool:
        """True for the objects without a node id (NMT, SYNC, TIME)."""
        return self in _BROADCAST


_BASE_IDS: Final = MappingProxyType(
    {
        CobFunction.NMT: NMT_ID,
        CobFunction.SYNC: SYNC_ID,
        CobFunction.TIME: TIME_ID,
        CobFunction.EMCY: 0x080,
        CobFunction.TPDO1: 0x180,
        CobFunction.RPDO1: 0x200,
        CobFunction.TPDO2: 0x280,
        CobFunction.RPDO2: 0x300,
        CobFunction.TPDO3: 0x380,
        CobFunction.RPDO3: 0x400,
        CobFunction.TPDO4: 0x480,
        CobFunction.RPDO4: 0x500,
        CobFunction.SDO_TX: 0x580,
        CobFunction.SDO_RX: 0x600,
        CobFunction.HEARTBEAT: 0x700,
    }
)
_BROADCAST: Final = frozenset((CobFunction.NMT, CobFunction.SYNC, CobFunction.TIME))
_NODE_FUNCTIONS: Final = MappingProxyType(
    {base >> 7: f for f, base in _BASE_IDS.items() if f not in _BROADCAST}
)
"""Function code (COB-ID >> 7) → node-addressed object."""


@dataclass(frozen=True, slots=True)
class CobId:
    """A classified COB-ID.

    Attributes:
        function: The communication object.
        node_id: Node id 1–127, or 0 for NMT, SYNC and TIME.
    """

    function: CobFunction
    node_id: int


def cob_id(function: CobFunction, node_id: int = 0) -> int:
    """Return the COB-ID of ``function`` for ``node_id``.

    Raises:
        EncodeError: ``node_id`` is not 0 for NMT/SYNC/TIME or not 1–127 for the others.
    """
    if function.broadcast:
        if node_id != 0:
            raise EncodeError("node_id", node_id, f"{function.name} has no node id")
    elif not 1 <= node_id <= MAX_NODE_ID:
        raise EncodeError("node_id", node_id, f"must be in [1, {MAX_NODE_ID}]")
    return _BASE_IDS[function] + node_id


def classify(arbitration_id: int, *, is_extended_id: bool = False) -> CobId:
    """Classify an arbitration id into ``(function, node_id)``.

    Real-time: a few integer operations and one small allocation.

    Raises:
        DecodeError: Extended id, or an id outside the predefined connection set (e.g. node 0
            of a node-addressed object, NMT/TIME with a node id, 0x680–0x6FF, LSS 0x7E4/0x7E5);
            ``field`` is ``"arbitration_id"``.
    """
    if is_extended_id or not 0 <= arbitration_id <= 0x7FF:
        raise DecodeError("arbitration_id", arbitration_id, "not an 11-bit CANopen COB-ID")
    code, node_id = arbitration_id >> 7, arbitration_id & 0x7F
    if node_id == 0:
        if arbitration_id == NMT_ID:
            return CobId(CobFunction.NMT, 0)
        if arbitration_id == SYNC_ID:
            return CobId(CobFunction.SYNC, 0)
        if arbitration_id == TIME_ID:
            return CobId(CobFunction.TIME, 0)
    else:
        function = _NODE_FUNCTIONS.get(code)
        if function is not None:
            return CobId(function, node_id)
    raise DecodeError("arbitration_id", arbitration_id, "not in the predefined connection set")


def require_function(frame: CanFrame, function: CobFunction) -> int:
    """Return the node id of ``frame`` after checking that its COB-ID is ``function``'s.

    Raises:
        DecodeError: Another object, or not in the predefined connection set
            (field ``"arbitration_id"``).
    """
    cob = classify(frame.arbitration_id, is_extended_id=frame.is_extended_id)
    if cob.function is not function:
        raise DecodeError(
            "arbitration_id", frame.arbitration_id, f"is {cob.function.name}, not {function.name}"
        )
    return cob.node_id


def require_length(frame: CanFrame, expected: int, what: str) -> None:
    """Raise unless ``frame`` carries exactly ``expected`` bytes.

    Raises:
        DecodeError: Field ``"length"``.
    """
    if len(frame.data) != expected:
        raise DecodeError("length", len(frame.data), f"{what} is {expected} bytes")
