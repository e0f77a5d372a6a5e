"""CiA 402 CST PDOs: golden frames, scaling, the codec both ways, malformed input, properties."""

from __future__ import annotations

import math
import struct
from typing import Any

import pytest
from hypothesis import assume, example, given, settings
from hypothesis import strategies as st

from drives.cia301 import Emcy, NmtCommand, NmtState, encode_emcy, encode_heartbeat, encode_nmt
from drives.cia402 import (
    Cia402Codec,
    Cia402Drive,
    Cia402Scaling,
    cia402_presets_from_dict,
)
from drives.cia402_state import Cia402State
from drives.codec import Encoded, FeedbackFlag, JointFeedback, OutOfRange
from drives.errors import DecodeError, DriveConfigError, EncodeError
from drives.frame import CanFrame

F = FeedbackFlag

NO_DEADLINE = settings(deadline=None)
"""Examples take microseconds; a deadline would only make a loaded CI host flaky."""


def frame(arbitration_id: int, data: str) -> CanFrame:
    return CanFrame(arbitration_id, bytes.fromhex(data))


# Scaling: rated 0.5 N·m, 4096 counts/rev, 10:1 gear, max 2000 ‰.
# 1 ‰ = 0.5·10/1000 = 5 mN·m at the joint; 1 count = 2π/(4096·10) rad.
SCALING = Cia402Scaling(
    rated_torque_nm=0.5, counts_per_rev=4096, gear_ratio=10.0, max_torque_permille=2000
)
RPM_SCALING = Cia402Scaling(rated_torque_nm=2.0, counts_per_rev=1000, velocity_counts_per_rev=60)


def codec(**kwargs: Any) -> Cia402Codec:
    return Cia402Codec([Cia402Drive(1, SCALING), Cia402Drive(2, RPM_SCALING)], **kwargs)


def rpdo1(c: Cia402Codec, joint: int, word: int, torque: float) -> Encoded:
    """``joint``'s RPDO1 in a tick that sends it ``word`` and ``torque`` (the other joint 0)."""
    words, torques = [0, 0], [0.0, 0.0]
    words[joint], torques[joint] = word, torque
    batch = c.encode_torques(torques, words)
    return Encoded(batch.frames[joint], frozenset(f for j, f in batch.clamped if j == joint))


# Golden frames, little-endian: RPDO1 <Hh (controlword, target torque ‰), TPDO1 <Hh
# (statusword, torque actual ‰), TPDO2 <ii (position counts, velocity units).
# (joint, controlword, torque N·m, frame): joint 0: 1 ‰ = 5 mN·m, so 1.0 N·m = 200 ‰ = C8 00,
# −2.5 N·m → −500 = 0xFE0C, −10 N·m = −2000 ‰ (its limit) = 0xF830; joint 1 (rated 2 N·m, gear
# 1: 1 ‰ = 2 mN·m): 1 N·m → 500 ‰ = F4 01, ±32767 ‰ = ±65.534 N·m = FF 7F / 01 80.
SCALED_RPDO1 = [
    (0, 0x000F, 1.0, frame(0x201, "0F 00 C8 00")),
    (0, 0x000F, -2.5, frame(0x201, "0F 00 0C FE")),
    (0, 0x0006, 0.0, frame(0x201, "06 00 00 00")),
    (0, 0x0080, -10.0, frame(0x201, "80 00 30 F8")),
    (1, 0x000F, 1.0, frame(0x202, "0F 00 F4 01")),
    (1, 0xFFFF, 32767 * 0.002, frame(0x202, "FF FF FF 7F")),
    (1, 0x0000, -32767 * 0.002, frame(0x202, "00 00 01 80")),
]


@pytest.mark.parametrize(("joint", "word", "torque", "expected"), SCALED_RPDO1)
def test_scaled_rpdo1(joint: int, word: int, torque: float, expected: CanFrame) -> None:
    encoded = rpdo1(codec(), joint, word, torque)
    assert encoded.frame == expected
    assert encoded.clamped == frozenset()
    setpoint = codec().decode_rpdo1(expected)
    assert (setpoint.joint, setpoint.controlword) == (joint, word)
    assert setpoint.torque_nm == pytest.approx(torque)


