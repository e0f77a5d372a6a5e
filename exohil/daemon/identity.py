"""CiA 402: read each drive's identity object 0x1018 over SDO, and hold it to the calibration.

``exohil zero`` records the identity of the drive it zeroed; ``exohil run`` reads it again at
start-up (after the SDO configuration, through python-canopen on the daemon's bus, as
:mod:`exohil.daemon.startup` does) and refuses to drive a joint whose drive is not the one
its calibration was made on: a swapped drive (same node id, another unit) carries another
zero, and maybe another sign.
"""

import threading
from collections.abc import Callable

import can
import canopen

from drives.cia402 import Cia402Codec
from drives.cia402_homing import IDENTITY, identity_text
from drives.cia402_od import load_object_dictionary
from exohil.calibration_file import CalibrationFile
from exohil.daemon.startup import StartupError


def read_identity(node: canopen.RemoteNode, where: str) -> str:
    """The node's 0x1018:01-04 as ``vendor:product:revision:serial`` (hex).

    Raises:
        StartupError: the drive does not answer or refuses.
    """
    values = []
    for access in IDENTITY:
        label = f"0x{access.index:04X}:{access.subindex:02X} ({access.description})"
        try:
            values.append(access.decode(node.sdo.upload(access.index, access.subindex)))
        except canopen.SdoAbortedError as exc:
            raise StartupError(f"{where}: the drive refused {label}: {exc}") from exc
        except canopen.SdoCommunicationError as exc:
            raise StartupError(f"{where}: no SDO answer for {label}: {exc}") from exc
    first, second, third, fourth = values
    return identity_text((first, second, third, fourth))


def check_identities(
    bus: can.BusABC,
    codec: Cia402Codec,
    calibration: CalibrationFile,
    timeout_s: float,
    while_reading: Callable[[threading.Event], object] | None = None,
) -> list[str]:
    """Read every drive's identity whose calibration entry records one, and compare.

    Returns:
        One report line per drive checked.

    Raises:
        StartupError: a drive does not answer, or is another unit than its calibration's.
    """
    wanted = [(j, e.drive.serial) for j, e in enumerate(calibration.joints) if e.drive.serial]
    if not wanted:
        return []
    network = canopen.Network()
    network.bus = bus
    stop = threading.Event()
    helper = None
    if while_reading is not None:
        helper = threading.Thread(target=while_reading, args=(stop,), daemon=True)
        helper.start()
    network.notifier = can.Notifier(bus, network.listeners, 0.05)
    lines = []
    try:
        for joint, serial in wanted:
            node_id = codec.drive_ids[joint]
            where = f"joint {joint + 1} (node {node_id})"
            node = network.add_node(node_id, load_object_dictionary(node_id))
            node.sdo.RESPONSE_TIMEOUT = timeout_s
            found = read_identity(node, where)
            if found != serial:
                raise StartupError(
                    f"{where}: the drive's identity 0x1018 is {found}, its calibration was made "
                    f"on {serial}: another drive, zero it (exohil zero --joint {joint + 1}) and "
                    "check its sign before driving it"
                )
            lines.append(f"{where}: identity 0x1018 {found} matches its calibration")
    finally:
        network.notifier.stop()
        network.bus = None
        stop.set()
        if helper is not None:
            helper.join(timeout=2.0)
    return lines
