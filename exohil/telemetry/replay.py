"""``exohil replay``: a CAN log back through the daemon's own deterministic core.

The core (:class:`~exohil.daemon.core.DaemonCore`) is frames in, frames out, with time as an
argument, so replaying a run is running the same core, built from the same config, on the
frames the daemon received, tick by tick. It decodes them with the drive codecs exactly as the
live daemon did, and yields the same tick records, hence the same dashboard and the same
metrics (:func:`exohil.metrics.compute_metrics`). The frames the replayed core chooses are
compared with the ones the daemon sent (the next tick's commands in the log): a replay that
reproduces them all is the evidence that the log holds the run.

Ticks are recovered from the log: a tick starts with the daemon's commands (a sent frame after
a received one, or after half a period) and holds the replies received until the next. The
direction of a frame is the log's own where the format writes one (``.log``, ``.asc``,
``.blf``), else from its id (the codec's feedback ids and error frames are received). Tick
indices come from the commands' timestamps (``round(Δt / period)``, so skipped ticks keep their
gap). The first tick is the first one whose commands equal the core's start frames: CANopen
start-up traffic before the loop is skipped.

Operator requests are not in a CAN log: the run folder's ``events.jsonl`` records each one
the core was given with its tick (:mod:`exohil.daemon.requests`, :mod:`exohil.daemon.runlog`),
and the replay re-delivers them at the same ticks. The first tick whose chosen frames differ
from the log's ends the replay there: :attr:`ReplayResult.divergence` says where and how they
differ, and the metrics cover the ticks before it only (what follows would be computed from a
core that no longer is the run's).
"""

import json
import logging
import math
from collections.abc import Iterable, Iterator, Mapping, Sequence
from dataclasses import dataclass, field, replace
from pathlib import Path

import can

from drives.frame import CanFrame
from exohil.daemon.core import DaemonCore
from exohil.daemon.recorder import TraceRecorder
from exohil.daemon.requests import Request, RequestRecordError, request_from_json
from exohil.daemon.runlog import read_requests
from exohil.daemon.session import DriveAction
from exohil.daemon.timing import overrun
from exohil.sim import SimTrace
from exohil.telemetry.canlog import (
    LoggedFrame,
    TickEntry,
    read_can_log,
    read_tick_index,
    tick_index_path,
)
from exohil.telemetry.columns import Batch, Event, SampleColumns
from exohil.telemetry.sample import TickSample
from exohil.telemetry.segments import first_segment, segment_paths
from exohil.telemetry.sinks import TelemetryError
from exohil.transport import from_message

log = logging.getLogger(__name__)

#: Formats whose files record each frame's direction.
_DIRECTIONAL = (".log", ".asc", ".blf")


@dataclass
class LogTick:
    """The frames of one tick in a CAN log.

    Attributes:
        t_s: Log time of the tick's first frame, s.
        sent: Frames the daemon sent at the start of the tick, in order.
        received: Frames it received during the tick, in order.
    """

    t_s: float
    sent: list[can.Message] = field(default_factory=list)
    received: list[can.Message] = field(default_factory=list)


def _stalls(
    ticks: Sequence[LogTick], indices: Sequence[int], grid_s: float, period_s: float
) -> list[float]:
    """Each tick's stall as the loop measured it: how late it started after the deadline it
    should have kept (the one after the previous tick's), skipped periods included, s."""
    stalls = []
    previous = None
    for group, k in zip(ticks, indices, strict=True):
        kept = k if previous is None else previous + 1
        stalls.append(max(0.0, group.t_s - grid_s - kept * period_s))
        previous = k
    return stalls


def tick_indices(
    times_s: Sequence[float], period_s: float, grid_s: float | None = None
) -> tuple[list[int], float]:
    """Tick indices of ticks that started at ``times_s``, and the log time of tick 0's deadline.

    The loop's deadlines are ``t0 + k·period`` and a tick starts in ``[deadline, deadline +
    period)`` (a late tick takes the newest deadline, skipping the missed ones), so
    ``k = ⌊(t − t0) / period⌋``, with a hundredth of a period for the log's timestamp rounding.

    Args:
        times_s: Log time of each tick's first frame, s.
        period_s: The loop period, s.
        grid_s: ``t0`` in log time (the run summary's ``telemetry.tick0_wall_s``); None:
            the first tick is taken to have started on time.
    """
    if not times_s:
        return [], 0.0
    grid = times_s[0] if grid_s is None else grid_s
    indices: list[int] = []
    previous = -1
    for t in times_s:
        k = max(previous + 1, math.floor((t - grid) / period_s + 0.01))
        indices.append(k)
        previous = k
    return indices, grid


