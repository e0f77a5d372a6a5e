"""CAN logs: a tap on the daemon's bus, and python-can's log writers and readers.

:class:`TappedBus` wraps the daemon's open python-can bus: every frame the daemon sends
(after the driver accepted it) and every frame it receives (error frames and foreign ids
included, before the transport sorts them) is handed to a tap with the daemon's monotonic
time — on the loop thread, one record packed into the frame ring. The telemetry process
writes them with :class:`CanLogWriter` through python-can's loggers, the format chosen by the file's
extension: candump ``.log`` (the default), Vector ``.asc`` and ``.blf``, ``.csv``.

Timestamps in the log are the daemon's monotonic clock shifted to wall-clock time by one
offset taken when telemetry started, so the log lines up with the recording's ``wall_time``
timeline and the order of frames is exactly the order the daemon saw them. In ``.log``,
``.asc`` and ``.blf`` files a frame's direction is written too (``T``/``R``, ``Tx``/``Rx``).

Beside the log, a tick index (``<stem>.ticks.csv``:
``tick,deadline_s,frames,sent_s,overrun_s,stall_s``, one line per tick: its index, its deadline
on the daemon's monotonic clock at full precision, how many frames the log holds up to the end
of that tick, when the tick's frames went out, which the slew limit depends on, and the late
streak and stall the loop told the core about, which the overrun and stall checks depend on
(empty: unknown; older indexes lack the last columns); a first comment line gives the offset
from
that clock to the log's timestamps) tells replay exactly which frames each tick sent and
received and at which time, however late a tick ran. Without it replay infers the ticks from
the timestamps.
"""

import logging
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import can

from exohil.telemetry.sample import TappedFrame, TickMark
from exohil.telemetry.sinks import TelemetryError

log = logging.getLogger(__name__)

#: Log formats exohil writes and replays (python-can's writers and readers of each).
CAN_LOG_FORMATS = (".log", ".asc", ".blf", ".csv")


class TappedBus(can.BusABC):
    """A python-can bus that hands every frame it sends or receives to ``tap``.

    Filters stay on the wrapped bus (the kernel's or driver's, installed when it was opened);
    periodic sends are not supported.

    Args:
        inner: The open bus; shut down with this one.
        tap: Called with each frame's time, the message and whether it was received, on the
            thread that sent or received it (must not block).
        clock: Monotonic clock stamping the frames, s (the loop's clock).
    """

    def __init__(
        self,
        inner: can.BusABC,
        tap: Callable[[float, can.Message, bool], object],
        clock: Callable[[], float],
    ) -> None:
        self._inner = inner
        self._tap = tap
        self._clock = clock
        self.channel_info = f"tapped {inner.channel_info}"
        channel = getattr(inner, "channel", None)
        super().__init__(channel=channel if channel is not None else inner.channel_info)

    @property
    def inner(self) -> can.BusABC:
        """The wrapped bus."""
        return self._inner

    def send(self, msg: can.Message, timeout: float | None = None) -> None:
        """Send on the wrapped bus, then hand the frame to the tap (not if sending failed).

        Real-time: one clock read and the tap's call.
        """
        self._inner.send(msg, timeout)
        self._tap(self._clock(), msg, False)

    def recv(self, timeout: float | None = None) -> can.Message | None:
        """Receive from the wrapped bus and hand the frame to the tap."""
        msg = self._inner.recv(timeout)
        if msg is not None:
            self._tap(self._clock(), msg, True)
        return msg

    def _recv_internal(self, timeout: float | None) -> tuple[can.Message | None, bool]:
        return self._inner.recv(timeout), True

    @property
    def state(self) -> can.BusState:
        """The wrapped bus's state."""
        return self._inner.state

    @state.setter
    def state(self, new_state: can.BusState) -> None:
        self._inner.state = new_state

    @property
    def protocol(self) -> can.CanProtocol:
        """The wrapped bus's protocol."""
        return self._inner.protocol

    def fileno(self) -> int:
        """The wrapped bus's file descriptor (where it has one)."""
        return self._inner.fileno()

    def flush_tx_buffer(self) -> None:
        """Flush the wrapped bus's transmit buffer."""
        self._inner.flush_tx_buffer()

    def shutdown(self) -> None:
        """Shut this bus and the wrapped one down; safe to call twice."""
        if self._is_shutdown:
            return
        super().shutdown()
        self._inner.shutdown()


def tick_index_path(log_path: Path) -> Path:
    """The tick index written beside a CAN log."""
    return log_path.with_name(f"{log_path.stem}.ticks.csv")


