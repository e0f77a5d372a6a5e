"""Properties of both codecs through the common DriveCodec surface, and of the feedback fold.

Golden byte tables live beside each protocol (``test_mit.py``, ``test_cia402.py``);
here, for codecs of random ranges and scalings: decode(encode(x)) is within one quantisation step,
clamps are reported exactly when a value is out of range, NaN/Inf raise a typed error naming the
field under either policy, malformed frames raise :class:`DecodeError` naming the field, and
:func:`collect_feedback` is :func:`merge_feedback` of each joint's decoded parts.
"""

from __future__ import annotations

import dataclasses
import math
from typing import Any

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from drives.cia402 import Cia402Codec, Cia402Drive, Cia402Scaling
from drives.codec import (
    DriveCodec,
    FeedbackFlag,
    FeedbackPart,
    JointFeedback,
    OutOfRange,
    collect_feedback,
    merge_feedback,
)
from drives.errors import DecodeError, EncodeError
from drives.frame import CanFrame
from drives.mit import TORQUE_BITS, MitCodec, MitDrive, MitError, MitRanges, MitReply, ValueRange

SETTINGS = settings(deadline=None, max_examples=60)
"""Examples take microseconds; a deadline would only make a loaded CI host flaky."""
F = FeedbackFlag


# -- strategies --------------------------------------------------------------------------------


@st.composite
def ranges_with_zero(draw: st.DrawFn, *, gains: bool = False) -> ValueRange:
    """A range containing 0 (every MIT command range must: the passive command is all zero)."""
    low = 0.0 if gains else -draw(st.floats(0.5, 200.0))
    return ValueRange(low, draw(st.floats(0.5, 600.0)))


@st.composite
def mit_codecs(draw: st.DrawFn) -> tuple[MitCodec, OutOfRange]:
    joints = draw(st.integers(1, 3))
    drives = []
    for joint in range(joints):
        position, velocity, torque = (draw(ranges_with_zero()) for _ in range(3))
        reply_torque = draw(st.one_of(st.just(torque), ranges_with_zero()))
        kp, kd = draw(ranges_with_zero(gains=True)), draw(ranges_with_zero(gains=True))
        ranges = MitRanges(position, velocity, kp, kd, torque, reply_torque)
        drives.append(MitDrive(joint + 1, ranges, draw(st.sampled_from((6, 7, 8)))))
    reply_id = draw(st.sampled_from((0, None, 0x7F0)))
    policy = draw(st.sampled_from(OutOfRange))
    return MitCodec(drives, reply_id=reply_id, out_of_range=policy), policy


@st.composite
def cia402_codecs(draw: st.DrawFn) -> tuple[Cia402Codec, OutOfRange]:
    joints = draw(st.integers(1, 3))
    nodes = draw(st.lists(st.integers(1, 127), min_size=joints, max_size=joints, unique=True))
    drives = [
        Cia402Drive(
            node,
            Cia402Scaling(
                rated_torque_nm=draw(st.floats(0.05, 20.0)),
                counts_per_rev=draw(st.integers(16, 1 << 20)),
                gear_ratio=draw(st.floats(1.0, 160.0)),
                velocity_counts_per_rev=draw(st.one_of(st.none(), st.just(60.0))),
                max_torque_permille=draw(st.integers(1, 0x7FFF)),
            ),
        )
        for node in nodes
    ]
    policy = draw(st.sampled_from(OutOfRange))
    return Cia402Codec(drives, out_of_range=policy, send_sync=draw(st.booleans())), policy


def codecs() -> st.SearchStrategy[tuple[DriveCodec, OutOfRange]]:
    """A codec of either protocol and the out-of-range policy it was built with."""
    return st.one_of(mit_codecs(), cia402_codecs())


def command_torque_range(codec: DriveCodec, joint: int) -> tuple[float, float, float]:
    """(min, max, one step) of a joint's commanded torque, N·m."""
    if isinstance(codec, MitCodec):
        r = codec.drives[joint].ranges.command_torque_nm
        return r.minimum, r.maximum, r.resolution(TORQUE_BITS)
    assert isinstance(codec, Cia402Codec)
    scaling = codec.drives[joint].scaling
    step = scaling.torque_resolution_nm
    limit = scaling.max_torque_permille * step
    return -limit, limit, step


# -- commands: encode_torques → decode_command -------------------------------------------------


