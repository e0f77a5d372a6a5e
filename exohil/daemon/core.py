"""The daemon's deterministic core: one call per tick, frames in, frames out.

No I/O and no clock: the real-time shell (``exohil.daemon.loop``) and the lockstep tests
call :meth:`DaemonCore.tick` with the tick's time, the frames received and the loop/bus
health, and send back what it returns at the start of the next tick. So a command computed
from the feedback of tick k goes on the bus at tick k+1: **one tick of latency**, the same for
MIT (each command answered by a reply carrying the state at its arrival) and CiA 402 (TPDOs
answer the SYNC at the start of the tick).

Each tick: fold the replies into per-joint feedback (counting undecodable frames), apply
operator requests, evaluate the reference and the controller (armed only), let the safety
supervisor have the last word on torque, follow the mode table, and pick the frames the
mode sends. Every path into FAULT ends in the session's safe frames, then disable.
"""

import math
import threading
from collections import deque
from collections.abc import Sequence
from concurrent.futures import Future
from dataclasses import dataclass, field
from typing import NamedTuple

from drives.codec import JointFeedback, collect_feedback
from drives.frame import CanFrame
from exohil.controllers.base import Controller, ControllerState, ControlOutput
from exohil.daemon.params import DaemonParams
from exohil.daemon.session import DriveSession
from exohil.errors import ExohilError
from exohil.modes import ENABLED_MODES, Event, Mode, TransitionError, transition
from exohil.references import ApproachReference, Reference, RefSample
from exohil.safety import (
    Decision,
    FaultKind,
    SafetyParams,
    SupervisorState,
    TickInput,
    Trip,
    supervise,
)

_ZERO2 = (0.0, 0.0)


class DiscoveryError(ExohilError):
    """A drive did not answer within the discovery timeout."""


@dataclass(frozen=True, slots=True)
class FaultRecord:
    """A latched fault: what, which joint (1-based or None), evidence, when."""

    kind: FaultKind
    joint: int | None
    detail: str
    t_s: float
    tick: int


@dataclass(frozen=True, slots=True)
class ModeChange:
    """One mode transition and its reason."""

    tick: int
    t_s: float
    old: Mode
    new: Mode
    reason: str


class TickRecord(NamedTuple):
    """What one tick saw and did (for statistics, telemetry and tests)."""

    tick: int
    t_s: float
    mode: Mode
    feedback: tuple[JointFeedback, JointFeedback]
    reference: RefSample | None
    control: ControlOutput | None
    decision: Decision
    frames_out: tuple[CanFrame, ...]


@dataclass(slots=True)
class CoreCounters:
    """Running counts of the core."""

    ticks: int = 0
    decode_errors: int = 0
    codec_clamps: int = 0
    supervisor_clamps: int = 0
    soft_limit_ticks: int = 0