# (frame, statusword, state, torque N·m, flags): 0x0237 = operation enabled + voltage enabled +
# remote; −250 ‰ = 0xFF06 → −1.25 N·m; 0x0208 fault; 0x02B7 warning (bit 7); joint 1: 2 mN·m/‰.
TPDO1_VECTORS = [
    (frame(0x181, "37 02 06 FF"), 0x0237, Cia402State.OPERATION_ENABLED, -1.25, F(0)),
    (frame(0x181, "B7 02 00 00"), 0x02B7, Cia402State.OPERATION_ENABLED, 0.0, F.WARNING),
    (
        frame(0x182, "08 02 E8 03"),
        0x0208,
        Cia402State.FAULT,
        2.0,
        F.FAULT | F.NOT_ENABLED,
    ),
    (frame(0x181, "40 02 00 80"), 0x0240, Cia402State.SWITCH_ON_DISABLED, -163.84, F.NOT_ENABLED),
]


@pytest.mark.parametrize(("incoming", "word", "state", "torque", "flags"), TPDO1_VECTORS)
def test_tpdo1_golden(
    incoming: CanFrame, word: int, state: Cia402State, torque: float, flags: FeedbackFlag
) -> None:
    status = codec().decode_tpdo1(incoming)
    joint = incoming.arbitration_id - 0x181
    assert (status.joint, status.statusword, status.state, status.flags) == (
        joint,
        word,
        state,
        flags,
    )
    assert status.torque_nm == pytest.approx(torque)
    assert status.part == codec().decode_feedback(incoming)
    assert codec().encode_tpdo1(joint, word, torque).frame == incoming


@pytest.mark.parametrize(
    ("decoder", "bad", "field"),
    [
        ("decode_rpdo1", frame(0x201, "0F 00 64"), "length"),
        ("decode_rpdo1", frame(0x201, "0F 00 64 00 00"), "length"),
        ("decode_rpdo1", frame(0x181, "0F 00 64 00"), "arbitration_id"),
        ("decode_rpdo1", frame(0x203, "0F 00 64 00"), "node_id"),
        ("decode_tpdo1", frame(0x181, ""), "length"),
        ("decode_tpdo1", frame(0x201, "37 02 06 FF"), "arbitration_id"),
        ("decode_tpdo1", frame(0x181, "01 00 00 00"), "statusword"),
        ("decode_feedback", frame(0x281, "00 10 00 00"), "length"),
        ("decode_feedback", frame(0x280, "00 10 00 00 00 F8 FF FF"), "arbitration_id"),
        ("decode_feedback", CanFrame(0x281, bytes(8), is_extended_id=True), "arbitration_id"),
    ],
)
def test_pdo_malformed(decoder: str, bad: CanFrame, field: str) -> None:
    with pytest.raises(DecodeError) as info:
        getattr(codec(), decoder)(bad)
    assert info.value.field == field


@pytest.mark.parametrize(
    ("call", "field"),
    [
        (lambda c: rpdo1(c, 0, 0x10000, 0.0), "controlword"),
        (lambda c: rpdo1(c, 0, -1, 0.0), "controlword"),
        (lambda c: c.encode_torques([0.0, 0.0], [0x000F, 0x10000]), "controlword"),
        (lambda c: c.encode_tpdo1(0, -1, 0.0), "statusword"),
        (lambda c: c.encode_tpdo1(0, 0x10000, 0.0), "statusword"),
        (lambda c: c.encode_tpdo1(2, 0, 0.0), "joint"),
        (lambda c: c.encode_tpdo2(-1, 0.0, 0.0), "joint"),
    ],
)
def test_pdo_encode_rejects(call: Any, field: str) -> None:
    with pytest.raises(EncodeError) as info:
        call(codec())
    assert info.value.field == field


