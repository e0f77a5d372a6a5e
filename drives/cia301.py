"""CANopen CiA 301 services the per-tick path needs: NMT, SYNC, heartbeat, EMCY.

Hand-written, pure, stdlib only, allocation-light (precompiled :mod:`struct` layouts), because
python-canopen runs these services on its own threads (CANopenNode ``CO_NMT_Heartbeat.h``,
``CO_Emergency.h``; python-canopen ``nmt.py``, ``emcy.py``).

* NMT: COB-ID 0x000, ``[command, node_id]``, node 0 = all nodes.
* SYNC: COB-ID 0x080, empty or one counter byte 1–240.
* Heartbeat: COB-ID 0x700 + node, one state byte (0x00 is the boot-up message).
* EMCY: COB-ID 0x080 + node, ``<HB5s``: error code, error register (0x1001), 5 bytes.
"""

from __future__ import annotations

import enum
import struct
from dataclasses import dataclass
from typing import Final

from drives.canopen_ids import (
    MAX_NODE_ID,
    NMT_ID,
    SYNC_ID,
    CobFunction,
    cob_id,
    require_function,
    require_length,
)
from drives.errors import DecodeError, EncodeError
from drives.frame import CanFrame

__all__ = [
    "EMCY_NAMES",
    "SYNC_COUNTER_MAX",
    "SYNC_FRAME",
    "Emcy",
    "Heartbeat",
    "NmtCommand",
    "NmtFrame",
    "NmtState",
    "decode_emcy",
    "decode_heartbeat",
    "decode_nmt",
    "decode_sync",
    "emcy_name",
    "encode_emcy",
    "encode_heartbeat",
    "encode_nmt",
]

SYNC_COUNTER_MAX: Final = 240
"""Largest SYNC counter value (CiA 301 synchronous counter overflow value)."""
_U16_MAX: Final = 0xFFFF
_U8_MAX: Final = 0xFF
_EMCY: Final = struct.Struct("<HB5s")
"""EMCY payload: error code, error register (0x1001), 5 manufacturer-specific bytes."""
_NMT: Final = struct.Struct("<BB")


class NmtCommand(enum.IntEnum):
    """NMT command specifiers (CiA 301)."""

    START_REMOTE_NODE = 0x01
    STOP_REMOTE_NODE = 0x02
    ENTER_PRE_OPERATIONAL = 0x80
    RESET_NODE = 0x81
    RESET_COMMUNICATION = 0x82


class NmtState(enum.IntEnum):
    """NMT states as a heartbeat reports them (CiA 301)."""

    BOOT_UP = 0x00
    STOPPED = 0x04
    OPERATIONAL = 0x05
    PRE_OPERATIONAL = 0x7F


@dataclass(frozen=True, slots=True)
class NmtFrame:
    """An NMT command.

    Attributes:
        command: The command.
        node_id: Addressed node, 1–127, or 0 for all nodes.
    """

    command: NmtCommand
    node_id: int


@dataclass(frozen=True, slots=True)
class Heartbeat:
    """A heartbeat (or boot-up) message.

    Attributes:
        node_id: Producing node.
        state: Its NMT state.
    """

    node_id: int
    state: NmtState


def encode_nmt(command: NmtCommand, node_id: int = 0) -> CanFrame:
    """Return the NMT frame ``[command, node_id]`` (COB-ID 0x000; node 0 = all nodes).

    Raises:
        EncodeError: ``node_id`` not in 0–127.
    """
    if not 0 <= node_id <= MAX_NODE_ID:
        raise EncodeError("node_id", node_id, f"must be in [0, {MAX_NODE_ID}]")
    return CanFrame(NMT_ID, _NMT.pack(NmtCommand(command), node_id))


def decode_nmt(frame: CanFrame) -> NmtFrame:
    """Decode an NMT frame.

    Raises:
        DecodeError: Not COB-ID 0x000, not 2 bytes, unknown command (``"nmt_command"``), node
            id above 127.
    """
    require_function(frame, CobFunction.NMT)
    require_length(frame, _NMT.size, "NMT")
    command, node_id = _NMT.unpack(frame.data)
    if node_id > MAX_NODE_ID:
        raise DecodeError("node_id", node_id, f"must be in [0, {MAX_NODE_ID}]")
    try:
        return NmtFrame(NmtCommand(command), node_id)
    except ValueError:
        raise DecodeError("nmt_command", command, "unknown NMT command") from None


SYNC_FRAME: Final = CanFrame(SYNC_ID, b"")
"""The empty SYNC frame (shared, immutable)."""


def decode_sync(frame: CanFrame) -> int | None:
    """Decode a SYNC frame; returns its counter, or None for an empty SYNC.

    Raises:
        DecodeError: Not COB-ID 0x080, longer than 1 byte, counter not in 1–240.
    """
    require_function(frame, CobFunction.SYNC)
    if len(frame.data) > 1:
        raise DecodeError("length", len(frame.data), "SYNC is 0 or 1 bytes")
    if not frame.data:
        return None
    counter = frame.data[0]
    if not 1 <= counter <= SYNC_COUNTER_MAX:
        raise DecodeError("sync_counter", counter, f"must be in [1, {SYNC_COUNTER_MAX}]")
    return counter


