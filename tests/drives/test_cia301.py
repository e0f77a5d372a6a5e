"""CiA 301 services: golden NMT, SYNC, heartbeat and EMCY frames, and malformed input."""

from __future__ import annotations

import pytest

from drives.cia301 import (
    Emcy,
    Heartbeat,
    NmtCommand,
    NmtFrame,
    NmtState,
    decode_emcy,
    decode_heartbeat,
    decode_nmt,
    decode_sync,
    emcy_name,
    encode_emcy,
    encode_heartbeat,
    encode_nmt,
)
from drives.errors import DecodeError, EncodeError
from drives.frame import CanFrame


def frame(arbitration_id: int, data: str) -> CanFrame:
    return CanFrame(arbitration_id, bytes.fromhex(data))


# NMT: COB-ID 0x000, [command specifier, node id] (node 0 = all).
NMT_VECTORS = [
    (NmtFrame(NmtCommand.START_REMOTE_NODE, 3), frame(0x000, "01 03")),
    (NmtFrame(NmtCommand.STOP_REMOTE_NODE, 0), frame(0x000, "02 00")),
    (NmtFrame(NmtCommand.ENTER_PRE_OPERATIONAL, 127), frame(0x000, "80 7F")),
    (NmtFrame(NmtCommand.RESET_NODE, 1), frame(0x000, "81 01")),
    (NmtFrame(NmtCommand.RESET_COMMUNICATION, 0), frame(0x000, "82 00")),
]


@pytest.mark.parametrize(("nmt", "expected"), NMT_VECTORS)
def test_nmt_golden(nmt: NmtFrame, expected: CanFrame) -> None:
    assert encode_nmt(nmt.command, nmt.node_id) == expected
    assert decode_nmt(expected) == nmt


@pytest.mark.parametrize(
    ("bad", "field"),
    [
        (frame(0x000, "01"), "length"),
        (frame(0x000, "01 02 03"), "length"),
        (frame(0x000, "03 01"), "nmt_command"),
        (frame(0x000, "01 80"), "node_id"),
        (frame(0x001, "01 01"), "arbitration_id"),
        (frame(0x080, "01 01"), "arbitration_id"),
    ],
)
def test_nmt_malformed(bad: CanFrame, field: str) -> None:
    with pytest.raises(DecodeError) as info:
        decode_nmt(bad)
    assert info.value.field == field


def test_nmt_encode_rejects_node() -> None:
    with pytest.raises(EncodeError) as info:
        encode_nmt(NmtCommand.START_REMOTE_NODE, 128)
    assert info.value.field == "node_id"


# SYNC: COB-ID 0x080, empty or one counter byte 1–240.
@pytest.mark.parametrize(
    ("counter", "expected"),
    [(None, frame(0x080, "")), (1, frame(0x080, "01")), (240, frame(0x080, "F0"))],
)
def test_sync_golden(counter: int | None, expected: CanFrame) -> None:
    assert decode_sync(expected) == counter


@pytest.mark.parametrize(
    ("bad", "field"),
    [
        (frame(0x080, "00"), "sync_counter"),
        (frame(0x080, "F1"), "sync_counter"),
        (frame(0x080, "01 02"), "length"),
        (frame(0x081, ""), "arbitration_id"),
    ],
)
def test_sync_malformed(bad: CanFrame, field: str) -> None:
    with pytest.raises(DecodeError) as info:
        decode_sync(bad)
    assert info.value.field == field


# Heartbeat: COB-ID 0x700 + node, one state byte; 0x00 is boot-up.
HEARTBEAT_VECTORS = [
    (Heartbeat(5, NmtState.BOOT_UP), frame(0x705, "00")),
    (Heartbeat(5, NmtState.STOPPED), frame(0x705, "04")),
    (Heartbeat(5, NmtState.OPERATIONAL), frame(0x705, "05")),
    (Heartbeat(127, NmtState.PRE_OPERATIONAL), frame(0x77F, "7F")),
]


