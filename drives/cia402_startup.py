"""Start-up SDO configuration of a CiA 402 drive for cyclic synchronous torque, as data.

:func:`cst_startup_sequence` lists the SDO transfers (index, sub-index, value, size) that map
our PDOs, select mode 10 and arm the drive's own watchdogs; the daemon runs them with any SDO
client (python-canopen's ``RemoteNode.sdo.download(index, subindex, write.data)`` at start-up;
:func:`drives.cia402_od.check_sequence` validates them against an object dictionary). Pure,
stdlib only.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Final

from drives._checks import check_int
from drives.canopen_ids import MAX_NODE_ID, CobFunction, cob_id
from drives.cia402 import AbortConnectionOption, ObjectIndex, OperationMode
from drives.errors import DecodeError, EncodeError

__all__ = [
    "PDO_TRANSMISSION_SYNC",
    "SdoRead",
    "SdoWrite",
    "cst_startup_sequence",
    "pdo_mapping_entry",
]

PDO_TRANSMISSION_SYNC: Final = 1
"""PDO transmission type: synchronous, on every SYNC."""
_PDO_DISABLED: Final = 0x8000_0000
"""Bit 31 of a PDO COB-ID entry: PDO not valid."""
_U16_MAX: Final = 0xFFFF
_U32_MAX: Final = 0xFFFF_FFFF


def _check_address(index: int, subindex: int, size: int) -> None:
    check_int("index", index, (0, _U16_MAX))
    check_int("subindex", subindex, (0, 0xFF))
    if size not in (1, 2, 4):
        raise EncodeError("size", size, "expedited SDO objects are 1, 2 or 4 bytes")


@dataclass(frozen=True, slots=True)
class SdoWrite:
    """One SDO download (expedited: at most 4 bytes), validated on construction.

    Attributes:
        index: Object index.
        subindex: Sub-index.
        value: Integer value.
        size: Size of the object, bytes (1, 2 or 4).
        signed: True for INTEGERn objects.
        description: What the write does.
    """

    index: int
    subindex: int
    value: int
    size: int
    signed: bool = False
    description: str = ""

    def __post_init__(self) -> None:
        _check_address(self.index, self.subindex, self.size)
        bits = 8 * self.size
        bounds = (
            (-(1 << (bits - 1)), (1 << (bits - 1)) - 1) if self.signed else (0, (1 << bits) - 1)
        )
        check_int("value", self.value, bounds)
        for name in ("index", "subindex", "value"):
            object.__setattr__(self, name, int(getattr(self, name)))

    @property
    def data(self) -> bytes:
        """The little-endian payload of the download."""
        return self.value.to_bytes(self.size, "little", signed=self.signed)


@dataclass(frozen=True, slots=True)
class SdoRead:
    """One SDO upload (expedited: at most 4 bytes), validated on construction.

    Attributes:
        index: Object index.
        subindex: Sub-index.
        size: Size of the object, bytes.
        signed: True for INTEGERn objects.
        description: What the value is.
    """

    index: int
    subindex: int
    size: int
    signed: bool = False
    description: str = ""

    def __post_init__(self) -> None:
        _check_address(self.index, self.subindex, self.size)
        for name in ("index", "subindex"):
            object.__setattr__(self, name, int(getattr(self, name)))

    def decode(self, data: bytes) -> int:
        """Return the value of an uploaded payload.

        Raises:
            DecodeError: ``data`` is not ``size`` bytes (field ``"length"``).
        """
        if len(data) != self.size:
            raise DecodeError(
                "length", len(data), f"0x{self.index:04X}:{self.subindex} is {self.size} bytes"
            )
        return int.from_bytes(data, "little", signed=self.signed)


def pdo_mapping_entry(index: int, subindex: int, bit_length: int) -> int:
    """Return a PDO mapping entry: ``index << 16 | subindex << 8 | bit_length``."""
    return (index << 16) | (subindex << 8) | bit_length


_RPDO1_MAP: Final = (
    pdo_mapping_entry(ObjectIndex.CONTROLWORD, 0, 16),
    pdo_mapping_entry(ObjectIndex.TARGET_TORQUE, 0, 16),
)
_TPDO1_MAP: Final = (
    pdo_mapping_entry(ObjectIndex.STATUSWORD, 0, 16),
    pdo_mapping_entry(ObjectIndex.TORQUE_ACTUAL_VALUE, 0, 16),
)
_TPDO2_MAP: Final = (
    pdo_mapping_entry(ObjectIndex.POSITION_ACTUAL_VALUE, 0, 32),
    pdo_mapping_entry(ObjectIndex.VELOCITY_ACTUAL_VALUE, 0, 32),
)
_TPDO3_MAP: Final = (pdo_mapping_entry(ObjectIndex.MOTOR_TEMPERATURE, 0, 16),)
_MAX_SYNCS: Final = 240
"""Synchronous cyclic transmission types: every n-th SYNC, n = 1-240 (CiA 301)."""


def _pdo_writes(
    name: str,
    communication: int,
    mapping: int,
    cob: int,
    entries: tuple[int, ...],
    event_timer_ms: int,
    every_syncs: int = PDO_TRANSMISSION_SYNC,
) -> list[SdoWrite]:
    """CiA 301 re-mapping: invalidate, set type, clear, map, set count, validate."""
    every = "every SYNC" if every_syncs == 1 else f"every {every_syncs}th SYNC"
    writes = [
        SdoWrite(communication, 1, _PDO_DISABLED | cob, 4, description=f"{name}: invalidate"),
        SdoWrite(
            communication,
            2,
            every_syncs,
            1,
            description=f"{name}: transmission type {every_syncs} ({every})",
        ),
    ]
    if event_timer_ms:
        writes.append(
            SdoWrite(
                communication,
                5,
                event_timer_ms,
                2,
                description=f"{name}: event timer / RPDO timeout, ms",
            )
        )
    writes.append(SdoWrite(mapping, 0, 0, 1, description=f"{name}: clear mapping"))
    writes.extend(
        SdoWrite(mapping, sub, entry, 4, description=f"{name}: map entry {sub}")
        for sub, entry in enumerate(entries, start=1)
    )
    writes.append(SdoWrite(mapping, 0, len(entries), 1, description=f"{name}: mapped count"))
    writes.append(SdoWrite(communication, 1, cob, 4, description=f"{name}: validate"))
    return writes


def cst_startup_sequence(
    node_id: int,
    *,
    heartbeat_producer_ms: int = 100,
    master_node_id: int | None = None,
    master_heartbeat_timeout_ms: int = 0,
    abort_connection_option: AbortConnectionOption = AbortConnectionOption.FAULT,
    rpdo_timeout_ms: int = 0,
    sync_period_us: int = 0,
    max_torque_permille: int | None = None,
    temperature_pdo_syncs: int = 0,
) -> tuple[SdoWrite | SdoRead, ...]:
    """Return the SDO transfers that configure a drive for CST with our PDO map, in order.

    Run them in NMT PRE-OPERATIONAL, then send NMT START. The drive's own watchdogs are the
    last line of defence when the host dies: heartbeat consumer (0x1016) on the master's
    heartbeat, RPDO timeout (0x1400:05 event timer → EMCY 0x8250), SYNC timeout
    (1.5 × 0x1006), and what to do then (0x6007).

    Args:
        node_id: Drive node id, 1–127.
        heartbeat_producer_ms: Drive heartbeat period, 0x1017, ms (0 = off).
        master_node_id: Node id of the master's heartbeat to consume (None = do not consume).
        master_heartbeat_timeout_ms: Consumer time for it, 0x1016:01, ms (> 0 if consuming;
            CiA 301: larger than the master's producer time, e.g. 1.5 ×).
        abort_connection_option: 0x6007 reaction to a lost master; default FAULT, which
            latches until an explicit fault reset.
        rpdo_timeout_ms: RPDO1 event timer (deadline), 0x1400:05, ms (0 = not written).
        sync_period_us: Communication cycle period, 0x1006, µs (0 = not written).
        max_torque_permille: Max torque, 0x6072, ‰ (None = not written).
        temperature_pdo_syncs: Map TPDO3 (winding temperature, 0x2100, the emulated drive's
            manufacturer object) to be sent on every n-th SYNC, n = 1-240 (0 = not mapped).

    Returns:
        Writes, then the reads of 0x6061 (mode display, expect 10) and 0x6076 (rated torque,
        mN·m) for :class:`Cia402Scaling`.

    Raises:
        EncodeError: A value out of its object's range; ``field`` names the argument.
    """
    cob_id(CobFunction.RPDO1, node_id)
    check_int("heartbeat_producer_ms", heartbeat_producer_ms, (0, _U16_MAX))
    check_int("rpdo_timeout_ms", rpdo_timeout_ms, (0, _U16_MAX))
    check_int("sync_period_us", sync_period_us, (0, _U32_MAX))
    check_int("temperature_pdo_syncs", temperature_pdo_syncs, (0, _MAX_SYNCS))
    writes: list[SdoWrite | SdoRead] = []
    writes += _pdo_writes(
        "RPDO1",
        ObjectIndex.RPDO1_COMMUNICATION,
        ObjectIndex.RPDO1_MAPPING,
        cob_id(CobFunction.RPDO1, node_id),
        _RPDO1_MAP,
        rpdo_timeout_ms,
    )
    writes += _pdo_writes(
        "TPDO1",
        ObjectIndex.TPDO1_COMMUNICATION,
        ObjectIndex.TPDO1_MAPPING,
        cob_id(CobFunction.TPDO1, node_id),
        _TPDO1_MAP,
        0,
    )
    writes += _pdo_writes(
        "TPDO2",
        ObjectIndex.TPDO2_COMMUNICATION,
        ObjectIndex.TPDO2_MAPPING,
        cob_id(CobFunction.TPDO2, node_id),
        _TPDO2_MAP,
        0,
    )
    if temperature_pdo_syncs:
        writes += _pdo_writes(
            "TPDO3",
            ObjectIndex.TPDO3_COMMUNICATION,
            ObjectIndex.TPDO3_MAPPING,
            cob_id(CobFunction.TPDO3, node_id),
            _TPDO3_MAP,
            0,
            temperature_pdo_syncs,
        )
    writes.append(
        SdoWrite(
            ObjectIndex.MODES_OF_OPERATION,
            0,
            OperationMode.CYCLIC_SYNCHRONOUS_TORQUE,
            1,
            signed=True,
            description="mode of operation: cyclic synchronous torque",
        )
    )
    writes.append(
        SdoWrite(
            ObjectIndex.ABORT_CONNECTION_OPTION_CODE,
            0,
            AbortConnectionOption(abort_connection_option),
            2,
            signed=True,
            description="reaction to a lost master",
        )
    )
    if max_torque_permille is not None:
        check_int("max_torque_permille", max_torque_permille, (1, _U16_MAX))
        writes.append(
            SdoWrite(
                ObjectIndex.MAX_TORQUE,
                0,
                max_torque_permille,
                2,
                description="max torque, per mille of rated torque",
            )
        )
    if sync_period_us:
        writes.append(
            SdoWrite(
                ObjectIndex.COMMUNICATION_CYCLE_PERIOD,
                0,
                sync_period_us,
                4,
                description="SYNC period, us (drive SYNC timeout 1.5 x)",
            )
        )
    if master_node_id is not None:
        check_int("master_node_id", master_node_id, (1, MAX_NODE_ID))
        check_int("master_heartbeat_timeout_ms", master_heartbeat_timeout_ms, (1, _U16_MAX))
        writes.append(
            SdoWrite(
                ObjectIndex.CONSUMER_HEARTBEAT_TIME,
                1,
                (master_node_id << 16) | master_heartbeat_timeout_ms,
                4,
                description="consume the master's heartbeat",
            )
        )
    elif master_heartbeat_timeout_ms:
        raise EncodeError(
            "master_heartbeat_timeout_ms", master_heartbeat_timeout_ms, "needs master_node_id"
        )
    writes.append(
        SdoWrite(
            ObjectIndex.PRODUCER_HEARTBEAT_TIME,
            0,
            heartbeat_producer_ms,
            2,
            description="drive heartbeat period, ms",
        )
    )
    writes.append(
        SdoRead(
            ObjectIndex.MODES_OF_OPERATION_DISPLAY,
            0,
            1,
            signed=True,
            description="mode of operation display (expect 10)",
        )
    )
    writes.append(
        SdoRead(ObjectIndex.MOTOR_RATED_TORQUE, 0, 4, description="motor rated torque, mN·m")
    )
    return tuple(writes)