def encode_heartbeat(node_id: int, state: NmtState) -> CanFrame:
    """Return the heartbeat of ``node_id`` (state BOOT_UP is the boot-up message).

    Raises:
        EncodeError: ``node_id`` not in 1–127.
    """
    return CanFrame(cob_id(CobFunction.HEARTBEAT, node_id), bytes((NmtState(state),)))


def decode_heartbeat(frame: CanFrame) -> Heartbeat:
    """Decode a heartbeat or boot-up frame.

    Raises:
        DecodeError: Not 0x701–0x77F, not 1 byte, unknown state (``"nmt_state"``, including a
            set node-guarding toggle bit: node guarding is not supported).
    """
    node_id = require_function(frame, CobFunction.HEARTBEAT)
    require_length(frame, 1, "a heartbeat")
    try:
        return Heartbeat(node_id, NmtState(frame.data[0]))
    except ValueError:
        raise DecodeError("nmt_state", frame.data[0], "unknown NMT state") from None


@dataclass(frozen=True, slots=True)
class Emcy:
    """An emergency message.

    Attributes:
        node_id: Producing node, 1–127.
        error_code: CiA 301 error code (e.g. 0x8130 heartbeat error, 0x2310 over-current;
            CANopenNode ``CO_Emergency.h``), 0 = error reset.
        error_register: Value of 0x1001 (bit 0 generic, 1 current, 2 voltage, 3 temperature,
            4 communication, 5 device profile, 7 manufacturer).
        manufacturer_data: The 5 manufacturer-specific bytes.
    """

    node_id: int
    error_code: int
    error_register: int = 0
    manufacturer_data: bytes = bytes(5)


def encode_emcy(emcy: Emcy) -> CanFrame:
    """Return the EMCY frame (COB-ID 0x080 + node, ``<HB5s``).

    Raises:
        EncodeError: Node id, error code (u16), error register (u8) out of range, or
            manufacturer data not 5 bytes.
    """
    if not 0 <= emcy.error_code <= _U16_MAX:
        raise EncodeError("error_code", emcy.error_code, "must be an unsigned 16-bit code")
    if not 0 <= emcy.error_register <= _U8_MAX:
        raise EncodeError("error_register", emcy.error_register, "must be an unsigned byte")
    if len(emcy.manufacturer_data) != 5:
        raise EncodeError("manufacturer_data", emcy.manufacturer_data, "must be 5 bytes")
    data = _EMCY.pack(emcy.error_code, emcy.error_register, emcy.manufacturer_data)
    return CanFrame(cob_id(CobFunction.EMCY, emcy.node_id), data)


def decode_emcy(frame: CanFrame) -> Emcy:
    """Decode an EMCY frame.

    Raises:
        DecodeError: Not 0x081–0x0FF, or not 8 bytes.
    """
    node_id = require_function(frame, CobFunction.EMCY)
    require_length(frame, _EMCY.size, "EMCY")
    code, register, manufacturer = _EMCY.unpack(frame.data)
    return Emcy(node_id, code, register, manufacturer)


EMCY_NAMES: Final = {
    0x0000: "error reset / no error",
    0x1000: "generic error",
    0x2310: "continuous over-current",
    0x2320: "short circuit / earth leakage",
    0x3210: "DC link over-voltage",
    0x3220: "DC link under-voltage",
    0x4210: "excess temperature device",
    0x4310: "excess temperature drive",
    0x5530: "EEPROM / data storage error",
    0x6100: "internal software error",
    0x7305: "incremental sensor 1 fault (encoder)",
    0x8110: "CAN overrun (objects lost)",
    0x8120: "CAN in error passive mode",
    0x8130: "life guard or heartbeat error (master lost)",
    0x8140: "recovered from bus off",
    0x8210: "PDO not processed due to length error",
    0x8250: "RPDO timeout",
    0x8611: "following error",
}
"""EMCY error codes a CiA 402 drive commonly sends (CiA 301 emergency error codes, CiA 402
device-profile codes; CANopenNode ``CO_Emergency.h`` lists the same)."""

_EMCY_CLASSES: Final = {
    0x1: "generic error",
    0x2: "current error",
    0x3: "voltage error",
    0x4: "temperature error",
    0x5: "device hardware error",
    0x6: "device software error",
    0x7: "additional modules error",
    0x8: "monitoring / communication error",
    0x9: "external error",
    0xF: "additional functions error",
}
"""EMCY code classes by the code's top hex digit (CiA 301)."""


def emcy_name(error_code: int) -> str:
    """The name of an EMCY error code, or its class (CiA 301, the code's top hex digit) when
    the code is not in :data:`EMCY_NAMES` (``0x2311`` → ``current error``)."""
    name = EMCY_NAMES.get(error_code)
    if name is not None:
        return name
    if error_code >= 0xFF00:
        return "device-specific error"
    return _EMCY_CLASSES.get(error_code >> 12, "unknown")
