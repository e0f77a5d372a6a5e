"""The CST drive's EDS through python-canopen: contents, sequence check, and SDO over a virtual bus.

The emulated drive (``canopen.LocalNode`` serving the EDS) and the daemon's client
(``canopen.RemoteNode``) talk over python-can's ``virtual`` interface in one test, like
python-canopen's own ``test/test_local.py``.
"""

from __future__ import annotations

import uuid
from collections.abc import Iterator

import can
import canopen
import pytest
from canopen import objectdictionary as od

from drives.cia402 import ObjectIndex
from drives.cia402_od import check_sequence, load_object_dictionary
from drives.cia402_startup import SdoRead, SdoWrite, cst_startup_sequence
from drives.errors import DriveConfigError

# (index, subindex, data type, access, PDO mappable)
REQUIRED = [
    (0x1000, 0, od.UNSIGNED32, "ro", False),
    (0x1001, 0, od.UNSIGNED8, "ro", True),
    (0x1017, 0, od.UNSIGNED16, "rw", False),
    (0x1016, 1, od.UNSIGNED32, "rw", False),
    (0x1400, 1, od.UNSIGNED32, "rw", False),
    (0x1600, 2, od.UNSIGNED32, "rw", False),
    (0x1800, 2, od.UNSIGNED8, "rw", False),
    (0x1A00, 1, od.UNSIGNED32, "rw", False),
    (0x1801, 1, od.UNSIGNED32, "rw", False),
    (0x1A01, 2, od.UNSIGNED32, "rw", False),
    (0x6007, 0, od.INTEGER16, "rw", False),
    (0x6040, 0, od.UNSIGNED16, "rw", True),
    (0x6041, 0, od.UNSIGNED16, "ro", True),
    (0x605A, 0, od.INTEGER16, "rw", False),
    (0x6060, 0, od.INTEGER8, "rw", True),
    (0x6061, 0, od.INTEGER8, "ro", True),
    (0x6064, 0, od.INTEGER32, "ro", True),
    (0x606C, 0, od.INTEGER32, "ro", True),
    (0x6071, 0, od.INTEGER16, "rw", True),
    (0x6076, 0, od.UNSIGNED32, "rw", False),
    (0x6077, 0, od.INTEGER16, "ro", True),
]


@pytest.mark.parametrize(("index", "subindex", "data_type", "access", "mappable"), REQUIRED)
def test_eds_describes_the_cst_objects(
    index: int, subindex: int, data_type: int, access: str, mappable: bool
) -> None:
    variable = load_object_dictionary(3).get_variable(index, subindex)
    assert variable is not None
    assert variable.data_type == data_type
    assert variable.access_type == access
    assert variable.pdo_mappable is mappable
    assert variable.default is not None


def test_eds_defaults_are_our_pdo_map() -> None:
    dictionary = load_object_dictionary(3)

    def default(index: int, subindex: int) -> object:
        variable = dictionary.get_variable(index, subindex)
        assert variable is not None
        return variable.default

    assert default(0x1000, 0) == 0x0002_0192  # CiA 402 servo drive
    assert default(0x1400, 1) == 0x203  # $NODEID + 0x200
    assert default(0x1800, 1) == 0x183
    assert default(0x1801, 1) == 0x283
    assert [default(0x1600, s) for s in (0, 1, 2)] == [2, 0x60400010, 0x60710010]
    assert [default(0x1A00, s) for s in (0, 1, 2)] == [2, 0x60410010, 0x60770010]
    assert [default(0x1A01, s) for s in (0, 1, 2)] == [2, 0x60640020, 0x606C0020]
    assert default(0x1400, 2) == default(0x1800, 2) == default(0x1801, 2) == 1


def test_load_rejects_node_id() -> None:
    with pytest.raises(DriveConfigError) as info:
        load_object_dictionary(0)
    assert info.value.field == "node_id"


def test_startup_sequence_fits_the_eds() -> None:
    sequence = cst_startup_sequence(
        3,
        master_node_id=0x7F,
        master_heartbeat_timeout_ms=300,
        rpdo_timeout_ms=20,
        sync_period_us=1000,
        max_torque_permille=1000,
    )
    check_sequence(load_object_dictionary(3), sequence)


