"""CanFrame validation and the error tree."""

from __future__ import annotations

import dataclasses
import pickle

import pytest

from drives.errors import (
    DecodeError,
    DriveConfigError,
    DriveError,
    EncodeError,
    FieldError,
    FrameError,
)
from drives.frame import CanFrame


@pytest.mark.parametrize(
    "kwargs",
    [
        {"arbitration_id": 0, "data": b""},
        {"arbitration_id": 0x7FF, "data": bytes(8)},
        {"arbitration_id": 0x1FFF_FFFF, "data": bytes(8), "is_extended_id": True},
        {"arbitration_id": 0x123, "data": bytes(12), "is_fd": True},
        {"arbitration_id": 0x123, "data": bytes(64), "is_fd": True},
    ],
)
def test_valid_frames(kwargs: dict[str, object]) -> None:
    frame = CanFrame(**kwargs)  # type: ignore[arg-type]
    assert hash(frame) == hash(CanFrame(**kwargs))  # type: ignore[arg-type]


@pytest.mark.parametrize(
    ("kwargs", "field"),
    [
        ({"arbitration_id": 0x800, "data": b""}, "arbitration_id"),
        ({"arbitration_id": -1, "data": b""}, "arbitration_id"),
        ({"arbitration_id": 0x2000_0000, "data": b"", "is_extended_id": True}, "arbitration_id"),
        ({"arbitration_id": True, "data": b""}, "arbitration_id"),
        ({"arbitration_id": 1, "data": bytes(9)}, "data"),
        ({"arbitration_id": 1, "data": bytes(9), "is_fd": True}, "data"),
        ({"arbitration_id": 1, "data": bytes(65), "is_fd": True}, "data"),
        ({"arbitration_id": 1, "data": "0102"}, "data"),
    ],
)
def test_invalid_frames(kwargs: dict[str, object], field: str) -> None:
    with pytest.raises(FrameError) as info:
        CanFrame(**kwargs)  # type: ignore[arg-type]
    assert info.value.field == field


def test_bytearray_payload_is_copied_to_bytes() -> None:
    payload = bytearray(b"\x01\x02")
    frame = CanFrame(1, payload)  # type: ignore[arg-type]
    payload[0] = 9
    assert frame.data == b"\x01\x02"
    assert type(frame.data) is bytes
    with pytest.raises(dataclasses.FrozenInstanceError):
        frame.data = b""  # type: ignore[misc]


@pytest.mark.parametrize("cls", [EncodeError, DecodeError, FrameError, DriveConfigError])
def test_field_errors(cls: type[FieldError]) -> None:
    error = cls("torque_nm", float("nan"), "must be finite")
    assert isinstance(error, DriveError)
    assert str(error) == "torque_nm=nan: must be finite"
    copy = pickle.loads(pickle.dumps(error))
    assert type(copy) is cls
    assert (copy.field, copy.reason) == ("torque_nm", "must be finite")
