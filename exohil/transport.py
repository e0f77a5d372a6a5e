"""CAN transport: the control loop's python-can bus, its only way to the drives.

The one other daemon-side python-can user is the CiA 402 start-up
(:mod:`exohil.daemon.startup`): python-canopen's SDO client on the same bus, once, before the
loop starts.

Opens any python-can bus from config (``ignore_config=True``: no ``~/.canrc`` influence),
installs driver/kernel filters for the configured ids, sends one tick's frames as a batch and
drains replies until a deadline. Frames cross this boundary as :class:`drives.frame.CanFrame`.

Nothing here raises into the control loop on a bus problem: a full transmit queue
(``ENOBUFS`` / :class:`can.CanOperationError`), an error frame, an unknown id or a malformed
frame is counted in :class:`TransportStats` and reported as a :class:`TransportEvent`.
With filters installed (real drivers), frames outside them are dropped by the driver/kernel
and not counted; ``install_filters: false`` counts every foreign frame (to diagnose a
babbling node). On python-can's ``virtual`` bus every foreign frame is counted.
"""

import errno
import logging
import queue
import time
from collections import deque
from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Literal

import can
from can.interfaces.virtual import VirtualBus

from drives.errors import FrameError
from drives.frame import CanFrame
from exohil.bus_params import BusParams
from exohil.errors import ExohilError

log = logging.getLogger(__name__)

EventKind = Literal["send_error", "error_frame", "receive_error", "malformed", "unknown_id"]


class TransportError(ExohilError):
    """The bus could not be opened."""


@dataclass(slots=True)
class TransportStats:
    """Running counters of one transport (mutable: owned by the imperative shell)."""

    tx: int = 0
    rx: int = 0
    unknown_id: int = 0
    malformed: int = 0
    send_errors: int = 0
    error_frames: int = 0
    receive_errors: int = 0
    events_dropped: int = 0


@dataclass(frozen=True, slots=True)
class TransportEvent:
    """Something went wrong on the bus; ``t_s`` is the transport clock's time."""

    kind: EventKind
    detail: str
    t_s: float


def to_message(frame: CanFrame) -> can.Message:
    """Convert our frame to a python-can message."""
    return can.Message(
        arbitration_id=frame.arbitration_id,
        data=frame.data,
        is_extended_id=frame.is_extended_id,
        is_fd=frame.is_fd,
    )


def from_message(msg: can.Message) -> CanFrame:
    """Convert a received python-can data frame to ours.

    Raises:
        FrameError: the message is a remote frame or not a valid data frame.
    """
    if msg.is_remote_frame:
        raise FrameError("is_remote_frame", True, "remote frames carry no data")
    return CanFrame(msg.arbitration_id, bytes(msg.data), msg.is_extended_id, msg.is_fd)


class InProcessBus(VirtualBus):
    """python-can's ``virtual`` bus, with a cheaper copy per receiver.

    ``VirtualBus.send`` gives every receiver its own copy of the message through
    ``copy.deepcopy`` (~8 µs a frame here, most of a tick's transport time); this builds the
    same copy with the ``Message`` constructor (~1 µs). Everything else — channels, queues,
    timestamps, ``receive_own_messages`` — is python-can's, and instances share channels with
    plain ``virtual`` buses (tests' taps, tools), which receive identical messages.
    """

    def send(self, msg: can.Message, timeout: float | None = None) -> None:
        """Put a copy of ``msg`` into every other receiver's queue (python-can's semantics).

        Raises:
            can.CanOperationError: the bus is closed, or a bounded receive queue was full.
        """
        self._check_if_open()
        timestamp = msg.timestamp if self.preserve_timestamps else time.time()
        all_sent = True
        for bus_queue in self.channel:
            own = bus_queue is self.queue
            if own and not self.receive_own_messages:
                continue
            copy = can.Message(
                timestamp=timestamp,
                arbitration_id=msg.arbitration_id,
                is_extended_id=msg.is_extended_id,
                is_remote_frame=msg.is_remote_frame,
                is_error_frame=msg.is_error_frame,
                channel=self.channel_id,
                dlc=msg.dlc,
                data=bytearray(msg.data),
                is_fd=msg.is_fd,
                is_rx=not own,
                bitrate_switch=msg.bitrate_switch,
                error_state_indicator=msg.error_state_indicator,
            )
            try:
                bus_queue.put(copy, block=True, timeout=timeout)
            except queue.Full:
                all_sent = False
        if not all_sent:
            raise can.CanOperationError("Could not send message to one or more recipients")


