"""The common codec surface: folding frame parts into per-joint feedback."""

from __future__ import annotations

import math

import pytest

from drives.cia402 import Cia402Codec, Cia402Drive, Cia402Scaling
from drives.codec import (
    FeedbackFlag,
    FeedbackPart,
    JointFeedback,
    collect_feedback,
    merge_feedback,
)
from drives.errors import DecodeError
from drives.frame import CanFrame
from drives.mit import MitCodec, MitDrive, MitRanges, ValueRange

F = FeedbackFlag


def test_merge_updates_only_what_parts_carry() -> None:
    previous = JointFeedback(1.0, 2.0, 3.0, F.WARNING | F.EMERGENCY, 0x8130, 30.0, fresh=True)
    merged = merge_feedback(previous, [FeedbackPart(0, torque_nm=4.0)])
    assert (merged.position_rad, merged.velocity_rad_s, merged.torque_nm) == (1.0, 2.0, 4.0)
    assert merged.flags == F.WARNING | F.EMERGENCY
    assert merged.fault_code == 0x8130
    assert merged.temperature_c == 30.0
    assert not merged.fresh


def test_merge_replaces_only_known_flags() -> None:
    previous = JointFeedback(flags=F.WARNING | F.EMERGENCY)
    part = FeedbackPart(0, flags=F.FAULT, flags_known=F.FAULT | F.WARNING | F.NOT_ENABLED)
    assert merge_feedback(previous, [part]).flags == F.FAULT | F.EMERGENCY
    cleared = FeedbackPart(0, fault_code=0, flags_known=F.EMERGENCY)
    merged = merge_feedback(previous, [cleared])
    assert merged.flags == F.WARNING
    assert merged.fault_code == 0


def test_merge_is_fresh_when_all_motion_fields_arrive() -> None:
    parts = [
        FeedbackPart(0, torque_nm=1.0),
        FeedbackPart(0, position_rad=2.0, velocity_rad_s=3.0),
        FeedbackPart(0, position_rad=5.0),  # later parts win
    ]
    merged = merge_feedback(JointFeedback(), parts)
    assert merged.fresh
    assert (merged.position_rad, merged.velocity_rad_s, merged.torque_nm) == (5.0, 3.0, 1.0)
    assert not merge_feedback(merged, []).fresh


def cia402_codec() -> Cia402Codec:
    scaling = Cia402Scaling(rated_torque_nm=1.0, counts_per_rev=4096)
    return Cia402Codec([Cia402Drive(1, scaling), Cia402Drive(2, scaling)])


def test_collect_cia402_tick() -> None:
    codec = cia402_codec()
    frames = [
        CanFrame(0x181, bytes.fromhex("37 02 64 00")),  # joint 0: enabled, 100 ‰ = 0.1 N·m
        CanFrame(0x281, bytes.fromhex("00 04 00 00 00 08 00 00")),  # 1024 counts, 2048/s
        CanFrame(0x182, bytes.fromhex("37 02")),  # malformed: counted, not fatal
        CanFrame(0x182, bytes.fromhex("08 02 00 00")),  # joint 1: fault
        CanFrame(0x082, bytes.fromhex("10 23 03 00 00 00 00 00")),  # joint 1: EMCY 0x2310
        CanFrame(0x7E5, b"\x00"),  # not ours
    ]
    batch = collect_feedback(codec, frames, [JointFeedback(), JointFeedback()])
    first, second = batch.joints
    assert first.fresh
    assert first.flags == F(0)
    assert first.torque_nm == pytest.approx(0.1)
    assert first.position_rad == pytest.approx(math.pi / 2)
    assert first.velocity_rad_s == pytest.approx(math.pi)
    assert not second.fresh
    assert second.flags == F.FAULT | F.NOT_ENABLED | F.EMERGENCY
    assert second.fault_code == 0x2310
    assert [(e.field, e.value) for e in batch.errors] == [("length", 2), ("arbitration_id", 0x7E5)]


def test_collect_mit_tick() -> None:
    ranges = MitRanges(*(ValueRange(-1.0, 1.0) for _ in range(6)))
    codec = MitCodec([MitDrive(1, ranges, 6), MitDrive(2, ranges, 6)])
    frames = [CanFrame(0, bytes.fromhex("02 FF FF FF FF FF")), CanFrame(0, bytes(6))]
    batch = collect_feedback(codec, frames, [JointFeedback(), JointFeedback()])
    assert not batch.joints[0].fresh
    assert batch.joints[1].fresh
    assert batch.joints[1].position_rad == 1.0
    assert [e.field for e in batch.errors] == ["driver_id"]


def test_collect_needs_one_previous_per_joint() -> None:
    with pytest.raises(DecodeError) as info:
        collect_feedback(cia402_codec(), [], [JointFeedback()])
    assert info.value.field == "previous"
