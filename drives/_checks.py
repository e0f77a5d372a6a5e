"""Private integer range checks shared by the CANopen modules."""

from __future__ import annotations

from drives.errors import EncodeError


def check_int(field: str, value: int, bounds: tuple[int, int]) -> None:
    """Raise :class:`EncodeError` naming ``field`` unless ``bounds[0] <= value <= bounds[1]``."""
    if not bounds[0] <= value <= bounds[1]:
        raise EncodeError(field, value, f"must be in [{bounds[0]}, {bounds[1]}]")