_IFF_UP = 0x1
_SYS_NET = Path("/sys/class/net")


def link_state(channel: str, sys_net: Path = _SYS_NET) -> Literal["missing", "down", "up"]:
    """A network interface's state from ``/sys/class/net/<channel>/flags`` (IFF_UP)."""
    try:
        flags = int((sys_net / channel / "flags").read_text().strip(), 16)
    except (OSError, ValueError):
        return "missing"
    return "up" if flags & _IFF_UP else "down"


def bring_up_hint(
    params: BusParams, state: Literal["missing", "down"], os_errno: int | None
) -> str:
    """What to type to get a SocketCAN bus ``params`` names up (pure; for the error message)."""
    channel = params.channel
    if channel.startswith("vcan"):
        up = f"sudo ip link set up {channel}"
        if state == "missing":
            up = f"sudo modprobe vcan && sudo ip link add dev {channel} type vcan && {up}"
    else:
        up = f"sudo ip link set {channel} up type can bitrate {params.bitrate_bps}"
    if os_errno == errno.EAFNOSUPPORT:
        return (
            "this kernel has no SocketCAN (address family not supported): load it with "
            f"`sudo modprobe can can_raw` (and the adapter's driver), then `{up}`"
        )
    if state == "down":
        return f"{channel} is down: bring it up with `{up}`"
    return (
        f"there is no interface {channel} (`ip -br link` lists them; plug the adapter in, load "
        f"its driver), then `{up}`"
    )


def open_bus(params: BusParams, ids: Iterable[int]) -> can.BusABC:
    """Open the python-can bus ``params`` describes, filtered to ``ids`` (if configured).

    A SocketCAN interface that is missing or down is refused with the ``ip link`` commands
    that bring it up (a down interface opens, but every send would fail).

    Raises:
        TransportError: python-can could not open the bus, or the SocketCAN interface is down
            (names interface and channel, and how to bring it up).
    """
    wanted = sorted(set(ids))
    filters: list[can.typechecking.CanFilter] | None = None
    # python-can's virtual bus applies filters in software inside recv(): a zero-timeout recv
    # then returns None after discarding a filtered frame (ending a drain early), and it
    # filters error frames by id. We filter by id ourselves, so it gets none. Real drivers
    # (socketcan) filter in the kernel, and deliver error frames regardless of id filters.
    if params.install_filters and wanted and params.interface != "virtual":
        filters = [
            {"can_id": i, "can_mask": 0x1FFFFFFF if i > 0x7FF else 0x7FF, "extended": i > 0x7FF}
            for i in wanted
        ]
    try:
        if params.interface == "virtual":
            bus: can.BusABC = InProcessBus(
                channel=params.channel,
                receive_own_messages=params.receive_own_messages,
                can_filters=filters,
            )
        else:
            bus = can.Bus(
                interface=params.interface,
                channel=params.channel,
                bitrate=params.bitrate_bps,
                fd=params.fd,
                receive_own_messages=params.receive_own_messages,
                can_filters=filters,
                ignore_config=True,
            )
    except (can.CanError, OSError, ValueError, ImportError) as exc:
        where = f"cannot open CAN bus interface={params.interface!r} channel={params.channel!r}"
        hint = ""
        if params.interface == "socketcan":
            state = link_state(params.channel)
            os_errno = _errno(exc)
            if state != "up" or os_errno == errno.EAFNOSUPPORT:
                hint = "; " + bring_up_hint(
                    params, "down" if state == "down" else "missing", os_errno
                )
        raise TransportError(f"{where}: {exc}{hint}") from exc
    if params.interface == "socketcan" and link_state(params.channel) == "down":
        bus.shutdown()
        raise TransportError(
            f"CAN bus interface='socketcan' channel={params.channel!r}: "
            + bring_up_hint(params, "down", None)
        )
    log.info(
        "opened CAN bus %s:%s (%d ids filtered)", params.interface, params.channel, len(wanted)
    )
    return bus


def _errno(exc: BaseException) -> int | None:
    """The OS error number behind ``exc`` (python-can wraps OSError in CanError)."""
    seen: BaseException | None = exc
    while seen is not None:
        if isinstance(seen, OSError) and seen.errno is not None:
            return seen.errno
        seen = seen.__cause__ or seen.__context__
    return None