class _Direction:
    """Tells a received frame from a sent one (the log's flag, else the id)."""

    def __init__(self, directional: bool, feedback_ids: frozenset[int]) -> None:
        self._directional = directional
        self._feedback_ids = feedback_ids

    def __call__(self, msg: can.Message) -> bool:
        if msg.is_error_frame:
            return True
        if self._directional:
            return bool(msg.is_rx)
        return msg.arbitration_id in self._feedback_ids


def split_ticks(
    frames: Iterable[LoggedFrame], period_s: float, is_received: _Direction
) -> list[LogTick]:
    """Group a log's frames into ticks (see the module docstring).

    Received frames before the first sent frame are dropped (nothing asked for them).
    """
    ticks: list[LogTick] = []
    current: LogTick | None = None
    for logged in frames:
        msg = logged.message
        if is_received(msg):
            if current is not None:
                current.received.append(msg)
            continue
        if current is None or current.received or logged.t_s - current.t_s > 0.5 * period_s:
            current = LogTick(logged.t_s)
            ticks.append(current)
        current.sent.append(msg)
    return ticks


def _frames(messages: Sequence[can.Message]) -> tuple[CanFrame, ...]:
    return tuple(from_message(m) for m in messages if not m.is_error_frame)


def _ticks_from_index(
    frames: Sequence[LoggedFrame],
    entries: Sequence[TickEntry],
    is_received: _Direction,
    start_frames: tuple[CanFrame, ...],
) -> tuple[list[LogTick], LogTick | None, int]:
    """Ticks as the tick index delimits them; start-up traffic before the start frames in the
    first tick is cut off. Returns the ticks, the frames after the last tick (the shutdown)
    and how many frames were cut (none: empty ticks)."""
    if not entries:
        return [], None, 0
    chunks: list[Sequence[LoggedFrame]] = []
    previous = 0
    for entry in entries:
        chunks.append(frames[previous : entry.frames])
        previous = entry.frames
    first = chunks[0]
    sent_at = [i for i, f in enumerate(first) if not is_received(f.message)]
    cut = next(
        (
            i
            for n, i in enumerate(sent_at)
            if _frames([first[j].message for j in sent_at[n:]]) == start_frames
        ),
        None,
    )
    if cut is None:
        return [], None, 0
    chunks[0] = first[cut:]

    def tick_of(chunk: Sequence[LoggedFrame], fallback_s: float) -> LogTick:
        tick = LogTick(chunk[0].t_s if chunk else fallback_s)
        for f in chunk:
            (tick.received if is_received(f.message) else tick.sent).append(f.message)
        return tick

    ticks = [tick_of(c, 0.0) for c in chunks]
    rest = frames[previous:]
    tail = tick_of(rest, 0.0) if rest else None
    return ticks, tail, cut


