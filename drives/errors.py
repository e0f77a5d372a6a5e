"""One exception tree for every codec in :mod:`drives`.

Every error that concerns a value names the offending ``field`` and carries the ``value``, so a
caller can count errors per field and a log line says exactly what was wrong::

    DriveError
    └── FieldError            (field, value, reason)
        ├── EncodeError       a command or feedback value cannot be put on the wire
        ├── DecodeError       received bytes are malformed, unexpected or out of range
        ├── FrameError        a CanFrame would not be a valid CAN frame
        └── DriveConfigError  a plain config dict is wrong; ``field`` is the dotted key path
"""

from __future__ import annotations

__all__ = [
    "DecodeError",
    "DriveConfigError",
    "DriveError",
    "EncodeError",
    "FieldError",
    "FrameError",
]


class DriveError(Exception):
    """Base class of every error raised by :mod:`drives`."""


class FieldError(DriveError):
    """An error about one named field and its value.

    Attributes:
        field: Name of the offending field (a dataclass field, a wire field such as
            ``"driver_id"`` or ``"length"``, or a dotted config key such as
            ``"AK80-9.ranges.position_rad"``).
        value: The offending value, as received or as passed in.
        reason: Human-readable explanation, without the field name.
    """

    def __init__(self, field: str, value: object, reason: str) -> None:
        self.field = field
        self.value = value
        self.reason = reason
        super().__init__(f"{field}={value!r}: {reason}")

    def __reduce__(self) -> tuple[type[FieldError], tuple[str, object, str]]:
        """Keep the error picklable (the emulator may run in another process)."""
        return (type(self), (self.field, self.value, self.reason))


class EncodeError(FieldError):
    """A value cannot be encoded: NaN/Inf, out of range under the RAISE policy, unknown joint."""


class DecodeError(FieldError):
    """Received bytes are malformed: wrong length, unknown id, invalid code or bit pattern."""


class FrameError(FieldError):
    """A :class:`~drives.frame.CanFrame` would not be a valid CAN frame."""


class DriveConfigError(FieldError):
    """A plain configuration mapping is invalid; ``field`` is the dotted key path."""
