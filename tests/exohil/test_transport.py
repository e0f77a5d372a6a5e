"""Transport over python-can's in-process virtual bus: batches, drains, counters, events."""

import errno
import itertools
import uuid
from collections.abc import Iterator
from pathlib import Path

import can
import pytest

from drives.frame import CanFrame
from exohil.bus_params import BusParams
from exohil.errors import ConfigError
from exohil.transport import (
    Transport,
    TransportError,
    bring_up_hint,
    link_state,
    open_bus,
)

_counter = itertools.count()


@pytest.fixture
def channel() -> str:
    """A virtual channel name no other test uses."""
    return f"transport-{uuid.uuid4().hex[:8]}-{next(_counter)}"


@pytest.fixture
def peer(channel: str) -> Iterator[can.BusABC]:
    """The other end of the virtual bus (stands in for a drive)."""
    bus = can.Bus(interface="virtual", channel=channel, ignore_config=True)
    yield bus
    bus.shutdown()


@pytest.fixture
def transport(channel: str) -> Iterator[Transport]:
    """A transport accepting ids 0x001 and 0x002."""
    t = Transport.open(BusParams(interface="virtual", channel=channel), {0x001, 0x002})
    yield t
    t.shutdown()


def test_send_batch_puts_every_frame_on_the_bus_in_order(
    transport: Transport, peer: can.BusABC
) -> None:
    """Both joints' frames arrive at the peer, in send order, with their bytes intact."""
    frames = [CanFrame(0x001, bytes(range(8))), CanFrame(0x002, b"\xff" * 8)]
    assert transport.send_batch(frames) == 2
    got = [peer.recv(timeout=1.0) for _ in frames]
    assert [(m.arbitration_id, bytes(m.data)) for m in got if m] == [
        (0x001, bytes(range(8))),
        (0x002, b"\xff" * 8),
    ]
    assert transport.stats.tx == 2


def test_drain_returns_accepted_frames_and_counts_unknown_ids(
    transport: Transport, peer: can.BusABC
) -> None:
    """Only accepted ids come back; a foreign id is counted and reported, not returned."""
    unfiltered = Transport(transport.bus, frozenset({0x001}))
    peer.send(can.Message(arbitration_id=0x001, data=b"\x01", is_extended_id=False))
    peer.send(can.Message(arbitration_id=0x002, data=b"\x02", is_extended_id=False))
    frames = unfiltered.drain(unfiltered.clock() + 0.5, expected=1)
    assert frames == [CanFrame(0x001, b"\x01")]
    rest = unfiltered.drain(unfiltered.clock() + 0.05)
    assert rest == []
    assert unfiltered.stats.unknown_id == 1
    assert [e.kind for e in unfiltered.take_events()] == ["unknown_id"]
    assert unfiltered.take_events() == []


def test_on_the_virtual_bus_foreign_ids_are_counted_and_queued_frames_all_drained(
    transport: Transport, peer: can.BusABC
) -> None:
    """python-can's virtual bus filters inside recv (a zero-timeout recv would then return None
    on a filtered frame), so the transport installs no filters there and filters by id itself:
    the foreign frame is counted, and the frames queued behind it are still drained."""
    peer.send(can.Message(arbitration_id=0x123, data=b"", is_extended_id=False))
    peer.send(can.Message(arbitration_id=0x001, data=b"\x06", is_extended_id=False))
    peer.send(can.Message(arbitration_id=0x002, data=b"\x07", is_extended_id=False))
    frames = transport.drain(transport.clock() - 1.0, expected=2)
    assert frames == [CanFrame(0x001, b"\x06"), CanFrame(0x002, b"\x07")]
    assert transport.stats.unknown_id == 1


def test_drain_stops_at_the_deadline(transport: Transport) -> None:
    """No traffic: drain returns empty, no earlier than the deadline and not much later."""
    start = transport.clock()
    assert transport.drain(start + 0.02) == []
    elapsed = transport.clock() - start
    assert 0.019 <= elapsed < 1.0


def test_error_and_remote_frames_are_counted_not_returned(
    transport: Transport, peer: can.BusABC
) -> None:
    """Error frames and remote frames become events and counters."""
    peer.send(can.Message(arbitration_id=0x001, is_error_frame=True, is_extended_id=False))
    peer.send(can.Message(arbitration_id=0x001, is_remote_frame=True, is_extended_id=False))
    assert transport.drain(transport.clock() + 0.1) == []
    assert transport.stats.error_frames == 1
    assert transport.stats.malformed == 1
    assert sorted(e.kind for e in transport.take_events()) == ["error_frame", "malformed"]