def test_scaled_tpdos() -> None:
    # 2π rad at the joint = 1 joint rev = 10 motor revs = 40960 counts = 0x0000A000;
    # −π rad/s = −20480 counts/s = 0xFFFFB000.
    encoded = codec().encode_tpdo2(0, 2 * math.pi, -math.pi)
    assert encoded.frame == frame(0x281, "00 A0 00 00 00 B0 FF FF")
    motion = codec().decode_feedback(encoded.frame)
    assert motion.position_rad == pytest.approx(2 * math.pi)
    assert motion.velocity_rad_s == pytest.approx(-math.pi)
    # rpm drive: 1 motor rev/s = 60 units; 2π rad/s → 60 = 3C 00 00 00; 0 counts.
    assert codec().encode_tpdo2(1, 0.0, 2 * math.pi).frame == frame(
        0x282, "00 00 00 00 3C 00 00 00"
    )
    status = codec().decode_tpdo1(frame(0x181, "37 02 06 FF"))
    assert status.state is Cia402State.OPERATION_ENABLED
    assert status.torque_nm == pytest.approx(-250 * 0.005)
    assert codec().encode_tpdo1(0, 0x0237, -1.25).frame == frame(0x181, "37 02 06 FF")


def test_i16_minimum_is_beyond_the_symmetric_limit() -> None:
    encoded = rpdo1(codec(), 1, 0x000F, -32768 * 0.002)
    assert encoded.frame == frame(0x202, "0F 00 01 80")
    assert encoded.clamped == frozenset({"torque_nm"})


def test_target_torque_beyond_configured_max_is_clamped_and_reported() -> None:
    # 20 N·m = 4000 ‰ > 2000 ‰ → 2000 = D0 07.
    encoded = rpdo1(codec(), 0, 0x000F, 20.0)
    assert encoded.frame == frame(0x201, "0F 00 D0 07")
    assert encoded.clamped == frozenset({"torque_nm"})
    assert rpdo1(codec(), 0, 0x000F, -20.0).frame == frame(0x201, "0F 00 30 F8")
    with pytest.raises(EncodeError) as info:
        rpdo1(codec(out_of_range=OutOfRange.RAISE), 0, 0x000F, 20.0)
    assert info.value.field == "torque_nm"
    assert info.value.value == 20.0


def test_feedback_beyond_wire_range_is_clamped_and_reported() -> None:
    big = codec().encode_tpdo2(0, 1e9, -1e9)
    assert big.frame == frame(0x281, "FF FF FF 7F 00 00 00 80")
    assert big.clamped == frozenset({"position_rad", "velocity_rad_s"})
    assert codec().encode_tpdo1(0, 0x0237, 1e6).clamped == frozenset({"torque_nm"})
    with pytest.raises(EncodeError):
        codec(out_of_range=OutOfRange.RAISE).encode_tpdo2(0, 1e9, 0.0)


NON_FINITE_CALLS = [
    (lambda c, bad: rpdo1(c, 0, 0x000F, bad), "torque_nm"),
    (lambda c, bad: c.encode_tpdo1(0, 0x0237, bad), "torque_nm"),
    (lambda c, bad: c.encode_tpdo2(0, bad, 0.0), "position_rad"),
    (lambda c, bad: c.encode_tpdo2(0, 0.0, bad), "velocity_rad_s"),
    (lambda c, bad: c.encode_torques([bad, 0.0]), "torque_nm"),
]


@pytest.mark.parametrize("policy", list(OutOfRange))
@pytest.mark.parametrize(("call", "field"), NON_FINITE_CALLS)
@pytest.mark.parametrize("bad", [math.nan, math.inf, -math.inf])
def test_non_finite_values_raise(policy: OutOfRange, call: Any, field: str, bad: float) -> None:
    with pytest.raises(EncodeError) as info:
        call(codec(out_of_range=policy), bad)
    assert info.value.field == field


def test_unknown_node_and_joint() -> None:
    with pytest.raises(DecodeError) as info:
        codec().decode_tpdo1(frame(0x185, "37 02 06 FF"))
    assert info.value.field == "node_id"


def test_ids() -> None:
    c = codec()
    assert c.protocol == "cia402"
    assert c.drive_ids == (1, 2)
    # TPDO1, TPDO2, TPDO3 (temperature), EMCY, heartbeat per node
    assert c.feedback_ids == frozenset(
        {0x181, 0x281, 0x381, 0x081, 0x701, 0x182, 0x282, 0x382, 0x082, 0x702}
    )
    assert c.command_ids == frozenset({0x000, 0x080, 0x201, 0x202})


# -- the common DriveCodec surface -----------------------------------------------------------


