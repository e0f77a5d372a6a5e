"""MIT protocol: golden byte vectors, worked out by hand from the wire layout, and malformed input.

Layout (see drives.mit): command ``p[15:8] p[7:0] v[11:4] v[3:0]|kp[11:8] kp[7:0]
kd[11:4] kd[3:0]|t[11:8] t[7:0]``; reply ``id p[15:8] p[7:0] v[11:4] v[3:0]|t[11:8] t[7:0]
[temperature] [error]``. Scaling ``u = round((x − min)·(2^bits − 1)/(max − min))``.

AK80-9 ranges: P ±12.5 rad (16 bit: 65535/25 LSB⁻¹), V ±50 rad/s (12 bit: 4095/100), Kp 0–500,
Kd 0–5, T ±18 N·m (4095/36).
"""

from __future__ import annotations

import math
from typing import Any

import pytest

from drives.codec import FeedbackFlag, JointFeedback, OutOfRange
from drives.errors import DecodeError, DriveConfigError, EncodeError
from drives.frame import CanFrame
from drives.mit import (
    MitCodec,
    MitCommand,
    MitDrive,
    MitError,
    MitRanges,
    MitReply,
    MitSpecial,
    ValueRange,
    recognise_special,
    safe_stop_command,
)


def ranges(
    torque: float = 18.0, velocity: float = 50.0, reply_torque: float | None = None
) -> MitRanges:
    reply = torque if reply_torque is None else reply_torque
    return MitRanges(
        position_rad=ValueRange(-12.5, 12.5),
        velocity_rad_s=ValueRange(-velocity, velocity),
        kp_nm_per_rad=ValueRange(0.0, 500.0),
        kd_nm_s_per_rad=ValueRange(0.0, 5.0),
        command_torque_nm=ValueRange(-torque, torque),
        reply_torque_nm=ValueRange(-reply, reply),
    )


AK80_9 = ranges()
AK70_10 = ranges(torque=25.0)
STIFF = MitRanges(
    AK80_9.position_rad,
    AK80_9.velocity_rad_s,
    ValueRange(1.0, 500.0),
    AK80_9.kd_nm_s_per_rad,
    AK80_9.command_torque_nm,
    AK80_9.reply_torque_nm,
)


def codec(reply_bytes: int = 8, **kwargs: object) -> MitCodec:
    """Joint 0: driver 1 (AK80-9); joint 1: driver 2 (AK70-10)."""
    drives = [MitDrive(1, AK80_9, reply_bytes), MitDrive(2, AK70_10, reply_bytes)]
    return MitCodec(drives, **kwargs)  # type: ignore[arg-type]


def hexbytes(text: str) -> bytes:
    return bytes.fromhex(text)


# (joint, command, bytes) — derivations per row.
COMMAND_VECTORS = [
    # All zero on AK80-9: p = round(12.5·65535/25) = round(32767.5) = 32768 = 0x8000 (the tie
    # goes to even; truncating firmware would send 0x7FFF); v = round(50·4095/100) =
    # round(2047.5) = 2048 = 0x800; kp = kd = 0; t = round(18·4095/36) = 2048 = 0x800.
    # b2 = v>>4 = 0x80; b3 = (v&0xF)<<4 | kp>>8 = 0x00; b6 = (kd&0xF)<<4 | t>>8 = 0x08.
    (0, MitCommand(), "80 00 80 00 00 00 08 00"),
    # Every field at its maximum: all ones.
    (0, MitCommand(12.5, 50.0, 500.0, 5.0, 18.0), "FF FF FF FF FF FF FF FF"),
    # Every field at its minimum: all zeros.
    (0, MitCommand(-12.5, -50.0, 0.0, 0.0, -18.0), "00 00 00 00 00 00 00 00"),
    # p = 1 rad: 13.5·65535/25 = 35388.9 → 35389 = 0x8A3D; v = −2 rad/s: 48·4095/100 =
    # 1965.6 → 1966 = 0x7AE; kp = 20: 20·4095/500 = 163.8 → 164 = 0x0A4; kd = 1: 4095/5 = 819
    # = 0x333; t = 3 N·m: 21·4095/36 = 2388.75 → 2389 = 0x955.
    # b2 = 0x7A; b3 = 0xE0 | 0x0 = 0xE0; b4 = 0xA4; b5 = 0x33; b6 = 0x30 | 0x9 = 0x39; b7 = 0x55.
    (0, MitCommand(1.0, -2.0, 20.0, 1.0, 3.0), "8A 3D 7A E0 A4 33 39 55"),
    # Torque mode, −5 N·m: t = 13·4095/36 = 1478.75 → 1479 = 0x5C7; rest as the zero row.
    (0, MitCommand(torque_nm=-5.0), "80 00 80 00 00 00 05 C7"),
    # AK70-10 (±25 N·m), 10 N·m: 35·4095/50 = 2866.5, an exact tie → round() gives the even
    # 2866 = 0xB32 (round-half-even, documented in drives.mit).
    (1, MitCommand(torque_nm=10.0), "80 00 80 00 00 00 0B 32"),
    # Safe stop with Kd = 2.5: kd = round(2.5·4095/5) = round(2047.5) = 2048 = 0x800;
    # b5 = 0x80, b6 = 0x00 | t>>8 = 0x08.
    (0, safe_stop_command(2.5), "80 00 80 00 00 80 08 00"),
]


