"""What the loop hands to telemetry each tick, and the frames the bus tap saw.

Both are tuples of references and numbers taken on the loop thread; everything derived from
them (errors, periods, columns) is computed by the worker.
"""

from typing import NamedTuple

import can

from drives.codec import JointFeedback
from exohil.daemon.core import FaultRecord, ModeChange, TickRecord
from exohil.daemon.requests import DeliveredRequest
from exohil.modes import Mode

#: Names of :attr:`TickSample.bus`, in order (the dashboard's bus-counter series).
BUS_COUNTERS = (
    "tx",
    "rx",
    "foreign",
    "error_frames",
    "send_errors",
    "receive_errors",
    "decode_errors",
)


class TickSample(NamedTuple):
    """One tick as the loop saw it.

    Attributes:
        tick: Tick index.
        t_s: The tick's deadline on the daemon's monotonic clock, s.
        mode: Mode after the tick.
        feedback: Freshest feedback per joint after the tick.
        record: The core's record of this tick (None when the tick made none: discovery).
        lateness_us: How late the tick started, µs.
        compute_us: The daemon's own work in the tick, µs.
        bus: Running bus counters, in the order of :data:`BUS_COUNTERS`.
        events: Operator requests, mode changes and faults new since the previous sample
            (usually empty).
        dropped: Samples dropped so far (a sink stalled), counting the one this offer drops.
    """

    tick: int
    t_s: float
    mode: Mode
    feedback: tuple[JointFeedback, JointFeedback]
    record: TickRecord | None
    lateness_us: float
    compute_us: float
    bus: tuple[int, int, int, int, int, int, int]
    events: tuple[DeliveredRequest | ModeChange | FaultRecord, ...]
    dropped: int


class TappedFrame(NamedTuple):
    """A frame the daemon sent or received.

    Attributes:
        t_s: When it crossed the daemon's bus, on the daemon's monotonic clock, s.
        message: The python-can message as sent or received (not modified).
        rx: True for a received frame, False for a sent one.
    """

    t_s: float
    message: can.Message
    rx: bool


class TickMark(NamedTuple):
    """The end of a tick in the frame stream (the CAN log's tick index).

    Attributes:
        tick: Tick index.
        t_s: The tick's deadline on the daemon's monotonic clock, s.
        sent_s: When the frames this tick sent went out, same clock (None: not known).
        overrun_s: How long the loop had been late in a row, s, as the core was told.
        stall_s: How late the tick started, s, as the core was told.
    """

    tick: int
    t_s: float
    sent_s: float | None = None
    overrun_s: float | None = None
    stall_s: float | None = None