@dataclass
class ReplayResult:
    """What a replay reproduced.

    Attributes:
        core: The replayed core (its mode changes, faults and counters).
        recorder: Its armed ticks (the metrics' trace).
        samples: One sample per replayed tick (the dashboard's input).
        ticks: Ticks replayed.
        compared: Ticks whose chosen frames could be compared with the log's next commands.
        matched: Of those, ticks whose frames equal the logged ones byte for byte.
        first_mismatch: Tick index of the first difference (None: none).
        skipped_frames: Frames in the log before the daemon's first tick (CANopen start-up).
        frames: Frames read from the log.
        log_t0_s: Log time of the first tick's deadline, s (estimated from the timestamps).
        shutdown_matched: The log ends with the frames the core sends on shutdown.
        divergence: Where and how the replay parted from the log (None: it did not); the
            replay stopped there.
        requests: Operator requests re-delivered.
        segments: The log's files read, in order (the log and its later segments).
    """

    core: DaemonCore
    recorder: TraceRecorder
    samples: list[TickSample]
    ticks: int
    compared: int
    matched: int
    first_mismatch: int | None
    skipped_frames: int
    frames: int
    log_t0_s: float
    shutdown_matched: bool
    divergence: str | None = None
    requests: int = 0
    segments: tuple[Path, ...] = ()

    def trace(self) -> SimTrace | None:
        """The armed ticks as a trace (None if the replay never armed)."""
        return self.recorder.trace(self.core.dt_s)

    def batches(self, size: int = 2000) -> Iterator[Batch]:
        """The dashboard's columns, ``size`` ticks per batch."""
        # daemon_time run-relative (from the replayed start), as the live dashboard's
        origin = self.core.changes[0].t_s if self.core.changes else 0.0
        wall_offset_s = self.log_t0_s - (origin + self.core.dt_s)
        columns = SampleColumns(origin, wall_offset_s, self.core.safety.joints)
        for start in range(0, len(self.samples), size):
            yield columns.batch(self.samples[start : start + size])


def _hex(frames: Sequence[CanFrame]) -> str:
    return ", ".join(f"{f.arbitration_id:#05x} [{bytes(f.data).hex(' ')}]" for f in frames)


def describe_divergence(
    tick: int,
    t_s: float,
    logged: Sequence[CanFrame],
    chosen: Sequence[CanFrame],
    core: DaemonCore,
    requests_recorded: bool,
) -> str:
    """Where a replay parted from its log, and how: the first frame that differs (id and
    bytes, logged and replayed), the replayed core's mode, and what the replay lacked."""
    first = next(
        (i for i, (a, b) in enumerate(zip(logged, chosen, strict=False)) if a != b),
        min(len(logged), len(chosen)),
    )
    what = (
        f"frame {first + 1}: logged {_hex(logged[first : first + 1]) or 'nothing'}, "
        f"replayed {_hex(chosen[first : first + 1]) or 'nothing'}"
        if len(logged) == len(chosen) or first < min(len(logged), len(chosen))
        else f"{len(logged)} frames logged, {len(chosen)} replayed"
    )
    hint = (
        ""
        if requests_recorded
        else "; no operator record (events.jsonl) beside the log: requests made with "
        "`exohil ctl` or a signal were not re-delivered"
    )
    return (
        f"diverged at tick {tick} (t = {t_s:.3f} s): the commands it chose differ from the "
        f"log's ({what}); the replayed daemon is {core.mode.value}{hint}"
    )


def requests_by_tick(path: Path) -> dict[int, list[Request]]:
    """The operator requests an ``events.jsonl`` records, by tick.

    Raises:
        TelemetryError: the file cannot be read, or holds a request the registry cannot read.
    """
    try:
        recorded = read_requests(path)
        return {tick: [request_from_json(r) for r in entries] for tick, entries in recorded.items()}
    except (OSError, ValueError, RequestRecordError) as exc:
        raise TelemetryError(f"{path}: unreadable operator record: {exc}") from exc