@pytest.mark.parametrize(("joint", "command", "expected"), COMMAND_VECTORS)
def test_encode_command_golden(joint: int, command: MitCommand, expected: str) -> None:
    encoded = codec().encode_command(joint, command)
    assert encoded.frame == CanFrame(joint + 1, hexbytes(expected))
    assert encoded.clamped == frozenset()


@pytest.mark.parametrize(("joint", "command", "expected"), COMMAND_VECTORS)
def test_decode_request_golden(joint: int, command: MitCommand, expected: str) -> None:
    request = codec().decode_request(CanFrame(joint + 1, hexbytes(expected)))
    assert request.joint == joint
    assert isinstance(request.payload, MitCommand)
    # Within half an LSB of what was encoded (P 0.19 mrad, V 12.2 mrad/s, T 4.4 mN·m at ±18).
    rng = AK80_9 if joint == 0 else AK70_10
    assert request.payload.position_rad == pytest.approx(command.position_rad, abs=25 / 65535)
    assert request.payload.velocity_rad_s == pytest.approx(command.velocity_rad_s, abs=100 / 4095)
    assert request.payload.torque_nm == pytest.approx(
        command.torque_nm, abs=rng.command_torque_nm.span / 4095
    )


def test_zero_decodes_half_an_lsb_high() -> None:
    """The half-LSB pitfall: 0x8000 decodes to +½ LSB, not 0."""
    command = codec().decode_request(CanFrame(1, hexbytes("80 00 80 00 00 00 08 00"))).payload
    assert isinstance(command, MitCommand)
    assert command.position_rad == pytest.approx(32768 * 25 / 65535 - 12.5)
    assert command.position_rad == pytest.approx(0.5 * 25 / 65535)
    assert command.torque_nm == pytest.approx(2048 * 36 / 4095 - 18)  # +4.4 mN·m


SPECIAL_VECTORS = [
    (MitSpecial.ENTER_MOTOR_MODE, "FF FF FF FF FF FF FF FC"),
    (MitSpecial.EXIT_MOTOR_MODE, "FF FF FF FF FF FF FF FD"),
    (MitSpecial.SET_ZERO, "FF FF FF FF FF FF FF FE"),
]


@pytest.mark.parametrize(("special", "expected"), SPECIAL_VECTORS)
def test_special_frames(special: MitSpecial, expected: str) -> None:
    assert codec().encode_special(1, special) == CanFrame(2, hexbytes(expected))
    assert recognise_special(hexbytes(expected)) is special
    request = codec().decode_request(CanFrame(1, hexbytes(expected)))
    assert request.joint == 0
    assert request.payload is special
    assert codec().decode_command(CanFrame(1, hexbytes(expected))) is None


@pytest.mark.parametrize(
    "data", ["FF FF FF FF FF FF FF FF", "FF FF FF FF FF FF FF FB", "FF FF FF FF FF FF FC", ""]
)
def test_not_special(data: str) -> None:
    assert recognise_special(hexbytes(data)) is None


@pytest.mark.parametrize("torque_raw", [0xFFC, 0xFFD, 0xFFE])
def test_command_colliding_with_special_frame_raises(torque_raw: int) -> None:
    torque = torque_raw * 36 / 4095 - 18
    with pytest.raises(EncodeError) as info:
        codec().encode_command(0, MitCommand(12.5, 50.0, 500.0, 5.0, torque))
    assert info.value.field == "command"


