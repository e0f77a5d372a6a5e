"""CiA 402 homing on the current position: the SDO steps ``exohil zero`` runs (pure data).

CiA 402 (IEC 61800-7-201) homing mode (0x6060 = 6) with method 37 (35 before version 4 of the
profile: both "the current position is the home position", no motion): the drive is enabled
(controlword 0x06 → 0x07 → 0x0F), bit 4 of the controlword (homing operation start) is
raised, and the drive reports homing attained (statusword bit 12) with target reached
(bit 10), or homing error (bit 13). Home offset 0x607C says what the drive counts at the home
position; drives differ on its sign convention (the profile's "zero = home + offset" against
"position actual := home offset"), so ``exohil zero`` does not rely on it: it reads the
position actual value 0x6064 back afterwards, and the calibration takes whatever the drive
now reports. Then the drive is disabled again (0x06, DISABLE VOLTAGE) and mode 10 (cyclic
synchronous torque) restored; the daemon's start-up writes the rest.

The steps are :class:`~drives.cia402_startup.SdoWrite` / ``SdoRead`` values, checked against
the object dictionary like the start-up's (:func:`drives.cia402_od.check_sequence`).
"""

import enum
from typing import Final

from drives.cia402 import ObjectIndex, OperationMode
from drives.cia402_startup import SdoRead, SdoWrite

HOMING_START_BIT: Final = 0x0010
"""Controlword bit 4 in homing mode: start homing on its rising edge."""


class HomingMethod(enum.IntEnum):
    """0x6098 methods on the current position (no motion)."""

    CURRENT_POSITION = 37
    CURRENT_POSITION_LEGACY = 35
    """The same before CiA 402 v4; some drives know only this one."""


class HomingStatus(enum.IntFlag):
    """Statusword bits in homing mode."""

    TARGET_REACHED = 0x0400
    HOMING_ATTAINED = 0x1000
    HOMING_ERROR = 0x2000


def _controlword(value: int, what: str) -> SdoWrite:
    return SdoWrite(ObjectIndex.CONTROLWORD, 0, value, 2, description=what)


def homing_steps(method: HomingMethod, home_offset_counts: int) -> tuple[SdoWrite, ...]:
    """The writes up to and including the start of homing (then poll :data:`STATUSWORD`).

    Args:
        method: 37, or 35 for older drives.
        home_offset_counts: 0x607C, position units.
    """
    return (
        SdoWrite(
            ObjectIndex.MODES_OF_OPERATION, 0, OperationMode.HOMING, 1, True, "mode 6 (homing)"
        ),
        SdoWrite(ObjectIndex.HOMING_METHOD, 0, method, 1, True, f"homing method {int(method)}"),
        SdoWrite(ObjectIndex.HOME_OFFSET, 0, home_offset_counts, 4, True, "home offset"),
        _controlword(0x0006, "shutdown"),
        _controlword(0x0007, "switch on"),
        _controlword(0x000F, "enable operation"),
        _controlword(0x000F | HOMING_START_BIT, "start homing (bit 4)"),
    )


STATUSWORD: Final = SdoRead(ObjectIndex.STATUSWORD, 0, 2, description="statusword")
POSITION_ACTUAL: Final = SdoRead(
    ObjectIndex.POSITION_ACTUAL_VALUE, 0, 4, True, "position actual value"
)
IDENTITY: Final = tuple(
    SdoRead(ObjectIndex.IDENTITY, sub, 4, description=what)
    for sub, what in ((1, "vendor id"), (2, "product code"), (3, "revision"), (4, "serial"))
)
"""The identity object's four entries, read to record which drive was calibrated."""

AFTER_HOMING: Final = (
    _controlword(0x0006, "shutdown (end homing)"),
    _controlword(0x0000, "disable voltage"),
    SdoWrite(
        ObjectIndex.MODES_OF_OPERATION,
        0,
        OperationMode.CYCLIC_SYNCHRONOUS_TORQUE,
        1,
        True,
        "mode 10 (CST) again",
    ),
)


def homing_outcome(statusword: int) -> bool | None:
    """True: homing attained (bits 12 and 10); False: homing error (bit 13); None: still
    running."""
    if statusword & HomingStatus.HOMING_ERROR:
        return False
    attained = HomingStatus.HOMING_ATTAINED | HomingStatus.TARGET_REACHED
    if statusword & attained == attained:
        return True
    return None


def identity_text(values: tuple[int, int, int, int]) -> str:
    """``vendor:product:revision:serial`` in hex, as the calibration file records it."""
    return ":".join(f"{v:08X}" for v in values)
