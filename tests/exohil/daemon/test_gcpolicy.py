"""The garbage-collection policy of ``exohil run``: frozen start-up, collections in the slack."""

import gc
from collections.abc import Iterator

import pytest

from exohil.daemon.gcpolicy import GcPolicy


class Clock:
    def __init__(self) -> None:
        self.now = 0.0

    def __call__(self) -> float:
        return self.now


@pytest.fixture
def restore_gc() -> Iterator[None]:
    """Leave the interpreter's collector as it was."""
    enabled = gc.isenabled()
    yield
    gc.unfreeze()
    if enabled:
        gc.enable()


def _garbage(n: int) -> None:
    """Allocate ``n`` containers that die at once (pending gen-0 allocations without
    retained memory: each list holds itself, so only the collector frees it)."""
    for _ in range(n):
        cycle: list[object] = []
        cycle.append(cycle)


def test_start_freezes_start_up_objects_and_turns_automatic_collection_off(
    restore_gc: None,
) -> None:
    policy = GcPolicy()
    policy.start()
    assert not gc.isenabled()
    assert gc.get_freeze_count() > 1000  # the interpreter, exohil, the test run: frozen
    assert gc.get_count()[0] < 100
    policy.stop()
    assert gc.isenabled() and gc.get_freeze_count() == 0
    policy.stop()  # twice: nothing more
    assert gc.isenabled()


def test_a_young_collection_runs_only_with_slack(restore_gc: None) -> None:
    clock = Clock()
    policy = GcPolicy(young_threshold=500, young_limit=10_000, min_slack_s=300e-6, clock=clock)
    policy.start()
    _garbage(600)
    policy.after_tick(100e-6)  # pending, but too little left before the deadline
    assert policy.collections == [0, 0, 0]
    policy.after_tick(500e-6)
    assert policy.collections == [1, 0, 0]
    assert gc.get_count()[0] < 500  # the cycles were freed
    policy.after_tick(500e-6)  # nothing pending: nothing to do
    assert policy.collections == [1, 0, 0]
    policy.stop()


def test_without_slack_a_young_collection_runs_at_the_limit(restore_gc: None) -> None:
    """A loop that never has slack still bounds the pending garbage (counted as forced)."""
    policy = GcPolicy(young_threshold=500, young_limit=2000, clock=Clock())
    policy.start()
    _garbage(1000)
    policy.after_tick(0.0)
    assert policy.collections == [0, 0, 0]
    _garbage(1500)
    policy.after_tick(0.0)
    assert policy.collections == [1, 0, 0] and policy.forced == 1
    policy.stop()


def test_every_nth_young_collection_is_generation_1(restore_gc: None) -> None:
    policy = GcPolicy(young_threshold=100, gen1_every=3, clock=Clock())
    policy.start()
    for _ in range(6):
        _garbage(200)
        policy.after_tick(1e-3)
    assert policy.collections == [4, 2, 0]
    policy.stop()


def test_a_full_collection_waits_for_its_period_and_enough_slack(restore_gc: None) -> None:
    """The first needs ``first_full_slack_s``, later ones ``full_margin`` × the last pause."""
    clock = Clock()
    policy = GcPolicy(
        young_threshold=100, full_every_s=60.0, first_full_slack_s=600e-6, clock=clock
    )
    policy.start()
    _garbage(200)
    clock.now = 30.0
    policy.after_tick(1e-3)  # too early for a full one: a young one
    assert policy.collections == [1, 0, 0]
    _garbage(200)
    clock.now = 61.0
    policy.after_tick(400e-6)  # due, but too little slack for the first: a young one
    assert policy.collections == [2, 0, 0]
    _garbage(200)
    policy.after_tick(700e-6)
    assert policy.collections == [2, 0, 1]
    # the simulated clock did not move during it: a 0 s pause, so any slack fits the next
    assert policy.worst_pause_s[2] == 0.0
    assert "gen 2: 1" in policy.describe()
    policy.stop()


class SlowClock(Clock):
    """Each read is 0.5 ms after the previous one (every collection pauses 0.5 ms)."""

    def __call__(self) -> float:
        self.now += 0.5e-3
        return self.now


def test_young_collections_need_slack_for_their_usual_pause(restore_gc: None) -> None:
    """After ten pauses of 0.5 ms (running mean 0.33 ms), 0.5 ms of slack no longer fits one
    (2 × the mean)."""
    policy = GcPolicy(young_threshold=100, min_slack_s=50e-6, young_margin=2.0, clock=SlowClock())
    policy.start()
    for _ in range(10):
        _garbage(200)
        policy.after_tick(10e-3)
    assert policy.collections[0] + policy.collections[1] == 10
    assert policy.worst_pause_s[0] == pytest.approx(0.5e-3)
    _garbage(200)
    policy.after_tick(0.5e-3)
    assert sum(policy.collections) == 10
    policy.stop()
