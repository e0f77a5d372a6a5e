"""What goes through the telemetry rings, field by field: the one place their layout is defined.

Three rings (:mod:`exohil.telemetry.ring`) carry a run from the loop's process to the
telemetry process:

* **ticks** — one record per tick (:data:`TICK_FIELDS`): the tick's index and deadline, mode,
  timing, bus counters, the freshest feedback of both joints (temperature included), the
  reference, the controller's output and the supervisor's decision;
* **frames** — every frame the daemon sent or received (:func:`frame_tap`,
  :data:`FRAME_FIELDS`); a tick record's ``frames_seq`` says where the tick's frames end, which
  gives the CAN log its tick index (:func:`marks_from`);
* **events** — mode changes, faults and the operator requests the core took, with their text
  (:data:`EVENT_FIELDS`).

Adding a tick field is one line in :data:`TICK_FIELDS` and its value in :func:`write_tick`'s
``pack_into`` call (the same position); the dtype, the struct format and the numpy view follow
from the table. On the telemetry side :func:`samples_from` turns records back into the
:class:`~exohil.telemetry.sample.TickSample` the dashboard's columns are built from, so every
column sink works on the same objects whether the run was live or replayed. Absent values
travel as NaN (a reference before arming, a temperature the protocol does not report) or as a
``has_…`` flag.

What does not travel: the frames a tick chose (``TickRecord.frames_out``, empty on the
telemetry side: the CAN log holds them) and the trips' joints and details (``Decision.trips``
travel as a mask of their kinds; the latched faults arrive, with details, as fault events).
"""

import json
import logging
import math
from collections.abc import Callable, Sequence
from typing import Any, Final

import can
import numpy as np
import numpy.typing as npt

from drives.codec import FeedbackFlag, JointFeedback
from exohil.controllers.base import ControlOutput
from exohil.daemon.core import FaultRecord, ModeChange, TickRecord
from exohil.daemon.loop import LoopStats
from exohil.daemon.requests import (
    DeliveredRequest,
    RequestRecordError,
    request_from_json,
    request_to_json,
)
from exohil.modes import Mode
from exohil.references import RefSample
from exohil.safety import Decision, FaultKind, Trip
from exohil.telemetry.ring import HEADER_BYTES, RingWriter, record_dtype
from exohil.telemetry.sample import TappedFrame, TickMark, TickSample
from exohil.transport import TransportStats

log = logging.getLogger(__name__)

I8, F8, U1, B1 = "<i8", "<f8", "|u1", "|b1"

#: What the event ring carries.
Event = ModeChange | FaultRecord | DeliveredRequest

MODES: Final = tuple(Mode)
FAULT_KINDS: Final = tuple(FaultKind)
MODE_CODE: Final = {m: i for i, m in enumerate(MODES)}
FAULT_CODE: Final = {k: i for i, k in enumerate(FAULT_KINDS)}


def _joint(j: int) -> list[tuple[str, str]]:
    return [
        (f"q{j}_rad", F8),
        (f"qdot{j}_rad_s", F8),
        (f"torque{j}_nm", F8),
        (f"flags{j}", I8),
        (f"fault_code{j}", I8),
        (f"temperature{j}_c", F8),
        (f"fresh{j}", B1),
    ]