@pytest.mark.parametrize(("heartbeat", "expected"), HEARTBEAT_VECTORS)
def test_heartbeat_golden(heartbeat: Heartbeat, expected: CanFrame) -> None:
    assert encode_heartbeat(heartbeat.node_id, heartbeat.state) == expected
    assert decode_heartbeat(expected) == heartbeat


@pytest.mark.parametrize(
    ("bad", "field"),
    [
        (frame(0x705, ""), "length"),
        (frame(0x705, "05 00"), "length"),
        (frame(0x705, "85"), "nmt_state"),  # node-guarding toggle bit
        (frame(0x705, "01"), "nmt_state"),
        (frame(0x700, "05"), "arbitration_id"),
        (frame(0x185, "05"), "arbitration_id"),
    ],
)
def test_heartbeat_malformed(bad: CanFrame, field: str) -> None:
    with pytest.raises(DecodeError) as info:
        decode_heartbeat(bad)
    assert info.value.field == field


# EMCY: COB-ID 0x080 + node, <HB5s: code LE, error register, 5 manufacturer bytes.
EMCY_VECTORS = [
    # 0x8130 heartbeat error → 30 81; register generic|communication = 0x11.
    (Emcy(2, 0x8130, 0x11), frame(0x082, "30 81 11 00 00 00 00 00")),
    # 0x8250 RPDO timeout.
    (Emcy(1, 0x8250, 0x11), frame(0x081, "50 82 11 00 00 00 00 00")),
    # 0x2310 (continuous over-current, drive specific within 0x23xx), register current|generic.
    (Emcy(3, 0x2310, 0x03, b"\x01\x02\x03\x04\x05"), frame(0x083, "10 23 03 01 02 03 04 05")),
    # 0x4210 device over-temperature.
    (Emcy(4, 0x4210, 0x09), frame(0x084, "10 42 09 00 00 00 00 00")),
    # 0x0000 error reset.
    (Emcy(127, 0x0000, 0x00), frame(0x0FF, "00 00 00 00 00 00 00 00")),
]


@pytest.mark.parametrize(("emcy", "expected"), EMCY_VECTORS)
def test_emcy_golden(emcy: Emcy, expected: CanFrame) -> None:
    assert encode_emcy(emcy) == expected
    assert decode_emcy(expected) == emcy


@pytest.mark.parametrize(
    ("bad", "field"),
    [
        (frame(0x082, "30 81 11"), "length"),
        (frame(0x082, "30 81 11 00 00 00 00"), "length"),
        (frame(0x080, "30 81 11 00 00 00 00 00"), "arbitration_id"),  # that is SYNC
    ],
)
def test_emcy_malformed(bad: CanFrame, field: str) -> None:
    with pytest.raises(DecodeError) as info:
        decode_emcy(bad)
    assert info.value.field == field


@pytest.mark.parametrize(
    ("emcy", "field"),
    [
        (Emcy(0, 0x1000), "node_id"),
        (Emcy(1, 0x10000), "error_code"),
        (Emcy(1, -1), "error_code"),
        (Emcy(1, 0x1000, 0x100), "error_register"),
        (Emcy(1, 0x1000, 0, b"\x00"), "manufacturer_data"),
    ],
)
def test_emcy_encode_rejects(emcy: Emcy, field: str) -> None:
    with pytest.raises(EncodeError) as info:
        encode_emcy(emcy)
    assert info.value.field == field


@pytest.mark.parametrize(
    ("code", "name"),
    [
        (0x4210, "excess temperature device"),
        (0x8130, "life guard or heartbeat error (master lost)"),
        (0x8250, "RPDO timeout"),
        (0x2311, "current error"),  # not in the table: its class, the top hex digit
        (0x3999, "voltage error"),
        (0xFF01, "device-specific error"),
        (0xA000, "unknown"),
    ],
)
def test_emcy_codes_have_names(code: int, name: str) -> None:
    assert emcy_name(code) == name
