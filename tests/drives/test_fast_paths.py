"""The per-tick fast paths equal the straightforward, validating implementation they replaced.

The reference functions below are the codecs' per-tick methods as first written (validating
constructors everywhere, no precomputation), expressed through public API only. Hypothesis
feeds both the same codecs and inputs, including NaN/Inf, out-of-range values under both
policies, malformed frames and odd configurations, and requires the same result, or the same
exception (type, message, ``field``, ``value``) for every input. The fast constructors of the
frozen dataclasses must build objects indistinguishable from the dataclasses' own constructors.
"""

from __future__ import annotations

import dataclasses
import math
import pickle
from collections.abc import Callable, Iterable, Sequence
from typing import Any

import pytest
from hypothesis import example, given, settings
from hypothesis import strategies as st

from drives import codec as codec_module
from drives._fast import slot_twin
from drives.canopen_ids import CobFunction, classify, cob_id, require_function, require_length
from drives.cia301 import (
    SYNC_FRAME,
    Emcy,
    NmtCommand,
    NmtState,
    decode_emcy,
    decode_heartbeat,
    decode_nmt,
    decode_sync,
    encode_emcy,
    encode_heartbeat,
    encode_nmt,
)
from drives.cia402 import (
    Cia402Codec,
    Cia402Drive,
    Cia402Motion,
    Cia402Scaling,
    Cia402Setpoint,
    Cia402Status,
    encode_rpdo1,
    encode_tpdo1,
    encode_tpdo2,
)
from drives.cia402_state import (
    Cia402Command,
    Cia402State,
    StatusBits,
    decode_statusword,
    statusword_for,
)
from drives.codec import (
    NO_CLAMPS,
    NO_FLAGS,
    NO_JOINT_CLAMPS,
    Encoded,
    EncodedBatch,
    FeedbackBatch,
    FeedbackFlag,
    FeedbackPart,
    JointCommand,
    JointFeedback,
    OutOfRange,
    collect_feedback,
    merge_feedback,
)
from drives.errors import DecodeError, EncodeError, FieldError, FrameError
from drives.frame import CanFrame, _is_plain_standard_id, _unchecked_frame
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
    MitRequest,
    MitSpecial,
    ValueRange,
    encode_special,
    float_to_uint,
    recognise_special,
    uint_to_float,
)

SETTINGS = settings(deadline=None, max_examples=200)
"""Examples take microseconds; a deadline would only make a loaded CI host flaky."""
F = FeedbackFlag
INF = math.inf
NAN = math.nan

# -- outcomes ----------------------------------------------------------------------------------


def outcome(call: Callable[[], object]) -> tuple[object, ...]:
    """The result of ``call``, or its exception as comparable data (NaN-safe, by repr)."""
    try:
        result = call()
    except Exception as exc:  # every exception type must match, not only DriveError
        if isinstance(exc, FieldError):
            return ("raise", type(exc), exc.field, repr(exc.value), exc.reason, str(exc))
        return ("raise", type(exc), str(exc))
    check_built_like_constructor(result)
    return ("ok", type(result), result)


def check_built_like_constructor(value: object) -> None:
    """Every dataclass in ``value`` equals one built by its own (validating) constructor."""
    if isinstance(value, tuple | list):
        for item in value:
            check_built_like_constructor(item)
        return
    if dataclasses.is_dataclass(value) and not isinstance(value, type):
        fields = {f.name: getattr(value, f.name) for f in dataclasses.fields(value) if f.init}
        assert type(value)(**fields) == value
        for item in fields.values():
            check_built_like_constructor(item)
    if isinstance(value, CanFrame):  # the unchecked constructor made only valid frames
        assert CanFrame(value.arbitration_id, value.data, value.is_extended_id, value.is_fd)


def same(fast: Callable[[], object], reference: Callable[[], object]) -> None:
    assert outcome(fast) == outcome(reference)


# -- references: MIT -----------------------------------------------------------------------------


def ref_quantise(
    value: float,
    value_range: ValueRange,
    bits: int,
    field: str,
    policy: OutOfRange,
    clamped: list[str],
) -> int:
    raw, was_clamped = float_to_uint(value, value_range, bits, field=field)
    if was_clamped:
        if policy is OutOfRange.RAISE:
            raise EncodeError(
                field, value, f"outside [{value_range.minimum}, {value_range.maximum}]"
            )
        clamped.append(field)
    return raw


def ref_mit_drive(codec: MitCodec, joint: int) -> MitDrive:
    drives = codec.drives
    if not 0 <= joint < len(drives):
        raise EncodeError("joint", joint, f"must be in [0, {len(drives) - 1}]")
    return drives[joint]


def ref_mit_encode_command(
    codec: MitCodec, policy: OutOfRange, joint: int, command: MitCommand
) -> Encoded:
    ranges = ref_mit_drive(codec, joint).ranges
    clamped: list[str] = []
    p = ref_quantise(
        command.position_rad, ranges.position_rad, POSITION_BITS, "position_rad", policy, clamped
    )
    v = ref_quantise(
        command.velocity_rad_s,
        ranges.velocity_rad_s,
        VELOCITY_BITS,
        "velocity_rad_s",
        policy,
        clamped,
    )
    kp = ref_quantise(
        command.kp_nm_per_rad, ranges.kp_nm_per_rad, KP_BITS, "kp_nm_per_rad", policy, clamped
    )
    kd = ref_quantise(
        command.kd_nm_s_per_rad,
        ranges.kd_nm_s_per_rad,
        KD_BITS,
        "kd_nm_s_per_rad",
        policy,
        clamped,
    )
    t = ref_quantise(
        command.torque_nm, ranges.command_torque_nm, TORQUE_BITS, "torque_nm", policy, clamped
    )
    data = bytes((
        p >> 8, p & 0xFF,
        v >> 4, ((v & 0xF) << 4) | (kp >> 8), kp & 0xFF,
        kd >> 4, ((kd & 0xF) << 4) | (t >> 8), t & 0xFF,
    ))  # fmt: skip
    special = recognise_special(data)
    if special is not None:
        raise EncodeError("command", command, f"encodes to the {special.name} special frame")
    frame = CanFrame(codec.drives[joint].driver_id, data)
    return Encoded(frame, frozenset(clamped) if clamped else NO_CLAMPS)


def ref_mit_encode_torques(
    codec: MitCodec, policy: OutOfRange, torques_nm: Sequence[float]
) -> EncodedBatch:
    if len(torques_nm) != len(codec.drives):
        raise EncodeError("torques_nm", len(torques_nm), f"expected {len(codec.drives)}")
    frames: list[CanFrame] = []
    clamps: list[tuple[int, str]] = []
    for joint, torque in enumerate(torques_nm):
        encoded = ref_mit_encode_command(codec, policy, joint, MitCommand(torque_nm=torque))
        frames.append(encoded.frame)
        clamps.extend((joint, name) for name in encoded.clamped)
    return EncodedBatch(tuple(frames), frozenset(clamps) if clamps else NO_JOINT_CLAMPS)