#: One tick record, after ``seq``; :func:`write_tick` packs the values in this order.
TICK_FIELDS: Final[tuple[tuple[str, str], ...]] = (
    ("tick", I8),
    ("t_s", F8),  # the tick's deadline, daemon clock
    ("mode", U1),  # index into MODES
    ("lateness_us", F8),
    ("compute_us", F8),
    ("sent_s", F8),  # when the tick's frames went out (NaN: none yet)
    ("overrun_s", F8),  # late streak the core was told, s (the CAN log's tick index)
    ("stall_s", F8),  # how late the tick started, as the core was told, s
    ("frames_seq", I8),  # frames published up to the end of this tick
    ("missed_ticks", I8),
    ("overruns", I8),
    ("tx", I8),
    ("rx", I8),
    ("foreign", I8),
    ("error_frames", I8),
    ("send_errors", I8),
    ("receive_errors", I8),
    ("decode_errors", I8),
    *_joint(1),
    *_joint(2),
    ("has_record", B1),
    ("has_reference", B1),
    ("q_d1_rad", F8),
    ("q_d2_rad", F8),
    ("qdot_d1_rad_s", F8),
    ("qdot_d2_rad_s", F8),
    ("qddot_d1_rad_s2", F8),
    ("qddot_d2_rad_s2", F8),
    ("has_control", B1),
    ("requested1_nm", F8),
    ("requested2_nm", F8),
    ("surface1", F8),
    ("surface2", F8),
    ("equivalent1_nm", F8),
    ("equivalent2_nm", F8),
    ("switching1_nm", F8),
    ("switching2_nm", F8),
    ("has_d_hat", B1),
    ("d_hat0", F8),
    ("d_hat1", F8),
    ("d_hat2", F8),
    ("commanded1_nm", F8),
    ("commanded2_nm", F8),
    ("clamped", U1),  # bit j-1: joint j clamped or slew-limited
    ("soft_limited", U1),  # bit j-1: joint j shaped by a soft limit
    ("torque_scale1", F8),  # the thermal derating's share of torque_max_nm left
    ("torque_scale2", F8),
    ("trips", I8),  # bit i: FAULT_KINDS[i] tripped this tick (details arrive as fault events)
)

FRAME_DATA_BYTES: Final = 64

#: One frame the daemon sent or received.
FRAME_FIELDS: Final[tuple[tuple[str, str], ...]] = (
    ("t_s", F8),
    ("arbitration_id", "<u4"),
    ("extended", B1),
    ("remote", B1),
    ("error", B1),
    ("fd", B1),
    ("rx", B1),
    ("bitrate_switch", B1),
    ("error_state", B1),
    ("dlc", U1),
    ("length", U1),
    ("data", f"|S{FRAME_DATA_BYTES}"),
)

EVENT_TEXT_BYTES: Final = 400
CHANGE, FAULT, REQUEST = 0, 1, 2

#: A mode change (``old``/``new`` index MODES) or a fault (``old``: index into FAULT_KINDS,
#: ``new``: joint, 0 for the system), with its reason or detail (UTF-8, cut at
#: EVENT_TEXT_BYTES); or an operator request (``old``: 1 accepted, 0 refused; text: JSON
#: ``{"request": ..., "message": ...}``, the request as :mod:`exohil.daemon.requests` writes
#: it).
EVENT_FIELDS: Final[tuple[tuple[str, str], ...]] = (
    ("kind", U1),
    ("tick", I8),
    ("t_s", F8),
    ("old", U1),
    ("new", U1),
    ("position_rad", F8),
    ("after_gap", B1),
    ("text", f"|S{EVENT_TEXT_BYTES}"),
)

TICK_DTYPE: Final = record_dtype(TICK_FIELDS)
FRAME_DTYPE: Final = record_dtype(FRAME_FIELDS)
EVENT_DTYPE: Final = record_dtype(EVENT_FIELDS)

_NAN = math.nan
_NAN2: Final = (_NAN, _NAN)
#: What a tick without a record, reference, controller output or estimates packs instead.
_NO_REFERENCE: Final = RefSample(_NAN, _NAN, _NAN, _NAN, _NAN, _NAN)
_NO_OUTPUT: Final = ControlOutput(_NAN2, _NAN2, _NAN2, _NAN2, None)
_NO_D_HAT: Final = (_NAN, _NAN, _NAN)
_NO_DECISION: Final = Decision(_NAN2)
#: Joint tuples (1-based, as ``Decision.clamped``) → bit masks (bit j-1: joint j).
_MASKS: Final = {(): 0, (1,): 1, (2,): 2, (1, 2): 3, (2, 1): 3}
#: A mode's index into MODES (``tuple.index`` compares identity first: no ``Enum.__hash__``).
_MODE_INDEX: Final = MODES.index