@SETTINGS
@given(st.data(), codecs())
def test_torques_round_trip_within_one_step(
    data: st.DataObject, built: tuple[DriveCodec, OutOfRange]
) -> None:
    codec, _ = built
    torques = []
    for joint in range(len(codec.drive_ids)):
        low, high, _ = command_torque_range(codec, joint)
        torques.append(data.draw(st.floats(low, high)))
    batch = codec.encode_torques(torques)
    assert batch.clamped == frozenset()
    commands = [codec.decode_command(frame) for frame in batch.frames]
    decoded = [c for c in commands if c is not None]  # SYNC decodes to None
    assert [c.joint for c in decoded] == list(range(len(torques)))
    for command, torque in zip(decoded, torques, strict=True):
        step = command_torque_range(codec, command.joint)[2]
        assert abs(command.torque_nm - torque) <= step * (1 + 1e-9)


@SETTINGS
@given(st.data(), codecs())
def test_out_of_range_torques_are_clamped_and_reported_or_raise(
    data: st.DataObject, built: tuple[DriveCodec, OutOfRange]
) -> None:
    codec, policy = built
    joints = len(codec.drive_ids)
    out = data.draw(st.integers(0, joints - 1))
    low, high, step = command_torque_range(codec, out)
    bound = data.draw(st.sampled_from((low, high)))
    # at least one step beyond the limit: within half a step of it is rounding, not a clamp
    # (it matters where the range is a single step, max_torque_permille = 1)
    beyond = bound * data.draw(st.floats(1.5, 1e6)) + math.copysign(step, bound)
    torques = [0.0] * joints
    torques[out] = beyond
    if policy is OutOfRange.RAISE:
        with pytest.raises(EncodeError) as info:
            codec.encode_torques(torques)
        assert info.value.field == "torque_nm"
        assert info.value.value == beyond
        return
    batch = codec.encode_torques(torques)
    assert batch.clamped == frozenset({(out, "torque_nm")})
    command = codec.decode_command(batch.frames[out])
    assert command is not None
    assert abs(command.torque_nm - bound) <= step


@SETTINGS
@given(codecs(), st.sampled_from((math.nan, math.inf, -math.inf)), st.data())
def test_non_finite_torques_raise_naming_the_field(
    built: tuple[DriveCodec, OutOfRange], bad: float, data: st.DataObject
) -> None:
    codec, _ = built
    torques = [0.0] * len(codec.drive_ids)
    torques[data.draw(st.integers(0, len(torques) - 1))] = bad
    with pytest.raises(EncodeError) as info:
        codec.encode_torques(torques)
    assert info.value.field == "torque_nm"


@SETTINGS
@given(codecs())
def test_wrong_number_of_torques_raises(built: tuple[DriveCodec, OutOfRange]) -> None:
    codec, _ = built
    with pytest.raises(EncodeError) as info:
        codec.encode_torques([0.0] * (len(codec.drive_ids) + 1))
    assert info.value.field == "torques_nm"


@SETTINGS
@given(st.data(), codecs())
def test_malformed_command_frames_raise_naming_the_field(
    data: st.DataObject, built: tuple[DriveCodec, OutOfRange]
) -> None:
    codec, _ = built
    good = codec.encode_torques([0.0] * len(codec.drive_ids)).frames[0]
    cut = data.draw(st.integers(0, len(good.data) - 1))
    unused = next(n for n in range(1, 128) if n not in codec.drive_ids)
    stranger = good.arbitration_id - codec.drive_ids[0] + unused  # the same object, another node
    mit = isinstance(codec, MitCodec)
    cases = [
        (CanFrame(good.arbitration_id, good.data[:cut]), "length"),
        (
            CanFrame(good.arbitration_id, good.data, is_extended_id=True),
            "is_extended_id" if mit else "arbitration_id",
        ),
        (CanFrame(stranger, good.data), "arbitration_id" if mit else "node_id"),
    ]
    for frame, field in cases:
        with pytest.raises(DecodeError) as info:
            codec.decode_command(frame)
        assert info.value.field == field


# -- feedback: encode_feedback → collect_feedback ----------------------------------------------


def feedback_steps(codec: DriveCodec, joint: int) -> tuple[float, float, float]:
    """One quantisation step of position, velocity and torque feedback."""
    if isinstance(codec, MitCodec):
        r = codec.drives[joint].ranges
        return (
            r.position_rad.resolution(16),
            r.velocity_rad_s.resolution(12),
            r.reply_torque_nm.resolution(12),
        )
    assert isinstance(codec, Cia402Codec)
    s = codec.drives[joint].scaling
    return s.position_resolution_rad, s.velocity_resolution_rad_s, s.torque_resolution_nm