@pytest.mark.parametrize(
    ("access", "field"),
    [
        (SdoWrite(0x2000, 0, 1, 1), "0x2000:00"),
        (SdoWrite(0x6041, 0, 1, 2), "0x6041:00"),  # read-only
        (SdoWrite(0x6060, 0, 10, 2, signed=True), "0x6060:00"),  # wrong size
        (SdoWrite(0x6060, 0, 10, 1), "0x6060:00"),  # wrong signedness
        (SdoWrite(0x1600, 9, 0, 4), "0x1600:09"),
        (SdoRead(0x6076, 0, 2), "0x6076:00"),
    ],
)
def test_check_sequence_names_the_bad_object(access: SdoWrite | SdoRead, field: str) -> None:
    with pytest.raises(DriveConfigError) as info:
        check_sequence(load_object_dictionary(3), [access])
    assert info.value.field == field


@pytest.fixture
def virtual_pair() -> Iterator[tuple[canopen.LocalNode, canopen.RemoteNode]]:
    """A LocalNode (emulated drive 3) and a RemoteNode (daemon side) on one virtual channel."""
    channel = f"exohil-drives-{uuid.uuid4().hex}"
    buses = [can.Bus(interface="virtual", channel=channel, ignore_config=True) for _ in range(2)]
    networks = [canopen.Network(bus) for bus in buses]
    local = canopen.LocalNode(3, load_object_dictionary(3))
    remote = canopen.RemoteNode(3, load_object_dictionary(3))
    try:
        for network in networks:
            network.NOTIFIER_CYCLE = 0.01  # fast shutdown of the notifier threads
            network.connect()
        networks[0].add_node(local)
        networks[1].add_node(remote)
        remote.sdo.RESPONSE_TIMEOUT = 1.0
        yield local, remote
    finally:
        local.nmt.stop_heartbeat()  # type: ignore[no-untyped-call]  # started by 0x1017
        for network in networks:
            network.disconnect()
        for bus in buses:
            bus.shutdown()  # safe to call twice


Node = canopen.LocalNode | canopen.RemoteNode


def read(node: Node, access: SdoRead) -> int:
    """SDO upload (remote: over the bus; local: the emulator's own dictionary)."""
    return access.decode(node.sdo.upload(access.index, access.subindex))


def write(node: Node, access: SdoWrite) -> None:
    """SDO download (remote: over the bus; local: the emulator's own dictionary)."""
    node.sdo.download(access.index, access.subindex, access.data)


MODE = SdoRead(ObjectIndex.MODES_OF_OPERATION, 0, 1, signed=True)
RATED = SdoRead(ObjectIndex.MOTOR_RATED_TORQUE, 0, 4)


def test_sdo_over_virtual_bus(virtual_pair: tuple[canopen.LocalNode, canopen.RemoteNode]) -> None:
    local, remote = virtual_pair
    # Write and read back the mode of operation (INTEGER8).
    write(remote, SdoWrite(ObjectIndex.MODES_OF_OPERATION, 0, 10, 1, signed=True))
    assert read(local, MODE) == 10
    assert read(remote, MODE) == 10
    # The emulator sets its rated torque (mN·m); the daemon reads it for Cia402Scaling.
    write(local, SdoWrite(ObjectIndex.MOTOR_RATED_TORQUE, 0, 2500, 4))
    assert read(remote, RATED) == 2500
    write(remote, SdoWrite(ObjectIndex.MOTOR_RATED_TORQUE, 0, 1200, 4))
    assert read(local, RATED) == 1200
    # A read-only object refuses the write with an SDO abort.
    with pytest.raises(canopen.SdoAbortedError):
        write(remote, SdoWrite(ObjectIndex.STATUSWORD, 0, 0x0237, 2))


def test_startup_sequence_over_virtual_bus(
    virtual_pair: tuple[canopen.LocalNode, canopen.RemoteNode],
) -> None:
    local, remote = virtual_pair
    write(local, SdoWrite(ObjectIndex.MOTOR_RATED_TORQUE, 0, 2500, 4))
    write(local, SdoWrite(ObjectIndex.MODES_OF_OPERATION_DISPLAY, 0, 10, 1, signed=True))
    sequence = cst_startup_sequence(
        3,
        heartbeat_producer_ms=100,
        rpdo_timeout_ms=20,
        master_node_id=0x7F,
        master_heartbeat_timeout_ms=300,
    )
    results = {}
    for access in sequence:
        if isinstance(access, SdoWrite):
            write(remote, access)
        else:
            results[access.index] = read(remote, access)
    assert results == {0x6061: 10, 0x6076: 2500}
    assert read(local, SdoRead(0x1400, 1, 4)) == 0x203
    assert read(local, SdoRead(0x1400, 5, 2)) == 20
    assert read(local, SdoRead(0x1016, 1, 4)) == 0x007F_012C
    assert read(local, MODE) == 10
    assert read(local, SdoRead(ObjectIndex.PRODUCER_HEARTBEAT_TIME, 0, 2)) == 100
