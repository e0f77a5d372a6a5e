"""When the garbage collector runs during a daemon run: only where a tick has slack.

CPython's automatic collector runs whenever enough container objects were allocated, on
whichever thread allocated the last one, for as long as the collection takes; a full
(generation 2) collection walks every tracked object of the process. :class:`GcPolicy`
takes that timing away from the allocator:

* :meth:`GcPolicy.start` (after start-up, before the loop runs) collects once, moves every
  object alive then into the permanent generation (``gc.freeze()``: never walked again) and
  turns automatic collection off;
* :meth:`GcPolicy.after_tick` (the loop's ``on_tick``) runs a young (generation 0, every
  ``gen1_every``-th time generation 1) collection once ``young_threshold`` container
  allocations are pending and the time left before the next deadline is at least
  ``min_slack_s`` and ``young_margin`` × the young collections' usual pause (a running mean);
  a full collection only when the time left exceeds ``full_margin`` × the
  last full collection's pause (the first one: when it is at least ``first_full_slack_s``),
  at most every ``full_every_s``. Past ``young_limit`` pending allocations (no slack for a
  long time) a young collection runs anyway, so memory stays bounded;
* :meth:`GcPolicy.stop` unfreezes and turns automatic collection back on.

It counts the collections it ran and keeps the longest pause of each generation.
"""

import gc
import time
from collections.abc import Callable
from dataclasses import dataclass, field


@dataclass
class GcPolicy:
    """Collections in the loop's slack (see the module docstring).

    Args:
        young_threshold: Pending container allocations that ask for a young collection.
        young_limit: Pending allocations after which one runs without slack.
        gen1_every: Every this many young collections, collect generation 1 too.
        min_slack_s: Time left before the next deadline a young collection needs at least, s.
        young_margin: A young collection also needs this many times the running mean of the
            young pauses left.
        full_every_s: Shortest time between two full collections, s.
        first_full_slack_s: Time left the first full collection needs, s.
        full_margin: A full collection needs this many times the last one's pause left.
        clock: Monotonic clock, s (times the pauses and spaces the full collections).

    Attributes:
        collections: Collections run, per generation.
        worst_pause_s: Longest pause of a collection run, per generation, s.
        forced: Young collections run without slack (``young_limit`` reached).
    """

    young_threshold: int = 2000
    young_limit: int = 50_000
    gen1_every: int = 10
    min_slack_s: float = 300e-6
    young_margin: float = 2.0
    full_every_s: float = 60.0
    first_full_slack_s: float = 600e-6
    full_margin: float = 2.0
    clock: Callable[[], float] = time.perf_counter
    collections: list[int] = field(default_factory=lambda: [0, 0, 0])
    worst_pause_s: list[float] = field(default_factory=lambda: [0.0, 0.0, 0.0])
    forced: int = 0
    _young: int = 0
    _last_full_s: float = 0.0
    _full_pause_s: float | None = None
    _young_pause_s: float = 0.0
    _was_enabled: bool = True
    _active: bool = False

    def start(self) -> float:
        """Collect, freeze what is alive, turn automatic collection off; returns the pause, s."""
        self._was_enabled = gc.isenabled()
        started = self.clock()
        gc.collect()
        gc.freeze()
        gc.disable()
        self._active = True
        self._last_full_s = self.clock()
        return self._last_full_s - started

    def after_tick(self, slack_s: float) -> None:
        """Collect if allocations are pending and ``slack_s`` (time left before the next
        deadline, s) allows.

        Real-time: one ``gc.get_count()`` when nothing is due.
        """
        if not self._active:
            return
        pending = gc.get_count()[0]
        if pending < self.young_threshold:
            return
        now = self.clock()
        if now - self._last_full_s >= self.full_every_s:
            needed = (
                self.first_full_slack_s
                if self._full_pause_s is None
                else self.full_margin * self._full_pause_s
            )
            if slack_s >= needed:
                self._full_pause_s = self._collect(2, now)
                self._last_full_s = self.clock()
                return
        fits = slack_s >= max(self.min_slack_s, self.young_margin * self._young_pause_s)
        if fits or pending >= self.young_limit:
            if not fits:
                self.forced += 1
            self._young += 1
            pause = self._collect(1 if self._young % self.gen1_every == 0 else 0, now)
            self._young_pause_s += 0.1 * (pause - self._young_pause_s)

    def _collect(self, generation: int, now: float) -> float:
        gc.collect(generation)
        pause = self.clock() - now
        self.collections[generation] += 1
        self.worst_pause_s[generation] = max(self.worst_pause_s[generation], pause)
        return pause

    def stop(self) -> None:
        """Unfreeze, turn automatic collection back on (if it was on at :meth:`start`); safe
        to call twice."""
        if self._active:
            self._active = False
            gc.unfreeze()
            if self._was_enabled:
                gc.enable()

    def describe(self) -> str:
        """One line: collections and worst pauses per generation."""
        parts = [
            f"gen {g}: {n} (worst {1e3 * w:.2f} ms)"
            for g, (n, w) in enumerate(zip(self.collections, self.worst_pause_s, strict=True))
        ]
        forced = f"; {self.forced} without slack" if self.forced else ""
        return "collections in the loop's slack: " + ", ".join(parts) + forced