def replay_can_log(
    path: Path | str,
    core: DaemonCore,
    tick0_s: float | None = None,
    requests: Mapping[int, Sequence[Request]] | None = None,
) -> ReplayResult:
    """Replay the CAN log at ``path`` through ``core``.

    A segmented log (``can.log``, ``can.001.log`` …, :mod:`exohil.telemetry.segments`) is
    read whole, segment after segment: each segment's tick index counts the frames of its own
    file, so its counts are shifted by the frames of the segments before it.

    Args:
        path: The CAN log (``.log``, ``.asc``, ``.blf``, ``.csv``); of a segmented log, the
            first segment.
        core: A fresh core, as ``exohil run`` built it for the run's configuration and
            duration (:func:`exohil.app.build_core`).
        tick0_s: Log time of the loop's first deadline (the run summary's
            ``telemetry.tick0_wall_s``); None: estimated from the first tick.
        requests: The operator requests of the run by tick (:func:`requests_by_tick`), each
            re-delivered at its tick; None: the run had none recorded.

    Raises:
        TelemetryError: the log cannot be read, holds no start of the configured daemon, or
            is a later segment (its core's state at the segment's start is in the ones
            before).
    """
    path = Path(path)
    first_path = first_segment(path)
    if first_path is not None:
        raise TelemetryError(
            f"{path} is a later segment of a run's CAN log: replay its first segment, "
            f"{first_path}, which reads every segment in order"
        )
    codec = core.session.codec
    dt = core.dt_s
    paths = segment_paths(path)
    frames: list[LoggedFrame] = []
    starts: list[int] = []  # where each segment's frames start
    for segment in paths:
        starts.append(len(frames))
        frames += read_can_log(segment)
    direction = _Direction(path.suffix.lower() in _DIRECTIONAL, codec.feedback_ids)
    # the loop's first deadline: from the tick index (the daemon's own clock, exactly), else
    # as on a clock that starts at 0 (lockstep's)
    t0 = dt
    start_frames = core.session.write(DriveAction.POLL).frames
    indexed = all(tick_index_path(p).is_file() for p in paths)
    ticks: list[LogTick] = []
    indices: list[int] = []
    grid_s = 0.0
    tail: LogTick | None = None
    first = 0
    deadlines: list[float] | None = None
    sent: list[float | None] | None = None
    told: list[tuple[float | None, float | None]] | None = None
    if indexed:
        offset, entries = _read_tick_indexes(paths, starts)
        ticks, tail, first = _ticks_from_index(frames, entries, direction, start_frames)
        if ticks:
            indices = [e.tick for e in entries]
            deadlines = [e.deadline_s for e in entries]
            sent = [e.sent_s for e in entries]
            told = [(e.overrun_s, e.stall_s) for e in entries]
            t0 = deadlines[0] - indices[0] * dt
            grid_s = t0 + offset
    else:
        groups = split_ticks(frames, dt, direction)
        found = next((i for i, g in enumerate(groups) if _frames(g.sent) == start_frames), None)
        if found is not None:
            ticks = groups[found:-1] if len(groups) > found + 1 else groups[found:]
            tail = groups[-1] if len(groups) > found + 1 else None
            start = ticks[0].sent[0]
            first = next(i for i, logged in enumerate(frames) if logged.message is start)
            indices, grid_s = tick_indices([g.t_s for g in ticks], dt, tick0_s)
    if not ticks:
        raise TelemetryError(
            f"{path}: no tick sends the configured daemon's start frames "
            f"({len(frames)} frames): wrong --config?"
        )
    core.start(0, t0 - dt)
    recorder = TraceRecorder()
    samples: list[TickSample] = []
    compared = matched = 0
    first_mismatch: int | None = None
    tx = rx = foreign = error_frames = 0
    late_since_s: float | None = None
    previous_k = -1
    seen_changes = seen_faults = seen_requests = 0
    stalls = _stalls(ticks, indices, grid_s, dt)
    if told is not None:  # what the loop told the core, where the index has it
        stalls = [s if t[1] is None else t[1] for s, t in zip(stalls, told, strict=True)]
    divergence: str | None = None
    delivered = 0
    origin_s = t0 - dt
    for i, (group, k) in enumerate(zip(ticks, indices, strict=True)):
        lateness_s = group.t_s - grid_s - k * dt
        late = k - previous_k > 1 or lateness_s > core.daemon.late_fraction * dt
        late_since_s, overrun_s = overrun(late_since_s, grid_s + k * dt, dt, late)
        told_overrun_s = None if told is None else told[i][0]
        if told_overrun_s is not None:
            overrun_s = told_overrun_s
        previous_k = k
        accepted = [m for m in group.received if not m.is_error_frame]
        errors_now = len(group.received) - len(accepted)
        received = [from_message(m) for m in accepted if m.arbitration_id in codec.feedback_ids]
        foreign_now = len(accepted) - len(received)
        tx += len(group.sent)
        rx += len(received)
        foreign += foreign_now
        error_frames += errors_now
        t_s = t0 + k * dt if deadlines is None else deadlines[i]
        sent_s = None if sent is None else sent[i]
        asked = () if requests is None else requests.get(k, ())
        delivered += len(asked)
        chosen = core.tick(
            k, t_s, received, overrun_s, errors_now, foreign_now, asked, sent_s, stalls[i]
        ).frames
        if i + 1 < len(ticks):
            chosen = core.frames_after_stall(stalls[i + 1], chosen)
            compared += 1
            logged = _frames(ticks[i + 1].sent)
            if logged == chosen:
                matched += 1
            else:
                first_mismatch = k
                divergence = describe_divergence(
                    k, t_s - origin_s, logged, chosen, core, requests is not None
                )
        if divergence is None:
            recorder.record(core)
        last = core.last
        record = last if last is not None and last.tick == k else None
        changes, faults = core.changes, core.faults
        if len(faults) < seen_faults:
            seen_faults = 0
        events: tuple[Event, ...] = (
            *core.delivered[seen_requests:],
            *changes[seen_changes:],
            *faults[seen_faults:],
        )
        seen_changes, seen_faults = len(changes), len(faults)
        seen_requests = len(core.delivered)
        samples.append(
            TickSample(
                k,
                t_s,
                core.mode,
                core.feedback,
                record,
                lateness_s * 1e6,
                math.nan,
                (tx, rx, foreign, error_frames, 0, 0, core.counters.decode_errors),
                events,
                0,
            )
        )
        if divergence is not None or core.finished(t_s):
            break
    final = core.shutdown(previous_k + 1, t0 + (previous_k + 1) * dt, "replay ended")
    shutdown_matched = divergence is None and tail is not None and _frames(tail.sent) == final
    if divergence is not None:
        log.warning("replay %s; it stops there", divergence)
    return ReplayResult(
        core,
        recorder,
        samples,
        len(samples),
        compared,
        matched,
        first_mismatch,
        first,
        len(frames),
        grid_s,
        shutdown_matched,
        divergence,
        delivered,
        tuple(paths),
    )