# (reply_bytes, bytes, (driver, position, velocity, torque, temperature, error)).
# 0x8000 → p = 32768·25/65535 − 12.5; 0x800 → v = 2048·100/4095 − 50, t = 2048·36/4095 − 18.
P0 = 32768 * 25 / 65535 - 12.5
V0 = 2048 * 100 / 4095 - 50
T0 = 2048 * 36 / 4095 - 18
REPLY_VECTORS = [
    (6, "01 80 00 80 08 00", (1, P0, V0, T0, None, None)),
    # byte 6: 0x1E = 30 °C.
    (7, "01 80 00 80 08 00 1E", (1, P0, V0, T0, 30.0, None)),
    (8, "01 80 00 80 08 00 1E 00", (1, P0, V0, T0, 30.0, MitError.NONE)),
    # Driver 1, p = 0xFFFF → +12.5; v = 0x000 → −50; t = 0xFFF → +18; 0x50 = 80 °C; error 1.
    (8, "01 FF FF 00 0F FF 50 01", (1, 12.5, -50.0, 18.0, 80.0, MitError.OVER_TEMPERATURE)),
    # Driver 2 (AK70-10, ±25 N·m): p = 0x8A3D = 35389 → 35389·25/65535 − 12.5;
    # v = 0x7AE = 1966 → 1966·100/4095 − 50; t = 0x32C = 812 → 812·50/4095 − 25; error 6.
    (
        8,
        "02 8A 3D 7A E3 2C 28 06",
        (
            2,
            35389 * 25 / 65535 - 12.5,
            1966 * 100 / 4095 - 50,
            812 * 50 / 4095 - 25,
            40.0,
            MitError.PHASE_UNBALANCE,
        ),
    ),
]


@pytest.mark.parametrize(("reply_bytes", "data", "values"), REPLY_VECTORS)
def test_decode_reply_golden(
    reply_bytes: int, data: str, values: tuple[int, float, float, float, float | None, MitError]
) -> None:
    driver, position, velocity, torque, temperature, error = values
    reply = codec(reply_bytes).decode_reply(CanFrame(0, hexbytes(data)))
    assert reply.driver_id == driver
    assert reply.position_rad == pytest.approx(position, abs=1e-12)
    assert reply.velocity_rad_s == pytest.approx(velocity, abs=1e-12)
    assert reply.torque_nm == pytest.approx(torque, abs=1e-12)
    assert reply.temperature_c == temperature
    assert reply.error is error


@pytest.mark.parametrize(("reply_bytes", "data", "values"), REPLY_VECTORS)
def test_encode_reply_golden(
    reply_bytes: int, data: str, values: tuple[int, float, float, float, float | None, MitError]
) -> None:
    driver, position, velocity, torque, temperature, error = values
    reply = MitReply(driver, position, velocity, torque, temperature, error)
    encoded = codec(reply_bytes).encode_reply(reply)
    assert encoded.frame == CanFrame(0, hexbytes(data))
    assert encoded.clamped == frozenset()


def test_reply_on_driver_id() -> None:
    """With reply_id=None the firmware replies on its own id; data[0] must agree."""
    mit = codec(6, reply_id=None)
    assert mit.feedback_ids == frozenset({1, 2})
    assert mit.decode_reply(CanFrame(2, hexbytes("02 80 00 80 08 00"))).driver_id == 2
    reply = MitReply(2, 0.0, 0.0, 0.0)
    assert mit.encode_reply(reply).frame.arbitration_id == 2
    with pytest.raises(DecodeError) as info:
        mit.decode_reply(CanFrame(1, hexbytes("02 80 00 80 08 00")))
    assert info.value.field == "arbitration_id"


def test_ids() -> None:
    mit = codec(reply_id=0x10)
    assert mit.protocol == "mit"
    assert mit.drive_ids == (1, 2)
    assert mit.command_ids == frozenset({1, 2})
    assert mit.feedback_ids == frozenset({0x10})
    assert mit.joint_of(2) == 1


# -- malformed input ------------------------------------------------------------------------

COMMAND_FIELDS = ["position_rad", "velocity_rad_s", "kp_nm_per_rad", "kd_nm_s_per_rad", "torque_nm"]