@dataclass
class DaemonCore:
    """The daemon's state machine around controller, supervisor and drive session.

    Args:
        session: Frames of the drives' protocol.
        controller: The control law (its nominal model inside).
        reference: The trajectory, started when the daemon arms.
        daemon: Daemon settings (rate, ramps, discovery, approach).
        safety: Supervisor limits.
        run_duration_s: Once armed, stop normally after this long (None: run until stopped).
    """

    session: DriveSession
    controller: Controller
    reference: Reference
    daemon: DaemonParams
    safety: SafetyParams
    run_duration_s: float | None = None
    mode: Mode = Mode.CONFIGURED
    faults: list[FaultRecord] = field(default_factory=list)
    changes: list[ModeChange] = field(default_factory=list)
    counters: CoreCounters = field(default_factory=CoreCounters)
    last: TickRecord | None = None
    armed_once: bool = False
    exit_requested: bool = False
    _feedback: tuple[JointFeedback, JointFeedback] = (JointFeedback(), JointFeedback())
    _age: tuple[int, int] = (1 << 30, 1 << 30)
    _answered: tuple[bool, bool] = (False, False)
    _supervisor: SupervisorState = field(default_factory=SupervisorState)
    _cstate: ControllerState = ()
    _active_reference: Reference | None = None
    _mode_since_s: float = 0.0
    _mode_since_tick: int = 0
    _fault_disabled: bool = False
    _t_ref0_s: float = 0.0
    _start_s: float = 0.0
    _requests: deque[tuple[Event, Future[str]]] = field(default_factory=deque)
    _lock: threading.Lock = field(default_factory=threading.Lock)
    _dt_s: float = field(init=False, default=0.0)

    @property
    def _fresh_ticks(self) -> int:
        """Feedback at most this many ticks old counts as fresh for arm and reset (half the
        stale-feedback limit: recent, yet tolerant of a drive that answers a tick late)."""
        return max(1, self.safety.stale_ticks // 2)

    def __post_init__(self) -> None:
        self._dt_s = 1.0 / self.daemon.rate_hz

    @property
    def dt_s(self) -> float:
        """Control period, s."""
        return self._dt_s

    # -- operator ----------------------------------------------------------------------

    def request(self, event: Event) -> "Future[str]":
        """Queue an operator request (ARM, STOP, ESTOP, RESET); thread-safe.

        The future resolves at the next tick with what happened, or with a TransitionError
        saying why it was refused.
        """
        future: Future[str] = Future()
        with self._lock:
            self._requests.append((event, future))
        return future

    def _take_requests(self) -> list[tuple[Event, "Future[str]"]]:
        with self._lock:
            requests = list(self._requests)
            self._requests.clear()
        return requests

    # -- transitions ---------------------------------------------------------------------

    def _go(self, event: Event, tick: int, t_s: float, reason: str) -> None:
        new = transition(self.mode, event)
        if new is not self.mode or event in (Event.FAULT, Event.ESTOP):
            self.changes.append(ModeChange(tick, t_s, self.mode, new, reason))
        if new is not self.mode:
            self.mode = new
            self._mode_since_s = t_s
            self._mode_since_tick = tick
            self._fault_disabled = False

    def _latch(self, trips: Sequence[Trip], tick: int, t_s: float) -> None:
        known = {(f.kind, f.joint) for f in self.faults}
        fresh = [tr for tr in trips if (tr.kind, tr.joint) not in known]
        for tr in fresh:
            self.faults.append(FaultRecord(tr.kind, tr.joint, tr.detail, t_s, tick))
        if self.mode is not Mode.FAULT:
            self._go(
                Event.FAULT, tick, t_s, "; ".join(f"{tr.kind.value}: {tr.detail}" for tr in trips)
            )

    def fault(self, kind: FaultKind, detail: str, tick: int, t_s: float) -> None:
        """Latch a fault found outside the tick (exception, discovery) and enter FAULT."""
        self._latch([Trip(kind, None, detail)], tick, t_s)

    def _pre_arm_problems(self) -> list[str]:
        problems = []
        for j, (fb, lim) in enumerate(zip(self._feedback, self.safety.joints, strict=True)):
            lo, hi = lim.position_soft_rad
            if not self._answered[j] or self._age[j] > self._fresh_ticks:
                problems.append(f"joint {j + 1}: no fresh feedback")
            elif not lo <= fb.position_rad <= hi:
                problems.append(f"joint {j + 1}: q = {fb.position_rad:.3f} rad outside soft limits")
            if fb.fault_code != 0:
                problems.append(f"joint {j + 1}: drive fault code {fb.fault_code}")
        return problems

    def _reset_problems(self) -> list[str]:
        problems = []
        for j, (fb, lim) in enumerate(zip(self._feedback, self.safety.joints, strict=True)):
            lo, hi = lim.position_hard_rad
            if self._age[j] > self._fresh_ticks:
                problems.append(f"joint {j + 1}: no fresh feedback")
            if fb.fault_code != 0:
                problems.append(f"joint {j + 1}: drive still reports fault code {fb.fault_code}")
            if not (math.isfinite(fb.position_rad) and lo <= fb.position_rad <= hi):
                problems.append(f"joint {j + 1}: position outside hard limits")
        return problems

    def _arm(self, tick: int, t_s: float, reason: str) -> tuple[CanFrame, ...]:
        problems = self._pre_arm_problems()
        if problems:
            raise _RefusedError("pre-arm checks failed: " + "; ".join(problems))
        self._go(Event.ARM, tick, t_s, reason)
        self.armed_once = True
        measured = (self._feedback[0].position_rad, self._feedback[1].position_rad)
        self._active_reference = (
            ApproachReference(self.reference, measured, self.daemon.approach_s)
            if self.daemon.approach_s > 0.0
            else self.reference
        )
        self._cstate = self.controller.initial_state()
        self._supervisor = SupervisorState()
        self._t_ref0_s = t_s + self.dt_s
        return self.session.enable()

    def _handle(
        self, event: Event, tick: int, t_s: float
    ) -> tuple[str, tuple[CanFrame, ...] | None]:
        if event is Event.ARM:
            if self.mode is not Mode.READY:
                raise _RefusedError(f"arm needs mode ready, the daemon is {self.mode.value}")
            return "armed", self._arm(tick, t_s, "operator arm")
        if event is Event.RESET:
            if self.mode is not Mode.FAULT:
                raise _RefusedError(f"reset needs mode fault, the daemon is {self.mode.value}")
            self.session.begin_fault_reset()
            problems = self._reset_problems()
            if self.last is not None and self.last.decision.trips:
                still = "; ".join(
                    f"{tr.kind.value}: {tr.detail}" for tr in self.last.decision.trips
                )
                problems.append(f"the supervisor still trips ({still})")
            if problems:
                raise _RefusedError(
                    "still unhealthy (drive fault reset sent where the protocol has one; retry "
                    "once the drives report healthy): " + "; ".join(problems)
                )
            self._go(Event.RESET, tick, t_s, "operator reset")
            self.faults.clear()
            return "reset: ready (disarmed)", None
        if event is Event.ESTOP:
            self._latch([Trip(FaultKind.OPERATOR_ESTOP, None, "operator estop")], tick, t_s)
            return "estop: safe stop", None
        if event is Event.STOP:
            if self.mode is Mode.ARMED:
                self._go(Event.STOP, tick, t_s, "operator stop")
                return "stopping", None
            return f"nothing to stop in mode {self.mode.value}", None
        raise _RefusedError(f"unsupported request {event.value}")

    # -- the tick --------------------------------------------------------------------------

    def start(self, tick: int, t_s: float) -> tuple[CanFrame, ...]:
        """Begin discovery; return the first frames to send."""
        self._start_s = t_s
        self._go(Event.START, tick, t_s, "start")
        return self.session.poll()

    def tick(
        self,
        tick: int,
        t_s: float,
        received: Sequence[CanFrame],
        overrun_streak: int = 0,
        bus_errors: int = 0,
        foreign_frames: int = 0,
    ) -> tuple[CanFrame, ...]:
        """Process one tick; return the frames to send at the start of the next one.

        Args:
            tick: Tick index.
            t_s: Time of the tick's deadline (s, the loop's monotonic clock).
            received: Frames received this tick, in arrival order.
            overrun_streak: Consecutive late ticks (from the loop).
            bus_errors: Error frames + send failures in this tick (from the transport).
            foreign_frames: Malformed frames / unknown ids the transport saw this tick.

        Raises:
            DiscoveryError: a drive did not answer within the discovery timeout.
        """
        counters = self.counters
        counters.ticks += 1
        session = self.session
        session.observe(received)
        batch = collect_feedback(session.codec, received, self._feedback)
        fb0, fb1 = batch.joints
        fb = self._feedback = (fb0, fb1)
        fresh0, fresh1 = fb0.fresh, fb1.fresh
        age0, age1 = self._age
        age = self._age = (0 if fresh0 else age0 + 1, 0 if fresh1 else age1 + 1)
        answered0, answered1 = self._answered
        if not (answered0 and answered1):
            self._answered = (answered0 or fresh0, answered1 or fresh1)
        errors = batch.errors
        if errors:
            counters.decode_errors += len(errors)

        override: tuple[CanFrame, ...] | None = None
        if self._requests:  # unlocked peek: a request queued after it is taken next tick
            for event, future in self._take_requests():
                try:
                    message, frames = self._handle(event, tick, t_s)
                except _RefusedError as exc:
                    future.set_exception(exc.as_transition_error())
                    continue
                if frames is not None:
                    override = frames
                future.set_result(message)

        mode = self.mode
        if mode is Mode.DISCOVERING:
            return self._discover(tick, t_s)
        if mode is Mode.READY and self.daemon.auto_arm and not self.armed_once:
            try:
                override = self._arm(tick, t_s, "auto-arm")
            except _RefusedError as exc:
                waited = t_s - self._mode_since_s
                if self.run_duration_s is not None and waited > self.daemon.discovery_timeout_s:
                    raise DiscoveryError(f"could not arm within {waited:.1f} s: {exc}") from exc
            mode = self.mode

        dt_s = self._dt_s
        position = (fb0.position_rad, fb1.position_rad)
        velocity = (fb0.velocity_rad_s, fb1.velocity_rad_s)
        enabled = mode in ENABLED_MODES
        ref: RefSample | None = None
        out: ControlOutput | None = None
        request = _ZERO2
        surface = _ZERO2
        d_hat = None
        reference_position = None
        if enabled and override is None and self._active_reference is not None:
            t_ref = t_s - self._t_ref0_s
            ref = self._active_reference.sample(t_ref)
            out, self._cstate = self.controller.step(
                t_ref, dt_s, position, velocity, ref, self._cstate
            )
            request = out.torque_nm
            surface = out.surface
            reference_position = (ref.q1_rad, ref.q2_rad)
            if self.controller.name == "antsmc":
                d_hat = out.d_hat
            if mode is Mode.STOPPING:
                ramp = self.daemon.stop_ramp_s
                scale = max(0.0, 1.0 - (t_s - self._mode_since_s) / ramp) if ramp > 0 else 0.0
                request = (request[0] * scale, request[1] * scale)
        decision, self._supervisor = supervise(
            self.safety,
            self._supervisor,
            TickInput(
                tick,
                dt_s,
                position,
                velocity,
                age,
                (fb0.fault_code, fb1.fault_code),
                (session.drive_enabled(0, fb0), session.drive_enabled(1, fb1)),
                enabled,
                reference_position,
                request,
                surface,
                d_hat,
                overrun_streak,
                len(errors) + foreign_frames,
                bus_errors,
            ),
        )
        if decision.clamped:
            counters.supervisor_clamps += len(decision.clamped)
        if decision.soft_limited:
            counters.soft_limit_ticks += 1
        if decision.trips and mode is not Mode.STOPPED:
            self._latch(decision.trips, tick, t_s)
        frames = override if override is not None else self._frames_for_mode(tick, t_s, decision)
        self.last = TickRecord(tick, t_s, self.mode, fb, ref, out, decision, frames)
        return frames

    def _discover(self, tick: int, t_s: float) -> tuple[CanFrame, ...]:
        if all(self._answered):
            self._go(Event.DISCOVERED, tick, t_s, "every drive answered")
            return self.session.poll()
        if t_s - self._start_s > self.daemon.discovery_timeout_s:
            silent = [
                f"joint {j + 1} (drive id {self.session.codec.drive_ids[j]})"
                for j in range(2)
                if not self._answered[j]
            ]
            raise DiscoveryError(
                f"no answer within {self.daemon.discovery_timeout_s} s from " + ", ".join(silent)
            )
        return self.session.poll()

    def _frames_for_mode(self, tick: int, t_s: float, decision: Decision) -> tuple[CanFrame, ...]:
        mode = self.mode
        if mode is Mode.ARMED or mode is Mode.STOPPING:
            if mode is Mode.STOPPING and t_s - self._mode_since_s >= self.daemon.stop_ramp_s:
                self._go(Event.RAMP_DONE, tick, t_s, "stop ramp done")
                return self.session.disable()
            duration = self.run_duration_s
            if duration is not None and mode is Mode.ARMED and t_s - self._t_ref0_s >= duration:
                self._go(Event.STOP, tick, t_s, f"run duration {self.run_duration_s} s reached")
            encoded = self.session.torque(decision.torque_nm)
            self.counters.codec_clamps += len(encoded.clamped)
            return encoded.frames
        if mode is Mode.FAULT:
            damping_ticks = max(1, round(self.daemon.fault_damping_s * self.daemon.rate_hz))
            if tick - self._mode_since_tick < damping_ticks:
                return self.session.safe()
            if not self._fault_disabled:
                self._fault_disabled = True
                return self.session.disable()
            return self.session.poll()
        if mode is Mode.STOPPED:
            return self.session.disable()
        return self.session.poll()

    def request_exit(self) -> None:
        """Controlled stop and exit (SIGINT/SIGTERM): ramp down, disable, then finish."""
        self.exit_requested = True
        self.request(Event.STOP)

    def finished(self, t_s: float) -> bool:
        """The loop may end: a timed run or an exit request has stopped normally, or faulted
        (armed or not: a timed run that faults before it could arm must end too) and the safe
        stop has settled.

        Without a run duration or exit request the daemon runs until told to stop (a fault
        stays latched and reported until an operator resets it).
        """
        if self.exit_requested and self.mode in (Mode.READY, Mode.DISCOVERING):
            return True
        if self.run_duration_s is None and not self.exit_requested:
            return False
        if self.mode is Mode.FAULT:
            settle_s = self.daemon.fault_damping_s + 2.0 * self.dt_s
            return t_s - self._mode_since_s >= settle_s
        return self.armed_once and self.mode is Mode.READY

    def shutdown(self, tick: int, t_s: float, reason: str) -> tuple[CanFrame, ...]:
        """Enter STOPPED; return the disable frames to send last."""
        if self.mode is not Mode.STOPPED:
            self._go(Event.SHUTDOWN, tick, t_s, reason)
        return self.session.disable()

    @property
    def feedback(self) -> tuple[JointFeedback, JointFeedback]:
        """Freshest feedback per joint."""
        return self._feedback

    @property
    def feedback_age_ticks(self) -> tuple[int, int]:
        """Ticks since each drive's last fresh feedback."""
        return self._age

    @property
    def reference_time_s(self) -> float:
        """Time on the reference's clock (since the first armed tick)."""
        return self._t_ref0_s


class _RefusedError(Exception):
    """An operator request the mode table or a guard refuses (internal)."""

    def as_transition_error(self) -> TransitionError:
        return TransitionError(str(self))