def test_encode_torques_sends_rpdos_then_sync() -> None:
    batch = codec().encode_torques([1.0, 1.0])
    assert batch.frames == (
        frame(0x201, "0F 00 C8 00"),
        frame(0x202, "0F 00 F4 01"),
        frame(0x080, ""),
    )
    assert codec(send_sync=False).encode_torques([1.0, 1.0]).frames == batch.frames[:2]
    enabling = codec().encode_torques([0.0, 0.0], controlwords=[0x0006, 0x0007])
    assert enabling.frames[:2] == (frame(0x201, "06 00 00 00"), frame(0x202, "07 00 00 00"))
    assert codec().encode_torques([99.0, 0.0]).clamped == frozenset({(0, "torque_nm")})
    wrong_counts: list[tuple[dict[str, Any], str]] = [
        ({"torques_nm": [1.0]}, "torques_nm"),
        ({"torques_nm": [1.0, 1.0], "controlwords": [0]}, "controlwords"),
    ]
    for kwargs, field in wrong_counts:
        with pytest.raises(EncodeError) as info:
            codec().encode_torques(**kwargs)
        assert info.value.field == field


@pytest.mark.parametrize(
    ("incoming", "expected"),
    [
        (frame(0x181, "37 02 06 FF"), {"torque_nm": -1.25, "flags": FeedbackFlag(0)}),
        (
            frame(0x181, "B7 02 00 00"),  # warning bit 7
            {"torque_nm": 0.0, "flags": FeedbackFlag.WARNING},
        ),
        (
            frame(0x182, "08 02 00 00"),
            {"joint": 1, "flags": FeedbackFlag.FAULT | FeedbackFlag.NOT_ENABLED},
        ),
        (frame(0x181, "50 02 00 00"), {"flags": FeedbackFlag.NOT_ENABLED}),
        (frame(0x281, "00 A0 00 00 00 B0 FF FF"), {"position_rad": 2 * math.pi}),
        (
            frame(0x082, "30 81 11 00 00 00 00 00"),
            {"joint": 1, "fault_code": 0x8130, "flags": FeedbackFlag.EMERGENCY},
        ),
        (frame(0x081, bytes(8).hex()), {"fault_code": 0, "flags": FeedbackFlag(0)}),
        (frame(0x701, "05"), {"flags": FeedbackFlag(0)}),
        (frame(0x701, "00"), {"flags": FeedbackFlag.NMT_NOT_OPERATIONAL}),
    ],
)
def test_decode_feedback(incoming: CanFrame, expected: dict[str, Any]) -> None:
    part = codec().decode_feedback(incoming)
    assert part.joint == expected.get("joint", 0)
    for name, value in expected.items():
        if isinstance(value, float):
            assert getattr(part, name) == pytest.approx(value)
        else:
            assert getattr(part, name) == value


@pytest.mark.parametrize(
    ("incoming", "field"),
    [
        (frame(0x201, "0F 00 00 00"), "arbitration_id"),
        (frame(0x581, "00"), "arbitration_id"),
        (frame(0x183, "37 02 00 00"), "node_id"),
        (frame(0x181, "01 00 00 00"), "statusword"),
        (frame(0x181, "37 02"), "length"),
        (frame(0x701, "03"), "nmt_state"),
        (frame(0x7E5, "00"), "arbitration_id"),
    ],
)
def test_decode_feedback_malformed(incoming: CanFrame, field: str) -> None:
    with pytest.raises(DecodeError) as info:
        codec().decode_feedback(incoming)
    assert info.value.field == field


def test_encode_feedback() -> None:
    batch = codec().encode_feedback(0, JointFeedback(2 * math.pi, -math.pi, -1.25))
    assert batch.frames == (frame(0x181, "37 02 06 FF"), frame(0x281, "00 A0 00 00 00 B0 FF FF"))
    fault = codec().encode_feedback(0, JointFeedback(flags=FeedbackFlag.FAULT))
    assert fault.frames[0] == frame(0x181, "08 02 00 00")
    disabled = codec().encode_feedback(0, JointFeedback(flags=FeedbackFlag.NOT_ENABLED))
    assert disabled.frames[0] == frame(0x181, "40 02 00 00")
    warning = codec().encode_feedback(0, JointFeedback(flags=FeedbackFlag.WARNING))
    assert warning.frames[0] == frame(0x181, "B7 02 00 00")
    clamped = codec().encode_feedback(1, JointFeedback(position_rad=1e12))
    assert clamped.clamped == frozenset({(1, "position_rad")})