def write_tick(
    ring: RingWriter,
    tick: int,
    t_s: float,
    mode: Mode,
    stats: LoopStats,
    sent_s: float | None,
    overrun_s: float,
    stall_s: float,
    frames_seq: int,
    bus: TransportStats,
    decode_errors: int,
    feedback: tuple[JointFeedback, JointFeedback],
    record: TickRecord | None,
) -> None:
    """Publish one tick record (:data:`TICK_FIELDS`, in that order) in the tick ring.

    Args:
        stats: The loop's statistics (the last lateness and compute time, the missed ticks
            and overruns so far).
        bus: The transport's counters.
        decode_errors: Frames the session could not decode so far.

    Real-time: attribute reads and one ``pack_into`` with every field passed straight from
    the loop's objects (no intermediate tuple, list or dict), then the ring's publish.
    """
    a, b = feedback
    ta, tb = a.temperature_c, b.temperature_c
    if record is None:
        has_record = has_reference = has_control = False
        reference, control, decision = _NO_REFERENCE, _NO_OUTPUT, _NO_DECISION
    else:
        has_record = True
        ref, out, decision = record.reference, record.control, record.decision
        has_reference, has_control = ref is not None, out is not None
        reference = _NO_REFERENCE if ref is None else ref
        control = _NO_OUTPUT if out is None else out
    torque, surface, equivalent, switching, d_hat = control
    commanded, trips, clamped, soft_limited, scale = decision
    seq = ring.next_seq
    # more than 30 arguments: the call is compiled as a list, which the tuples extend whole
    ring.pack_into(
        ring.buf,
        HEADER_BYTES + seq % ring.capacity * ring.itemsize,  # RingWriter.slot(seq)
        seq,
        tick,
        t_s,
        _MODE_INDEX(mode),
        stats.lateness_us.last,
        stats.compute_us.last,
        _NAN if sent_s is None else sent_s,
        overrun_s,
        stall_s,
        frames_seq,
        stats.missed_ticks,
        stats.overruns,
        bus.tx,
        bus.rx,
        bus.unknown_id + bus.malformed,
        bus.error_frames,
        bus.send_errors,
        bus.receive_errors,
        decode_errors,
        a.position_rad,
        a.velocity_rad_s,
        a.torque_nm,
        a.flags,
        a.fault_code,
        _NAN if ta is None else ta,
        a.fresh,
        b.position_rad,
        b.velocity_rad_s,
        b.torque_nm,
        b.flags,
        b.fault_code,
        _NAN if tb is None else tb,
        b.fresh,
        has_record,
        has_reference,
        *reference,
        has_control,
        *torque,
        *surface,
        *equivalent,
        *switching,
        d_hat is not None,
        *(_NO_D_HAT if d_hat is None else d_hat),
        *commanded,
        _MASKS[clamped],
        _MASKS[soft_limited],
        *scale,
        _trip_mask(trips) if trips else 0,
    )
    ring.next_seq = seq + 1
    ring.publish()


def _trip_mask(trips: Sequence[Trip]) -> int:
    mask = 0
    for trip in trips:
        mask |= 1 << FAULT_CODE[trip.kind]
    return mask


def _trips(mask: int) -> tuple[Trip, ...]:
    """The kinds a trip mask names, as trips without joint or detail (the fault events carry
    those)."""
    return tuple(Trip(kind, None, "") for i, kind in enumerate(FAULT_KINDS) if mask >> i & 1)


def frame_tap(ring: RingWriter) -> Callable[[float, can.Message, bool], None]:
    """The bus tap of a frame ring: ``tap(t_s, msg, rx)`` stages one frame the daemon sent
    (``rx`` False) or received at ``t_s``, in :data:`FRAME_FIELDS` order; the tick's end
    publishes it.

    Real-time: attribute reads and one ``pack_into`` with the fields passed straight from the
    message (no intermediate tuple). A plain function, so that the bus's call to it is a
    Python-to-Python call (through :func:`functools.partial` it would cost as much again).
    """
    pack_into, buf, capacity, itemsize = ring.pack_into, ring.buf, ring.capacity, ring.itemsize

    def tap(t_s: float, msg: can.Message, rx: bool) -> None:
        data = msg.data
        seq = ring.next_seq
        pack_into(
            buf,
            HEADER_BYTES + seq % capacity * itemsize,  # RingWriter.slot(seq)
            seq,
            t_s,
            msg.arbitration_id,
            msg.is_extended_id,
            msg.is_remote_frame,
            msg.is_error_frame,
            msg.is_fd,
            rx,
            msg.bitrate_switch,
            msg.error_state_indicator,
            msg.dlc,
            len(data),
            data,
        )
        ring.next_seq = seq + 1

    return tap


