"""Faults the emulator can inject, from config at start and through its API while running.

Link faults act on frames between the daemon and the drives; joint faults on one drive; bus
faults on the whole bus. Reactions are the drive's, as real firmware behaves: a drive fault
disables torque and is reported in the protocol's own way (MIT error byte; CiA 402 EMCY and
the FAULT state), a silent drive neither receives nor sends, a rebooting drive comes back in
its initial state (MIT: not in motor mode; CiA 402: boot-up, pre-operational).
"""

import enum
from dataclasses import dataclass, field
from typing import Literal

from exohil.config_loader import check_non_negative
from exohil.errors import ConfigError


class DriveFault(enum.Enum):
    """Fault conditions a drive can report."""

    NONE = "none"
    OVER_TEMPERATURE = "over_temperature"
    OVER_CURRENT = "over_current"
    UNDER_VOLTAGE = "under_voltage"


DriveFaultName = Literal["none", "over_temperature", "over_current", "under_voltage"]


def _check_rate(name: str, value: float) -> None:
    if not 0.0 <= value < 1.0:
        raise ConfigError(name, f"must be a probability in [0, 1), got {value!r}")


@dataclass(frozen=True, slots=True)
class LinkFaults:
    """Frame-level faults between daemon and drives.

    Attributes:
        drop_rate_to_drive: Probability that a frame from the daemon is lost.
        drop_rate_to_daemon: Probability that a frame from a drive is lost.
        latency_s: Added one-way delay in each direction.
        jitter_s: Extra uniform random delay in [0, jitter_s] per frame (may reorder frames).
        duplicate_rate: Probability that a drive's frame is sent twice.
        corrupt_rate_to_daemon: Probability that one random bit of a drive's frame is flipped
            on its way (a faulty transceiver or gateway: the frame still arrives, wrong).
    """

    drop_rate_to_drive: float = 0.0
    drop_rate_to_daemon: float = 0.0
    latency_s: float = 0.0
    jitter_s: float = 0.0
    duplicate_rate: float = 0.0
    corrupt_rate_to_daemon: float = 0.0

    def __post_init__(self) -> None:
        _check_rate("drop_rate_to_drive", self.drop_rate_to_drive)
        _check_rate("drop_rate_to_daemon", self.drop_rate_to_daemon)
        check_non_negative("latency_s", self.latency_s)
        check_non_negative("jitter_s", self.jitter_s)
        _check_rate("duplicate_rate", self.duplicate_rate)
        _check_rate("corrupt_rate_to_daemon", self.corrupt_rate_to_daemon)


@dataclass(frozen=True, slots=True)
class JointFaults:
    """Faults of one drive present from the start of a run.

    Attributes:
        stuck_encoder: The reported position freezes (velocity estimate goes to 0).
        drive_fault: A fault the drive reports and reacts to.
        silent: The drive neither receives nor sends.
    """

    stuck_encoder: bool = False
    drive_fault: DriveFaultName = "none"
    silent: bool = False


@dataclass(frozen=True, slots=True)
class FaultParams:
    """The ``emulator.faults`` config section.

    Attributes:
        link: Link faults.
        joints: Per-joint faults (joint 1, joint 2).
        babble_rate_hz: Garbage frames per second on the drives' ids (random length/bytes).
        error_frame_rate_hz: Error frames per second (virtual bus only: SocketCAN does not let
            user space send error frames, so on vcan this fault is unavailable).
    """

    link: LinkFaults = field(default_factory=LinkFaults)
    joints: tuple[JointFaults, JointFaults] = (JointFaults(), JointFaults())
    babble_rate_hz: float = 0.0
    error_frame_rate_hz: float = 0.0

    def __post_init__(self) -> None:
        check_non_negative("babble_rate_hz", self.babble_rate_hz)
        check_non_negative("error_frame_rate_hz", self.error_frame_rate_hz)
