"""Drive start-up before the loop: CiA 402 SDO configuration through python-canopen.

This is the part of CANopen that runs once, so it uses python-canopen's SDO client (a
``canopen.Network`` on the daemon's own bus, with its own notifier thread, stopped again
before the loop starts). The sequence is data (``drives.cia402_startup``), checked against the
object dictionary first: NMT PRE-OPERATIONAL (addressed to each configured node: the bus may be
shared), the PDO map of ``drives.cia402``, mode 10, the drive-side watchdogs (RPDO1 event
timer, the consumer heartbeat time 0x1016 on the daemon's heartbeat, heartbeat producer, 0x6007
abort option), then reads of the mode display (must be 10) and the rated torque (must match
the configured preset), then NMT START to each node. MIT drives need no start-up (the protocol
table, :mod:`exohil.protocols`, says which protocol has one).

Besides the loop's transport (:mod:`exohil.transport`), this is the daemon's only python-can
user: python-canopen needs the bus itself (and a ``can.Notifier``), for these few seconds.
"""

import logging
import threading
from collections.abc import Callable

import can
import canopen

from drives.cia301 import NmtCommand, encode_nmt
from drives.cia402 import Cia402Codec, ObjectIndex
from drives.cia402_od import check_sequence, load_object_dictionary
from drives.cia402_startup import SdoRead, SdoWrite, cst_startup_sequence
from exohil.drive_setup import Cia402BusParams
from exohil.errors import ExohilError
from exohil.transport import to_message

log = logging.getLogger(__name__)


class StartupError(ExohilError):
    """A drive could not be configured; the message names the drive and the object."""


def configure_cia402(
    bus: can.BusABC,
    codec: Cia402Codec,
    params: Cia402BusParams,
    while_configuring: Callable[[threading.Event], object] | None = None,
) -> list[str]:
    """Configure every drive over SDO and start it; return one report line per drive.

    Args:
        bus: The daemon's open bus (not shut down here).
        codec: The CiA 402 codec (node ids and scaling).
        params: Watchdog and timeout settings.
        while_configuring: Run in a thread meanwhile (the in-process emulator in real time),
            stopped through its event when configuration ends.

    Raises:
        StartupError: a drive does not answer, aborts a transfer, or reports a mode or rated
            torque that disagrees with the configuration.
    """
    network = canopen.Network()
    network.bus = bus
    stop = threading.Event()
    helper = None
    if while_configuring is not None:
        helper = threading.Thread(target=while_configuring, args=(stop,), daemon=True)
        helper.start()
    network.notifier = can.Notifier(bus, network.listeners, 0.05)
    report = []
    try:
        # Addressed to each configured node, never broadcast (node 0): other nodes on a
        # shared bus keep their NMT state.
        for node_id in codec.drive_ids:
            bus.send(to_message(encode_nmt(NmtCommand.ENTER_PRE_OPERATIONAL, node_id)))
        for joint, node_id in enumerate(codec.drive_ids):
            report.append(_configure_one(network, codec, params, joint, node_id))
        for node_id in codec.drive_ids:
            bus.send(to_message(encode_nmt(NmtCommand.START_REMOTE_NODE, node_id)))
    finally:
        network.notifier.stop()
        network.bus = None
        stop.set()
        if helper is not None:
            helper.join(timeout=2.0)
    return report


def _configure_one(
    network: canopen.Network, codec: Cia402Codec, params: Cia402BusParams, joint: int, node_id: int
) -> str:
    od = load_object_dictionary(node_id)
    node = network.add_node(node_id, od)
    node.sdo.RESPONSE_TIMEOUT = params.sdo_timeout_s
    consumer_ms = params.heartbeat_consumer_ms
    sequence = cst_startup_sequence(
        node_id,
        heartbeat_producer_ms=params.heartbeat_producer_ms,
        rpdo_timeout_ms=params.rpdo_timeout_ms,
        master_node_id=params.master_node_id if consumer_ms else None,
        master_heartbeat_timeout_ms=consumer_ms,
        temperature_pdo_syncs=params.temperature_pdo_syncs,
    )
    check_sequence(od, sequence)
    where = f"joint {joint + 1} (node {node_id})"
    values: dict[int, int] = {}
    for access in sequence:
        label = f"0x{access.index:04X}:{access.subindex:02X} ({access.description})"
        try:
            if isinstance(access, SdoWrite):
                node.sdo.download(access.index, access.subindex, access.data)
            elif isinstance(access, SdoRead):
                values[access.index] = access.decode(node.sdo.upload(access.index, access.subindex))
        except canopen.SdoAbortedError as exc:
            raise StartupError(f"{where}: the drive refused {label}: {exc}") from exc
        except canopen.SdoCommunicationError as exc:
            raise StartupError(f"{where}: no SDO answer for {label}: {exc}") from exc
    mode = values.get(ObjectIndex.MODES_OF_OPERATION_DISPLAY)
    if mode != 10:
        raise StartupError(f"{where}: mode of operation display is {mode}, not 10 (CST)")
    rated_mnm = values.get(ObjectIndex.MOTOR_RATED_TORQUE)
    expected_mnm = round(codec.drives[joint].scaling.rated_torque_nm * 1000)
    if rated_mnm != expected_mnm:
        raise StartupError(
            f"{where}: the drive reports rated torque {rated_mnm} mN·m (0x6076) but its preset "
            f"says {expected_mnm} mN·m: fix drives.cia402 presets before driving it"
        )
    consumer = (
        f"consumes master heartbeat (node {params.master_node_id}) within {consumer_ms} ms"
        if consumer_ms
        else "no master heartbeat consumer"
    )
    every = params.temperature_pdo_syncs
    temperature = f"temperature every {every} SYNC" if every else "no temperature PDO"
    line = (
        f"{where}: CST configured, RPDO watchdog {params.rpdo_timeout_ms} ms, {consumer}, "
        f"heartbeat {params.heartbeat_producer_ms} ms, {temperature}, rated torque "
        f"{rated_mnm} mN·m"
    )
    log.info("%s", line)
    return line
