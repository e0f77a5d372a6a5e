"""The daemon's log as things happen: mode changes, latched faults, bus events.

Called after each tick by the run's shell (never from the pure core): it logs the core's new
mode changes (a change into FAULT at ERROR level, with the trips that caused it) and the
transport's events (send failures, error frames, malformed frames, unknown ids) at WARNING.
A babbling node can cause an event every frame, so events are rate limited per kind: at most
one line per ``interval_s`` of the loop's clock, which says how many were folded into it.
"""

import logging
from dataclasses import dataclass, field

from exohil.daemon.loop import ControlLoop
from exohil.modes import Mode

log = logging.getLogger("exohil.daemon")


@dataclass
class RunLog:
    """Logs what changed since the previous call (mode changes, transport events).

    Args:
        interval_s: Shortest time between two log lines of one kind of transport event, s.
    """

    interval_s: float = 1.0
    _changes_seen: int = 0
    _next_s: dict[str, float] = field(default_factory=dict)
    _folded: dict[str, int] = field(default_factory=dict)

    def __call__(self, loop: ControlLoop) -> None:
        """Log the mode changes and transport events since the last call."""
        changes = loop.core.changes
        while self._changes_seen < len(changes):
            change = changes[self._changes_seen]
            self._changes_seen += 1
            level = logging.ERROR if change.new is Mode.FAULT else logging.INFO
            log.log(
                level,
                "tick %d: %s -> %s (%s)",
                change.tick,
                change.old.value,
                change.new.value,
                change.reason,
            )
        for event in loop.transport.take_events():
            kind = event.kind
            if event.t_s < self._next_s.get(kind, float("-inf")):
                self._folded[kind] = self._folded.get(kind, 0) + 1
                continue
            folded = self._folded.pop(kind, 0)
            self._next_s[kind] = event.t_s + self.interval_s
            more = f" ({folded} more since the last {kind} line)" if folded else ""
            log.warning("bus: %s: %s%s", kind, event.detail, more)

    def finish(self, loop: ControlLoop) -> None:
        """After the loop closed: log what is left (the closing mode change, folded counts)."""
        self(loop)
        for kind, folded in sorted(self._folded.items()):
            log.warning("bus: %d more %s events since the last %s line", folded, kind, kind)
        self._folded.clear()
