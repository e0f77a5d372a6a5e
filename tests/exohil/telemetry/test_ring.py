"""The shared-memory ring: what a reader gets for any interleaving of writes and reads, and the
tick record's round trip from the loop's objects to the dashboard's samples."""

import math

import can
import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from drives.codec import FeedbackFlag, JointFeedback
from exohil.controllers.base import ControlOutput
from exohil.controllers.live import SetGain
from exohil.daemon.core import FaultRecord, ModeChange, TickRecord
from exohil.daemon.loop import LoopStats
from exohil.daemon.requests import DeliveredRequest
from exohil.modes import Event, Mode
from exohil.references import RefSample
from exohil.safety import Decision, FaultKind, Trip
from exohil.telemetry.layout import (
    EVENT_DTYPE,
    FRAME_DTYPE,
    TICK_DTYPE,
    event_values,
    events_from,
    frame_tap,
    frames_from,
    marks_from,
    samples_from,
    write_tick,
)
from exohil.telemetry.ring import RingReader, RingWriter, record_dtype, struct_format
from exohil.telemetry.sample import TappedFrame
from exohil.transport import TransportStats

SMALL = record_dtype((("value", "<i8"), ("x", "<f8")))


def _pair(capacity: int) -> tuple[RingWriter, RingReader]:
    writer = RingWriter(SMALL, capacity)
    return writer, RingReader(writer.name, SMALL, other_process=False)


@given(
    capacity=st.integers(2, 12),
    steps=st.lists(st.tuples(st.integers(0, 30), st.integers(1, 40)), min_size=1, max_size=12),
)
def test_a_reader_gets_every_record_in_order_or_counts_it_lost(
    capacity: int, steps: list[tuple[int, int]]
) -> None:
    """Any interleaving of bursts of writes and reads: what is read is in order, each record
    once, and read + lost + unread = written; a reader never falls more than the ring behind."""
    writer, reader = _pair(capacity)
    try:
        written = 0
        got: list[int] = []
        lost = 0
        for writes, limit in steps:
            for _ in range(writes):
                writer.write(written, written * 0.5)
                written += 1
            records, lost_now = reader.take(limit)
            lost += lost_now
            got += records["value"].tolist()
            assert (records["x"] == records["value"] * 0.5).all()
            assert writer.unread <= capacity
        assert got == sorted(set(got))
        assert len(got) + lost + writer.unread == written
        assert reader.lost == lost and writer.lost == lost
    finally:
        reader.close()
        writer.close()


def test_a_reader_behind_by_more_than_the_ring_resumes_with_the_newest() -> None:
    """After 10 writes into 4 slots the reader gets the 3 newest that are safe (the oldest
    slot could be mid-overwrite) and counts 7 lost."""
    writer, reader = _pair(4)
    try:
        for i in range(10):
            writer.write(i, 0.0)
        records, lost = reader.take(100)
        assert records["value"].tolist() == [7, 8, 9] and lost == 7
        writer.write(10, 0.0)
        records, lost = reader.take(100)
        assert records["value"].tolist() == [10] and lost == 0
    finally:
        reader.close()
        writer.close()


def test_a_reader_refuses_a_block_of_another_layout() -> None:
    writer = RingWriter(SMALL, 4)
    try:
        with pytest.raises(ValueError, match="records of 24 B"):
            RingReader(writer.name, TICK_DTYPE, other_process=False)
    finally:
        writer.close()


def test_the_struct_format_packs_the_dtype_byte_for_byte() -> None:
    """The loop packs with struct, the reader views with numpy: same bytes, every ring."""
    for dtype in (TICK_DTYPE, FRAME_DTYPE, EVENT_DTYPE, SMALL):
        assert struct_format(dtype)
    with pytest.raises(ValueError, match="cannot go in a ring record"):
        struct_format(record_dtype((("bad", "<f4"),)))


FEEDBACK = (
    JointFeedback(0.5, -1.25, 3.0, FeedbackFlag(0), 0, 41.5, True),
    JointFeedback(-0.75, 2.0, -4.5, FeedbackFlag(0), 7, None, False),
)
RECORD = TickRecord(
    tick=42,
    t_s=12.5,
    mode=Mode.ARMED,
    feedback=FEEDBACK,
    reference=RefSample(0.1, 0.2, 0.3, 0.4, 0.5, 0.6),
    control=ControlOutput((1.0, 2.0), (0.01, 0.02), (3.0, 4.0), (-2.0, -2.0), (2.0, 5.0, 9.0)),
    decision=Decision(
        (1.5, -60.0), (Trip(FaultKind.TRACKING_LOST, None, ""),), (2,), (1,), (1.0, 0.75)
    ),
    frames_out=(),
)


def _stats() -> tuple[LoopStats, TransportStats]:
    stats = LoopStats(overruns=4, missed_ticks=3)
    stats.lateness_us.add(17.0)
    stats.compute_us.add(88.0)
    return stats, TransportStats(
        tx=100, rx=99, unknown_id=1, error_frames=2, send_errors=3, receive_errors=4
    )


