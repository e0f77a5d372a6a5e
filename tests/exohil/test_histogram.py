"""The log-spaced latency histogram against the exact sorted-list statistics."""

import random
import statistics

import pytest

from exohil.histogram import LogHistogram


def exact(data: list[float], q: float) -> float:
    """The percentile ``LoopStats`` printed before the histogram: rank ``int(q·n)``."""
    ordered = sorted(data)
    return ordered[min(len(ordered) - 1, int(q * len(ordered)))]


def _samples(kind: str, n: int, rng: random.Random) -> list[float]:
    if kind == "lognormal":  # lateness-like: tens of µs with a long tail
        return [rng.lognormvariate(4.0, 1.0) for _ in range(n)]
    if kind == "bimodal":  # compute-like with rare stalls of milliseconds
        return [
            rng.gauss(80.0, 5.0) if rng.random() < 0.99 else rng.uniform(2e3, 3e4) for _ in range(n)
        ]
    return [rng.uniform(-3.0, 200.0) for _ in range(n)]  # a few early wake-ups below 1 µs


@pytest.mark.parametrize("kind", ["lognormal", "bimodal", "uniform"])
@pytest.mark.parametrize("n", [1, 2, 7, 1000, 50_000])
def test_percentiles_within_the_resolution(kind: str, n: int) -> None:
    """Median, p99, p99.9 within 0.5 % (≥ 1 µs) or (1 µs − min)/2 below; max, min exact."""
    rng = random.Random(n * 31 + len(kind))
    data = _samples(kind, n, rng)
    hist = LogHistogram()
    for v in data:
        hist.add(v)

    def close(got: float, want: float) -> bool:
        if want >= hist.low:
            return abs(got - want) <= 0.005 * want
        return abs(got - want) <= 0.5 * (hist.low - hist.minimum)

    for q in (0.0, 0.5, 0.9, 0.99, 0.999, 1.0):
        assert close(hist.percentile(q), exact(data, q)), q
    assert close(hist.median(), statistics.median(data))  # even n: the mean of two, each close
    assert hist.maximum == max(data) and hist.minimum == min(data)
    assert hist.count == n and hist.last == data[-1]
    assert hist.total == pytest.approx(sum(data))


def test_the_size_is_fixed() -> None:
    """A million values later the histogram has as many bins as at the start."""
    hist = LogHistogram()
    bins = hist.bins
    rng = random.Random(1)
    for _ in range(1_000_000 // 10):
        for _ in range(10):
            hist.add(rng.expovariate(0.01))
    assert hist.bins == bins == 1622  # 1 % bins over 1 µs .. 10 s, plus under- and overflow


def test_values_above_the_range_share_the_last_bin_reported_as_the_maximum() -> None:
    hist = LogHistogram(high=1000.0)
    for v in (10.0, 5e4, 2e5):
        hist.add(v)
    assert hist.percentile(1.0) == 2e5 and hist.percentile(0.5) == 2e5


def test_empty() -> None:
    hist = LogHistogram()
    assert hist.percentile(0.99) == hist.median() == hist.maximum == 0.0 and len(hist) == 0


def test_bad_range() -> None:
    with pytest.raises(ValueError):
        LogHistogram(low=0.0)