@pytest.mark.parametrize(
    ("feedback", "field"),
    [
        (JointFeedback(fault_code=0x8130), "fault_code"),
        (JointFeedback(flags=FeedbackFlag.EMERGENCY), "flags"),
        (JointFeedback(flags=FeedbackFlag.NMT_NOT_OPERATIONAL), "flags"),
    ],
)
def test_encode_feedback_rejects_events(feedback: JointFeedback, field: str) -> None:
    with pytest.raises(EncodeError) as info:
        codec().encode_feedback(0, feedback)
    assert info.value.field == field


def test_decode_command() -> None:
    command = codec().decode_command(frame(0x202, "0F 00 F4 01"))
    assert command is not None
    assert (command.joint, command.kp_nm_per_rad, command.kd_nm_s_per_rad) == (1, 0.0, 0.0)
    assert command.torque_nm == pytest.approx(1.0)
    assert codec().decode_command(frame(0x080, "")) is None
    assert codec().decode_command(encode_nmt(NmtCommand.START_REMOTE_NODE, 1)) is None
    for bad, field in (
        (frame(0x080, "00"), "sync_counter"),
        (frame(0x000, "07 01"), "nmt_command"),
        (frame(0x181, "00 00 00 00"), "arbitration_id"),
        (frame(0x203, "0F 00 00 00"), "node_id"),
        (encode_emcy(Emcy(1, 0x1000)), "arbitration_id"),
        (encode_heartbeat(1, NmtState.OPERATIONAL), "arbitration_id"),
    ):
        with pytest.raises(DecodeError) as info:
            codec().decode_command(bad)
        assert info.value.field == field


# -- configuration ---------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("kwargs", "field"),
    [
        ({"rated_torque_nm": 0.0}, "rated_torque_nm"),
        ({"rated_torque_nm": math.nan}, "rated_torque_nm"),
        ({"gear_ratio": -1.0}, "gear_ratio"),
        ({"counts_per_rev": 0}, "counts_per_rev"),
        ({"velocity_counts_per_rev": 0.0}, "velocity_counts_per_rev"),
        ({"max_torque_permille": 0}, "max_torque_permille"),
        ({"max_torque_permille": 32768}, "max_torque_permille"),
    ],
)
def test_scaling_rejects(kwargs: dict[str, Any], field: str) -> None:
    values: dict[str, Any] = {"rated_torque_nm": 1.0, "counts_per_rev": 4096, **kwargs}
    with pytest.raises(DriveConfigError) as info:
        Cia402Scaling(**values)
    assert info.value.field == field


@pytest.mark.parametrize(
    ("drives", "field"),
    [
        ([], "drives"),
        ([Cia402Drive(0, SCALING)], "drives[0].node_id"),
        ([Cia402Drive(128, SCALING)], "drives[0].node_id"),
        ([Cia402Drive(1, SCALING), Cia402Drive(1, RPM_SCALING)], "drives[1].node_id"),
    ],
)
def test_codec_rejects_node_ids(drives: list[Cia402Drive], field: str) -> None:
    with pytest.raises(DriveConfigError) as info:
        Cia402Codec(drives)
    assert info.value.field == field


def presets(**scaling: Any) -> dict[str, Any]:
    """A presets document with one entry, ``p``, its scaling updated with ``scaling``."""
    values = {"rated_torque_nm": 0.5, "counts_per_rev": 4096, "gear_ratio": 10, **scaling}
    return {"p": {"source": "test", "scaling": values}}


def test_preset_scaling_from_dict() -> None:
    built = cia402_presets_from_dict(presets(max_torque_permille=2000))["p"]
    assert built == SCALING
    rpm = presets(rated_torque_nm=2, counts_per_rev=1000, velocity_counts_per_rev=60)
    del rpm["p"]["scaling"]["gear_ratio"]
    assert cia402_presets_from_dict(rpm)["p"] == RPM_SCALING


