"""The ``telemetry:`` config section: how ``exohil run`` records (no I/O here)."""

import re
from dataclasses import dataclass

from exohil.config_loader import check_positive
from exohil.errors import ConfigError

#: A size as Rerun's ``--server-memory-limit`` takes it: bytes with a unit, or % of the RAM.
_MEMORY_LIMIT = re.compile(r"^\d+(\.\d+)?(B|kB|KB|KiB|MB|MiB|GB|GiB|TB|TiB|%)$")

#: What a served web viewer's gRPC server keeps for browsers that connect later (Rerun's own
#: default is 1 GiB); past it the oldest data is dropped.
DEFAULT_SERVER_MEMORY_LIMIT = "256MiB"


@dataclass(frozen=True, slots=True)
class TelemetryParams:
    """How a run's telemetry buffers, batches and segments its files.

    Attributes:
        segment_minutes: The recording (``.rrd``) and the CAN log start a new file after this
            much run time, minutes (``recording.001.rrd``, ``can.001.log``, …); None: one file
            each however long the run.
        buffer_s: How far the telemetry process may fall behind the loop before ticks are
            lost, s (the tick ring holds ``buffer_s`` × the loop's rate records).
        batch_rate_hz: How often the telemetry process sends a batch to the dashboard and
            flushes the files, Hz: a killed process loses at most ``1 / batch_rate_hz`` s.
        server_memory_limit: How much of the run the served web viewer's gRPC server
            (``--rerun serve``) keeps for browsers that connect later, as Rerun's
            ``--server-memory-limit`` takes it (``"256MiB"``, ``"2GB"``, ``"5%"`` of the RAM):
            past it the oldest data is dropped. Rerun's own default is 1 GiB.
    """

    segment_minutes: float | None = 10.0
    buffer_s: float = 5.0
    batch_rate_hz: float = 2.0
    server_memory_limit: str = DEFAULT_SERVER_MEMORY_LIMIT

    def __post_init__(self) -> None:
        if self.segment_minutes is not None:
            check_positive("segment_minutes", self.segment_minutes)
        check_positive("buffer_s", self.buffer_s)
        if not 1.0 <= self.batch_rate_hz <= 50.0:
            raise ConfigError("batch_rate_hz", f"must be in [1, 50], got {self.batch_rate_hz}")
        if not _MEMORY_LIMIT.match(self.server_memory_limit):
            raise ConfigError(
                "server_memory_limit",
                f"must be a size such as 256MiB, 2GB or 5%, got {self.server_memory_limit!r}",
            )
        if self.buffer_s * self.batch_rate_hz < 2.0:
            raise ConfigError(
                "buffer_s",
                f"must hold at least two batches (buffer_s × batch_rate_hz >= 2), got "
                f"{self.buffer_s} s at {self.batch_rate_hz} Hz",
            )