def event_values(event: ModeChange | FaultRecord | DeliveredRequest) -> tuple[object, ...]:
    """The values of one event record, in :data:`EVENT_FIELDS` order (a request's JSON is
    built here, on the loop thread: requests are rare, a few per run)."""
    if isinstance(event, DeliveredRequest):
        body = {"request": request_to_json(event.request), "message": event.message}
        text = json.dumps(body).encode("utf-8")
        if len(text) > EVENT_TEXT_BYTES:  # a long answer: cut the message, keep the request
            over = len(text) - EVENT_TEXT_BYTES
            body["message"] = event.message.encode("utf-8")[: -over - 8].decode("utf-8", "ignore")
            text = json.dumps(body).encode("utf-8")[:EVENT_TEXT_BYTES]
        return (REQUEST, event.tick, event.t_s, int(event.accepted), 0, _NAN, False, text)
    if isinstance(event, FaultRecord):
        text = event.detail.encode("utf-8")[:EVENT_TEXT_BYTES]
        return (
            FAULT,
            event.tick,
            event.t_s,
            FAULT_CODE[event.kind],
            event.joint or 0,
            event.position_rad,
            event.after_gap,
            text,
        )
    text = event.reason.encode("utf-8")[:EVENT_TEXT_BYTES]
    return (
        CHANGE,
        event.tick,
        event.t_s,
        MODE_CODE[event.old],
        MODE_CODE[event.new],
        _NAN,
        False,
        text,
    )


# -- telemetry side -------------------------------------------------------------------------


def events_from(records: npt.NDArray[np.void]) -> list[Event]:
    """Event records back as the core's :class:`ModeChange`, :class:`FaultRecord` and
    :class:`DeliveredRequest` (a request record that does not parse is skipped, logged)."""
    events: list[Event] = []
    for r in records.tolist():
        _, kind, tick, t_s, old, new, position, after_gap, text = r
        words = text.decode("utf-8", errors="replace")
        if kind == REQUEST:
            try:
                body = json.loads(words)
                request = request_from_json(body["request"])
            except (ValueError, KeyError, TypeError, RequestRecordError) as exc:
                log.warning("telemetry: an unreadable request record at tick %d: %s", tick, exc)
                continue
            events.append(DeliveredRequest(tick, t_s, request, bool(old), str(body["message"])))
        elif kind == FAULT:
            kind_ = FAULT_KINDS[old]
            events.append(FaultRecord(kind_, new or None, words, t_s, tick, position, after_gap))
        else:
            events.append(ModeChange(tick, t_s, MODES[old], MODES[new], words))
    return events


_JOINTS: Final = ((), (1,), (2,), (1, 2))


_NAMES: Final = TICK_DTYPE.names or ()
_AT: Final = {name: i for i, name in enumerate(_NAMES)}


def _joint_reader(j: int) -> Callable[[Sequence[Any]], JointFeedback]:
    q, v, tau, flags, code, temp, fresh = (
        _AT[f"q{j}_rad"],
        _AT[f"qdot{j}_rad_s"],
        _AT[f"torque{j}_nm"],
        _AT[f"flags{j}"],
        _AT[f"fault_code{j}"],
        _AT[f"temperature{j}_c"],
        _AT[f"fresh{j}"],
    )

    def read(r: Sequence[Any]) -> JointFeedback:
        t = r[temp]
        return JointFeedback(
            r[q],
            r[v],
            r[tau],
            FeedbackFlag(r[flags]),
            r[code],
            None if math.isnan(t) else t,
            r[fresh],
        )

    return read


_JOINT_READERS: Final = (_joint_reader(1), _joint_reader(2))


def _span(first: str, count: int) -> slice:
    return slice(_AT[first], _AT[first] + count)


