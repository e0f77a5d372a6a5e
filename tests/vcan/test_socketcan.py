"""The daemon's transport on real SocketCAN (vcan0), against a peer process and candump.

Three independent parties share ``vcan0``: the :class:`~exohil.transport.Transport` in this
process, an echo peer in a separate process (``echo_peer.py``, plain python-can) and ``candump``
as the observer. What the transport sent and received must match, frame for frame, what candump
saw on the bus. Functional assertions only: the guest kernel runs emulated, so nothing here
measures time, and every wait is generous.
"""

from __future__ import annotations

import pytest
from can.interfaces.socketcan import SocketcanBus
from vcan_support import CHANNEL, WAIT_S, Capture, PeerFactory, reply_payload, wire

from drives.frame import MAX_STANDARD_ID, CanFrame
from exohil.bus_params import BusParams
from exohil.transport import Transport, TransportError

pytestmark = pytest.mark.vcan

BATCH = 10
"""Frames per send_batch/drain cycle, like one control tick carrying several commands."""


def _requests(arbitration_id: int, count: int) -> list[CanFrame]:
    """``count`` distinct requests whose payload lengths cycle through 0–8 bytes."""
    extended = arbitration_id > MAX_STANDARD_ID
    return [
        CanFrame(arbitration_id, bytes((k * 37 + i * 11) & 0xFF for i in range(k % 9)), extended)
        for k in range(count)
    ]


def _replies(requests: list[CanFrame], reply_id: int) -> list[CanFrame]:
    extended = reply_id > MAX_STANDARD_ID
    return [CanFrame(reply_id, reply_payload(f.data), extended) for f in requests]


def _exchange(transport: Transport, requests: list[CanFrame]) -> list[CanFrame]:
    """Send ``requests`` batch by batch, draining each batch's replies before the next."""
    received: list[CanFrame] = []
    for start in range(0, len(requests), BATCH):
        batch = requests[start : start + BATCH]
        assert transport.send_batch(batch) == len(batch)
        got = transport.drain(transport.clock() + WAIT_S, expected=len(batch))
        assert len(got) == len(batch), f"batch at {start}: {len(got)} of {len(batch)} replies"
        received += got
    return received


def _on(frames: list[CanFrame], arbitration_id: int, extended: bool) -> list[CanFrame]:
    return [f for f in frames if (f.arbitration_id, f.is_extended_id) == (arbitration_id, extended)]


@pytest.mark.parametrize(
    ("request_id", "reply_id", "count"),
    [
        pytest.param(0x101, 0x181, 300, id="11-bit"),
        pytest.param(0x1F00_0101, 0x1F00_0181, 100, id="29-bit"),
    ],
)
def test_round_trip_with_a_peer_process_matches_the_candump_capture(
    capture: Capture, start_peer: PeerFactory, request_id: int, reply_id: int, count: int
) -> None:
    """Every request reaches the peer, every reply comes back, all as candump saw them."""
    peer = start_peer(request=wire(request_id), reply=wire(reply_id), count=count)
    requests = _requests(request_id, count)
    transport = Transport.open(BusParams(interface="socketcan", channel=CHANNEL), {reply_id})
    try:
        received = _exchange(transport, requests)
        stats = transport.stats
    finally:
        transport.shutdown()
    peer.finish()
    on_bus = capture.stop()

    assert received == _replies(requests, reply_id)
    assert (stats.tx, stats.rx) == (count, count)
    assert (stats.unknown_id, stats.malformed, stats.send_errors) == (0, 0, 0)
    assert (stats.error_frames, stats.receive_errors) == (0, 0)

    extended = request_id > MAX_STANDARD_ID
    assert len(on_bus) == 2 * count
    assert _on(on_bus, request_id, extended) == requests
    assert _on(on_bus, reply_id, extended) == received
    # Causality, not timing: the k-th reply is on the bus after the k-th request.
    request_at = [i for i, f in enumerate(on_bus) if f.arbitration_id == request_id]
    reply_at = [i for i, f in enumerate(on_bus) if f.arbitration_id == reply_id]
    assert all(r > q for q, r in zip(request_at, reply_at, strict=True))


def test_kernel_filters_keep_foreign_ids_out(capture: Capture, start_peer: PeerFactory) -> None:
    """Frames on a neighbouring id, and on the same number as a 29-bit id, are on the bus
    (candump saw them) but the kernel never hands them to the filtered transport."""
    count = 100
    peer = start_peer(request="102", reply="182", count=count, noise=("183", "00000182"))
    requests = _requests(0x102, count)
    transport = Transport.open(BusParams(interface="socketcan", channel=CHANNEL), {0x182})
    try:
        received = _exchange(transport, requests)
        # Anything the filter let through would be queued by now: the peer has exited.
        peer.finish()
        late = transport.drain(transport.clock())
        stats = transport.stats
    finally:
        transport.shutdown()
    on_bus = capture.stop()

    assert received == _replies(requests, 0x182)
    assert late == []
    assert (stats.rx, stats.unknown_id) == (count, 0)
    assert len(on_bus) == 4 * count
    assert [f.data for f in _on(on_bus, 0x183, False)] == [f.data for f in requests]
    assert [f.data for f in _on(on_bus, 0x182, True)] == [f.data for f in requests]
    assert _on(on_bus, 0x182, False) == received


def test_without_kernel_filters_foreign_ids_are_counted(
    capture: Capture, start_peer: PeerFactory
) -> None:
    """Control for the filter test: with ``install_filters: false`` the same foreign frames do
    reach the transport, which counts them as unknown ids and returns only accepted ones.

    The noise here is a neighbouring 11-bit id only: a 29-bit frame with the same number as an
    accepted 11-bit id is not told apart by the transport's own (software) id check today.
    """
    count = 50
    peer = start_peer(request="103", reply="184", count=count, noise=("185",))
    requests = _requests(0x103, count)
    params = BusParams(interface="socketcan", channel=CHANNEL, install_filters=False)
    transport = Transport.open(params, {0x184})
    try:
        received = _exchange(transport, requests)
        stats = transport.stats
        kinds = {e.kind for e in transport.take_events()}
    finally:
        transport.shutdown()
    peer.finish()
    on_bus = capture.stop()

    assert received == _replies(requests, 0x184)
    assert (stats.rx, stats.unknown_id) == (count, count)
    assert kinds == {"unknown_id"}
    assert len(on_bus) == 3 * count
    assert [f.data for f in _on(on_bus, 0x185, False)] == [f.data for f in requests]


def _close_sockets_leaked_by(error: BaseException) -> None:
    """Close the socket python-can leaves open when ``bind()`` fails.

    python-can 4.6's ``SocketcanBus.__init__`` creates its socket, then re-raises the ``OSError``
    of a failed bind without closing it. Left to the garbage collector, the ``ResourceWarning``
    surfaces at some later point of the session (``filterwarnings = error`` then fails the run,
    blamed on no test), so the test closes it deterministically.
    """
    tb = error.__cause__.__traceback__ if error.__cause__ is not None else None
    while tb is not None:
        bus = tb.tb_frame.f_locals.get("self")
        if isinstance(bus, SocketcanBus):
            bus.socket.close()
        tb = tb.tb_next


def test_opening_a_missing_socketcan_interface_is_a_transport_error() -> None:
    """The kernel refuses to bind to an interface that does not exist; the transport says so."""
    with pytest.raises(TransportError, match="vcan9") as excinfo:
        Transport.open(BusParams(interface="socketcan", channel="vcan9"), {0x181})
    _close_sockets_leaked_by(excinfo.value)