def ref_mit_decode_reply(codec: MitCodec, frame: CanFrame) -> MitReply:
    data = frame.data
    if frame.is_extended_id:
        raise DecodeError("is_extended_id", True, "MIT replies use 11-bit ids")
    if not data:
        raise DecodeError("length", 0, "empty reply")
    driver_id = data[0]
    if codec.reply_id is None:
        if frame.arbitration_id != driver_id:
            raise DecodeError(
                "arbitration_id", frame.arbitration_id, f"reply of driver {driver_id}"
            )
    elif frame.arbitration_id != codec.reply_id:
        raise DecodeError("arbitration_id", frame.arbitration_id, f"not {codec.reply_id}")
    drive = codec.drives[codec.joint_of(driver_id)]
    if len(data) != drive.reply_bytes:
        raise DecodeError(
            "length", len(data), f"driver {driver_id} sends {drive.reply_bytes}-byte replies"
        )
    ranges = drive.ranges
    temperature: float | None = None
    error: MitError | None = None
    if len(data) >= 7:
        temperature = float(data[6])
    if len(data) == 8:
        try:
            error = MitError(data[7])
        except ValueError:
            raise DecodeError("error", data[7], "unknown MIT error code") from None
    return MitReply(
        driver_id=driver_id,
        position_rad=uint_to_float((data[1] << 8) | data[2], ranges.position_rad, POSITION_BITS),
        velocity_rad_s=uint_to_float(
            (data[3] << 4) | (data[4] >> 4), ranges.velocity_rad_s, VELOCITY_BITS
        ),
        torque_nm=uint_to_float(
            ((data[4] & 0xF) << 8) | data[5], ranges.reply_torque_nm, TORQUE_BITS
        ),
        temperature_c=temperature,
        error=error,
    )


def ref_mit_decode_feedback(codec: MitCodec, frame: CanFrame) -> FeedbackPart:
    reply = ref_mit_decode_reply(codec, frame)
    error = reply.error
    return FeedbackPart(
        joint=codec.joint_of(reply.driver_id),
        position_rad=reply.position_rad,
        velocity_rad_s=reply.velocity_rad_s,
        torque_nm=reply.torque_nm,
        temperature_c=reply.temperature_c,
        fault_code=None if error is None else int(error),
        flags=FeedbackFlag.FAULT if error else NO_FLAGS,
        flags_known=NO_FLAGS if error is None else FeedbackFlag.FAULT,
    )


def ref_mit_decode_request(codec: MitCodec, frame: CanFrame) -> MitRequest:
    by_id = {d.driver_id: j for j, d in enumerate(codec.drives)}
    if frame.is_extended_id:
        raise DecodeError("is_extended_id", True, "MIT commands use 11-bit ids")
    joint = by_id.get(frame.arbitration_id)
    if joint is None:
        raise DecodeError("arbitration_id", frame.arbitration_id, f"not one of {sorted(by_id)}")
    data = frame.data
    if len(data) != 8:
        raise DecodeError("length", len(data), "MIT commands are 8 bytes")
    special = recognise_special(data)
    if special is not None:
        return MitRequest(joint, special)
    ranges = codec.drives[joint].ranges
    command = MitCommand(
        position_rad=uint_to_float((data[0] << 8) | data[1], ranges.position_rad, POSITION_BITS),
        velocity_rad_s=uint_to_float(
            (data[2] << 4) | (data[3] >> 4), ranges.velocity_rad_s, VELOCITY_BITS
        ),
        kp_nm_per_rad=uint_to_float(
            ((data[3] & 0xF) << 8) | data[4], ranges.kp_nm_per_rad, KP_BITS
        ),
        kd_nm_s_per_rad=uint_to_float(
            (data[5] << 4) | (data[6] >> 4), ranges.kd_nm_s_per_rad, KD_BITS
        ),
        torque_nm=uint_to_float(
            ((data[6] & 0xF) << 8) | data[7], ranges.command_torque_nm, TORQUE_BITS
        ),
    )
    return MitRequest(joint, command)


def ref_mit_decode_command(codec: MitCodec, frame: CanFrame) -> JointCommand | None:
    request = ref_mit_decode_request(codec, frame)
    command = request.payload
    if isinstance(command, MitSpecial):
        return None
    return JointCommand(
        joint=request.joint,
        torque_nm=command.torque_nm,
        position_rad=command.position_rad,
        velocity_rad_s=command.velocity_rad_s,
        kp_nm_per_rad=command.kp_nm_per_rad,
        kd_nm_s_per_rad=command.kd_nm_s_per_rad,
    )


def ref_mit_encode_reply(codec: MitCodec, policy: OutOfRange, reply: MitReply) -> Encoded:
    by_id = {d.driver_id: j for j, d in enumerate(codec.drives)}
    joint = by_id.get(reply.driver_id)
    if joint is None:
        raise EncodeError("driver_id", reply.driver_id, f"not one of {sorted(by_id)}")
    drive = codec.drives[joint]
    ranges = drive.ranges
    clamped: list[str] = []
    p = ref_quantise(
        reply.position_rad, ranges.position_rad, POSITION_BITS, "position_rad", policy, clamped
    )
    v = ref_quantise(
        reply.velocity_rad_s,
        ranges.velocity_rad_s,
        VELOCITY_BITS,
        "velocity_rad_s",
        policy,
        clamped,
    )
    t = ref_quantise(
        reply.torque_nm, ranges.reply_torque_nm, TORQUE_BITS, "torque_nm", policy, clamped
    )
    payload: list[Any] = [
        drive.driver_id, p >> 8, p & 0xFF, v >> 4, ((v & 0xF) << 4) | (t >> 8), t & 0xFF,
    ]  # fmt: skip
    if drive.reply_bytes >= 7:
        if reply.temperature_c is None:
            raise EncodeError("temperature_c", None, "7- and 8-byte replies carry a temperature")
        payload.append(
            ref_quantise(
                reply.temperature_c,
                ValueRange(0.0, 255.0),
                8,
                "temperature_c",
                policy,
                clamped,
            )
        )
    if drive.reply_bytes == 8:
        if reply.error is None:
            raise EncodeError("error", None, "8-byte replies carry an error code")
        try:
            payload.append(MitError(reply.error))
        except ValueError:
            raise EncodeError("error", reply.error, "not an MIT error code") from None
    elif reply.error not in (None, MitError.NONE):
        raise EncodeError("error", reply.error, f"{drive.reply_bytes}-byte replies have none")
    frame = CanFrame(drive.driver_id if codec.reply_id is None else codec.reply_id, bytes(payload))
    return Encoded(frame, frozenset(clamped) if clamped else NO_CLAMPS)


def ref_mit_encode_feedback(
    codec: MitCodec, policy: OutOfRange, joint: int, feedback: JointFeedback
) -> EncodedBatch:
    drive = ref_mit_drive(codec, joint)
    flags = int(feedback.flags)
    if flags & ~1:
        raise EncodeError("flags", feedback.flags, "MIT replies carry only FAULT")
    if bool(flags & 1) != (feedback.fault_code != 0):
        raise EncodeError("flags", feedback.flags, "FAULT must be set iff fault_code != 0")
    try:
        error = MitError(feedback.fault_code)
    except ValueError:
        raise EncodeError("fault_code", feedback.fault_code, "not an MIT error code") from None
    reply = MitReply(
        driver_id=drive.driver_id,
        position_rad=feedback.position_rad,
        velocity_rad_s=feedback.velocity_rad_s,
        torque_nm=feedback.torque_nm,
        temperature_c=feedback.temperature_c,
        error=error if drive.reply_bytes == 8 or error else None,
    )
    encoded = ref_mit_encode_reply(codec, policy, reply)
    clamps = frozenset((joint, name) for name in encoded.clamped)
    return EncodedBatch((encoded.frame,), clamps if clamps else NO_JOINT_CLAMPS)