_TICK, _T, _MODE, _LATE, _COMPUTE = (
    _AT[n] for n in ("tick", "t_s", "mode", "lateness_us", "compute_us")
)
_HAS_RECORD, _HAS_REF, _HAS_OUT, _HAS_D = (
    _AT[n] for n in ("has_record", "has_reference", "has_control", "has_d_hat")
)
_REF = _span("q_d1_rad", 6)
_BUS = _span("tx", 7)
_OUT = tuple(_span(n, 2) for n in ("requested1_nm", "surface1", "equivalent1_nm", "switching1_nm"))
_D = _span("d_hat0", 3)
_COMMANDED = _span("commanded1_nm", 2)
_CLAMPED, _SOFT = _AT["clamped"], _AT["soft_limited"]
_SCALE = _span("torque_scale1", 2)
_TRIPS = _AT["trips"]


def samples_from(
    records: npt.NDArray[np.void],
    events: Sequence[Event],
    dropped: int,
) -> list[TickSample]:
    """Tick records back as :class:`TickSample` (what the dashboard's columns are built from).

    Args:
        records: Tick records in tick order.
        events: Mode changes, faults and requests to attach (all to the first sample).
        dropped: Ticks lost so far (the samples' ``dropped``).
    """
    samples: list[TickSample] = []
    read1, read2 = _JOINT_READERS
    for r in records.tolist():
        feedback = (read1(r), read2(r))
        mode = MODES[r[_MODE]]
        tick, t_s = r[_TICK], r[_T]
        record = None
        if r[_HAS_RECORD]:
            reference = RefSample(*r[_REF]) if r[_HAS_REF] else None
            control = None
            if r[_HAS_OUT]:
                torque, surface, equivalent, switching = (tuple(r[s]) for s in _OUT)
                d_hat = tuple(r[_D]) if r[_HAS_D] else None
                control = ControlOutput(torque, surface, equivalent, switching, d_hat)
            decision = Decision(
                tuple(r[_COMMANDED]),
                _trips(r[_TRIPS]),
                _JOINTS[r[_CLAMPED]],
                _JOINTS[r[_SOFT]],
                tuple(r[_SCALE]),
            )
            record = TickRecord(tick, t_s, mode, feedback, reference, control, decision, ())
        samples.append(
            TickSample(
                tick,
                t_s,
                mode,
                feedback,
                record,
                r[_LATE],
                r[_COMPUTE],
                tuple(r[_BUS]),
                tuple(events) if not samples else (),
                dropped,
            )
        )
    return samples


def frames_from(
    records: npt.NDArray[np.void], wall_offset_s: float, channel: str
) -> list[TappedFrame]:
    """Frame records back as :class:`TappedFrame` (the CAN log's input): each message stamped
    with its log time (``t_s + wall_offset_s``), ``channel`` and its direction."""
    items: list[TappedFrame] = []
    for row in records.tolist():
        _, t_s, arbitration_id, ext, remote, error, fd, rx, brs, esi, dlc, length, data = row
        message = can.Message(
            timestamp=t_s + wall_offset_s,
            arbitration_id=arbitration_id,
            is_extended_id=ext,
            is_remote_frame=remote,
            is_error_frame=error,
            channel=channel,
            dlc=dlc,
            data=data[:length].ljust(length, b"\0"),
            is_fd=fd,
            is_rx=rx,
            bitrate_switch=brs,
            error_state_indicator=esi,
            check=False,
        )
        items.append(TappedFrame(t_s, message, rx))
    return items


def marks_from(records: npt.NDArray[np.void]) -> list[tuple[int, TickMark]]:
    """Tick records as the CAN log's tick ends: (frames published up to the end of the tick,
    its :class:`TickMark`)."""
    sent = records["sent_s"].tolist()
    return [
        (end, TickMark(tick, t_s, None if math.isnan(s) else s, overrun, stall))
        for end, tick, t_s, s, overrun, stall in zip(
            records["frames_seq"].tolist(),
            records["tick"].tolist(),
            records["t_s"].tolist(),
            sent,
            records["overrun_s"].tolist(),
            records["stall_s"].tolist(),
            strict=True,
        )
    ]