class _FullQueueBus(can.BusABC):
    """A bus whose transmit queue is always full (like ENOBUFS on SocketCAN)."""

    def __init__(self) -> None:
        super().__init__(channel="full")

    def send(self, msg: can.Message, timeout: float | None = None) -> None:
        raise can.CanOperationError("Transmit buffer full", error_code=105)

    def _recv_internal(self, timeout: float | None) -> tuple[can.Message | None, bool]:
        return None, False


def test_a_full_transmit_queue_is_an_event_not_an_exception() -> None:
    """Every frame is still attempted; each failure is counted."""
    t = Transport(_FullQueueBus(), frozenset())
    frames = [CanFrame(0x001, b""), CanFrame(0x002, b"")]
    assert t.send_batch(frames) == 0
    assert t.stats.send_errors == 2
    assert t.stats.tx == 0
    assert [e.kind for e in t.take_events()] == ["send_error", "send_error"]
    t.shutdown()


def test_event_overflow_is_counted(transport: Transport, peer: can.BusABC) -> None:
    """More events than the buffer holds: the oldest go, and the loss is counted."""
    small = Transport(transport.bus, frozenset(), max_events=2)
    for _ in range(5):
        peer.send(can.Message(arbitration_id=0x001, data=b"", is_extended_id=False))
    small.drain(small.clock() + 0.1, expected=None)
    assert len(small.take_events()) == 2
    assert small.stats.events_dropped == 3


def test_shutdown_is_safe_twice(channel: str) -> None:
    """Calling shutdown twice does not raise."""
    t = Transport.open(BusParams(interface="virtual", channel=channel), {0x001})
    t.shutdown()
    t.shutdown()


def test_unknown_interface_is_a_config_error_naming_the_key() -> None:
    """A typo in the interface name is caught at load time."""
    with pytest.raises(ConfigError) as info:
        BusParams(interface="sockettcan")
    assert info.value.key == "interface"


def test_an_unopenable_bus_names_interface_and_channel() -> None:
    """No such CAN device (and here no AF_CAN at all): a TransportError naming both."""
    with pytest.raises(TransportError) as info:
        Transport.open(BusParams(interface="socketcan", channel="nonexistent-can9"), {1})
    assert "socketcan" in str(info.value)
    assert "nonexistent-can9" in str(info.value)


def test_a_29_bit_frame_with_an_accepted_number_is_foreign(
    transport: Transport, peer: can.BusABC
) -> None:
    """0x00000001 as a 29-bit id is not the accepted 11-bit id 0x001: counted, not returned."""
    peer.send(can.Message(arbitration_id=0x001, data=b"\x09", is_extended_id=True))
    peer.send(can.Message(arbitration_id=0x001, data=b"\x08", is_extended_id=False))
    assert transport.drain(transport.clock() - 1.0, expected=1) == [CanFrame(0x001, b"\x08")]
    assert transport.stats.unknown_id == 1


def test_bring_up_hints_name_the_ip_link_commands() -> None:
    """A missing or down SocketCAN bus is refused with the commands that bring it up."""
    can0 = BusParams(interface="socketcan", channel="can0", bitrate_bps=500000)
    up = "`sudo ip link set can0 up type can bitrate 500000`"
    assert bring_up_hint(can0, "down", None) == f"can0 is down: bring it up with {up}"
    assert bring_up_hint(can0, "missing", errno.ENODEV).endswith(f"then {up}")
    assert "there is no interface can0" in bring_up_hint(can0, "missing", errno.ENODEV)
    no_socketcan = bring_up_hint(can0, "missing", errno.EAFNOSUPPORT)
    assert "`sudo modprobe can can_raw`" in no_socketcan and no_socketcan.endswith(up)
    vcan0 = BusParams(interface="socketcan", channel="vcan0")
    assert bring_up_hint(vcan0, "missing", errno.ENODEV).endswith(
        "`sudo modprobe vcan && sudo ip link add dev vcan0 type vcan && sudo ip link set up vcan0`"
    )
    assert bring_up_hint(vcan0, "down", None).endswith("`sudo ip link set up vcan0`")


def test_link_state_reads_the_interface_flags(tmp_path: Path) -> None:
    (tmp_path / "can0").mkdir()
    (tmp_path / "can0" / "flags").write_text("0x80\n")
    (tmp_path / "can1").mkdir()
    (tmp_path / "can1" / "flags").write_text("0x81\n")
    assert link_state("can0", tmp_path) == "down"
    assert link_state("can1", tmp_path) == "up"
    assert link_state("can9", tmp_path) == "missing"


def test_a_missing_socketcan_bus_is_refused_with_the_commands() -> None:
    """On this machine (no SocketCAN, or no can9) opening fails naming the fix."""
    if link_state("nocan9") != "missing":
        pytest.skip("an interface of that name exists")
    params = BusParams(interface="socketcan", channel="nocan9")
    with pytest.raises(TransportError, match=r"ip link set nocan9 up type can"):
        open_bus(params, [0x1])
