"""The ``bus:`` config section: which python-can bus to open (validated at load time)."""

from dataclasses import dataclass

from exohil.config_loader import check_positive
from exohil.errors import ConfigError


@dataclass(frozen=True, slots=True)
class BusParams:
    """The ``bus:`` section: which python-can bus to open.

    Attributes:
        interface: python-can interface name (``socketcan``, ``virtual``, ``pcan``, ...).
        channel: Channel (``can0``, ``vcan0``, a virtual bus name, ...).
        bitrate_bps: Nominal bitrate (ignored by ``socketcan``/``virtual``: set it with ip link).
        fd: Open the bus in CAN FD mode.
        install_filters: Install driver/kernel filters for the configured ids.
        receive_own_messages: Deliver our own frames back (for loopback tests only).
    """

    interface: str = "virtual"
    channel: str = "exohil"
    bitrate_bps: int = 1_000_000
    fd: bool = False
    install_filters: bool = True
    receive_own_messages: bool = False

    def __post_init__(self) -> None:
        from can import VALID_INTERFACES  # noqa: PLC0415 - keeps config import light

        if self.interface not in VALID_INTERFACES:
            known = ", ".join(sorted(VALID_INTERFACES))
            raise ConfigError(
                "interface", f"unknown python-can interface {self.interface!r} (known: {known})"
            )
        check_positive("bitrate_bps", self.bitrate_bps)
