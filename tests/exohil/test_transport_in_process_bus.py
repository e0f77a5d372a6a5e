"""``InProcessBus``: python-can's virtual bus semantics with a cheaper per-receiver copy."""

import itertools
import uuid

import can
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from exohil.bus_params import BusParams
from exohil.transport import InProcessBus, open_bus

_counter = itertools.count()


@pytest.fixture
def channel() -> str:
    return f"inproc-{uuid.uuid4().hex[:8]}-{next(_counter)}"


def _fields(msg: can.Message) -> tuple[object, ...]:
    return (
        msg.timestamp,
        msg.arbitration_id,
        msg.is_extended_id,
        msg.is_remote_frame,
        msg.is_error_frame,
        msg.channel,
        msg.dlc,
        bytes(msg.data),
        msg.is_fd,
        msg.is_rx,
        msg.bitrate_switch,
        msg.error_state_indicator,
    )


@settings(max_examples=60)
@given(
    arbitration_id=st.integers(0, 0x1FFFFFFF),
    data=st.binary(max_size=8),
    kind=st.sampled_from(["data", "remote", "error"]),
    timestamp=st.floats(0.0, 1e9),
)
def test_every_receiver_gets_the_message_python_can_virtual_would_deliver(
    arbitration_id: int, data: bytes, kind: str, timestamp: float
) -> None:
    """The same message sent by our bus and by python-can's: every receiver sees identical
    fields (channel, is_rx, timestamps included), each its own object with its own data."""
    channel = f"inproc-{uuid.uuid4().hex[:8]}-{next(_counter)}"
    extended = arbitration_id > 0x7FF
    msg = can.Message(
        timestamp=timestamp,
        arbitration_id=arbitration_id,
        is_extended_id=extended,
        is_remote_frame=kind == "remote",
        is_error_frame=kind == "error",
        dlc=len(data),
        data=b"" if kind == "remote" else data,
    )
    ours = InProcessBus(channel=channel, preserve_timestamps=True)
    stock = can.Bus(interface="virtual", channel=channel, preserve_timestamps=True)
    receivers = [can.Bus(interface="virtual", channel=channel), InProcessBus(channel=channel)]
    try:
        got = []
        for sender in (ours, stock):
            sender.send(msg, timeout=0.0)
            got.append([rx.recv(timeout=0.0) for rx in receivers])
        ours_got, stock_got = got
        assert [_fields(m) for m in ours_got] == [_fields(m) for m in stock_got]
        first, second = ours_got
        assert first is not second and first.data is not second.data
        assert first.data is not msg.data
    finally:
        for bus in (ours, stock, *receivers):
            bus.shutdown()


def test_receive_own_messages_is_honoured(channel: str) -> None:
    quiet = InProcessBus(channel=channel)
    echo = InProcessBus(channel=channel, receive_own_messages=True)
    try:
        quiet.send(can.Message(arbitration_id=1, is_extended_id=False), timeout=0.0)
        assert quiet.recv(timeout=0.0) is None
        assert echo.recv(timeout=0.0).arbitration_id == 1  # type: ignore[union-attr]
        echo.send(can.Message(arbitration_id=2, is_extended_id=False), timeout=0.0)
        own = echo.recv(timeout=0.0)
        assert own is not None and own.arbitration_id == 2 and not own.is_rx
        assert quiet.recv(timeout=0.0).arbitration_id == 2  # type: ignore[union-attr]
    finally:
        quiet.shutdown()
        echo.shutdown()


def test_a_full_receive_queue_raises_like_python_can(channel: str) -> None:
    sender = InProcessBus(channel=channel)
    receiver = can.Bus(interface="virtual", channel=channel, rx_queue_size=1)
    try:
        sender.send(can.Message(arbitration_id=1, is_extended_id=False), timeout=0.0)
        with pytest.raises(can.CanOperationError, match="one or more recipients"):
            sender.send(can.Message(arbitration_id=2, is_extended_id=False), timeout=0.0)
    finally:
        sender.shutdown()
        receiver.shutdown()


def test_a_closed_bus_refuses_to_send(channel: str) -> None:
    bus = InProcessBus(channel=channel)
    bus.shutdown()
    with pytest.raises(can.CanOperationError):
        bus.send(can.Message(arbitration_id=1, is_extended_id=False))


def test_the_virtual_interface_opens_an_in_process_bus(channel: str) -> None:
    bus = open_bus(BusParams(interface="virtual", channel=channel), [1, 2])
    try:
        assert isinstance(bus, InProcessBus)
    finally:
        bus.shutdown()