@pytest.mark.parametrize("field", COMMAND_FIELDS)
@pytest.mark.parametrize("bad", [math.nan, math.inf, -math.inf])
def test_command_non_finite_raises(field: str, bad: float) -> None:
    command = MitCommand(**{field: bad})
    for policy in OutOfRange:
        with pytest.raises(EncodeError) as info:
            codec(out_of_range=policy).encode_command(0, command)
        assert info.value.field == field
        assert field in str(info.value)


@pytest.mark.parametrize(
    ("field", "value", "expected"),
    [
        ("position_rad", 13.0, "FF FF 80 00 00 00 08 00"),
        ("velocity_rad_s", -51.0, "80 00 00 00 00 00 08 00"),
        ("kp_nm_per_rad", -1.0, "80 00 80 00 00 00 08 00"),
        ("kd_nm_s_per_rad", 6.0, "80 00 80 00 00 FF F8 00"),
        ("torque_nm", 30.0, "80 00 80 00 00 00 0F FF"),
    ],
)
def test_command_out_of_range_is_clamped_and_reported(
    field: str, value: float, expected: str
) -> None:
    encoded = codec().encode_command(0, MitCommand(**{field: value}))
    assert encoded.frame.data == hexbytes(expected)
    assert encoded.clamped == frozenset({field})
    with pytest.raises(EncodeError) as info:
        codec(out_of_range=OutOfRange.RAISE).encode_command(0, MitCommand(**{field: value}))
    assert info.value.field == field
    assert info.value.value == value


def test_several_clamps_are_all_reported() -> None:
    encoded = codec().encode_command(0, MitCommand(position_rad=-99.0, torque_nm=99.0))
    assert encoded.clamped == frozenset({"position_rad", "torque_nm"})


@pytest.mark.parametrize(
    ("frame", "field"),
    [
        (CanFrame(0, b""), "length"),
        (CanFrame(0, hexbytes("01 80 00 80 08 00")), "length"),  # 6 bytes, firmware sends 8
        (CanFrame(0, hexbytes("01 80 00 80 08 00 1E")), "length"),
        (CanFrame(0, hexbytes("03 80 00 80 08 00 1E 00")), "driver_id"),
        (CanFrame(0, hexbytes("00 80 00 80 08 00 1E 00")), "driver_id"),
        (CanFrame(5, hexbytes("01 80 00 80 08 00 1E 00")), "arbitration_id"),
        (CanFrame(0, hexbytes("01 80 00 80 08 00 1E 00"), is_extended_id=True), "is_extended_id"),
        (CanFrame(0, hexbytes("01 80 00 80 08 00 1E 07")), "error"),
        (CanFrame(0, hexbytes("01 80 00 80 08 00 1E FF")), "error"),
    ],
)
def test_decode_reply_malformed(frame: CanFrame, field: str) -> None:
    with pytest.raises(DecodeError) as info:
        codec(8).decode_reply(frame)
    assert info.value.field == field
    with pytest.raises(DecodeError):
        codec(8).decode_feedback(frame)


@pytest.mark.parametrize("length", [6, 7])
def test_decode_reply_too_long_for_firmware(length: int) -> None:
    with pytest.raises(DecodeError) as info:
        codec(length).decode_reply(CanFrame(0, hexbytes("01 80 00 80 08 00 1E 00")))
    assert info.value.field == "length"
    assert info.value.value == 8


@pytest.mark.parametrize(
    ("frame", "field"),
    [
        (CanFrame(3, bytes(8)), "arbitration_id"),
        (CanFrame(1, bytes(7)), "length"),
        (CanFrame(1, bytes(8), is_extended_id=True), "is_extended_id"),
    ],
)
def test_decode_request_malformed(frame: CanFrame, field: str) -> None:
    with pytest.raises(DecodeError) as info:
        codec().decode_request(frame)
    assert info.value.field == field