# -- references: the common fold ---------------------------------------------------------------


def ref_merge_feedback(previous: JointFeedback, parts: Iterable[FeedbackPart]) -> JointFeedback:
    position, velocity, torque = previous.position_rad, previous.velocity_rad_s, previous.torque_nm
    fault_code, temperature = previous.fault_code, previous.temperature_c
    flags = int(previous.flags)
    updated = 0
    for part in parts:
        if part.position_rad is not None:
            position = part.position_rad
            updated |= 0b001
        if part.velocity_rad_s is not None:
            velocity = part.velocity_rad_s
            updated |= 0b010
        if part.torque_nm is not None:
            torque = part.torque_nm
            updated |= 0b100
        if part.temperature_c is not None:
            temperature = part.temperature_c
        if part.fault_code is not None:
            fault_code = part.fault_code
        if part.flags_known:
            known = int(part.flags_known)
            flags = (flags & ~known) | (int(part.flags) & known)
    return JointFeedback(
        position_rad=position,
        velocity_rad_s=velocity,
        torque_nm=torque,
        flags=FeedbackFlag(flags),
        fault_code=fault_code,
        temperature_c=temperature,
        fresh=updated == 0b111,
    )


def ref_collect_feedback(
    decode: Callable[[CanFrame], FeedbackPart],
    joints: int,
    frames: Iterable[CanFrame],
    previous: Sequence[JointFeedback],
) -> FeedbackBatch:
    if len(previous) != joints:
        raise DecodeError("previous", len(previous), f"expected {joints} joints")
    parts: list[list[FeedbackPart]] = [[] for _ in previous]
    errors: list[DecodeError] = []
    for frame in frames:
        try:
            part = decode(frame)
        except DecodeError as exc:
            errors.append(exc)
            continue
        parts[part.joint].append(part)
    merged = tuple(ref_merge_feedback(p, q) for p, q in zip(previous, parts, strict=True))
    return FeedbackBatch(joints=merged, errors=tuple(errors))


def batch_outcome(call: Callable[[], FeedbackBatch]) -> tuple[object, ...]:
    """:func:`outcome` with the decode errors compared as data (exceptions compare by id)."""
    result = outcome(call)
    if result[0] != "ok":
        return result
    batch = result[2]
    assert isinstance(batch, FeedbackBatch)
    errors = tuple((type(e), e.field, repr(e.value), e.reason) for e in batch.errors)
    flag_types = tuple(type(j.flags) for j in batch.joints)
    return ("ok", batch.joints, errors, flag_types)


# -- references: CiA 402 -----------------------------------------------------------------------


def ref_to_wire(
    value_si: float,
    resolution: float,
    bounds: tuple[int, int],
    field_name: str,
    policy: OutOfRange,
    clamped: list[str],
) -> int:
    if not math.isfinite(value_si):
        raise EncodeError(field_name, value_si, "must be finite")
    raw = round(value_si / resolution)
    low, high = bounds
    if low <= raw <= high:
        return raw
    if policy is OutOfRange.RAISE:
        raise EncodeError(field_name, value_si, f"wire value {raw} outside [{low}, {high}]")
    clamped.append(field_name)
    return low if raw < low else high


I16 = (-0x8000, 0x7FFF)
I32 = (-0x8000_0000, 0x7FFF_FFFF)
FEEDBACK_FUNCTIONS = (CobFunction.TPDO1, CobFunction.TPDO2, CobFunction.EMCY, CobFunction.HEARTBEAT)


def ref_cia_drive(codec: Cia402Codec, joint: int) -> Cia402Drive:
    drives = codec.drives
    if not 0 <= joint < len(drives):
        raise EncodeError("joint", joint, f"must be in [0, {len(drives) - 1}]")
    return drives[joint]


def ref_routes(codec: Cia402Codec) -> dict[int, tuple[CobFunction, int]]:
    routes: dict[int, tuple[CobFunction, int]] = {}
    for joint, node in enumerate(codec.drive_ids):
        for function in (*FEEDBACK_FUNCTIONS, CobFunction.RPDO1):
            routes[cob_id(function, node)] = (function, joint)
    return routes


def ref_route(codec: Cia402Codec, frame: CanFrame, function: CobFunction) -> int:
    route = None if frame.is_extended_id else ref_routes(codec).get(frame.arbitration_id)
    if route is not None and route[0] is function:
        return route[1]
    node_id = require_function(frame, function)
    raise DecodeError("node_id", node_id, f"not one of {sorted(codec.drive_ids)}")


def ref_cia_encode_rpdo1(
    codec: Cia402Codec, policy: OutOfRange, joint: int, controlword: int, torque_nm: float
) -> Encoded:
    drive = ref_cia_drive(codec, joint)
    scaling = drive.scaling
    clamped: list[str] = []
    limit = scaling.max_torque_permille
    permille = ref_to_wire(
        torque_nm, scaling.torque_resolution_nm, (-limit, limit), "torque_nm", policy, clamped
    )
    frame = encode_rpdo1(drive.node_id, controlword, permille)
    return Encoded(frame, frozenset(clamped) if clamped else NO_CLAMPS)


def ref_cia_encode_torques(
    codec: Cia402Codec,
    policy: OutOfRange,
    send_sync: bool,
    torques_nm: Sequence[float],
    controlwords: Sequence[int] | None,
) -> EncodedBatch:
    count = len(codec.drives)
    if len(torques_nm) != count:
        raise EncodeError("torques_nm", len(torques_nm), f"expected {count}")
    if controlwords is not None and len(controlwords) != count:
        raise EncodeError("controlwords", len(controlwords), f"expected {count}")
    frames: list[CanFrame] = []
    clamps: list[tuple[int, str]] = []
    for joint, torque in enumerate(torques_nm):
        word = Cia402Command.ENABLE_OPERATION if controlwords is None else controlwords[joint]
        encoded = ref_cia_encode_rpdo1(codec, policy, joint, word, torque)
        frames.append(encoded.frame)
        clamps.extend((joint, name) for name in encoded.clamped)
    if send_sync:
        frames.append(SYNC_FRAME)
    return EncodedBatch(tuple(frames), frozenset(clamps) if clamps else NO_JOINT_CLAMPS)


def ref_cia_decode_tpdo1(codec: Cia402Codec, frame: CanFrame) -> Cia402Status:
    joint = ref_route(codec, frame, CobFunction.TPDO1)
    require_length(frame, 4, "TPDO1")
    statusword = int.from_bytes(frame.data[:2], "little")
    permille = int.from_bytes(frame.data[2:], "little", signed=True)
    scaling = codec.drives[joint].scaling
    return Cia402Status(
        joint, statusword, decode_statusword(statusword), scaling.permille_to_torque_nm(permille)
    )


def ref_cia_decode_tpdo2(codec: Cia402Codec, frame: CanFrame) -> Cia402Motion:
    joint = ref_route(codec, frame, CobFunction.TPDO2)
    require_length(frame, 8, "TPDO2")
    counts = int.from_bytes(frame.data[:4], "little", signed=True)
    units = int.from_bytes(frame.data[4:], "little", signed=True)
    scaling = codec.drives[joint].scaling
    return Cia402Motion(
        joint, scaling.counts_to_position_rad(counts), scaling.units_to_velocity_rad_s(units)
    )


