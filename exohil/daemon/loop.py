"""The fixed-rate loop: the daemon core on a clock, a transport and (optionally) an emulator.

Deadlines are absolute (``t0 + k·period``). A tick that starts later than
``late_fraction · period`` is an overrun; when whole periods were missed they are counted and
skipped, never caught up. The supervisor gets both in elapsed time
(:mod:`exohil.daemon.timing`): how long the loop has been late in a row, and how late this
tick started after the deadline it should have kept (the stall, skipped periods included).
Each tick: send the frames the previous tick chose — after a stall beyond
``safety.max_stall_s`` (or the drive watchdog) while they command torque, the session's
safe-stop frames instead (:meth:`DaemonCore.frames_after_stall`; those frames are stale) —
let an in-process emulator advance, drain replies until ``deadline + drain_fraction ·
period`` (or until every drive answered), run the core with the operator requests that
arrived meanwhile, and answer them with its replies. The core is told when the frames went
out (the clock just before sending), so the slew limit holds per second between command
frames as the drives receive them, also after a late tick.

The in-process emulator keeps the loop's time: each tick it is advanced to the end of the
tick's period (one period when on time, so its replies are there to drain); a tick that
starts a period or more after the time the emulator reached first advances it through the
time the loop did not run, before any frame goes out. Plant time is loop time (wall time in a
run, the simulated clock in lockstep tests), so a stalled daemon meets the emulated drives'
watchdog as it would meet real drives'.

Operator requests come from other threads (``exohil ctl``): :meth:`ControlLoop.request` queues
one under a lock and returns a future; the core sees requests only as data, once per tick.

Every way out ends in safe torque: a normal exit sends the session's disable frames, an
exception sends safe-stop then disable frames before it propagates; the transport is shut
down either way.
"""

import logging
import os
import threading
import time
from collections import deque
from collections.abc import Callable, Sequence
from concurrent.futures import Future
from dataclasses import dataclass, field
from typing import Protocol

from drives.frame import CanFrame
from exohil.daemon.core import DaemonCore, Reply
from exohil.daemon.requests import Request
from exohil.daemon.timing import overrun
from exohil.histogram import LogHistogram
from exohil.modes import TransitionError
from exohil.safety import FaultKind
from exohil.transport import Transport

log = logging.getLogger(__name__)


class Serviceable(Protocol):
    """Anything advanced with the loop's time (the in-process emulator)."""

    def service(self, dt_s: float) -> None:
        """Take the frames sent so far, advance by ``dt_s`` seconds, send what is due."""
        ...


@dataclass
class OperatorInbox:
    """Operator requests from other threads, taken by the loop once per tick; thread-safe."""

    _pending: deque[tuple[Request, Future[str]]] = field(default_factory=deque)
    _lock: threading.Lock = field(default_factory=threading.Lock)

    def submit(self, event: Request) -> Future[str]:
        """Queue ``event``; the future resolves once a tick has answered it."""
        future: Future[str] = Future()
        with self._lock:
            self._pending.append((event, future))
        return future

    def take(self) -> list[tuple[Request, Future[str]]]:
        """Every request queued so far (empty without taking the lock when there is none:
        a request queued meanwhile is taken next tick)."""
        if not self._pending:
            return []
        with self._lock:
            taken = list(self._pending)
            self._pending.clear()
        return taken


def _answer(taken: Sequence[tuple[Request, Future[str]]], replies: Sequence[Reply]) -> None:
    """Resolve each taken request's future with the core's reply (a refusal as a
    :class:`~exohil.modes.TransitionError` saying why)."""
    for (_, future), reply in zip(taken, replies, strict=True):
        if reply.accepted:
            future.set_result(reply.message)
        else:
            future.set_exception(TransitionError(reply.message))


@dataclass
class LoopStats:
    """Timing statistics of a run, µs per tick, in constant memory.

    ``compute_us`` is the daemon's own work in a tick (transport, codecs, controller,
    supervisor), without the sleep and without the in-process emulator, whose time is
    ``emulator_us``. Each is a :class:`~exohil.histogram.LogHistogram` (1 % bins from 1 µs
    to 10 s): percentiles within 0.5 % of the exact ones, maximum and last value exact.
    """

    lateness_us: LogHistogram = field(default_factory=LogHistogram)
    compute_us: LogHistogram = field(default_factory=LogHistogram)
    emulator_us: LogHistogram = field(default_factory=LogHistogram)
    overruns: int = 0
    missed_ticks: int = 0
    ticks: int = 0

    def summary(self) -> dict[str, float | int]:
        """Percentiles of lateness and compute time, and the counts."""
        out: dict[str, float | int] = {
            "ticks": self.ticks,
            "overruns": self.overruns,
            "missed_ticks": self.missed_ticks,
        }
        series = (
            ("lateness_us", self.lateness_us),
            ("compute_us", self.compute_us),
            ("emulator_us", self.emulator_us),
        )
        for name, data in series:
            out[f"{name}_median"] = data.median()
            out[f"{name}_p99"] = data.percentile(0.99)
            out[f"{name}_p999"] = data.percentile(0.999)
            out[f"{name}_max"] = data.maximum
        return out