@dataclass
class Transport:
    """A python-can bus seen as batches of :class:`CanFrame`.

    Args:
        bus: An open python-can bus (the transport owns it and shuts it down).
        accepted_ids: Arbitration ids we expect to receive; others are counted as unknown.
        clock: Monotonic clock in s (injected for tests).
        max_events: Events kept until :meth:`take_events` (older ones are dropped, counted).
    """

    bus: can.BusABC
    accepted_ids: frozenset[int]
    clock: Callable[[], float] = time.monotonic
    max_events: int = 256
    stats: TransportStats = field(default_factory=TransportStats)
    _events: deque[TransportEvent] = field(init=False)
    _closed: bool = field(default=False, init=False)

    def __post_init__(self) -> None:
        self._events = deque(maxlen=self.max_events)

    @classmethod
    def open(
        cls,
        params: BusParams,
        accepted_ids: Iterable[int],
        clock: Callable[[], float] = time.monotonic,
    ) -> "Transport":
        """Open the configured bus with filters for ``accepted_ids``.

        Raises:
            TransportError: python-can could not open the bus (names interface and channel).
        """
        ids = frozenset(accepted_ids)
        return cls(open_bus(params, ids), ids, clock)

    def _event(self, kind: EventKind, detail: str) -> None:
        if len(self._events) == self.max_events:
            self.stats.events_dropped += 1
        self._events.append(TransportEvent(kind, detail, self.clock()))

    def send_batch(self, frames: Sequence[CanFrame]) -> int:
        """Send ``frames`` in order; return how many went out.

        A failed send (full queue, bus-off, driver error) is counted and reported as an event;
        the remaining frames are still attempted, so one joint's failure does not silence the
        other's command.
        """
        sent = 0
        for frame in frames:
            try:
                self.bus.send(to_message(frame), timeout=0.0)
            except (can.CanError, OSError) as exc:
                self.stats.send_errors += 1
                self._event("send_error", f"id 0x{frame.arbitration_id:X}: {exc}")
            else:
                sent += 1
        self.stats.tx += sent
        return sent

    def drain(self, deadline_s: float, expected: int | None = None) -> list[CanFrame]:
        """Receive frames until ``deadline_s`` (transport clock), or until ``expected``
        accepted frames arrived and nothing more is queued.

        Frames are returned in arrival order. Error frames, malformed frames and unknown ids
        are counted, reported as events, and not returned. ``deadline_s`` in the past still
        takes every frame already queued.
        """
        frames: list[CanFrame] = []
        while True:
            enough = expected is not None and len(frames) >= expected
            timeout = 0.0 if enough else max(deadline_s - self.clock(), 0.0)
            try:
                msg = self.bus.recv(timeout=timeout)
            except (can.CanError, OSError) as exc:
                self.stats.receive_errors += 1
                self._event("receive_error", str(exc))
                break
            if msg is None:
                break
            self._accept(msg, frames)
        return frames

    def _accept(self, msg: can.Message, frames: list[CanFrame]) -> None:
        if msg.is_error_frame:
            self.stats.error_frames += 1
            self._event(
                "error_frame",
                f"error frame id 0x{msg.arbitration_id:X} data {bytes(msg.data).hex()}",
            )
            return
        try:
            frame = from_message(msg)
        except FrameError as exc:
            self.stats.malformed += 1
            self._event("malformed", str(exc))
            return
        # An accepted id is 11-bit when it fits in 11 bits (the rule open_bus filters by):
        # a 29-bit frame 0x00000184 is not the 11-bit 0x184.
        wanted_extended = frame.arbitration_id > 0x7FF
        if frame.arbitration_id not in self.accepted_ids or frame.is_extended_id != wanted_extended:
            self.stats.unknown_id += 1
            self._event("unknown_id", f"id 0x{frame.arbitration_id:X}")
            return
        self.stats.rx += 1
        frames.append(frame)

    def take_events(self) -> list[TransportEvent]:
        """Return and clear the events since the last call."""
        events = list(self._events)
        self._events.clear()
        return events

    def shutdown(self) -> None:
        """Shut the bus down; safe to call more than once."""
        if self._closed:
            return
        self._closed = True
        self.bus.shutdown()