def _read_tick_indexes(
    paths: Sequence[Path], starts: Sequence[int]
) -> tuple[float, list[TickEntry]]:
    """The tick indexes of a log's segments as one: the offset to log time (the first
    segment's; the telemetry process writes the same into every segment) and the entries,
    each one's frame count shifted by ``starts`` (the frames of the segments before its own).

    Raises:
        TelemetryError: an index cannot be read.
    """
    offset = 0.0
    entries: list[TickEntry] = []
    for i, (path, start) in enumerate(zip(paths, starts, strict=True)):
        segment_offset, segment_entries = read_tick_index(tick_index_path(path))
        if i == 0:
            offset = segment_offset
        entries += [replace(e, frames=e.frames + start) for e in segment_entries]
    return offset, entries


@dataclass(frozen=True)
class RunFolder:
    """What a run folder says about its CAN log (all None outside a run folder).

    Attributes:
        config: The run's ``config.json``.
        duration_s: The run's armed duration.
        config_dir: The folder the run's config was loaded from (drive presets).
        tick0_s: Log time of the loop's first deadline.
        events: The run's ``events.jsonl`` (its operator requests).
    """

    config: Path | None = None
    duration_s: float | None = None
    config_dir: Path | None = None
    tick0_s: float | None = None
    events: Path | None = None


def run_folder(log_path: Path) -> RunFolder:
    """Read ``config.json`` and ``summary.json`` beside ``log_path``, where they exist (and
    find ``events.jsonl``).

    Raises:
        TelemetryError: ``summary.json`` exists but is not valid JSON.
    """
    folder = log_path.parent
    config = folder / "config.json"
    summary = folder / "summary.json"
    data: object = {}
    if summary.is_file():
        try:
            data = json.loads(summary.read_text(encoding="utf-8"))
        except (OSError, ValueError) as exc:
            raise TelemetryError(f"{summary}: unreadable run summary: {exc}") from exc
    if not isinstance(data, dict):
        data = {}
    telemetry = data.get("telemetry")
    tick0 = telemetry.get("tick0_wall_s") if isinstance(telemetry, dict) else None
    duration = data.get("duration_s")
    where = data.get("config_dir")
    return RunFolder(
        config if config.is_file() else None,
        float(duration) if isinstance(duration, int | float) else None,
        Path(where) if isinstance(where, str) else None,
        float(tick0) if isinstance(tick0, int | float) else None,
        events if (events := folder / "events.jsonl").is_file() else None,
    )