def sleep_until(deadline_s: float, clock: Callable[[], float], stop: threading.Event) -> None:
    """Sleep until ``deadline_s`` on ``clock`` (woken early only by ``stop``)."""
    remaining = deadline_s - clock()
    if remaining > 0.0:
        stop.wait(remaining)


def spin_waiter(spin_s: float) -> Callable[[float, Callable[[], float], threading.Event], None]:
    """A wait that sleeps until ``spin_s`` before the deadline, then spins on the clock until
    it (``daemon.spin``): the OS's wake-up lateness is absorbed by the spin."""

    def spin_until(deadline_s: float, clock: Callable[[], float], stop: threading.Event) -> None:
        remaining = deadline_s - spin_s - clock()
        if remaining > 0.0:
            stop.wait(remaining)
        while clock() < deadline_s:
            pass

    return spin_until


def a_core_is_free() -> bool:
    """A core is free now: at least two CPUs this process may run on, and the 1-minute load
    average plus one spinning loop at most their number."""
    try:
        cpus = len(os.sched_getaffinity(0))
        load = os.getloadavg()[0]
    except (AttributeError, OSError):
        return False
    return cpus >= 2 and load + 1.0 <= cpus


@dataclass
class ControlLoop:
    """Runs a :class:`DaemonCore` at its rate.

    Args:
        core: The daemon core.
        transport: The CAN transport (shut down when the loop ends).
        emulator: Advanced with the loop's time: through a stall before the tick's frames
            go out, to the end of the tick's period after (None: external drives).
        clock: Monotonic clock, s.
        wait: Sleeps until a deadline (tests pass a simulated clock and wait).
        stop: Set to end the loop after the current tick.
        on_tick: Called after every tick with the loop (telemetry, tests).
        inbox: Operator requests waiting for the next tick (:meth:`request`).

    Attributes:
        tick_index: The last tick's index.
        overrun_s: How long the loop had been late in a row at the last tick, s (what the
            core was told; the CAN log's tick index keeps it, so a replay is told the same).
        stall_s: How late the last tick started after the deadline it should have kept, s.
    """

    core: DaemonCore
    transport: Transport
    emulator: Serviceable | None = None
    clock: Callable[[], float] = time.monotonic
    wait: Callable[[float, Callable[[], float], threading.Event], None] = sleep_until
    stop: threading.Event = field(default_factory=threading.Event)
    on_tick: Callable[["ControlLoop"], None] | None = None
    stats: LoopStats = field(default_factory=LoopStats)
    inbox: OperatorInbox = field(default_factory=OperatorInbox)
    tick_index: int = 0
    overrun_s: float = 0.0
    stall_s: float = 0.0
    _frames: tuple[CanFrame, ...] = ()
    _emulator_s: float = 0.0
    _started: bool = False
    _closed: bool = False
    _t0: float = 0.0
    _k: int = 0
    _late_since_s: float | None = None
    _emulated_s: float = 0.0
    _sent_s: float | None = None

    @property
    def sent_s(self) -> float | None:
        """When the newest batch of frames went onto the bus (the loop's clock, s; None before
        the first): the CAN log's tick index keeps it, so a replay limits the slew over the
        same intervals."""
        return self._sent_s

    @property
    def next_deadline_s(self) -> float:
        """The next tick's deadline on the loop's clock, s (what ``on_tick`` has left is
        this minus the clock)."""
        return self._t0 + self._k / self.core.daemon.rate_hz

    def request(self, event: Request) -> Future[str]:
        """Queue an operator request (ARM, STOP, ESTOP, RESET, a gain change, ...:
        :mod:`exohil.daemon.requests`) for the next tick; thread-safe.

        The future resolves at that tick with what happened, or with a TransitionError saying
        why it was refused.
        """
        return self.inbox.submit(event)

    def run(self, max_ticks: int | None = None) -> LoopStats:
        """Run until ``stop`` is set or the core has finished (then close), or for ``max_ticks``.

        A run that ends on ``max_ticks`` can be resumed by calling :meth:`run` again (tests
        step the loop this way); every other ending closes the loop: disable frames, bus
        shut down.

        Raises:
            Whatever the core raises (after safe-stop frames went out and the bus was shut).
        """
        core = self.core
        daemon = core.daemon
        period = 1.0 / daemon.rate_hz
        if not self._started:
            self._started = True
            self._t0 = self.clock() + period
            self._emulated_s = self._t0
            self._frames = core.start(0, self._t0 - period)
        ran = 0
        try:
            while not self.stop.is_set():
                if max_ticks is not None and ran >= max_ticks:
                    return self.stats
                k = self._k
                deadline = self._t0 + k * period
                self.wait(deadline, self.clock, self.stop)
                started = self.clock()
                lateness = started - deadline
                missed = int(lateness / period) if lateness >= period else 0
                if missed:
                    # Skip the missed periods, never catch up: this tick takes the newest one.
                    self.stats.missed_ticks += missed
                    k += missed
                    deadline = self._t0 + k * period
                late = missed > 0 or lateness > daemon.late_fraction * period
                self._late_since_s, overrun_s = overrun(self._late_since_s, deadline, period, late)
                self.stats.overruns += 1 if late else 0
                self.overrun_s, self.stall_s = overrun_s, lateness
                self._frames = self._one_tick(k, deadline, period, overrun_s, lateness, started)
                self.stats.lateness_us.add(lateness * 1e6)
                self.stats.compute_us.add((self.clock() - started - self._emulator_s) * 1e6)
                if self.emulator is not None:
                    self.stats.emulator_us.add(self._emulator_s * 1e6)
                self.stats.ticks += 1
                self.tick_index = k
                self._k = k + 1
                ran += 1
                if self.on_tick is not None:
                    self.on_tick(self)
                if core.finished(deadline):
                    break
        except BaseException as exc:
            self._safe_exit(self._k, f"{type(exc).__name__}: {exc}")
            raise
        self.close()
        return self.stats

    def close(self) -> None:
        """Send the disable frames and shut the bus down; safe to call twice."""
        if self._closed:
            return
        self._closed = True
        try:
            if self._started:
                self._send(self.core.shutdown(self._k, self.clock(), "loop ended"))
        finally:
            self.transport.shutdown()

    def _one_tick(
        self,
        k: int,
        deadline: float,
        period: float,
        overrun_s: float,
        stall_s: float,
        started: float,
    ) -> tuple[CanFrame, ...]:
        transport = self.transport
        stats_before = transport.stats.malformed + transport.stats.unknown_id
        errors_before = transport.stats.error_frames + transport.stats.send_errors
        frames = self.core.frames_after_stall(stall_s, self._frames)
        emulator = self.emulator
        self._emulator_s = 0.0
        if emulator is not None and started - self._emulated_s >= period:
            # The plant lived through the time the loop did not run (its drives' watchdogs
            # included) before any frame of this tick reaches it.
            before = self.clock()
            emulator.service(started - self._emulated_s)
            self._emulated_s = started
            self._emulator_s = self.clock() - before
        if frames:
            self._sent_s = self.clock()
            self.transport.send_batch(frames)
        if emulator is not None:
            before = self.clock()
            emulator.service(deadline + period - self._emulated_s)
            self._emulated_s = deadline + period
            self._emulator_s += self.clock() - before
        received = transport.drain(
            deadline + self.core.daemon.drain_fraction * period, self.core.session.replies_per_tick
        )
        s = transport.stats
        foreign = s.malformed + s.unknown_id - stats_before
        bus_errors = s.error_frames + s.send_errors - errors_before
        taken = self.inbox.take()
        try:
            result = self.core.tick(
                k,
                deadline,
                received,
                overrun_s,
                bus_errors,
                foreign,
                [e for e, _ in taken],
                self._sent_s,
                stall_s,
            )
        except BaseException as exc:
            for _, future in taken:
                future.set_exception(TransitionError(f"the control loop failed: {exc}"))
            raise
        if taken:
            _answer(taken, result.replies)
        return result.frames

    def _send(self, frames: tuple[CanFrame, ...]) -> None:
        if frames:
            self.transport.send_batch(frames)

    def _safe_exit(self, k: int, reason: str) -> None:
        """Exception path: safe-stop frames, then disable, then shut the bus."""
        log.error("control loop failed (%s): safe stop", reason)
        try:
            self.core.fault(FaultKind.EXCEPTION, reason, k, self.clock())
            self._send(self.core.safe_stop())
        finally:
            self.close()