def ref_cia_decode_rpdo1(codec: Cia402Codec, frame: CanFrame) -> Cia402Setpoint:
    joint = ref_route(codec, frame, CobFunction.RPDO1)
    require_length(frame, 4, "RPDO1")
    controlword = int.from_bytes(frame.data[:2], "little")
    permille = int.from_bytes(frame.data[2:], "little", signed=True)
    scaling = codec.drives[joint].scaling
    return Cia402Setpoint(joint, controlword, scaling.permille_to_torque_nm(permille))


def ref_status_flags(state: Cia402State, warning: bool) -> FeedbackFlag:
    flags = NO_FLAGS
    if state in (Cia402State.FAULT, Cia402State.FAULT_REACTION_ACTIVE):
        flags |= FeedbackFlag.FAULT
    if not state.applies_torque:
        flags |= FeedbackFlag.NOT_ENABLED
    if warning:
        flags |= FeedbackFlag.WARNING
    return flags


def ref_cia_decode_feedback(codec: Cia402Codec, frame: CanFrame) -> FeedbackPart:
    routes = ref_routes(codec)
    route = None if frame.is_extended_id else routes.get(frame.arbitration_id)
    if route is None or route[0] is CobFunction.RPDO1:
        cob = classify(frame.arbitration_id, is_extended_id=frame.is_extended_id)
        if cob.function in FEEDBACK_FUNCTIONS:
            raise DecodeError("node_id", cob.node_id, f"not one of {sorted(codec.drive_ids)}")
        raise DecodeError(
            "arbitration_id", frame.arbitration_id, f"{cob.function.name} is not drive feedback"
        )
    function, joint = route
    if function is CobFunction.TPDO1:
        status = ref_cia_decode_tpdo1(codec, frame)
        warning = bool(status.statusword & StatusBits.WARNING)
        return FeedbackPart(
            joint,
            torque_nm=status.torque_nm,
            flags=ref_status_flags(status.state, warning),
            flags_known=F.FAULT | F.NOT_ENABLED | F.WARNING,
        )
    if function is CobFunction.TPDO2:
        motion = ref_cia_decode_tpdo2(codec, frame)
        return FeedbackPart(
            joint, position_rad=motion.position_rad, velocity_rad_s=motion.velocity_rad_s
        )
    if function is CobFunction.EMCY:
        emcy = decode_emcy(frame)
        return FeedbackPart(
            joint,
            fault_code=emcy.error_code,
            flags=FeedbackFlag.EMERGENCY if emcy.error_code else NO_FLAGS,
            flags_known=FeedbackFlag.EMERGENCY,
        )
    heartbeat = decode_heartbeat(frame)
    operational = heartbeat.state is NmtState.OPERATIONAL
    return FeedbackPart(
        joint,
        flags=NO_FLAGS if operational else FeedbackFlag.NMT_NOT_OPERATIONAL,
        flags_known=FeedbackFlag.NMT_NOT_OPERATIONAL,
    )


def ref_cia_encode_tpdo1(
    codec: Cia402Codec, policy: OutOfRange, joint: int, statusword: int, torque_nm: float
) -> Encoded:
    drive = ref_cia_drive(codec, joint)
    clamped: list[str] = []
    permille = ref_to_wire(
        torque_nm, drive.scaling.torque_resolution_nm, I16, "torque_nm", policy, clamped
    )
    frame = encode_tpdo1(drive.node_id, statusword, permille)
    return Encoded(frame, frozenset(clamped) if clamped else NO_CLAMPS)


def ref_cia_encode_tpdo2(
    codec: Cia402Codec, policy: OutOfRange, joint: int, position: float, velocity: float
) -> Encoded:
    drive = ref_cia_drive(codec, joint)
    scaling = drive.scaling
    clamped: list[str] = []
    counts = ref_to_wire(
        position, scaling.position_resolution_rad, I32, "position_rad", policy, clamped
    )
    units = ref_to_wire(
        velocity, scaling.velocity_resolution_rad_s, I32, "velocity_rad_s", policy, clamped
    )
    frame = encode_tpdo2(drive.node_id, counts, units)
    return Encoded(frame, frozenset(clamped) if clamped else NO_CLAMPS)


def ref_feedback_statusword(flags: FeedbackFlag) -> int:
    bits = StatusBits.REMOTE
    if flags & FeedbackFlag.WARNING:
        bits |= StatusBits.WARNING
    if flags & FeedbackFlag.FAULT:
        state = Cia402State.FAULT
    elif flags & FeedbackFlag.NOT_ENABLED:
        state = Cia402State.SWITCH_ON_DISABLED
    else:
        state = Cia402State.OPERATION_ENABLED
        bits |= StatusBits.VOLTAGE_ENABLED
    return statusword_for(state, bits)


def ref_cia_encode_feedback(
    codec: Cia402Codec, policy: OutOfRange, joint: int, feedback: JointFeedback
) -> EncodedBatch:
    flags = int(feedback.flags)
    if flags & ~0b111:
        raise EncodeError(
            "flags",
            feedback.flags,
            "EMERGENCY/NMT flags are events: use encode_emcy/encode_heartbeat",
        )
    if feedback.fault_code:
        raise EncodeError(
            "fault_code", feedback.fault_code, "EMCY codes are events: use encode_emcy"
        )
    statusword = ref_feedback_statusword(FeedbackFlag(flags))
    status = ref_cia_encode_tpdo1(codec, policy, joint, statusword, feedback.torque_nm)
    motion = ref_cia_encode_tpdo2(
        codec, policy, joint, feedback.position_rad, feedback.velocity_rad_s
    )
    clamps = frozenset((joint, name) for name in status.clamped | motion.clamped)
    return EncodedBatch((status.frame, motion.frame), clamps if clamps else NO_JOINT_CLAMPS)


def ref_cia_decode_command(codec: Cia402Codec, frame: CanFrame) -> JointCommand | None:
    cob = classify(frame.arbitration_id, is_extended_id=frame.is_extended_id)
    if cob.function is CobFunction.RPDO1:
        setpoint = ref_cia_decode_rpdo1(codec, frame)
        return JointCommand(setpoint.joint, setpoint.torque_nm)
    if cob.function is CobFunction.SYNC:
        decode_sync(frame)
        return None
    if cob.function is CobFunction.NMT:
        decode_nmt(frame)
        return None
    raise DecodeError(
        "arbitration_id", frame.arbitration_id, f"{cob.function.name} is not a drive command"
    )


# -- strategies --------------------------------------------------------------------------------

POLICIES = st.sampled_from(OutOfRange)
NAMED_RANGES = [
    ValueRange(-12.5, 12.5),
    ValueRange(-50.0, 50.0),
    ValueRange(0.0, 500.0),
    ValueRange(0.0, 5.0),
    ValueRange(-18.0, 18.0),
    ValueRange(-10.0, 0.0),  # zero at the maximum: all ones, special frames possible
    ValueRange(0.5, 3.0),  # zero outside: the zero command clamps
    ValueRange(-3.0, -0.5),
    ValueRange(0, 500),  # integer bounds
]


