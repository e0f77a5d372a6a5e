"""The daemon's log and its record of events as things happen: requests, mode changes, faults.

Called after each tick by the run's shell (never from the pure core): it logs the operator
requests the core was given, its new mode changes (a change into FAULT at ERROR level, with the
trips that caused it) and the transport's events (send failures, error frames, malformed
frames, unknown ids) at WARNING. A babbling node can cause an event every frame, so transport
events are rate limited per kind: at most one line per ``interval_s`` of the loop's clock,
which says how many were folded into it.

With a ``record`` callback, every request, mode change and latched fault also becomes one JSON
object (:func:`request_entry`, :func:`change_entry`, :func:`fault_entry`): ``exohil run``
writes them to the run folder's ``events.jsonl`` through :class:`JsonLinesFile` (a writer
thread: the loop thread only queues them), and ``exohil replay`` reads the requests back to
re-deliver them at the same ticks. Times in it are run-relative: seconds since the daemon
started (its first mode change, the origin of every time the run prints).
"""

import json
import logging
import math
import queue
import threading
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import IO

from exohil.daemon.core import FaultRecord, ModeChange
from exohil.daemon.loop import ControlLoop
from exohil.daemon.requests import DeliveredRequest, request_to_json
from exohil.modes import Mode

log = logging.getLogger("exohil.daemon")

Entry = dict[str, object]


def _finite(x: float) -> float | None:
    return x if math.isfinite(x) else None


def request_entry(d: DeliveredRequest, origin_s: float) -> Entry:
    """The ``events.jsonl`` object of a delivered request."""
    return {
        "kind": "request",
        "tick": d.tick,
        "t_s": d.t_s - origin_s,
        "request": request_to_json(d.request),
        "accepted": d.accepted,
        "message": d.message,
    }


def change_entry(c: ModeChange, origin_s: float) -> Entry:
    """The ``events.jsonl`` object of a mode change."""
    return {
        "kind": "mode",
        "tick": c.tick,
        "t_s": c.t_s - origin_s,
        "from": c.old.value,
        "to": c.new.value,
        "reason": c.reason,
    }


def fault_entry(f: FaultRecord, origin_s: float) -> Entry:
    """The ``events.jsonl`` object of a latched fault (``position_rad`` null: a system fault)."""
    return {
        "kind": "fault",
        "tick": f.tick,
        "t_s": f.t_s - origin_s,
        "fault": f.kind.value,
        "joint": f.joint,
        "detail": f.detail,
        "position_rad": _finite(f.position_rad),
        "after_gap": f.after_gap,
    }


def read_requests(path: Path) -> dict[int, list[Mapping[str, object]]]:
    """The recorded requests of an ``events.jsonl``, by tick (their JSON, in delivery order).

    A last line cut off (the daemon was killed while writing it) is skipped.

    Raises:
        ValueError: a line other than the last is not a JSON object (says which).
    """
    by_tick: dict[int, list[Mapping[str, object]]] = {}
    lines = path.read_text(encoding="utf-8").splitlines()
    for number, line in enumerate(lines, 1):
        if not line.strip():
            continue
        try:
            entry = json.loads(line)
        except ValueError as exc:
            if number == len(lines):
                log.warning("%s:%d: a cut-off last line skipped", path, number)
                break
            raise ValueError(f"{path}:{number}: not JSON: {exc}") from exc
        if not isinstance(entry, dict):
            raise ValueError(f"{path}:{number}: not a JSON object")
        if entry.get("kind") != "request":
            continue
        tick, request = entry.get("tick"), entry.get("request")
        if not isinstance(tick, int) or not isinstance(request, dict):
            raise ValueError(f"{path}:{number}: a request entry needs 'tick' and 'request'")
        by_tick.setdefault(tick, []).append(request)
    return by_tick


