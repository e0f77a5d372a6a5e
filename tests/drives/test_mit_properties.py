"""MIT property tests: round trips within half a quantisation step, exact byte round trips."""

from __future__ import annotations

import pytest
from hypothesis import assume, given, settings
from hypothesis import strategies as st

from drives.codec import OutOfRange
from drives.errors import EncodeError
from drives.frame import CanFrame
from drives.mit import (
    KD_BITS,
    KP_BITS,
    POSITION_BITS,
    TORQUE_BITS,
    VELOCITY_BITS,
    MitCodec,
    MitCommand,
    MitDrive,
    MitError,
    MitRanges,
    MitReply,
    ValueRange,
    _Field,
    recognise_special,
)

NO_DEADLINE = settings(deadline=None)
"""Examples take microseconds; a deadline would only make a loaded CI host flaky."""

AK80_9 = MitRanges(
    position_rad=ValueRange(-12.5, 12.5),
    velocity_rad_s=ValueRange(-50.0, 50.0),
    kp_nm_per_rad=ValueRange(0.0, 500.0),
    kd_nm_s_per_rad=ValueRange(0.0, 5.0),
    command_torque_nm=ValueRange(-18.0, 18.0),
    reply_torque_nm=ValueRange(-20.0, 20.0),
)
CODEC = MitCodec([MitDrive(1, AK80_9, 8)])
SHORT_CODEC = MitCodec([MitDrive(1, AK80_9, 6)])
EPS = 1e-9


def within(value_range: ValueRange) -> st.SearchStrategy[float]:
    return st.floats(value_range.minimum, value_range.maximum, allow_nan=False)


def half_lsb(value_range: ValueRange, bits: int) -> float:
    return value_range.resolution(bits) / 2 + EPS


@NO_DEADLINE
@given(
    within(AK80_9.position_rad),
    within(AK80_9.velocity_rad_s),
    within(AK80_9.kp_nm_per_rad),
    within(AK80_9.kd_nm_s_per_rad),
    within(AK80_9.command_torque_nm),
)
def test_command_round_trip_within_half_lsb(
    position: float, velocity: float, kp: float, kd: float, torque: float
) -> None:
    command = MitCommand(position, velocity, kp, kd, torque)
    try:
        encoded = CODEC.encode_command(0, command)
    except EncodeError as exc:  # all fields at their maximum would be a special frame
        assert exc.field == "command"
        assume(False)
    assert encoded.clamped == frozenset()
    decoded = CODEC.decode_request(encoded.frame).payload
    assert isinstance(decoded, MitCommand)
    r = AK80_9
    assert abs(decoded.position_rad - position) <= half_lsb(r.position_rad, POSITION_BITS)
    assert abs(decoded.velocity_rad_s - velocity) <= half_lsb(r.velocity_rad_s, VELOCITY_BITS)
    assert abs(decoded.kp_nm_per_rad - kp) <= half_lsb(r.kp_nm_per_rad, KP_BITS)
    assert abs(decoded.kd_nm_s_per_rad - kd) <= half_lsb(r.kd_nm_s_per_rad, KD_BITS)
    assert abs(decoded.torque_nm - torque) <= half_lsb(r.command_torque_nm, TORQUE_BITS)


@NO_DEADLINE
@given(
    within(AK80_9.position_rad),
    within(AK80_9.velocity_rad_s),
    within(AK80_9.reply_torque_nm),
    st.integers(0, 255),
    st.sampled_from(MitError),
)
def test_reply_round_trip_within_half_lsb(
    position: float, velocity: float, torque: float, temperature: int, error: MitError
) -> None:
    encoded = CODEC.encode_reply(MitReply(1, position, velocity, torque, temperature, error))
    assert encoded.clamped == frozenset()
    reply = CODEC.decode_reply(encoded.frame)
    r = AK80_9
    assert abs(reply.position_rad - position) <= half_lsb(r.position_rad, POSITION_BITS)
    assert abs(reply.velocity_rad_s - velocity) <= half_lsb(r.velocity_rad_s, VELOCITY_BITS)
    assert abs(reply.torque_nm - torque) <= half_lsb(r.reply_torque_nm, TORQUE_BITS)
    assert (reply.temperature_c, reply.error) == (temperature, error)


@NO_DEADLINE
@given(st.binary(min_size=8, max_size=8))
def test_command_bytes_round_trip_exactly(data: bytes) -> None:
    frame = CanFrame(1, data)
    payload = CODEC.decode_request(frame).payload
    if recognise_special(data) is not None:
        assert payload is recognise_special(data)
        return
    assert isinstance(payload, MitCommand)
    assert CODEC.encode_command(0, payload).frame == frame


@NO_DEADLINE
@given(st.binary(min_size=6, max_size=6), st.integers(0, 255), st.sampled_from(MitError))
def test_reply_bytes_round_trip_exactly(body: bytes, temperature: int, error: MitError) -> None:
    data = bytes((1,)) + body[1:] + bytes((temperature, error))
    frame = CanFrame(0, data)
    assert CODEC.encode_reply(CODEC.decode_reply(frame)).frame == frame
    short = CanFrame(0, data[:6])
    assert SHORT_CODEC.encode_reply(SHORT_CODEC.decode_reply(short)).frame == short


@pytest.mark.parametrize(
    ("value_range", "bits"),
    [
        (AK80_9.position_rad, POSITION_BITS),
        (AK80_9.velocity_rad_s, VELOCITY_BITS),
        (AK80_9.kp_nm_per_rad, KP_BITS),
        (AK80_9.kd_nm_s_per_rad, KD_BITS),
        (AK80_9.command_torque_nm, TORQUE_BITS),
        (ValueRange(-95.5, 95.5), POSITION_BITS),
        (ValueRange(-144.0, 144.0), TORQUE_BITS),
    ],
)
def test_every_raw_value_round_trips(value_range: ValueRange, bits: int) -> None:
    """Exhaustive: encode(decode(u)) == u for every u of the field."""
    field = _Field(value_range, bits, "x")
    clamped: list[str] = []
    for raw in range(1 << bits):
        assert field.encode(field.decode(raw), OutOfRange.RAISE, clamped) == raw
    assert clamped == []


@NO_DEADLINE
@given(st.floats(allow_nan=False, allow_infinity=False), st.sampled_from([12, 16]))
def test_quantiser_clamps_exactly_when_out_of_range(value: float, bits: int) -> None:
    value_range = AK80_9.velocity_rad_s
    clamped: list[str] = []
    raw = _Field(value_range, bits, "x").encode(value, OutOfRange.CLAMP, clamped)
    assert 0 <= raw <= (1 << bits) - 1
    assert bool(clamped) == (not value_range.minimum <= value <= value_range.maximum)
    if value < value_range.minimum:
        assert raw == 0
    if value > value_range.maximum:
        assert raw == (1 << bits) - 1
