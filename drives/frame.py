"""A CAN frame type of our own, independent of any bus library.

The transport converts between :class:`CanFrame` and ``can.Message``; codecs only ever see
:class:`CanFrame`, which keeps them free of python-can and trivially testable.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Final

from drives.errors import FrameError

__all__ = ["CLASSIC_MAX_LENGTH", "FD_LENGTHS", "MAX_EXTENDED_ID", "MAX_STANDARD_ID", "CanFrame"]

MAX_STANDARD_ID: Final = 0x7FF
"""Largest 11-bit (CAN 2.0A) identifier."""
MAX_EXTENDED_ID: Final = 0x1FFF_FFFF
"""Largest 29-bit (CAN 2.0B) identifier."""
CLASSIC_MAX_LENGTH: Final = 8
"""Largest payload of a classic CAN data frame, bytes."""
FD_LENGTHS: Final = frozenset((0, 1, 2, 3, 4, 5, 6, 7, 8, 12, 16, 20, 24, 32, 48, 64))
"""Payload lengths a CAN FD frame can have (DLC 0–15), bytes."""


@dataclass(frozen=True, slots=True)
class CanFrame:
    """One CAN data frame.

    Construction validates the frame, so a ``CanFrame`` that exists is a frame the bus can carry.
    A ``bytearray`` payload (as python-can delivers it) is copied into ``bytes`` so the frame stays
    immutable and hashable.

    Attributes:
        arbitration_id: Identifier, 0–0x7FF (standard) or 0–0x1FFFFFFF (extended).
        data: Payload, at most 8 bytes for classic CAN, or one of :data:`FD_LENGTHS` for CAN FD.
        is_extended_id: True for a 29-bit identifier.
        is_fd: True for a CAN FD frame.

    Raises:
        FrameError: On an identifier out of range or a payload of an impossible length.
    """

    arbitration_id: int
    data: bytes
    is_extended_id: bool = False
    is_fd: bool = False

    def __post_init__(self) -> None:
        if type(self.data) is not bytes:
            if not isinstance(self.data, bytes | bytearray | memoryview):
                raise FrameError("data", self.data, "must be bytes")
            object.__setattr__(self, "data", bytes(self.data))
        limit = MAX_EXTENDED_ID if self.is_extended_id else MAX_STANDARD_ID
        if type(self.arbitration_id) is not int or not 0 <= self.arbitration_id <= limit:
            kind = "29-bit" if self.is_extended_id else "11-bit"
            raise FrameError("arbitration_id", self.arbitration_id, f"not a {kind} identifier")
        length = len(self.data)
        if self.is_fd:
            if length not in FD_LENGTHS:
                raise FrameError("data", self.data.hex(" "), f"{length} bytes is no CAN FD length")
        elif length > CLASSIC_MAX_LENGTH:
            raise FrameError("data", self.data.hex(" "), f"{length} bytes exceed classic CAN's 8")