@st.composite
def value_ranges(draw: st.DrawFn) -> ValueRange:
    if draw(st.booleans()):
        return draw(st.sampled_from(NAMED_RANGES))
    low = draw(st.floats(-1000.0, 1000.0))
    span = draw(st.floats(1e-3, 2000.0))
    return ValueRange(low, low + span)


@st.composite
def mit_ranges(draw: st.DrawFn) -> MitRanges:
    return MitRanges(*(draw(value_ranges()) for _ in range(6)))


@st.composite
def mit_codecs(draw: st.DrawFn) -> tuple[MitCodec, OutOfRange]:
    count = draw(st.integers(1, 3))
    ids = draw(st.lists(st.integers(1, 255), min_size=count, max_size=count, unique=True))
    drives = [MitDrive(i, draw(mit_ranges()), draw(st.sampled_from((6, 7, 8)))) for i in ids]
    reply_id = draw(
        st.one_of(st.none(), st.just(0), st.integers(0, 0x7FF).filter(lambda i: i not in ids))
    )
    policy = draw(POLICIES)
    return MitCodec(drives, reply_id=reply_id, out_of_range=policy), policy


def values_near(value_range: ValueRange) -> st.SearchStrategy[float]:
    """Any float, and the bounds, their neighbours and a half-LSB tie of the range."""
    low, high = value_range.minimum, value_range.maximum
    edges = [low, high, math.nextafter(low, -INF), math.nextafter(high, INF), (low + high) / 2]
    return st.one_of(
        st.floats(),
        st.floats(low - 1.0, high + 1.0),
        st.sampled_from(edges),
        st.sampled_from([0.0, -0.0, NAN, INF, -INF, 1e308, -1e308]),
        st.integers(-300, 300),
    )


def mid(value_range: ValueRange) -> float:
    return (value_range.minimum + value_range.maximum) / 2


@st.composite
def payloads(draw: st.DrawFn, first_bytes: Sequence[int]) -> bytes:
    data = bytearray(draw(st.binary(min_size=0, max_size=8)))
    if data and draw(st.booleans()):
        data[0] = draw(st.sampled_from(first_bytes))
    if len(data) == 8 and draw(st.integers(0, 9)) == 0:  # a special frame
        data[:7] = b"\xff" * 7
        data[7] = draw(st.sampled_from([0xFC, 0xFD, 0xFE, 0xFB, 0xFF]))
    if len(data) == 8 and draw(st.booleans()):
        data[7] = draw(st.integers(0, 8))  # mostly valid MIT error codes
    return bytes(data)


@st.composite
def frames_for(draw: st.DrawFn, ids: Sequence[int], first_bytes: Sequence[int]) -> CanFrame:
    extended = draw(st.integers(0, 19)) == 0
    if extended:
        arbitration_id = draw(st.integers(0, 0x1FFF_FFFF))
    else:
        arbitration_id = draw(st.one_of(st.sampled_from(ids), st.integers(0, 0x7FF)))
    return CanFrame(arbitration_id, draw(payloads(first_bytes)), is_extended_id=extended)


def mit_reply_frames(codec: MitCodec) -> st.SearchStrategy[CanFrame]:
    ids = list(codec.feedback_ids) + list(codec.drive_ids)
    return frames_for(ids, codec.drive_ids)


@st.composite
def feedbacks(draw: st.DrawFn) -> JointFeedback:
    finite = st.floats(-1e6, 1e6)
    return JointFeedback(
        position_rad=draw(finite),
        velocity_rad_s=draw(finite),
        torque_nm=draw(finite),
        flags=FeedbackFlag(draw(st.integers(0, 31))),
        fault_code=draw(st.integers(0, 0xFFFF)),
        temperature_c=draw(st.one_of(st.none(), finite)),
        fresh=draw(st.booleans()),
    )


# -- MIT ---------------------------------------------------------------------------------------


@SETTINGS
@given(st.data(), mit_codecs())
def test_mit_encode_torques_equals_reference(
    data: st.DataObject, built: tuple[MitCodec, OutOfRange]
) -> None:
    codec, policy = built
    torques = [data.draw(values_near(d.ranges.command_torque_nm)) for d in codec.drives]
    if data.draw(st.integers(0, 9)) == 0:
        torques.append(1.0)  # wrong count
    same(
        lambda: codec.encode_torques(torques),
        lambda: ref_mit_encode_torques(codec, policy, torques),
    )


@pytest.mark.parametrize("policy", list(OutOfRange))
def test_mit_encode_torques_near_special_frames(policy: OutOfRange) -> None:
    """Zero at the top of every range: the zero command is all ones, as a special frame is."""
    top = ValueRange(-10.0, 0.0)
    codec = MitCodec([MitDrive(1, MitRanges(top, top, top, top, top, top))], out_of_range=policy)
    for torque in (0.0, -0.001, -0.01, -0.02, -1.0, 5.0, -20.0):
        same(
            lambda t=torque: codec.encode_torques([t]),  # type: ignore[misc]
            lambda t=torque: ref_mit_encode_torques(codec, policy, [t]),  # type: ignore[misc]
        )


@SETTINGS
@given(st.data(), mit_codecs())
def test_mit_encode_command_equals_reference(
    data: st.DataObject, built: tuple[MitCodec, OutOfRange]
) -> None:
    codec, policy = built
    joint = data.draw(st.integers(-1, len(codec.drives)))
    r = codec.drives[min(max(joint, 0), len(codec.drives) - 1)].ranges
    command = MitCommand(
        data.draw(values_near(r.position_rad)),
        data.draw(values_near(r.velocity_rad_s)),
        data.draw(values_near(r.kp_nm_per_rad)),
        data.draw(values_near(r.kd_nm_s_per_rad)),
        data.draw(values_near(r.command_torque_nm)),
    )
    same(
        lambda: codec.encode_command(joint, command),
        lambda: ref_mit_encode_command(codec, policy, joint, command),
    )


@SETTINGS
@given(st.data(), mit_codecs())
def test_mit_decoders_equal_reference(
    data: st.DataObject, built: tuple[MitCodec, OutOfRange]
) -> None:
    codec, _ = built
    frame = data.draw(mit_reply_frames(codec))
    same(lambda: codec.decode_reply(frame), lambda: ref_mit_decode_reply(codec, frame))
    same(lambda: codec.decode_feedback(frame), lambda: ref_mit_decode_feedback(codec, frame))
    same(lambda: codec.decode_request(frame), lambda: ref_mit_decode_request(codec, frame))
    same(lambda: codec.decode_command(frame), lambda: ref_mit_decode_command(codec, frame))