@st.composite
def feedback_for(draw: st.DrawFn, codec: DriveCodec, joint: int) -> JointFeedback:
    """Feedback within what ``joint``'s frames can carry."""
    if isinstance(codec, MitCodec):
        r = codec.drives[joint].ranges
        error = draw(st.sampled_from(MitError)) if codec.drives[joint].reply_bytes == 8 else 0
        return JointFeedback(
            position_rad=draw(st.floats(r.position_rad.minimum, r.position_rad.maximum)),
            velocity_rad_s=draw(st.floats(r.velocity_rad_s.minimum, r.velocity_rad_s.maximum)),
            torque_nm=draw(st.floats(r.reply_torque_nm.minimum, r.reply_torque_nm.maximum)),
            flags=F.FAULT if error else F(0),
            fault_code=int(error),
            temperature_c=float(draw(st.integers(0, 255))),
        )
    s = codec.drives[joint].scaling  # type: ignore[attr-defined]
    return JointFeedback(
        position_rad=draw(st.floats(-1e6, 1e6)) * s.position_resolution_rad,
        velocity_rad_s=draw(st.floats(-1e6, 1e6)) * s.velocity_resolution_rad_s,
        torque_nm=draw(st.floats(-3e4, 3e4)) * s.torque_resolution_nm,
        flags=draw(st.sampled_from((F(0), F.NOT_ENABLED, F.FAULT | F.NOT_ENABLED)))
        | draw(st.sampled_from((F(0), F.WARNING))),
    )


@SETTINGS
@given(st.data(), codecs())
def test_feedback_round_trips_within_one_step(
    data: st.DataObject, built: tuple[DriveCodec, OutOfRange]
) -> None:
    codec, _ = built
    joints = range(len(codec.drive_ids))
    sent = [data.draw(feedback_for(codec, joint)) for joint in joints]
    frames: list[CanFrame] = []
    for joint in joints:
        batch = codec.encode_feedback(joint, sent[joint])
        assert batch.clamped == frozenset()
        frames.extend(batch.frames)
    frames = data.draw(st.permutations(frames))  # arrival order across joints is free
    received = collect_feedback(codec, frames, [JointFeedback()] * len(sent))
    assert received.errors == ()
    for joint, (got, want) in enumerate(zip(received.joints, sent, strict=True)):
        position_step, velocity_step, torque_step = feedback_steps(codec, joint)
        assert abs(got.position_rad - want.position_rad) <= position_step * (1 + 1e-9)
        assert abs(got.velocity_rad_s - want.velocity_rad_s) <= velocity_step * (1 + 1e-9)
        assert abs(got.torque_nm - want.torque_nm) <= torque_step * (1 + 1e-9)
        assert got.fresh
        assert type(got.flags) is FeedbackFlag
        if isinstance(codec, MitCodec) and codec.drives[joint].reply_bytes < 8:
            assert (got.flags, got.fault_code) == (F(0), 0)  # short replies report no fault
        else:
            assert (got.flags, got.fault_code) == (want.flags, want.fault_code)
        if isinstance(codec, MitCodec) and codec.drives[joint].reply_bytes >= 7:
            assert got.temperature_c == want.temperature_c


@SETTINGS
@given(st.data(), codecs(), st.sampled_from((math.nan, math.inf, -math.inf)))
def test_non_finite_feedback_raises_naming_the_field(
    data: st.DataObject, built: tuple[DriveCodec, OutOfRange], bad: float
) -> None:
    codec, _ = built
    field = data.draw(st.sampled_from(("position_rad", "velocity_rad_s", "torque_nm")))
    feedback = data.draw(feedback_for(codec, 0))
    replacement: dict[str, Any] = {field: bad}
    broken = dataclasses.replace(feedback, **replacement)
    with pytest.raises(EncodeError) as info:
        codec.encode_feedback(0, broken)
    assert info.value.field == field