@pytest.mark.parametrize(
    ("reply_bytes", "reply", "field"),
    [
        (8, MitReply(9, 0.0, 0.0, 0.0, 20.0, MitError.NONE), "driver_id"),
        (8, MitReply(1, 0.0, 0.0, 0.0, None, MitError.NONE), "temperature_c"),
        (7, MitReply(1, 0.0, 0.0, 0.0, None), "temperature_c"),
        (8, MitReply(1, 0.0, 0.0, 0.0, 20.0, None), "error"),
        (6, MitReply(1, 0.0, 0.0, 0.0, None, MitError.ENCODER), "error"),
        (7, MitReply(1, 0.0, 0.0, 0.0, 20.0, MitError.ENCODER), "error"),
        (8, MitReply(1, math.nan, 0.0, 0.0, 20.0, MitError.NONE), "position_rad"),
        (8, MitReply(1, 0.0, 0.0, math.inf, 20.0, MitError.NONE), "torque_nm"),
        (8, MitReply(1, 0.0, 0.0, 0.0, math.nan, MitError.NONE), "temperature_c"),
        (8, MitReply(1, 0.0, 0.0, 0.0, 20.0, 9), "error"),  # type: ignore[arg-type]
    ],
)
def test_encode_reply_malformed(reply_bytes: int, reply: MitReply, field: str) -> None:
    with pytest.raises(EncodeError) as info:
        codec(reply_bytes).encode_reply(reply)
    assert info.value.field == field


def test_encode_reply_clamps_are_reported() -> None:
    reply = MitReply(1, 20.0, 0.0, -40.0, 300.0, MitError.NONE)
    encoded = codec().encode_reply(reply)
    assert encoded.clamped == frozenset({"position_rad", "torque_nm", "temperature_c"})
    assert encoded.frame.data == hexbytes("01 FF FF 80 00 00 FF 00")


def test_reply_torque_range_is_separate() -> None:
    """Katz firmware: the reply range includes a sense buffer (here ±20 vs command ±18)."""
    mit = MitCodec([MitDrive(1, ranges(torque=18.0, reply_torque=20.0), 6)])
    assert mit.decode_reply(CanFrame(0, hexbytes("01 80 00 80 0F FF"))).torque_nm == 20.0
    assert mit.encode_command(0, MitCommand(torque_nm=20.0)).clamped == frozenset({"torque_nm"})


def test_unknown_joint() -> None:
    for call in (
        lambda: codec().encode_command(2, MitCommand()),
        lambda: codec().encode_special(-1, MitSpecial.SET_ZERO),
        lambda: codec().encode_feedback(5, JointFeedback()),
    ):
        with pytest.raises(EncodeError) as info:
            call()
        assert info.value.field == "joint"


@pytest.mark.parametrize("bad", [-0.1, math.nan, math.inf])
def test_safe_stop_rejects_bad_damping(bad: float) -> None:
    with pytest.raises(EncodeError) as info:
        safe_stop_command(bad)
    assert info.value.field == "kd_nm_s_per_rad"


@pytest.mark.parametrize(
    ("drives", "kwargs", "field"),
    [
        ([], {}, "drives"),
        ([MitDrive(0, AK80_9)], {}, "drives[0].driver_id"),
        ([MitDrive("2", AK80_9)], {}, "drives[0].driver_id"),  # type: ignore[arg-type]
        ([MitDrive(256, AK80_9)], {}, "drives[0].driver_id"),
        ([MitDrive(1, AK80_9), MitDrive(1, AK80_9)], {}, "drives[1].driver_id"),
        ([MitDrive(1, AK80_9, 5)], {}, "drives[0].reply_bytes"),
        ([MitDrive(1, AK80_9)], {"reply_id": 1}, "reply_id"),
        ([MitDrive(1, AK80_9)], {"reply_id": 0x800}, "reply_id"),
        # The passive command (all zero, sent while disabled) must encode without a clamp.
        ([MitDrive(1, STIFF)], {}, "drives[0].ranges.kp_nm_per_rad"),
    ],
)
def test_codec_config_errors(drives: list[MitDrive], kwargs: dict[str, Any], field: str) -> None:
    with pytest.raises(DriveConfigError) as info:
        MitCodec(drives, **kwargs)
    assert info.value.field == field


@pytest.mark.parametrize(("low", "high"), [(1.0, 1.0), (2.0, 1.0), (math.nan, 1.0), (0, math.inf)])
def test_value_range_rejects(low: float, high: float) -> None:
    with pytest.raises(DriveConfigError):
        ValueRange(low, high)


# -- the common DriveCodec surface -----------------------------------------------------------