def _round_trip(record: TickRecord | None, mode: Mode) -> object:
    writer = RingWriter(TICK_DTYPE, 4)
    reader = RingReader(writer.name, TICK_DTYPE, other_process=False)
    try:
        stats, bus = _stats()
        write_tick(
            writer, 42, 12.5, mode, stats, 12.4995, 0.003, 0.0015, 7, bus, 5, FEEDBACK, record
        )
        records, _ = reader.take(10)
        assert records["frames_seq"].tolist() == [7]
        ((_, mark),) = marks_from(records)
        assert (mark.sent_s, mark.overrun_s, mark.stall_s) == (12.4995, 0.003, 0.0015)
        assert records["missed_ticks"].tolist() == [3] and records["overruns"].tolist() == [4]
        (sample,) = samples_from(records, [], 11)
        return sample
    finally:
        reader.close()
        writer.close()


def test_a_tick_record_comes_back_as_the_sample_the_loop_saw() -> None:
    """Every field of the core's record, the feedback (temperature included: None stays None),
    the loop's timing and the bus counters survive the ring exactly (float64 throughout)."""
    sample = _round_trip(RECORD, Mode.ARMED)
    assert sample.tick == 42 and sample.t_s == 12.5 and sample.mode is Mode.ARMED
    assert sample.feedback == FEEDBACK
    assert sample.record == RECORD
    assert (sample.lateness_us, sample.compute_us) == (17.0, 88.0)
    assert sample.bus == (100, 99, 1, 2, 3, 4, 5)
    assert sample.dropped == 11 and sample.events == ()


def test_a_tick_without_record_reference_or_estimates_stays_without() -> None:
    """Discovery ticks have no record; a record before arming has no reference, output or d̂."""
    assert _round_trip(None, Mode.DISCOVERING).record is None
    bare = RECORD._replace(reference=None, control=None, decision=Decision((0.0, 0.0)))
    assert _round_trip(bare, Mode.READY).record == bare._replace(mode=Mode.READY)
    no_d = RECORD._replace(control=RECORD.control._replace(d_hat=None))  # type: ignore[union-attr]
    assert _round_trip(no_d, Mode.ARMED).record == no_d


def test_events_come_back_with_their_text() -> None:
    events = [
        ModeChange(3, 0.25, Mode.READY, Mode.ARMED, "auto-arm: approach 2.251 s"),
        FaultRecord(FaultKind.STALE_FEEDBACK, 2, "no reply for 6 ms", 1.5, 1500, 0.7, True),
        FaultRecord(FaultKind.LOOP_STALL, None, "é" * 300, 2.0, 2000),
    ]
    records = np.array([(i, *event_values(e)) for i, e in enumerate(events)], dtype=EVENT_DTYPE)
    back = events_from(records)
    assert back[:2] == events[:2]
    third = back[2]
    assert isinstance(third, FaultRecord) and third.joint is None
    assert math.isnan(third.position_rad)
    assert events[2].detail.startswith(third.detail) and len(third.detail.encode()) <= 400


def test_operator_requests_come_back_as_the_core_recorded_them() -> None:
    """A request the core took (accepted or refused, with its answer) travels as an event and
    comes back equal; an answer too long for the record is cut, the request kept whole."""
    events = [
        DeliveredRequest(700, 0.7, Event.STOP, True, "stopping"),
        DeliveredRequest(900, 0.9, SetGain("beta[1]", 0.8), True, "set antsmc.beta: ..."),
        DeliveredRequest(910, 0.91, SetGain("sigma", 500.0), False, "outside its range " * 40),
    ]
    records = np.array([(i, *event_values(e)) for i, e in enumerate(events)], dtype=EVENT_DTYPE)
    back = events_from(records)
    assert back[:2] == events[:2]
    cut = back[2]
    assert isinstance(cut, DeliveredRequest)
    assert (cut.tick, cut.request, cut.accepted) == (910, SetGain("sigma", 500.0), False)
    assert events[2].message.startswith(cut.message) and cut.message


def test_frames_come_back_for_the_can_log() -> None:
    sent = can.Message(
        arbitration_id=0x01, is_extended_id=False, is_rx=False, data=bytes([0x7F, 0xFF] + [0] * 6)
    )
    received = can.Message(arbitration_id=0x1ABCDE, is_extended_id=True, data=b"\x00\x01\x00")
    error = can.Message(is_error_frame=True, dlc=0)
    writer = RingWriter(FRAME_DTYPE, 8)
    reader = RingReader(writer.name, FRAME_DTYPE, other_process=False)
    try:
        tap = frame_tap(writer)
        tap(1.0, sent, False)
        tap(1.0001, received, True)
        tap(1.0002, error, True)
        assert reader.take(10)[0].size == 0  # staged, not published yet
        writer.publish()
        records, _ = reader.take(10)
    finally:
        reader.close()
        writer.close()
    a, b, c = frames_from(records, 100.0, "can7")
    assert isinstance(a, TappedFrame) and not a.rx and a.t_s == 1.0
    assert a.message.timestamp == 101.0 and a.message.channel == "can7"
    assert a.message.equals(sent, timestamp_delta=None, check_channel=False)
    assert isinstance(b, TappedFrame) and b.rx and b.message.is_extended_id
    assert bytes(b.message.data) == b"\x00\x01\x00"  # trailing zero bytes kept
    assert isinstance(c, TappedFrame) and c.message.is_error_frame