@SETTINGS
@given(st.data(), codecs())
def test_malformed_feedback_frames_raise_naming_the_field(
    data: st.DataObject, built: tuple[DriveCodec, OutOfRange]
) -> None:
    codec, _ = built
    good = codec.encode_feedback(0, data.draw(feedback_for(codec, 0))).frames[-1]
    extra = data.draw(st.integers(1, 8 - len(good.data))) if len(good.data) < 8 else 0
    shorter = CanFrame(
        good.arbitration_id, good.data[: data.draw(st.integers(1, len(good.data) - 1))]
    )
    cases = [(shorter, "length"), (CanFrame(0x7E5, good.data), "arbitration_id")]
    if extra:
        cases.append((CanFrame(good.arbitration_id, good.data + bytes(extra)), "length"))
    if isinstance(codec, MitCodec):
        unknown = CanFrame(good.arbitration_id, bytes((0xFE,)) + good.data[1:])
        cases.append((unknown, "driver_id" if codec.reply_id is not None else "arbitration_id"))
    for frame, field in cases:
        with pytest.raises(DecodeError) as info:
            codec.decode_feedback(frame)
        assert info.value.field == field
        start = [JointFeedback()] * len(codec.drive_ids)
        batch = collect_feedback(codec, [frame, good], start)
        assert [e.field for e in batch.errors] == [field]  # counted, the good frame still used
        assert batch.joints == collect_feedback(codec, [good], start).joints


# -- the fold ----------------------------------------------------------------------------------


@st.composite
def parts(draw: st.DrawFn) -> FeedbackPart:
    maybe = st.one_of(st.none(), st.floats(-10.0, 10.0))
    return FeedbackPart(
        joint=0,
        position_rad=draw(maybe),
        velocity_rad_s=draw(maybe),
        torque_nm=draw(maybe),
        temperature_c=draw(maybe),
        fault_code=draw(st.one_of(st.none(), st.integers(0, 0xFFFF))),
        flags=F(draw(st.integers(0, 31))),
        flags_known=F(draw(st.integers(0, 31))),
    )


@SETTINGS
@given(
    st.builds(
        JointFeedback,
        st.floats(-1.0, 1.0),
        st.floats(-1.0, 1.0),
        st.floats(-1.0, 1.0),
        st.integers(0, 31).map(F),
        st.integers(0, 9),
        st.one_of(st.none(), st.floats(0.0, 90.0)),
        st.booleans(),
    ),
    st.lists(parts(), max_size=5),
)
def test_merge_takes_the_last_value_of_each_field(
    previous: JointFeedback, folded: list[FeedbackPart]
) -> None:
    merged = merge_feedback(previous, folded)

    def last(name: str, default: object) -> object:
        values = [getattr(p, name) for p in folded if getattr(p, name) is not None]
        return values[-1] if values else default

    assert merged.position_rad == last("position_rad", previous.position_rad)
    assert merged.velocity_rad_s == last("velocity_rad_s", previous.velocity_rad_s)
    assert merged.torque_nm == last("torque_nm", previous.torque_nm)
    assert merged.temperature_c == last("temperature_c", previous.temperature_c)
    assert merged.fault_code == last("fault_code", previous.fault_code)
    for bit in F:
        reports = [p for p in folded if p.flags_known & bit]
        expected = bool(reports[-1].flags & bit) if reports else bool(previous.flags & bit)
        assert bool(merged.flags & bit) == expected
    assert type(merged.flags) is FeedbackFlag
    motion = ("position_rad", "velocity_rad_s", "torque_nm")
    assert merged.fresh == all(last(name, None) is not None for name in motion)


def test_mit_torque_only_command_that_is_a_special_frame_raises() -> None:
    """Ranges ending at 0: the zero fields are all ones, so a torque near its top is a special."""
    top = ValueRange(-1.0, 0.0)
    gains_at_top = MitRanges(top, top, top, top, ValueRange(-18.0, 18.0), top)
    codec = MitCodec([MitDrive(1, gains_at_top)])
    special_torque = 0xFFD * 36 / 4095 - 18  # EXIT_MOTOR_MODE's low byte
    with pytest.raises(EncodeError) as info:
        codec.encode_torques([special_torque])
    assert info.value.field == "command"
    assert codec.encode_torques([special_torque - 0.1]).clamped == frozenset()


def test_collected_flags_are_canonical_members() -> None:
    r = MitRanges(*(ValueRange(-20.0, 20.0) for _ in range(6)))
    codec = MitCodec([MitDrive(1, r)])
    frame = codec.encode_reply(MitReply(1, 0.0, 0.0, 1.0, 20.0, MitError.ENCODER)).frame
    batch = collect_feedback(codec, [frame], [JointFeedback(flags=F.WARNING)])
    assert batch.joints[0].flags is F.FAULT | F.WARNING