@pytest.mark.parametrize(
    ("scaling", "field"),
    [
        ({"rated_torque_nm": -1}, "p.scaling.rated_torque_nm"),
        ({"counts_per_rev": 4096.0}, "p.scaling.counts_per_rev"),
        ({"gear_ratio": "10"}, "p.scaling.gear_ratio"),
        ({"max_torque_permille": 40000}, "p.scaling.max_torque_permille"),
        ({"velocity_counts_per_rev": 0}, "p.scaling.velocity_counts_per_rev"),
        ({"encoder": "abs"}, "p.scaling.encoder"),
    ],
)
def test_preset_scaling_errors_name_the_key(scaling: dict[str, Any], field: str) -> None:
    with pytest.raises(DriveConfigError) as info:
        cia402_presets_from_dict(presets(**scaling))
    assert info.value.field == field


def test_presets_file() -> None:
    from pathlib import Path

    import yaml

    path = Path(__file__).resolve().parents[2] / "config" / "motors" / "cia402.yaml"
    presets = cia402_presets_from_dict(yaml.safe_load(path.read_text(encoding="utf-8")))
    assert presets["emulated-cst"].rated_torque_nm == 1.0
    with pytest.raises(DriveConfigError) as info:
        cia402_presets_from_dict({"x": {"source": "s", "scaling": {}, "extra": 1}})
    assert info.value.field == "x.extra"


# -- properties ------------------------------------------------------------------------------


@NO_DEADLINE
@given(st.floats(-10.0, 10.0), st.floats(-1e3, 1e3), st.floats(-1e3, 1e3))
def test_scaling_round_trip_within_half_a_step(
    torque: float, position: float, speed: float
) -> None:
    c = codec()
    setpoint = c.decode_rpdo1(rpdo1(c, 0, 0x000F, torque).frame)
    assert abs(setpoint.torque_nm - torque) <= SCALING.torque_resolution_nm / 2 + 1e-12
    motion = c.decode_feedback(c.encode_tpdo2(0, position, speed).frame)
    assert abs(motion.position_rad - position) <= SCALING.position_resolution_rad / 2 + 1e-9
    assert abs(motion.velocity_rad_s - speed) <= SCALING.velocity_resolution_rad_s / 2 + 1e-9


@NO_DEADLINE
@given(st.binary(min_size=4, max_size=4), st.binary(min_size=8, max_size=8))
@example(bytes.fromhex("FF FF 01 80"), bytes.fromhex("00 00 00 80 FF FF FF 7F"))
def test_pdo_bytes_round_trip_exactly(short: bytes, long: bytes) -> None:
    c = codec()
    word, permille = struct.unpack("<Hh", short)
    # −32768 ‰ is the one i16 value beyond the symmetric ±32767 limit: it is clamped.
    assume(permille != -32768)
    rpdo = CanFrame(0x202, short)  # joint 1: max torque 32767 ‰
    setpoint = c.decode_rpdo1(rpdo)
    assert rpdo1(c, 1, setpoint.controlword, setpoint.torque_nm).frame == rpdo
    torque = permille * SCALING.torque_resolution_nm
    assert c.encode_tpdo1(0, word, torque).frame == CanFrame(0x181, short)
    tpdo2 = CanFrame(0x281, long)
    motion = c.decode_feedback(tpdo2)
    assert c.encode_tpdo2(0, motion.position_rad, motion.velocity_rad_s).frame == tpdo2


def test_golden_tpdo3_winding_temperature() -> None:
    """TPDO3 carries 0x2100, INTEGER16 in 0.1 °C: node 1 at 36.6 °C → 0x381 [6E 01]
    (366 = 0x016E, little-endian); node 2 at -5.0 °C → 0x382 [CE FF] (-50)."""
    c = codec()
    assert c.encode_tpdo3(0, 36.6).frame == CanFrame(0x381, bytes([0x6E, 0x01]))
    assert c.encode_tpdo3(1, -5.0).frame == CanFrame(0x382, bytes([0xCE, 0xFF]))
    part = c.decode_feedback(CanFrame(0x381, bytes([0x6E, 0x01])))
    assert (part.joint, part.temperature_c, part.position_rad) == (0, pytest.approx(36.6), None)
    with pytest.raises(DecodeError, match="TPDO3 is 2 bytes"):
        c.decode_feedback(CanFrame(0x381, bytes([0x6E, 0x01, 0x00])))
