"""How the loop waits for a deadline: sleep, or sleep then spin (``daemon.spin``)."""

import threading

import pytest

from exohil.app import loop_wait
from exohil.config import parse_config
from exohil.daemon.loop import sleep_until, spin_waiter
from exohil.daemon.params import DaemonParams
from exohil.errors import ConfigError


class FakeClock:
    """A clock that a wait advances: ``stop.wait(s)`` sleeps s (plus the OS's lateness),
    each clock read while spinning costs ``read_s``."""

    def __init__(self, lateness_s: float, read_s: float) -> None:
        self.now = 0.0
        self.lateness_s = lateness_s
        self.read_s = read_s
        self.reads = 0
        self.slept: list[float] = []

    def __call__(self) -> float:
        self.reads += 1
        self.now += self.read_s
        return self.now


class FakeStop(threading.Event):
    def __init__(self, clock: FakeClock) -> None:
        super().__init__()
        self.clock = clock

    def wait(self, timeout: float | None = None) -> bool:
        assert timeout is not None
        self.clock.slept.append(timeout)
        self.clock.now += timeout + self.clock.lateness_s
        return False


def test_spinning_ends_at_the_deadline_whatever_the_oss_lateness_below_spin_s() -> None:
    """Sleep to 200 µs before the deadline; the OS wakes it 150 µs late; the spin reads the
    clock until the deadline: the wait ends within one clock read of it."""
    clock = FakeClock(lateness_s=150e-6, read_s=1e-6)
    wait = spin_waiter(200e-6)
    wait(1.0, clock, FakeStop(clock))
    assert clock.slept == [pytest.approx(1.0 - 200e-6 - 1e-6)]
    assert 1.0 <= clock.now <= 1.0 + 1e-6
    assert clock.reads > 40  # it spun through the 50 µs left


def test_a_plain_sleep_ends_as_late_as_the_os_wakes_it() -> None:
    clock = FakeClock(lateness_s=150e-6, read_s=1e-6)
    sleep_until(1.0, clock, FakeStop(clock))
    assert clock.now == pytest.approx(1.0 + 150e-6)


def test_past_the_deadline_neither_sleeps() -> None:
    clock = FakeClock(lateness_s=0.0, read_s=1e-6)
    clock.now = 2.0
    spin_waiter(200e-6)(1.0, clock, FakeStop(clock))
    assert clock.slept == [] and clock.reads == 2


def test_always_and_never_choose_the_wait() -> None:
    assert loop_wait(DaemonParams(spin="never")) is sleep_until
    assert loop_wait(DaemonParams(spin="always")) is not sleep_until


@pytest.mark.parametrize(
    ("daemon", "message"),
    [
        ({"spin": "fast"}, "daemon.spin: must be one of 'auto', 'always', 'never'"),
        ({"spin_s": 0.002}, "daemon.spin_s: must be in \\(0, one period = 0.001 s\\)"),
        ({"spin_s": 0.0}, "daemon.spin_s"),
    ],
)
def test_a_bad_spin_setting_names_its_key(daemon: dict[str, object], message: str) -> None:
    with pytest.raises(ConfigError, match=message):
        parse_config({"daemon": daemon})