@SETTINGS
@given(st.data(), mit_codecs())
def test_mit_encode_reply_and_feedback_equal_reference(
    data: st.DataObject, built: tuple[MitCodec, OutOfRange]
) -> None:
    codec, policy = built
    joint = data.draw(st.integers(0, len(codec.drives) - 1))
    drive = codec.drives[joint]
    r = drive.ranges
    driver_id = data.draw(st.one_of(st.just(drive.driver_id), st.integers(0, 256)))
    temperature = data.draw(st.one_of(st.none(), values_near(ValueRange(0.0, 255.0))))
    error = data.draw(st.one_of(st.none(), st.sampled_from(MitError), st.integers(-1, 8)))
    reply = MitReply(
        driver_id,
        data.draw(values_near(r.position_rad)),
        data.draw(values_near(r.velocity_rad_s)),
        data.draw(values_near(r.reply_torque_nm)),
        temperature,
        error,  # type: ignore[arg-type]
    )
    same(lambda: codec.encode_reply(reply), lambda: ref_mit_encode_reply(codec, policy, reply))
    fault = data.draw(st.integers(0, 8))
    flags = data.draw(st.sampled_from([NO_FLAGS, F.FAULT, F.WARNING, F.FAULT if fault else 0]))
    feedback = JointFeedback(
        reply.position_rad,
        reply.velocity_rad_s,
        reply.torque_nm,
        flags,  # type: ignore[arg-type]
        fault,
        temperature,
    )
    same(
        lambda: codec.encode_feedback(joint, feedback),
        lambda: ref_mit_encode_feedback(codec, policy, joint, feedback),
    )


@SETTINGS
@given(st.data(), mit_codecs())
def test_mit_collect_feedback_equals_reference(
    data: st.DataObject, built: tuple[MitCodec, OutOfRange]
) -> None:
    codec, _ = built
    frames = data.draw(st.lists(mit_reply_frames(codec), max_size=6))
    if data.draw(st.booleans()):  # valid replies, so that joints are updated
        frames += [
            codec.encode_reply(
                MitReply(
                    d.driver_id,
                    mid(d.ranges.position_rad),
                    mid(d.ranges.velocity_rad_s),
                    mid(d.ranges.reply_torque_nm),
                    20.0,
                    MitError.NONE,
                )
            ).frame
            for d in data.draw(st.permutations(codec.drives))
        ]
    previous = data.draw(
        st.lists(feedbacks(), min_size=len(codec.drives), max_size=len(codec.drives) + 1)
    )

    def reference() -> FeedbackBatch:
        return ref_collect_feedback(
            lambda f: ref_mit_decode_feedback(codec, f), len(codec.drives), frames, previous
        )

    assert batch_outcome(lambda: collect_feedback(codec, frames, previous)) == batch_outcome(
        reference
    )
    assert batch_outcome(lambda: collect_feedback(codec, iter(frames), previous)) == (
        batch_outcome(reference)
    )


@pytest.mark.parametrize("driver_id", [1.0, True])
@pytest.mark.parametrize("reply_id", [None, 0])
def test_mit_odd_driver_ids_fail_as_before(driver_id: Any, reply_id: int | None) -> None:
    """A driver id that is no plain int keeps the validating frame constructor's errors."""
    r = MitRanges(*(ValueRange(-10.0, 10.0) for _ in range(6)))
    codec = MitCodec([MitDrive(driver_id, r)], reply_id=reply_id)
    policy = OutOfRange.CLAMP
    same(lambda: codec.encode_torques([1.0]), lambda: ref_mit_encode_torques(codec, policy, [1.0]))
    reply = MitReply(1, 0.0, 0.0, 0.0, 20.0, MitError.NONE)
    same(lambda: codec.encode_reply(reply), lambda: ref_mit_encode_reply(codec, policy, reply))
    same(
        lambda: codec.encode_special(0, MitSpecial.ENTER_MOTOR_MODE),
        lambda: encode_special(driver_id, MitSpecial.ENTER_MOTOR_MODE),
    )


def test_mit_float_reply_bytes_decode_as_before() -> None:
    """``reply_bytes=8.0`` passes the codec's check; messages keep showing it as given."""
    r = MitRanges(*(ValueRange(-10.0, 10.0) for _ in range(6)))
    codec = MitCodec([MitDrive(1, r, 8.0)])  # type: ignore[arg-type]
    for data in (b"\x01" + bytes(7), b"\x01" + bytes(5), b"\x01" + bytes(6) + b"\x09"):
        frame = CanFrame(0, data)
        same(lambda f=frame: codec.decode_reply(f), lambda f=frame: ref_mit_decode_reply(codec, f))  # type: ignore[misc]
    reply = MitReply(1, 0.0, 0.0, 0.0, 20.0, MitError.NONE)
    policy = OutOfRange.CLAMP
    same(lambda: codec.encode_reply(reply), lambda: ref_mit_encode_reply(codec, policy, reply))


def test_mit_special_frames_are_the_module_function_s() -> None:
    r = MitRanges(*(ValueRange(-10.0, 10.0) for _ in range(6)))
    codec = MitCodec([MitDrive(3, r), MitDrive(4, r)])
    for joint, driver_id in enumerate((3, 4)):
        for special in MitSpecial:
            assert codec.encode_special(joint, special) == encode_special(driver_id, special)
        frame = codec.encode_special(joint, 0xFC)  # type: ignore[arg-type]
        assert frame == encode_special(driver_id, MitSpecial.ENTER_MOTOR_MODE)
    with pytest.raises(EncodeError) as info:
        codec.encode_special(2, MitSpecial.SET_ZERO)
    assert info.value.field == "joint"


# -- the general collect_feedback path ---------------------------------------------------------


class _PlainMitCodec(MitCodec):
    """A subclass: collect_feedback must take the general path (decode_feedback per frame)."""

    __slots__ = ()


@SETTINGS
@given(st.data(), mit_codecs())
def test_general_collect_feedback_equals_reference(
    data: st.DataObject, built: tuple[MitCodec, OutOfRange]
) -> None:
    base, policy = built
    codec = _PlainMitCodec(base.drives, reply_id=base.reply_id, out_of_range=policy)
    frames = data.draw(st.lists(mit_reply_frames(codec), max_size=6))
    previous = data.draw(st.lists(feedbacks(), min_size=len(codec.drives)))
    assert batch_outcome(lambda: collect_feedback(codec, frames, previous)) == batch_outcome(
        lambda: ref_collect_feedback(codec.decode_feedback, len(codec.drives), frames, previous)
    )


class _Parts:
    """A codec whose decode_feedback returns prepared parts (any joint index)."""

    protocol = "parts"
    feedback_ids = frozenset({1})
    command_ids = frozenset({1})

    def __init__(self, joints: int, parts: Sequence[FeedbackPart | DecodeError]) -> None:
        self.drive_ids = tuple(range(1, joints + 1))
        self._parts = iter(parts)

    def decode_feedback(self, frame: CanFrame) -> FeedbackPart:
        part = next(self._parts)
        if isinstance(part, DecodeError):
            raise part
        return part

    def encode_torques(self, torques_nm: Sequence[float]) -> EncodedBatch:
        raise NotImplementedError

    def encode_feedback(self, joint: int, feedback: JointFeedback) -> EncodedBatch:
        raise NotImplementedError

    def decode_command(self, frame: CanFrame) -> JointCommand | None:
        raise NotImplementedError


@st.composite
def parts(draw: st.DrawFn, joints: int) -> FeedbackPart | DecodeError:
    if draw(st.integers(0, 9)) == 0:
        return DecodeError("length", 3, "bad")
    maybe = st.one_of(st.none(), st.floats(-10.0, 10.0))
    flags: st.SearchStrategy[Any] = st.one_of(
        st.integers(0, 63).map(FeedbackFlag), st.integers(0, 63)
    )  # plain ints too: the fold must treat them as the reference does
    return FeedbackPart(
        joint=draw(st.one_of(st.integers(-joints - 1, joints), st.booleans())),
        position_rad=draw(maybe),
        velocity_rad_s=draw(maybe),
        torque_nm=draw(maybe),
        temperature_c=draw(maybe),
        fault_code=draw(st.one_of(st.none(), st.integers(0, 0xFFFF))),
        flags=draw(flags),
        flags_known=draw(flags),
    )