class CanLogWriter:
    """Writes tapped frames to a CAN log with python-can's writer for the file's extension,
    and the tick index beside it.

    Args:
        path: The log file (``.log``, ``.asc``, ``.blf`` or ``.csv``); its folder must exist.
        channel: Interface name written with each frame (candump ``.log``; others map it).
        wall_offset_s: Added to the daemon's monotonic time to get the logged wall time, s.

    Raises:
        TelemetryError: an unsupported extension, or the files cannot be created.
    """

    def __init__(self, path: Path, channel: str, wall_offset_s: float) -> None:
        if path.suffix.lower() not in CAN_LOG_FORMATS:
            raise TelemetryError(
                f"CAN log {path}: unsupported format {path.suffix!r} "
                f"(use one of {', '.join(CAN_LOG_FORMATS)})"
            )
        try:
            self._writer = can.Logger(path)
        except (OSError, ValueError) as exc:
            raise TelemetryError(f"cannot create CAN log {path}: {exc}") from exc
        self.ticks_path = tick_index_path(path)
        try:
            self._ticks = self.ticks_path.open("w", encoding="ascii")
        except OSError as exc:
            self._writer.stop()
            raise TelemetryError(f"cannot create {self.ticks_path}: {exc}") from exc
        self._ticks.write(
            f"# log time = deadline_s + {wall_offset_s!r}\n"
            "tick,deadline_s,frames,sent_s,overrun_s,stall_s\n"
        )
        self.path = path
        self.channel = channel
        self.wall_offset_s = wall_offset_s
        self.frames = 0
        self._closed = False

    def write(self, items: Sequence[TappedFrame | TickMark]) -> None:
        """Append frames and tick ends (in the order the daemon saw them).

        Each frame's message is written as it is: its ``timestamp`` the log time (the
        daemon's clock plus :attr:`wall_offset_s`), its ``channel`` and direction set
        (:func:`exohil.telemetry.layout.frames_from` builds them so).
        """
        writer = self._writer
        for item in items:
            if isinstance(item, TickMark):
                told = (item.sent_s, item.overrun_s, item.stall_s)
                sent, late, stall = ("" if x is None else repr(x) for x in told)
                self._ticks.write(f"{item.tick},{item.t_s!r},{self.frames},{sent},{late},{stall}\n")
                continue
            self.frames += 1
            writer.on_message_received(item.message)

    def flush(self) -> None:
        """Push what was written to the operating system (the telemetry process does after
        every batch, so a killed process loses at most the last batch period): the text
        formats' file buffer; ``.blf``'s container buffer, compressed into a container of its
        own (a ``.blf`` killed mid-run lacks only its header's final counts)."""
        if self._closed:
            return
        writer: Any = self._writer
        flush_container = getattr(writer, "_flush", None)
        if callable(flush_container):
            flush_container()
        file = getattr(writer, "file", None)
        if file is not None and not file.closed:
            file.flush()
        self._ticks.flush()

    def close(self) -> None:
        """Flush and close the file; safe to call twice."""
        if self._closed:
            return
        self._closed = True
        try:
            self._writer.stop()
        finally:
            self._ticks.close()


@dataclass(frozen=True, slots=True)
class TickEntry:
    """One line of a tick index.

    Attributes:
        tick: Tick index.
        deadline_s: The tick's deadline on the daemon's monotonic clock, s.
        frames: Frames in the log up to the end of this tick.
        sent_s: When the tick's frames went out, same clock (None: not in the index).
        overrun_s: The loop's late streak the core was told, s (None: not in the index).
        stall_s: The tick's stall the core was told, s (None: not in the index).
    """

    tick: int
    deadline_s: float
    frames: int
    sent_s: float | None = None
    overrun_s: float | None = None
    stall_s: float | None = None


def read_tick_index(path: Path) -> tuple[float, list[TickEntry]]:
    """Read a tick index written by :class:`CanLogWriter`: the offset from the daemon's
    monotonic clock to log time (s), and the entries.

    Raises:
        TelemetryError: the file cannot be read or is malformed.
    """
    try:
        lines = path.read_text(encoding="ascii").splitlines()
    except (OSError, UnicodeDecodeError) as exc:
        raise TelemetryError(f"cannot read tick index {path}: {exc}") from exc
    head = "# log time = deadline_s + "
    if len(lines) < 2 or not lines[0].startswith(head):
        raise TelemetryError(f"{path}: not a tick index (no '{head}…' line)")
    try:
        offset = float(lines[0].removeprefix(head))
    except ValueError as exc:
        raise TelemetryError(f"{path}:1: malformed offset {lines[0]!r}") from exc
    entries = []
    for number, line in enumerate(lines[2:], start=3):
        try:
            tick, deadline, frames, *rest = line.split(",")
            if len(rest) > 3:
                raise ValueError("too many fields")
            sent, late, stall = (float(x) if x else None for x in (*rest, "", "", "")[:3])
            entries.append(TickEntry(int(tick), float(deadline), int(frames), sent, late, stall))
        except ValueError as exc:
            raise TelemetryError(f"{path}:{number}: malformed tick index line {line!r}") from exc
    return offset, entries


@dataclass(frozen=True, slots=True)
class LoggedFrame:
    """One frame read back from a CAN log.

    Attributes:
        t_s: Its timestamp in the log, s (the format decides the origin).
        message: The message as python-can's reader returned it.
    """

    t_s: float
    message: can.Message


def read_can_log(path: Path) -> Iterator[LoggedFrame]:
    """The frames of a CAN log, in file order, read with python-can's reader for its extension.

    Raises:
        TelemetryError: an unsupported extension, or the file cannot be read or parsed.
    """
    if path.suffix.lower() not in CAN_LOG_FORMATS:
        raise TelemetryError(
            f"{path}: unsupported CAN log format {path.suffix!r} "
            f"(use one of {', '.join(CAN_LOG_FORMATS)})"
        )
    reader: Any
    try:
        reader = can.LogReader(path)
    except (OSError, ValueError) as exc:
        raise TelemetryError(f"cannot read CAN log {path}: {exc}") from exc
    try:
        for msg in reader:
            yield LoggedFrame(float(msg.timestamp), msg)
    except (ValueError, IndexError, KeyError) as exc:
        raise TelemetryError(f"{path}: not a valid {path.suffix} CAN log: {exc}") from exc
    finally:
        reader.stop()