class JsonLinesFile:
    """Appends JSON objects to a file, one per line, from a writer thread.

    :meth:`write` only queues (safe on the loop thread: no I/O, no formatting); the thread
    writes and flushes each line, so a killed daemon leaves every line written before it.
    """

    def __init__(self, path: Path) -> None:
        self.path = path
        self._file: IO[str] = path.open("a", encoding="utf-8")
        self._queue: queue.SimpleQueue[Entry | None] = queue.SimpleQueue()
        self._thread = threading.Thread(target=self._run, name="exohil-events", daemon=True)
        self._thread.start()
        self._closed = False

    def write(self, entry: Entry) -> None:
        """Queue one object."""
        self._queue.put(entry)

    def _run(self) -> None:
        while (entry := self._queue.get()) is not None:
            self._file.write(json.dumps(entry, ensure_ascii=False) + "\n")
            self._file.flush()

    def close(self, timeout_s: float = 5.0) -> None:
        """Write what is queued and close the file; safe to call twice."""
        if self._closed:
            return
        self._closed = True
        self._queue.put(None)
        self._thread.join(timeout_s)
        self._file.close()


@dataclass
class RunLog:
    """Logs (and records) what changed since the previous call.

    Args:
        interval_s: Shortest time between two log lines of one kind of transport event, s.
        record: Where each request, mode change and fault goes as a JSON object (None: logged
            only).
    """

    interval_s: float = 1.0
    record: Callable[[Entry], None] | None = None
    origin_s: float | None = None
    _changes_seen: int = 0
    _requests_seen: int = 0
    _faults_seen: int = 0
    _next_s: dict[str, float] = field(default_factory=dict)
    _folded: dict[str, int] = field(default_factory=dict)

    def __call__(self, loop: ControlLoop) -> None:
        """Log the requests, mode changes and transport events since the last call.

        Real-time: three length comparisons when nothing changed.
        """
        core = loop.core
        changes, delivered, faults = core.changes, core.delivered, core.faults
        if self.origin_s is None and changes:
            self.origin_s = changes[0].t_s
        origin = self.origin_s or 0.0
        if len(delivered) != self._requests_seen:
            self._requests(delivered[self._requests_seen :], origin)
            self._requests_seen = len(delivered)
        if len(faults) < self._faults_seen:  # an operator reset cleared them
            self._faults_seen = 0
        if len(faults) != self._faults_seen and self.record is not None:
            for fault in faults[self._faults_seen :]:
                self.record(fault_entry(fault, origin))
        self._faults_seen = len(faults)
        if len(changes) != self._changes_seen:
            self._changes(changes[self._changes_seen :], origin)
            self._changes_seen = len(changes)
        for event in loop.transport.take_events():
            kind = event.kind
            if event.t_s < self._next_s.get(kind, float("-inf")):
                self._folded[kind] = self._folded.get(kind, 0) + 1
                continue
            folded = self._folded.pop(kind, 0)
            self._next_s[kind] = event.t_s + self.interval_s
            more = f" ({folded} more since the last {kind} line)" if folded else ""
            log.warning("bus: %s: %s%s", kind, event.detail, more)

    def _requests(self, fresh: Sequence[DeliveredRequest], origin: float) -> None:
        for d in fresh:
            entry = request_entry(d, origin)
            what = entry["request"]
            log.info(
                "tick %d (t = %.3f s): request %s %s: %s",
                d.tick,
                d.t_s - origin,
                json.dumps(what),
                "accepted" if d.accepted else "refused",
                d.message,
            )
            if self.record is not None:
                self.record(entry)

    def _changes(self, fresh: Sequence[ModeChange], origin: float) -> None:
        for change in fresh:
            level = logging.ERROR if change.new is Mode.FAULT else logging.INFO
            log.log(
                level,
                "tick %d (t = %.3f s): %s -> %s (%s)",
                change.tick,
                change.t_s - origin,
                change.old.value,
                change.new.value,
                change.reason,
            )
            if self.record is not None:
                self.record(change_entry(change, origin))

    def finish(self, loop: ControlLoop) -> None:
        """After the loop closed: log what is left (the closing mode change, folded counts)."""
        self(loop)
        for kind, folded in sorted(self._folded.items()):
            log.warning("bus: %d more %s events since the last %s line", folded, kind, kind)
        self._folded.clear()