@SETTINGS
@given(st.data(), st.integers(1, 3))
def test_collect_feedback_of_any_parts_equals_reference(data: st.DataObject, joints: int) -> None:
    """Also parts with a negative, bool or out-of-range joint: wrapped or raised alike."""
    prepared = data.draw(st.lists(parts(joints), max_size=6))
    previous = data.draw(st.lists(feedbacks(), min_size=joints, max_size=joints))
    frames = [CanFrame(1, b"")] * len(prepared)
    fast = _Parts(joints, prepared)
    reference = _Parts(joints, prepared)
    assert batch_outcome(lambda: collect_feedback(fast, frames, previous)) == batch_outcome(
        lambda: ref_collect_feedback(reference.decode_feedback, joints, frames, previous)
    )


@SETTINGS
@given(feedbacks(), st.lists(parts(1), max_size=5))
def test_merge_feedback_equals_reference(
    previous: JointFeedback, prepared: list[FeedbackPart | DecodeError]
) -> None:
    items = [p for p in prepared if isinstance(p, FeedbackPart)]
    assert outcome(lambda: merge_feedback(previous, items)) == outcome(
        lambda: ref_merge_feedback(previous, items)
    )
    assert type(merge_feedback(previous, iter(items)).flags) is FeedbackFlag


# -- CiA 402 -----------------------------------------------------------------------------------


@st.composite
def cia_codecs(draw: st.DrawFn) -> tuple[Cia402Codec, OutOfRange, bool]:
    count = draw(st.integers(1, 3))
    nodes = draw(st.lists(st.integers(1, 127), min_size=count, max_size=count, unique=True))
    drives = []
    for node in nodes:
        scaling = Cia402Scaling(
            rated_torque_nm=draw(st.floats(0.01, 100.0)),
            counts_per_rev=draw(st.integers(1, 1 << 20)),
            gear_ratio=draw(st.floats(0.1, 200.0)),
            velocity_counts_per_rev=draw(st.one_of(st.none(), st.floats(1.0, 1e6))),
            max_torque_permille=draw(st.integers(1, 0x7FFF)),
        )
        drives.append(Cia402Drive(node, scaling))
    policy = draw(POLICIES)
    send_sync = draw(st.booleans())
    return Cia402Codec(drives, out_of_range=policy, send_sync=send_sync), policy, send_sync


def torque_values(scaling: Cia402Scaling) -> st.SearchStrategy[float]:
    limit = scaling.max_torque_permille * scaling.torque_resolution_nm
    return values_near(ValueRange(-limit, limit))


def cia_frames(codec: Cia402Codec) -> st.SearchStrategy[CanFrame]:
    ids = [
        cob_id(function, node)
        for node in (*codec.drive_ids, 126)
        for function in (*FEEDBACK_FUNCTIONS, CobFunction.RPDO1)
    ] + [0x000, 0x080, 0x100]
    special = []
    for node in codec.drive_ids:
        special += [
            encode_emcy(Emcy(node, 0x8130, 0x11)),
            encode_emcy(Emcy(node, 0)),
            encode_heartbeat(node, NmtState.OPERATIONAL),
            encode_heartbeat(node, NmtState.PRE_OPERATIONAL),
            CanFrame(cob_id(CobFunction.TPDO1, node), bytes((0x37, 0x02, 0x10, 0x00))),
            CanFrame(cob_id(CobFunction.TPDO1, node), bytes((0x08, 0x00, 0xF0, 0xFF))),
            CanFrame(cob_id(CobFunction.TPDO1, node), bytes((0x2F, 0x00, 0x00, 0x00))),  # no state
            encode_tpdo2(node, 123_456, -789),
            encode_rpdo1(node, 0x000F, -250),
            encode_rpdo1(node, 0x0080, 32767),
        ]
    special += [encode_nmt(NmtCommand.START_REMOTE_NODE), CanFrame(0x000, b"\x01\x80")]
    special += [SYNC_FRAME, *(CanFrame(0x080, data) for data in (b"\x05", b"\x00", b"\xf1", b"12"))]
    return st.one_of(frames_for(ids, [0x37, 0x08, 0x00]), st.sampled_from(special))


WORDS: st.SearchStrategy[Any] = st.one_of(
    st.sampled_from(Cia402Command),
    st.integers(0, 0xFFFF),
    st.sampled_from([-1, 0x10000, 0xFFFF, 15.0, True]),
)
"""Controlwords and statuswords: valid, out of u16, and of the wrong type."""


@SETTINGS
@given(st.data(), cia_codecs())
def test_cia_encode_torques_equals_reference(
    data: st.DataObject, built: tuple[Cia402Codec, OutOfRange, bool]
) -> None:
    codec, policy, send_sync = built
    torques = [data.draw(torque_values(d.scaling)) for d in codec.drives]
    words = data.draw(
        st.one_of(
            st.none(),
            st.lists(
                WORDS,
                min_size=len(torques),
                max_size=len(torques) + 1,
            ),
        )
    )
    same(
        lambda: codec.encode_torques(torques, words),
        lambda: ref_cia_encode_torques(codec, policy, send_sync, torques, words),
    )
    joint = data.draw(st.integers(-1, len(torques)))
    word = data.draw(WORDS)
    same(
        lambda: codec.encode_rpdo1(joint, word, torques[0]),
        lambda: ref_cia_encode_rpdo1(codec, policy, joint, word, torques[0]),
    )


@SETTINGS
@given(st.data(), cia_codecs())
def test_cia_decoders_equal_reference(
    data: st.DataObject, built: tuple[Cia402Codec, OutOfRange, bool]
) -> None:
    codec, _, _ = built
    frame = data.draw(cia_frames(codec))
    same(lambda: codec.decode_feedback(frame), lambda: ref_cia_decode_feedback(codec, frame))
    same(lambda: codec.decode_tpdo1(frame), lambda: ref_cia_decode_tpdo1(codec, frame))
    same(lambda: codec.decode_tpdo2(frame), lambda: ref_cia_decode_tpdo2(codec, frame))
    same(lambda: codec.decode_rpdo1(frame), lambda: ref_cia_decode_rpdo1(codec, frame))
    same(lambda: codec.decode_command(frame), lambda: ref_cia_decode_command(codec, frame))


@SETTINGS
@given(st.data(), cia_codecs())
def test_cia_encoders_of_feedback_equal_reference(
    data: st.DataObject, built: tuple[Cia402Codec, OutOfRange, bool]
) -> None:
    codec, policy, _ = built
    joint = data.draw(st.integers(-1, len(codec.drives)))
    scaling = codec.drives[min(max(joint, 0), len(codec.drives) - 1)].scaling
    huge = st.one_of(st.floats(), st.sampled_from([1e9, -1e9, NAN, INF]))
    position = data.draw(st.one_of(huge, st.floats(-100.0, 100.0)))
    velocity = data.draw(st.one_of(huge, st.floats(-100.0, 100.0)))
    torque = data.draw(st.one_of(huge, values_near(ValueRange(-40.0, 40.0))))
    statusword = data.draw(WORDS)
    same(
        lambda: codec.encode_tpdo1(joint, statusword, torque * scaling.rated_torque_nm),
        lambda: ref_cia_encode_tpdo1(
            codec, policy, joint, statusword, torque * scaling.rated_torque_nm
        ),
    )
    same(
        lambda: codec.encode_tpdo2(joint, position, velocity),
        lambda: ref_cia_encode_tpdo2(codec, policy, joint, position, velocity),
    )
    feedback = JointFeedback(
        position,
        velocity,
        torque,
        FeedbackFlag(data.draw(st.integers(0, 31))),
        data.draw(st.sampled_from([0, 0, 0x8130])),
    )
    same(
        lambda: codec.encode_feedback(joint, feedback),
        lambda: ref_cia_encode_feedback(codec, policy, joint, feedback),
    )