def test_encode_torques() -> None:
    batch = codec().encode_torques([-5.0, 10.0])
    assert batch.frames == (
        CanFrame(1, hexbytes("80 00 80 00 00 00 05 C7")),
        CanFrame(2, hexbytes("80 00 80 00 00 00 0B 32")),
    )
    assert batch.clamped == frozenset()
    assert codec().encode_torques([0.0, 99.0]).clamped == frozenset({(1, "torque_nm")})
    with pytest.raises(EncodeError) as info:
        codec().encode_torques([0.0])
    assert info.value.field == "torques_nm"


def test_decode_feedback_reports_fault_only_with_error_byte() -> None:
    part = codec(8).decode_feedback(CanFrame(0, hexbytes("02 FF FF 00 0F FF 50 02")))
    assert part.joint == 1
    assert part.fault_code == MitError.OVER_CURRENT
    assert part.flags == FeedbackFlag.FAULT
    assert part.flags_known == FeedbackFlag.FAULT
    assert part.temperature_c == 80.0
    healthy = codec(8).decode_feedback(CanFrame(0, hexbytes("01 80 00 80 08 00 1E 00")))
    assert (healthy.flags, healthy.flags_known, healthy.fault_code) == (
        FeedbackFlag(0),
        FeedbackFlag.FAULT,
        0,
    )
    short = codec(6).decode_feedback(CanFrame(0, hexbytes("01 80 00 80 08 00")))
    assert (short.flags_known, short.fault_code, short.temperature_c) == (
        FeedbackFlag(0),
        None,
        None,
    )


def test_encode_feedback_round_trip() -> None:
    feedback = JointFeedback(1.0, -2.0, 3.0, FeedbackFlag.FAULT, int(MitError.ENCODER), 41.0)
    batch = codec(8).encode_feedback(1, feedback)
    assert batch.clamped == frozenset()
    (frame,) = batch.frames
    part = codec(8).decode_feedback(frame)
    assert part.joint == 1
    assert part.fault_code == MitError.ENCODER
    assert part.flags == FeedbackFlag.FAULT
    assert part.position_rad == pytest.approx(1.0, abs=25 / 65535)
    assert part.temperature_c == 41.0
    clamped = codec(6).encode_feedback(0, JointFeedback(torque_nm=-50.0))
    assert clamped.clamped == frozenset({(0, "torque_nm")})


@pytest.mark.parametrize(
    ("reply_bytes", "feedback", "field"),
    [
        (8, JointFeedback(flags=FeedbackFlag.WARNING, temperature_c=20.0), "flags"),
        (8, JointFeedback(flags=FeedbackFlag.FAULT, temperature_c=20.0), "flags"),
        (8, JointFeedback(fault_code=1, temperature_c=20.0), "flags"),
        (
            8,
            JointFeedback(flags=FeedbackFlag.FAULT, fault_code=99, temperature_c=20.0),
            "fault_code",
        ),
        (6, JointFeedback(flags=FeedbackFlag.FAULT, fault_code=1), "error"),
        (8, JointFeedback(), "temperature_c"),
    ],
)
def test_encode_feedback_rejects_what_the_reply_cannot_carry(
    reply_bytes: int, feedback: JointFeedback, field: str
) -> None:
    with pytest.raises(EncodeError) as info:
        codec(reply_bytes).encode_feedback(0, feedback)
    assert info.value.field == field


def test_decode_command() -> None:
    frame = CanFrame(1, hexbytes("8A 3D 7A E0 A4 33 39 55"))
    command = codec().decode_command(frame)
    assert command is not None
    assert command.joint == 0
    assert command.kp_nm_per_rad == pytest.approx(164 * 500 / 4095)
    assert command.kd_nm_s_per_rad == pytest.approx(819 * 5 / 4095)
    request = codec().decode_request(frame).payload
    assert isinstance(request, MitCommand)
    fields = (request.position_rad, request.velocity_rad_s, request.torque_nm)
    assert (command.position_rad, command.velocity_rad_s, command.torque_nm) == fields


def test_error_codes_are_described_by_name() -> None:
    codec = MitCodec([MitDrive(1, AK80_9, 8)])
    assert codec.describe_fault(1) == "error 1 (over-temperature)"
    assert codec.describe_fault(6) == "error 6 (phase-unbalance)"
    assert codec.describe_fault(99) == "error 99 (unknown)"
