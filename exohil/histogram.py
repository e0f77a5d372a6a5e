"""A fixed-size histogram with log-spaced bins, for latency statistics of runs of any length.

Bin 0 holds values below ``low``; bin i ≥ 1 holds [low·g^(i−1), low·g^i) with
g = 1 + ``resolution``; the last bin also holds everything above ``high``. A percentile is
the geometric middle of the bin its rank falls in, clamped to the exact minimum and maximum
seen, so it is within ``resolution``/2 (relative) of the value the sorted list would give for
values in [low, high], and within (``low`` − minimum)/2 (absolute) below ``low``. The
minimum, maximum, count, sum and the last value are exact.

Pure: stdlib only, no clock, no I/O; a later telemetry process can keep the same histograms
from the records it reads.
"""

import math


class LogHistogram:
    """Counts of values in log-spaced bins (constant memory, O(1) per value).

    Args:
        low: Lower edge of the first log bin (values below share bin 0).
        high: Values from here up share the last bin.
        resolution: Relative width of a bin (0.01: each bin is 1 % wider than the previous).

    Attributes:
        count: Values added.
        total: Their sum.
        minimum, maximum: Exact extremes (0.0 before the first value).
        last: The newest value (0.0 before the first).
    """

    __slots__ = (
        "_bins",
        "_inv_log_g",
        "_sqrt_g",
        "count",
        "high",
        "last",
        "low",
        "maximum",
        "minimum",
        "resolution",
        "total",
    )

    def __init__(self, low: float = 1.0, high: float = 1e7, resolution: float = 0.01) -> None:
        if not (0.0 < low < high and resolution > 0.0):
            raise ValueError(f"need 0 < low < high and resolution > 0: {low}, {high}, {resolution}")
        self.low = low
        self.high = high
        self.resolution = resolution
        g = 1.0 + resolution
        self._inv_log_g = 1.0 / math.log(g)
        self._sqrt_g = math.sqrt(g)
        self._bins = [0] * (math.ceil(math.log(high / low) * self._inv_log_g) + 2)
        self.count = 0
        self.total = 0.0
        self.minimum = 0.0
        self.maximum = 0.0
        self.last = 0.0

    @property
    def bins(self) -> int:
        """Number of bins (fixed at construction)."""
        return len(self._bins)

    def add(self, value: float) -> None:
        """Count ``value``.

        Real-time: one logarithm and a list increment; no allocation beyond the int and float
        results.
        """
        if value < self.low:
            i = 0
        else:
            i = min(len(self._bins) - 1, 1 + int(math.log(value / self.low) * self._inv_log_g))
        self._bins[i] += 1
        if self.count == 0 or value < self.minimum:
            self.minimum = value
        if self.count == 0 or value > self.maximum:
            self.maximum = value
        self.count += 1
        self.total += value
        self.last = value

    def _at_rank(self, rank: int) -> float:
        """The value of the ``rank``-th smallest (0-based) to within the bin's resolution."""
        seen = 0
        i = 0
        for n in self._bins:
            seen += n
            if seen > rank:
                break
            i += 1
        if i == 0:
            middle = 0.5 * (self.minimum + self.low)
        elif i == len(self._bins) - 1:
            middle = self.maximum
        else:
            middle = self.low * (1.0 + self.resolution) ** (i - 1) * self._sqrt_g
        return min(self.maximum, max(self.minimum, middle))

    def percentile(self, q: float) -> float:
        """The value at rank ``min(n − 1, int(q·n))`` of the sorted values (0.0 if empty)."""
        if self.count == 0:
            return 0.0
        return self._at_rank(min(self.count - 1, int(q * self.count)))

    def median(self) -> float:
        """The median (the mean of the middle two for an even count; 0.0 if empty)."""
        n = self.count
        if n == 0:
            return 0.0
        if n % 2:
            return self._at_rank(n // 2)
        return 0.5 * (self._at_rank(n // 2 - 1) + self._at_rank(n // 2))

    def __len__(self) -> int:
        return self.count