@SETTINGS
@given(st.data(), cia_codecs())
def test_cia_collect_feedback_equals_reference(
    data: st.DataObject, built: tuple[Cia402Codec, OutOfRange, bool]
) -> None:
    codec, _, _ = built
    frames = data.draw(st.lists(cia_frames(codec), max_size=8))
    if data.draw(st.booleans()):  # every joint's TPDOs, so that joints are fresh
        for joint in data.draw(st.permutations(range(len(codec.drives)))):
            scaling = codec.drives[joint].scaling
            feedback = JointFeedback(
                100 * scaling.position_resolution_rad,
                -100 * scaling.velocity_resolution_rad_s,
                100 * scaling.torque_resolution_nm,
            )
            frames += codec.encode_feedback(joint, feedback).frames
    previous = data.draw(
        st.lists(feedbacks(), min_size=len(codec.drives), max_size=len(codec.drives) + 1)
    )

    def reference() -> FeedbackBatch:
        return ref_collect_feedback(
            lambda f: ref_cia_decode_feedback(codec, f), len(codec.drives), frames, previous
        )

    assert batch_outcome(lambda: collect_feedback(codec, frames, previous)) == batch_outcome(
        reference
    )


# -- the fast constructors ---------------------------------------------------------------------


def test_every_codec_frame_is_a_valid_frame() -> None:
    """Frames built unchecked are accepted by the validating constructor (checked in outcome)."""
    r = MitRanges(*(ValueRange(-10.0, 10.0) for _ in range(6)))
    mit = MitCodec([MitDrive(1, r), MitDrive(255, r, 6)], reply_id=0x7FF)
    cia = Cia402Codec([Cia402Drive(127, Cia402Scaling(1.0, 4096))])
    outcome(lambda: mit.encode_torques([1.0, -1.0]))
    outcome(lambda: mit.encode_reply(MitReply(255, 1.0, 1.0, 1.0)))
    outcome(lambda: cia.encode_torques([0.5]))
    outcome(lambda: cia.encode_feedback(0, JointFeedback(1.0, 1.0, 1.0)))


@SETTINGS
@given(
    st.one_of(
        st.integers(-10, 0x900), st.booleans(), st.floats(0.0, 3.0), st.sampled_from([1.0, 2.5])
    ),
    st.binary(max_size=8),
)
def test_unchecked_frames_are_frames_the_validating_constructor_accepts(
    arbitration_id: Any, data: bytes
) -> None:
    if _is_plain_standard_id(arbitration_id):
        assert _unchecked_frame(arbitration_id, data) == CanFrame(arbitration_id, data)
    else:
        with pytest.raises(FrameError):
            CanFrame(arbitration_id, data)


FACTORIES: list[tuple[Callable[..., object], type, tuple[object, ...]]] = [
    (_unchecked_frame, CanFrame, (0x123, b"\x01\x02")),
    (codec_module._encoded, Encoded, (CanFrame(1, b""), frozenset({"torque_nm"}))),
    (codec_module._encoded_batch, EncodedBatch, ((CanFrame(1, b""),), NO_JOINT_CLAMPS)),
    (
        codec_module._joint_feedback,
        JointFeedback,
        (1.0, 2.0, 3.0, F.FAULT | F.WARNING, 5, None, True),
    ),
    (
        codec_module._feedback_part,
        FeedbackPart,
        (1, 1.0, None, 3.0, 40.0, None, F.FAULT, F.FAULT),
    ),
    (codec_module._joint_command, JointCommand, (0, 1.0, 2.0, 3.0, 4.0, 5.0)),
    (codec_module._feedback_batch, FeedbackBatch, ((JointFeedback(),), ())),
]


def _module_factories() -> list[tuple[Callable[..., object], type, tuple[object, ...]]]:
    from drives import cia402, mit

    return [
        (mit._mit_command, MitCommand, (1.0, 2.0, 3.0, 4.0, 5.0)),
        (mit._mit_reply, MitReply, (1, 1.0, 2.0, 3.0, 30.0, MitError.OVER_CURRENT)),
        (mit._mit_request, MitRequest, (0, MitSpecial.SET_ZERO)),
        (cia402._cia402_status, Cia402Status, (0, 0x237, Cia402State.OPERATION_ENABLED, 1.5)),
        (cia402._cia402_motion, Cia402Motion, (1, 0.5, -0.5)),
        (cia402._cia402_setpoint, Cia402Setpoint, (0, 0x0F, 2.0)),
    ]


@pytest.mark.parametrize(("factory", "cls", "args"), FACTORIES + _module_factories())
def test_fast_constructors_build_what_the_dataclass_builds(
    factory: Callable[..., object], cls: Any, args: tuple[object, ...]
) -> None:
    fast: Any = factory(*args)
    slow: Any = cls(*args)
    assert type(fast) is type(slow)
    assert fast == slow
    assert repr(fast) == repr(slow)
    assert hash(fast) == hash(slow)
    assert dataclasses.astuple(fast) == dataclasses.astuple(slow)
    assert pickle.loads(pickle.dumps(fast)) == slow
    assert dataclasses.replace(fast) == slow
    name = dataclasses.fields(slow)[0].name
    with pytest.raises(dataclasses.FrozenInstanceError):
        setattr(fast, name, None)
    assert not hasattr(fast, "__dict__")


def test_slot_twin_rejects_classes_without_own_slots() -> None:
    class Plain:
        pass

    @dataclasses.dataclass(frozen=True, slots=True)
    class Base:
        x: int

    @dataclasses.dataclass(frozen=True, slots=True)
    class Derived(Base):
        y: int

    with pytest.raises(TypeError):
        slot_twin(Plain)
    with pytest.raises(TypeError):
        slot_twin(Derived)
    twin = slot_twin(Base)
    obj = twin()
    obj.x = 3
    obj.__class__ = Base
    assert obj == Base(3)


@example(0.0)
@given(st.floats(-20.0, 20.0))
def test_feedback_flags_stay_canonical(torque: float) -> None:
    """Folded flags are the FeedbackFlag members/pseudo-members FeedbackFlag(value) returns."""
    r = MitRanges(*(ValueRange(-20.0, 20.0) for _ in range(6)))
    codec = MitCodec([MitDrive(1, r)])
    frame = codec.encode_reply(MitReply(1, 0.0, 0.0, torque, 20.0, MitError.ENCODER)).frame
    batch = collect_feedback(codec, [frame], [JointFeedback(flags=F.WARNING)])
    assert batch.joints[0].flags is FeedbackFlag(int(F.FAULT | F.WARNING))
