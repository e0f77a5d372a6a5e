"""Object dictionary of the exohil CST drive, through python-canopen.

The only module of :mod:`drives` that imports ``canopen``; ``drives/__init__`` does not import
it, so the rest of the package stays stdlib only. What uses canopen, and why:

* :func:`load_object_dictionary` parses ``drives/data/cia402_cst.eds`` (0x1000, 0x1001, 0x1006,
  0x1016, 0x1017, 0x1018, PDO parameters 0x1400/0x1600/0x1800/0x1801/0x1A00/0x1A01, 0x6007,
  0x6040, 0x6041, 0x605A, 0x6060, 0x6061, 0x6064, 0x606C, 0x6071, 0x6072, 0x6076, 0x6077) into
  the dictionary the emulator serves with ``canopen.LocalNode`` (SDO server, NMT) and the
  daemon gives ``canopen.RemoteNode`` for start-up SDO transfers;
* :func:`check_sequence` validates a start-up SDO sequence
  (:func:`drives.cia402_startup.cst_startup_sequence`) against any object dictionary — ours,
  or a real drive's vendor EDS — before it is sent.

The per-tick path (PDOs, SYNC, NMT, heartbeat, EMCY) is hand-written in :mod:`drives.cia402`
and :mod:`drives.cia301` (why: :mod:`drives.cia402`).
"""

from __future__ import annotations

from collections.abc import Iterable
from importlib import resources
from typing import Final

import canopen
from canopen import objectdictionary

from drives.canopen_ids import MAX_NODE_ID
from drives.cia402_startup import SdoRead, SdoWrite
from drives.errors import DriveConfigError

__all__ = ["EDS_RESOURCE", "check_sequence", "load_object_dictionary"]

EDS_RESOURCE: Final = "data/cia402_cst.eds"
"""Path of the EDS file inside the ``drives`` package."""


def load_object_dictionary(node_id: int) -> objectdictionary.ObjectDictionary:
    """Parse the CST drive's EDS for ``node_id`` (``$NODEID`` COB-IDs resolved).

    Raises:
        DriveConfigError: ``node_id`` not in 1–127.
    """
    if not 1 <= node_id <= MAX_NODE_ID:
        raise DriveConfigError("node_id", node_id, f"must be in [1, {MAX_NODE_ID}]")
    with resources.as_file(resources.files("drives").joinpath(EDS_RESOURCE)) as path:
        return canopen.import_od(str(path), node_id)


def check_sequence(
    od: objectdictionary.ObjectDictionary, sequence: Iterable[SdoWrite | SdoRead]
) -> None:
    """Check every transfer against ``od``: object exists, access allows it, size and sign match.

    Raises:
        DriveConfigError: ``field`` is ``"0xIIII:SS"`` of the first offending transfer.
    """
    for access in sequence:
        where = f"0x{access.index:04X}:{access.subindex:02X}"
        variable = od.get_variable(access.index, access.subindex)
        if variable is None:
            raise DriveConfigError(where, access.description, "object not in the dictionary")
        if isinstance(access, SdoWrite) and not variable.writable:
            raise DriveConfigError(where, access.description, "object is not writable")
        if isinstance(access, SdoRead) and not variable.readable:
            raise DriveConfigError(where, access.description, "object is not readable")
        if len(variable) != 8 * access.size:
            raise DriveConfigError(
                where, access.size, f"object is {len(variable) // 8} bytes, not {access.size}"
            )
        signed = variable.data_type in objectdictionary.SIGNED_TYPES
        if signed != access.signed:
            raise DriveConfigError(where, access.signed, f"object signedness is {signed}")
