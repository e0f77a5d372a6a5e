"""The daemon's deterministic core: one call per tick, frames in, frames out.

No I/O, no clock and no threads: the real-time shell (``exohil.daemon.loop``) and the lockstep
tests call :meth:`DaemonCore.tick` with the tick's time, the frames received, the loop/bus
health and the operator requests that arrived (as data), and send back the frames it returns
at the start of the next tick (the loop answers the requests with the returned replies). So a
command computed from the feedback of tick k goes on the bus at tick k+1: **one tick of
latency**, the same for MIT (each command answered by a reply carrying the state at its
arrival) and CiA 402 (TPDOs answer the SYNC at the start of the tick). The loop also passes
the time those frames went out, so the supervisor limits the torque slew per second between
command frames as the drive receives them, whatever the tick's lateness. Every timing input is
elapsed time on the tick clock: feedback ages (the tick's time minus each joint's last fresh
sample), how long the loop has been late in a row, and the stall (how late the tick started,
skipped periods included); after a stall beyond the limit the loop asks
:meth:`DaemonCore.frames_after_stall` what to send in place of the stale frames.

Each tick, in named steps: read the feedback (the session decodes and folds it), apply the
operator's requests, discover or auto-arm, evaluate the reference and the controller (armed
only, ramped while stopping), let the safety supervisor have the last word on torque (and
latch its trips), write the frames the mode asks for (and the session's own periodic frames:
the CiA 402 master heartbeat, so a loop that stops falls silent), record the tick. Every path
into FAULT ends in a safe stop (``exohil.safe_stop``): the session's safe frames (damp); after a
fault whose feedback is trusted and with ``safety.safe_stop.trusted: hold``, a
gravity-compensated hold of the last trusted pose; after any other fault and with
``safety.safe_stop.untrusted: support``, an open-loop constant torque on the joints in doubt
(the gravity torque of the last trusted pose where that is stable, a capped descent torque
where it is not; ``exohil.safe_stop.support_torque``), the others held, with drive-side
damping; hold and support through the supervisor's limits; then disable.
"""

import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Literal, NamedTuple

from drives.codec import JointFeedback
from drives.frame import CanFrame
from exohil.arm_model import ArmCoefficients
from exohil.controllers.base import Controller, ControllerState, ControlOutput
from exohil.controllers.live import GainRefusedError, SetGain
from exohil.daemon.params import DaemonParams
from exohil.daemon.requests import AcknowledgeReset, DeliveredRequest, ExitRequest, Request
from exohil.daemon.session import DriveAction, DriveSession, Feedback
from exohil.errors import ExohilError
from exohil.modes import ENABLED_MODES, Event, Mode, transition
from exohil.references import ApproachReference, Reference, RefSample
from exohil.safe_stop import (
    NO_JOINTS,
    TRUSTED_FEEDBACK,
    Flags,
    StopPolicy,
    hold_pose,
    hold_scale,
    hold_torque,
    stop_policy,
    support_position,
    support_torque,
    untrusted_joints,
)
from exohil.safety import (
    FEEDBACK_FAULTS,
    TIME_TOLERANCE_S,
    Decision,
    FaultKind,
    SafetyParams,
    SupervisorState,
    TickInput,
    Trip,
    is_stall,
    shape_torque,
    supervise,
)

_ZERO2 = (0.0, 0.0)
_NO_FAULT_TEXTS = ("", "")


class DiscoveryError(ExohilError):
    """A drive did not answer within the discovery timeout."""


@dataclass(frozen=True, slots=True)
class FaultRecord:
    """A latched fault: what, which joint (1-based or None), evidence, when, that joint's
    reported position then (rad; NaN for a system fault), and whether that joint's sample was
    the first after stale feedback (the motion of an unheard joint shows as a jump)."""

    kind: FaultKind
    joint: int | None
    detail: str
    t_s: float
    tick: int
    position_rad: float = math.nan
    after_gap: bool = False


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


class Reply(NamedTuple):
    """The answer to one operator request.

    Attributes:
        event: The request (a mode-table event or another :data:`Request`).
        accepted: False: refused (the mode table, a guard or a gain's range), ``message``
            says why.
        message: What happened, or why not.
    """

    event: Request
    accepted: bool
    message: str


class TickResult(NamedTuple):
    """What one tick returns: the frames to send next, the answers to this tick's requests."""

    frames: tuple[CanFrame, ...]
    replies: tuple[Reply, ...] = ()


@dataclass(slots=True)
class CoreCounters:
    """Running counts of the core."""

    ticks: int = 0
    decode_errors: int = 0
    codec_clamps: int = 0
    supervisor_clamps: int = 0
    soft_limit_ticks: int = 0
    thermal_derate_ticks: int = 0
    peak_temperature_c: tuple[float | None, float | None] = (None, None)

    def note_temperatures(self, t0: float | None, t1: float | None) -> None:
        """Keep each joint's highest reported winding temperature, °C."""
        p0, p1 = self.peak_temperature_c
        if (t0 is not None and (p0 is None or t0 > p0)) or (
            t1 is not None and (p1 is None or t1 > p1)
        ):
            self.peak_temperature_c = (
                t0 if p0 is None or (t0 is not None and t0 > p0) else p0,
                t1 if p1 is None or (t1 is not None and t1 > p1) else p1,
            )


@dataclass
class DaemonCore:
    """The daemon's state machine around controller, supervisor and drive session.

    Args:
        session: Frames of the drives' protocol, both directions.
        controller: The control law (its nominal model inside).
        reference: The trajectory, started when the daemon arms.
        daemon: Daemon settings (rate, ramps, discovery, approach).
        safety: Supervisor limits.
        run_duration_s: Once armed, stop normally after this long (None: run until stopped).
        arm: The nominal arm model, for the gravity term of a safe-stop hold or support (None:
            every safe stop damps) and the supervisor's stuck-encoder check (None: it takes
            the model's acceleration as zero).
        drive_watchdog_s: The drives' own command watchdog, s (None: unknown or off): a loop
            stall longer than it is a fault whatever ``safety.max_stall_s`` says.
        monitor: ``exohil monitor``: never arms (arm refused, no auto-arm); ``"read"``: the
            drives stay disabled and polled; ``"enable"``: in READY they are enabled at zero
            torque (to move the arm by hand against no brake). None: the daemon.
    """

    session: DriveSession
    controller: Controller
    reference: Reference
    daemon: DaemonParams
    safety: SafetyParams
    run_duration_s: float | None = None
    arm: ArmCoefficients | None = None
    drive_watchdog_s: float | None = None
    monitor: Literal["read", "enable"] | None = None
    mode: Mode = Mode.CONFIGURED
    faults: list[FaultRecord] = field(default_factory=list)
    changes: list[ModeChange] = field(default_factory=list)
    delivered: list[DeliveredRequest] = field(default_factory=list)
    counters: CoreCounters = field(default_factory=CoreCounters)
    last: TickRecord | None = None
    armed_once: bool = False
    exit_requested: bool = False
    _exit_pending: bool = False
    _feedback: tuple[JointFeedback, JointFeedback] = (JointFeedback(), JointFeedback())
    _fresh_s: tuple[float, float] = (-math.inf, -math.inf)
    _age_s: tuple[float, float] = (math.inf, math.inf)
    _answered: tuple[bool, bool] = (False, False)
    _supervisor: SupervisorState = field(default_factory=SupervisorState)
    _cstate: ControllerState = ()
    _active_reference: Reference | None = None
    _mode_since_s: float = 0.0
    _mode_since_tick: int = 0
    _fault_disabled: bool = False
    _stop: StopPolicy = "damp"
    _stop_since_s: float = 0.0
    _hold_rad: tuple[float, float] = _ZERO2
    _untrusted: Flags = NO_JOINTS
    _release_hold: bool = False
    _t_ref0_s: float = 0.0
    _start_s: float = 0.0
    _sent_s: float | None = None
    _suspect_s: tuple[float, float] = (0.0, 0.0)
    _gap_s: tuple[float, float] = (0.0, 0.0)
    _acknowledge_reset: bool = False
    _monitor_enabled: bool = False
    _dt_s: float = field(init=False, default=0.0)

    @property
    def _fresh_age_s(self) -> float:
        """Feedback at most this old (s) counts as fresh for arm and reset (half the
        stale-feedback limit, at least a period: recent, yet tolerant of a drive that answers
        a tick late)."""
        return max(self._dt_s, 0.5 * self.safety.stale_feedback_s) + TIME_TOLERANCE_S

    def __post_init__(self) -> None:
        self._dt_s = 1.0 / self.daemon.rate_hz

    @property
    def dt_s(self) -> float:
        """Control period, s."""
        return self._dt_s

    # -- the tick --------------------------------------------------------------------------

    def start(self, tick: int, t_s: float) -> tuple[CanFrame, ...]:
        """Begin discovery; return the first frames to send."""
        self._start_s = t_s
        self._go(Event.START, tick, t_s, "start")
        return self._write(DriveAction.POLL)

    def tick(
        self,
        tick: int,
        t_s: float,
        received: Sequence[CanFrame],
        overrun_s: float = 0.0,
        bus_errors: int = 0,
        foreign_frames: int = 0,
        requests: Sequence[Request] = (),
        sent_s: float | None = None,
        stall_s: float = 0.0,
    ) -> TickResult:
        """Process one tick; return the frames to send at the start of the next one and the
        answers to ``requests``.

        Args:
            tick: Tick index.
            t_s: Time of the tick's deadline (s, the loop's monotonic clock).
            received: Frames received this tick, in arrival order.
            overrun_s: How long the loop has been late in a row (s, from the loop:
                :func:`exohil.daemon.timing.overrun`; 0: on time).
            bus_errors: Error frames + send failures in this tick (from the transport).
            foreign_frames: Malformed frames / unknown ids the transport saw this tick.
            requests: Operator requests (:data:`exohil.daemon.requests.Request`: ARM, STOP,
                ESTOP, RESET, a :class:`SetGain`, an acknowledgement, an exit) that arrived
                since the previous tick, in arrival order; answered in the result, in the same
                order, and kept in :attr:`delivered` with this tick's index (a pending
                :meth:`request_exit` is delivered first, unanswered). A gain change applies
                from this tick's controller step on, and is logged as a same-mode
                :class:`ModeChange`.
            sent_s: When the frames the previous tick returned went onto the bus (s, the same
                clock; the loop sends them at the start of this tick, late if the tick is
                late). None: at ``t_s``, on time. The torque decided now goes out at the
                next deadline at the earliest, so its slew step is limited over
                ``t_s + dt_s − sent_s``.
            stall_s: How late this tick started after its deadline (s, the periods the loop
                skipped included); beyond the stall limit it is a fault (``LOOP_STALL``).

        Raises:
            DiscoveryError: a drive did not answer within the discovery timeout.
        """
        self.counters.ticks += 1
        self._sent_s = sent_s
        feedback = self._read(received, t_s)
        action, replies = self._operator(requests, tick, t_s)
        if self.mode is Mode.DISCOVERING:
            return TickResult(self._discover(tick, t_s) + self.session.periodic(t_s), replies)
        if self._auto_arm(tick, t_s):
            action = DriveAction.ENABLE
        control = self._control(t_s, feedback, may_run=action is None)
        health = (overrun_s, stall_s, bus_errors, foreign_frames)
        decision = self._supervise(tick, t_s, feedback, control, health)
        frames = self._write(self._mode_action(tick, t_s) if action is None else action, decision)
        beat = self.session.periodic(t_s)
        if beat:
            frames += beat
        fb, ref, out = feedback.joints, control.reference, control.output
        self.last = TickRecord(tick, t_s, self.mode, fb, ref, out, decision, frames)
        return TickResult(frames, replies)

    # -- the tick's steps ------------------------------------------------------------------

    def _read(self, received: Sequence[CanFrame], t_s: float) -> Feedback:
        """Read: the session's feedback; ages (elapsed time since each joint's last fresh
        sample), first answers and undecodable frames counted."""
        feedback = self.session.read(received)
        fb0, fb1 = self._feedback = feedback.joints
        fresh0, fresh1 = fb0.fresh, fb1.fresh
        was0, was1 = self._fresh_s
        self._gap_s = (t_s - was0 if fresh0 else 0.0, t_s - was1 if fresh1 else 0.0)
        self._fresh_s = (t_s if fresh0 else was0, t_s if fresh1 else was1)
        self._age_s = (0.0 if fresh0 else t_s - was0, 0.0 if fresh1 else t_s - was1)
        answered0, answered1 = self._answered
        if not (answered0 and answered1):
            self._answered = (answered0 or fresh0, answered1 or fresh1)
        if feedback.undecodable:
            self.counters.decode_errors += feedback.undecodable
        return feedback

    def _operator(
        self, requests: Sequence[Request], tick: int, t_s: float
    ) -> tuple[DriveAction | None, tuple[Reply, ...]]:
        """Operator requests (a pending exit first): apply and record each; ENABLE if one
        armed."""
        if self._exit_pending:
            self._exit_pending = False
            self._deliver(ExitRequest(), tick, t_s)
        if not requests:
            return None, ()
        action = None
        replies = []
        for request in requests:
            reply, armed = self._deliver(request, tick, t_s)
            if armed:
                action = DriveAction.ENABLE
            replies.append(reply)
        if self._release_hold:
            self._release_hold = False
            action = DriveAction.DISABLE if action is None else action
        return action, tuple(replies)

    def _deliver(self, request: Request, tick: int, t_s: float) -> tuple[Reply, bool]:
        """Apply one request and record it; its reply and whether it armed."""
        try:
            message, armed = self._handle(request, tick, t_s)
        except _RefusedError as exc:
            reply, armed = Reply(request, False, str(exc)), False
        else:
            reply = Reply(request, True, message)
        self.delivered.append(DeliveredRequest(tick, t_s, request, reply.accepted, reply.message))
        return reply, armed

    def _discover(self, tick: int, t_s: float) -> tuple[CanFrame, ...]:
        """Discover: READY once every drive answered; polls meanwhile."""
        if all(self._answered):
            self._go(Event.DISCOVERED, tick, t_s, "every drive answered")
        elif t_s - self._start_s > self.daemon.discovery_timeout_s:
            silent = [
                f"joint {j + 1} (drive id {self.session.drive_ids[j]})"
                for j in range(2)
                if not self._answered[j]
            ]
            raise DiscoveryError(
                f"no answer within {self.daemon.discovery_timeout_s} s from " + ", ".join(silent)
            )
        return self._write(DriveAction.POLL)

    def _auto_arm(self, tick: int, t_s: float) -> bool:
        """Arm once when READY with ``daemon.auto_arm``; whether it armed this tick.

        Raises:
            DiscoveryError: a timed run could not arm within the discovery timeout.
        """
        if self.mode is not Mode.READY or not self.daemon.auto_arm or self.armed_once:
            return False
        if self.monitor is not None:
            return False
        try:
            self._arm(tick, t_s, "auto-arm")
        except _RefusedError as exc:
            waited = t_s - self._mode_since_s
            if self.run_duration_s is not None and waited > self.daemon.discovery_timeout_s:
                raise DiscoveryError(f"could not arm within {waited:.1f} s: {exc}") from exc
            return False
        return True

    def _control(self, t_s: float, feedback: Feedback, may_run: bool) -> "_Control":
        """Reference + controller while enabled (``may_run``: not the tick that enables), the
        torque ramped down while stopping; zero torque otherwise."""
        reference = self._active_reference
        if not may_run or reference is None or self.mode not in ENABLED_MODES:
            return _NO_CONTROL
        fb0, fb1 = feedback.joints
        t_ref = t_s - self._t_ref0_s
        ref = reference.sample(t_ref)
        out, self._cstate = self.controller.step(
            t_ref,
            self._dt_s,
            (fb0.position_rad, fb1.position_rad),
            (fb0.velocity_rad_s, fb1.velocity_rad_s),
            ref,
            self._cstate,
        )
        torque_nm = out.torque_nm
        if self.mode is Mode.STOPPING:
            ramp = self.daemon.stop_ramp_s
            scale = max(0.0, 1.0 - (t_s - self._mode_since_s) / ramp) if ramp > 0 else 0.0
            torque_nm = (torque_nm[0] * scale, torque_nm[1] * scale)
        return _Control(ref, out, torque_nm)

    def _supervise(
        self,
        tick: int,
        t_s: float,
        feedback: Feedback,
        control: "_Control",
        health: tuple[float, float, int, int],
    ) -> Decision:
        """Supervise: the supervisor's decision on this tick, its trips latched (not once
        STOPPED). ``health``: overrun time (s), stall (s), bus errors, foreign frames."""
        fb0, fb1 = feedback.joints
        ref, out = control.reference, control.output
        overrun_s, stall_s, bus_errors, foreign_frames = health
        mode = self.mode
        tracks = ref is not None and self.controller.tracks_reference
        sent_s = self._sent_s
        before = self._supervisor
        holding = self.holding
        decision, self._supervisor = supervise(
            self.safety,
            self._supervisor,
            TickInput(
                tick=tick,
                dt_s=self._dt_s,
                position_rad=(fb0.position_rad, fb1.position_rad),
                velocity_rad_s=(fb0.velocity_rad_s, fb1.velocity_rad_s),
                feedback_age_s=self._age_s,
                drive_fault_codes=(fb0.fault_code, fb1.fault_code),
                drive_enabled=feedback.drive_enabled,
                expect_enabled=mode in ENABLED_MODES or holding,
                # A controller that follows no reference (gravity compensation) is not held
                # to one: neither the stuck-encoder growth nor tracking-lost looks at q_d.
                reference_position_rad=(ref.q1_rad, ref.q2_rad) if tracks and ref else None,
                torque_request_nm=control.torque_request_nm,
                surface=_ZERO2 if out is None else out.surface,
                d_hat=out.d_hat if out is not None and self.controller.adaptive else None,
                overrun_s=overrun_s,
                malformed_frames=feedback.undecodable + foreign_frames,
                bus_errors=bus_errors,
                t_s=t_s,
                tracking=tracks and mode is Mode.ARMED,
                command_interval_s=None if sent_s is None else t_s + self._dt_s - sent_s,
                torque_reported_nm=(fb0.torque_nm, fb1.torque_nm),
                stall_s=stall_s,
                drive_watchdog_s=self.drive_watchdog_s,
                arm=self.arm,
                drive_faults=self._fault_texts(fb0.fault_code, fb1.fault_code),
                temperature_c=(fb0.temperature_c, fb1.temperature_c),
            ),
        )
        self._note_suspect(t_s, decision)
        counters = self.counters
        if decision.clamped:
            counters.supervisor_clamps += len(decision.clamped)
        if decision.soft_limited:
            counters.soft_limit_ticks += 1
        if decision.torque_scale[0] < 1.0 or decision.torque_scale[1] < 1.0:
            counters.thermal_derate_ticks += 1
        counters.note_temperatures(fb0.temperature_c, fb1.temperature_c)
        if decision.trips and mode is not Mode.STOPPED:
            self._latch(decision.trips, tick, t_s)
        if self.mode is Mode.FAULT and self._stop != "damp":
            decision = self._hold(decision, before, tick, t_s, feedback)
        return decision

    def _hold(
        self,
        decision: Decision,
        before: SupervisorState,
        tick: int,
        t_s: float,
        feedback: Feedback,
    ) -> Decision:
        """A safe-stop hold's or support's torque: τ = g(q) + Kp (q_hold − q) − Kd q̇ on the
        joints whose feedback is trusted, the support law's constant torque alone on those in
        doubt (g or its capped descent torque, ``support_torque``; at the believed pose: their
        last trusted angle, the others' measured one), scaled by the ramp, shaped
        by the supervisor's limits from the last commanded torque (even while a fault still
        trips; a joint in doubt is shaped at its target clamped into the soft limits, so its
        reading adds no soft-limit spring); non-finite feedback in use switches to damp."""
        fb0, fb1 = feedback.joints
        untrusted, target = self._untrusted, self._hold_rad
        q = support_position((fb0.position_rad, fb1.position_rad), target, untrusted)
        scale = hold_scale(self.safety.safe_stop, t_s - self._stop_since_s)
        arm = self.arm
        if scale is None or arm is None:
            return self._send_held(decision, _ZERO2)
        w = (fb0.velocity_rad_s, fb1.velocity_rad_s)
        stop = self.safety.safe_stop
        gravity = support_torque(stop, arm, q, untrusted).torque_nm
        tau = hold_torque(stop, gravity, target, q, w, untrusted)
        if tau is None:
            self._damp_now(t_s, tick, "non-finite feedback")
            return self._send_held(decision, _ZERO2)
        sent_s = self._sent_s
        interval_s = self._dt_s if sent_s is None else max(0.0, t_s + self._dt_s - sent_s)
        request = (tau[0] * scale, tau[1] * scale)
        shaped_at = support_position(q, hold_pose(target, self._soft_rad), untrusted)
        torque = shape_torque(self.safety, before.last_torque_nm, shaped_at, request, interval_s)
        return self._send_held(decision, torque)

    def _send_held(self, decision: Decision, torque_nm: tuple[float, float]) -> Decision:
        """The hold's torque replaces the supervisor's: the slew limit and the torque-applied
        check compare the next ticks against what is really sent."""
        state = self._supervisor
        commanded = state.plausibility._replace(commanded_nm=torque_nm)
        self._supervisor = state._replace(last_torque_nm=torque_nm, plausibility=commanded)
        return decision._replace(torque_nm=torque_nm)

    @property
    def _soft_rad(self) -> tuple[tuple[float, float], tuple[float, float]]:
        joints = self.safety.joints
        return (joints[0].position_soft_rad, joints[1].position_soft_rad)

    def _last_trusted_rad(self, joint: int) -> float:
        """The last trusted angle of a joint whose feedback a fault of this tick put in doubt:
        its reading in the tick before (before a jump; the last fresh one when stale; the
        frozen or creeping reading the daemon believed until the check tripped), rad."""
        last = self.last
        before = self._feedback if last is None else last.feedback
        return before[joint].position_rad

    def _begin_stop(self, trips: Sequence[Trip], tick: int, t_s: float) -> str:
        """Entering FAULT: choose the safe stop for ``trips``; return it for the reason. Hold
        and support need the arm model, drives that were enabled and a finite target."""
        fb0, fb1 = self._feedback
        policy = stop_policy(self.safety.safe_stop, (tr.kind.value for tr in trips))
        untrusted = NO_JOINTS
        if policy == "support":
            untrusted = untrusted_joints((tr.kind.value, tr.joint) for tr in trips)
        measured = hold_pose((fb0.position_rad, fb1.position_rad), self._soft_rad)
        target = (
            self._last_trusted_rad(0) if untrusted[0] else measured[0],
            self._last_trusted_rad(1) if untrusted[1] else measured[1],
        )
        if policy != "damp" and (
            self.arm is None
            or self.mode not in ENABLED_MODES
            or not all(map(math.isfinite, target))
        ):
            policy = "damp"
        self._stop, self._stop_since_s = policy, t_s
        if policy == "damp":
            return "safe stop: damp"
        self._hold_rad, self._untrusted = target, untrusted
        return f"safe stop: {policy} {self._describe_stop()}"

    def _describe_stop(self) -> str:
        target, untrusted = self._hold_rad, self._untrusted
        text = f"q = ({target[0]:.3f}, {target[1]:.3f}) rad"
        arm = self.arm
        if arm is None or not any(untrusted):
            return text
        law = support_torque(self.safety.safe_stop, arm, target, untrusted)
        for j in range(2):
            if untrusted[j]:
                kind = "g(q*)" if law.stable[j] else "capped descent (g(q*) unstable)"
                text += f", joint {j + 1} open-loop {law.torque_nm[j]:.2f} N·m {kind}"
        return text

    def _escalate(self, fresh: Sequence[Trip], tick: int, t_s: float) -> None:
        """A fault of the damp class during a hold or support: with ``untrusted: support`` its
        joints join those in doubt (their target: their reading in the tick before), else (or
        with a kind that always damps, or a non-finite target) damp at once."""
        kinds = [tr.kind.value for tr in fresh if tr.kind.value not in TRUSTED_FEEDBACK]
        if not kinds:
            return
        why = ", ".join(kinds)
        doubt = untrusted_joints((tr.kind.value, tr.joint) for tr in fresh)
        old, target = self._untrusted, list(self._hold_rad)
        for j in range(2):
            if doubt[j] and not old[j]:
                target[j] = self._last_trusted_rad(j)
        if stop_policy(self.safety.safe_stop, kinds) == "damp" or not all(
            map(math.isfinite, target)
        ):
            self._damp_now(t_s, tick, why)
            return
        previous = self._stop
        self._stop, self._hold_rad = "support", (target[0], target[1])
        self._untrusted = (old[0] or doubt[0], old[1] or doubt[1])
        if self._untrusted != old:
            self.changes.append(
                ModeChange(
                    tick,
                    t_s,
                    self.mode,
                    self.mode,
                    f"safe stop: {previous} → support {self._describe_stop()} ({why})",
                )
            )

    def _damp_now(self, t_s: float, tick: int, why: str) -> None:
        """A hold or support ends in damp at once (latched until reset)."""
        previous = self._stop
        self._stop, self._stop_since_s = "damp", t_s
        self._untrusted = NO_JOINTS
        self.changes.append(
            ModeChange(tick, t_s, self.mode, self.mode, f"safe stop: {previous} → damp ({why})")
        )

    def _note_suspect(self, t_s: float, decision: Decision) -> None:
        """Per joint, the last time its feedback was not fresh or failed a feedback check
        (the reset guard measures ``feedback_healthy_s`` from it)."""
        suspect0, suspect1 = self._suspect_s
        age0, age1 = self._age_s
        if age0 > self._fresh_age_s:
            suspect0 = t_s
        if age1 > self._fresh_age_s:
            suspect1 = t_s
        for tr in decision.trips:
            if tr.kind in FEEDBACK_FAULTS:
                if tr.joint == 1:
                    suspect0 = t_s
                elif tr.joint == 2:
                    suspect1 = t_s
        self._suspect_s = (suspect0, suspect1)

    def _mode_action(self, tick: int, t_s: float) -> DriveAction:
        """What the mode sends (ending the stop ramp and a timed run on the way)."""
        mode = self.mode
        if mode is Mode.ARMED or mode is Mode.STOPPING:
            if mode is Mode.STOPPING and t_s - self._mode_since_s >= self.daemon.stop_ramp_s:
                self._go(Event.RAMP_DONE, tick, t_s, "stop ramp done")
                return DriveAction.DISABLE
            duration = self.run_duration_s
            if duration is not None and mode is Mode.ARMED and t_s - self._t_ref0_s >= duration:
                self._go(Event.STOP, tick, t_s, f"run duration {self.run_duration_s} s reached")
            return DriveAction.TORQUE
        if mode is Mode.FAULT:
            if self._stop != "damp":
                if hold_scale(self.safety.safe_stop, t_s - self._stop_since_s) is not None:
                    hold = self._stop == "hold"
                    return DriveAction.TORQUE if hold else DriveAction.SUPPORT
            else:
                # Elapsed time, at least the tick that entered FAULT: after a stall the window
                # has passed in the drives' time too.
                window_s = max(self._dt_s, self.daemon.fault_damping_s) - TIME_TOLERANCE_S
                if t_s - self._stop_since_s < window_s:
                    return DriveAction.SAFE
            if not self._fault_disabled:
                self._fault_disabled = True
                return DriveAction.DISABLE
            return DriveAction.POLL
        if mode is Mode.STOPPED:
            return DriveAction.DISABLE
        if mode is Mode.READY and self.monitor == "enable":
            # exohil monitor --enable: drives enabled at zero torque (MIT: Kp = Kd = 0)
            if not self._monitor_enabled:
                self._monitor_enabled = True
                return DriveAction.ENABLE
            return DriveAction.TORQUE
        return DriveAction.POLL

    def _write(self, action: DriveAction, decision: Decision | None = None) -> tuple[CanFrame, ...]:
        """Write: the session's frames for ``action`` (the decision's torque), clamps counted."""
        torque = _ZERO2 if decision is None or self.monitor is not None else decision.torque_nm
        encoded = self.session.write(action, torque)  # a monitor commands no torque
        if encoded.clamped:
            self.counters.codec_clamps += len(encoded.clamped)
        return encoded.frames

    # -- transitions and operator requests -------------------------------------------------

    def _go(self, event: Event, tick: int, t_s: float, reason: str) -> None:
        new = transition(self.mode, event)
        if new is not self.mode or event in (Event.FAULT, Event.ESTOP):
            self.changes.append(ModeChange(tick, t_s, self.mode, new, reason))
        if new is not self.mode:
            self.mode = new
            self._mode_since_s = t_s
            self._mode_since_tick = tick
            self._fault_disabled = False
            self._monitor_enabled = False

    def _latch(self, trips: Sequence[Trip], tick: int, t_s: float) -> None:
        known = {(f.kind, f.joint) for f in self.faults}
        fresh = [tr for tr in trips if (tr.kind, tr.joint) not in known]
        for tr in fresh:
            j = None if tr.joint is None else tr.joint - 1
            q = math.nan if j is None else self._feedback[j].position_rad
            gap = j is not None and self._gap_s[j] > self.safety.stale_feedback_s + TIME_TOLERANCE_S
            self.faults.append(FaultRecord(tr.kind, tr.joint, tr.detail, t_s, tick, q, gap))
        if self.mode is not Mode.FAULT:
            stop = self._begin_stop(trips, tick, t_s)
            self._go(
                Event.FAULT,
                tick,
                t_s,
                "; ".join(f"{tr.kind.value}: {tr.detail}" for tr in trips) + f"; {stop}",
            )
        elif self._stop != "damp" and not self._fault_disabled:
            self._escalate(fresh, tick, t_s)

    def fault(self, kind: FaultKind, detail: str, tick: int, t_s: float) -> None:
        """Latch a fault found outside the tick (exception, discovery) and enter FAULT."""
        self._latch([Trip(kind, None, detail)], tick, t_s)

    def _fault_texts(self, code0: int, code1: int) -> tuple[str, str]:
        """The drives' fault codes as the codec names them (empty for 0: no string per tick)."""
        if not (code0 or code1):
            return _NO_FAULT_TEXTS
        describe = self.session.codec.describe_fault
        return (describe(code0) if code0 else "", describe(code1) if code1 else "")

    def _pre_arm_problems(self) -> list[str]:
        problems = []
        for j, (fb, lim) in enumerate(zip(self._feedback, self.safety.joints, strict=True)):
            lo, hi = lim.position_soft_rad
            if not self._answered[j] or self._age_s[j] > self._fresh_age_s:
                problems.append(f"joint {j + 1}: no fresh feedback")
            elif not lo <= fb.position_rad <= hi:
                problems.append(f"joint {j + 1}: q = {fb.position_rad:.3f} rad outside soft limits")
            if fb.fault_code != 0:
                what = self.session.codec.describe_fault(fb.fault_code)
                problems.append(f"joint {j + 1}: drive fault {what}")
        return problems

    def _reset_problems(self) -> list[str]:
        problems = []
        for j, (fb, lim) in enumerate(zip(self._feedback, self.safety.joints, strict=True)):
            lo, hi = lim.position_hard_rad
            if self._age_s[j] > self._fresh_age_s:
                problems.append(f"joint {j + 1}: no fresh feedback")
            if fb.fault_code != 0:
                what = self.session.codec.describe_fault(fb.fault_code)
                problems.append(f"joint {j + 1}: drive still reports fault {what}")
            warning_c = self.safety.thermal.warning_c
            if fb.temperature_c is not None and not fb.temperature_c < warning_c:
                problems.append(
                    f"joint {j + 1}: winding still {fb.temperature_c:.1f} °C (a reset needs it "
                    f"below safety.thermal.warning_c {warning_c:g} °C)"
                )
            if not (math.isfinite(fb.position_rad) and lo <= fb.position_rad <= hi):
                problems.append(f"joint {j + 1}: position outside hard limits")
        return problems

    def _feedback_problems(self, t_s: float) -> list[str]:
        """Why a latched feedback-class fault's joint is not yet shown healthy: its feedback
        must have been fresh and passed every feedback check for ``feedback_healthy_s``, and
        after a stuck encoder its reading must have changed from the value it stuck at. A fault
        found on the first sample after stale feedback (the joint moved while unheard) is
        judged with the stale fault: fresh feedback is enough."""
        problems = []
        need_s = self.safety.feedback_healthy_s
        for fault in self.faults:
            if fault.kind not in FEEDBACK_FAULTS or fault.joint is None or fault.after_gap:
                continue
            j = fault.joint - 1
            healthy_s = t_s - self._suspect_s[j]
            what = f"joint {fault.joint}: {fault.kind.value}"
            if fault.kind is FaultKind.STUCK_ENCODER and (
                self._feedback[j].position_rad == fault.position_rad
            ):
                problems.append(
                    f"{what}: the reading is still {fault.position_rad:.4f} rad, the value it "
                    "stuck at (it must change, then pass the feedback checks)"
                )
            elif healthy_s < need_s:
                problems.append(
                    f"{what}: feedback plausible for {max(0.0, healthy_s):.3f} s of the "
                    f"{need_s} s needed (safety.feedback_healthy_s)"
                )
        return problems

    def _arm(self, tick: int, t_s: float, reason: str) -> None:
        """Enter ARMED (the caller writes the ENABLE frames): the reference starts afresh
        with a bounded approach from the measured pose, the controller's state as
        ``daemon.rearm_adaptation`` says; the mode change's reason states both."""
        problems = self._pre_arm_problems()
        if problems:
            raise _RefusedError("pre-arm checks failed: " + "; ".join(problems))
        daemon = self.daemon
        measured = (self._feedback[0].position_rad, self._feedback[1].position_rad)
        approach = ApproachReference.bounded(
            self.reference,
            measured,
            daemon.approach_s,
            daemon.approach_velocity_rad_s,
            daemon.approach_acceleration_rad_s2,
        )
        keep = self.armed_once and daemon.rearm_adaptation == "keep"
        if not keep:
            self._cstate = self.controller.initial_state()
        how = "kept" if keep else ("reset" if self.armed_once else "initial")
        # an adaptive controller's state starts with d̂ (a velocity estimator's follows it)
        state = ", ".join(f"{x:.4g}" for x in self._cstate[:3])
        adaptation = f"d̂ {how} ({state})" if self.controller.adaptive else f"state {how}"
        self._go(
            Event.ARM,
            tick,
            t_s,
            f"{reason}: approach {approach.approach_s:.3f} s from q = ({measured[0]:.3f}, "
            f"{measured[1]:.3f}) rad; rearm_adaptation {daemon.rearm_adaptation}: {adaptation}",
        )
        self.armed_once = True
        self._active_reference = approach
        self._supervisor = SupervisorState()
        self._t_ref0_s = t_s + self.dt_s

    def _retune(self, request: SetGain, tick: int, t_s: float) -> str:
        """Apply a live gain change: the controller rebuilt with it (its state carries over),
        the change logged as a same-mode mode change (the run log and the dashboard's events
        show it with its tick).

        Raises:
            _RefusedError: the gain is not live, or the value is outside its range.
        """
        try:
            controller, change = self.controller.retune(request)
        except GainRefusedError as exc:
            raise _RefusedError(f"set {self.controller.name}.{exc}") from exc
        self.controller = controller
        reason = f"gain {controller.name}.{change} (operator set, tick {tick})"
        self.changes.append(ModeChange(tick, t_s, self.mode, self.mode, reason))
        return f"set {controller.name}.{change}"

    def _handle(self, event: Request, tick: int, t_s: float) -> tuple[str, bool]:
        """Apply one request; return what happened and whether it armed.

        Raises:
            _RefusedError: the mode table or a guard refuses it.
        """
        if isinstance(event, ExitRequest):
            self.exit_requested = True
            return self._handle(Event.STOP, tick, t_s)
        if isinstance(event, SetGain):
            return self._retune(event, tick, t_s), False
        if isinstance(event, AcknowledgeReset):
            self._acknowledge_reset = True
            return "acknowledged: the next reset is accepted although feedback is unproven", False
        if event is Event.ARM:
            if self.monitor is not None:
                raise _RefusedError("exohil monitor never arms (stop it, then exohil run)")
            if self.mode is not Mode.READY:
                raise _RefusedError(f"arm needs mode ready, the daemon is {self.mode.value}")
            self._arm(tick, t_s, "operator arm")
            return "armed", True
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
            acknowledged, self._acknowledge_reset = self._acknowledge_reset, False
            unproven = self._feedback_problems(t_s)
            if problems or (unproven and not acknowledged):
                raise _RefusedError(
                    "still unhealthy (drive fault reset sent where the protocol has one; retry "
                    "once the drives report healthy"
                    + (", or acknowledge: exohil ctl reset --acknowledge" if unproven else "")
                    + "): "
                    + "; ".join(problems + unproven)
                )
            self._release_hold = self._stop != "damp" and not self._fault_disabled
            self._stop, self._untrusted = "damp", NO_JOINTS
            reason = "operator reset"
            if unproven:
                reason += ", acknowledged with feedback not shown healthy: " + "; ".join(unproven)
            self._go(Event.RESET, tick, t_s, reason)
            self.faults.clear()
            return ("reset (acknowledged): " if unproven else "reset: ") + "ready (disarmed)", False
        if event is Event.ESTOP:
            self._latch([Trip(FaultKind.OPERATOR_ESTOP, None, "operator estop")], tick, t_s)
            return "estop: safe stop", False
        if event is Event.STOP:
            if self.mode is Mode.ARMED:
                self._go(Event.STOP, tick, t_s, "operator stop")
                return "stopping", False
            return f"nothing to stop in mode {self.mode.value}", False
        raise _RefusedError(f"unsupported request {event!r}")

    def request_exit(self) -> None:
        """Controlled stop and exit (SIGINT/SIGTERM): ramp down, disable, then finish.

        Safe from a signal handler (it only sets a flag): the next tick delivers an
        :class:`~exohil.daemon.requests.ExitRequest` (recorded like any request), which sets
        :attr:`exit_requested` and applies the STOP.
        """
        self._exit_pending = True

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
            stop = self.safety.safe_stop
            settle_s = self.daemon.fault_damping_s
            if self._stop != "damp" and stop.hold_s is not None:
                settle_s = stop.hold_s + stop.hold_ramp_s
            return t_s - self._stop_since_s >= settle_s + 2.0 * self.dt_s
        return self.armed_once and self.mode is Mode.READY

    def shutdown(self, tick: int, t_s: float, reason: str) -> tuple[CanFrame, ...]:
        """Enter STOPPED; return the disable frames to send last."""
        if self.mode is not Mode.STOPPED:
            self._go(Event.SHUTDOWN, tick, t_s, reason)
        return self._write(DriveAction.DISABLE)

    def safe_stop(self) -> tuple[CanFrame, ...]:
        """The session's safe-stop frames (the loop's exception path sends them)."""
        return self._write(DriveAction.SAFE)

    def frames_after_stall(
        self, stall_s: float, pending: tuple[CanFrame, ...]
    ) -> tuple[CanFrame, ...]:
        """The frames to send at the start of a tick that began ``stall_s`` late.

        ``pending`` were computed before the stall; after a stall beyond the limit
        (:func:`exohil.safety.is_stall`) while they may command torque (armed, stopping or
        holding), they are stale: the session's safe-stop frames go instead, and the tick
        latches ``LOOP_STALL``. Otherwise ``pending`` unchanged.
        """
        if not is_stall(self.safety, stall_s, self.drive_watchdog_s):
            return pending
        if self.mode in ENABLED_MODES or self.holding:
            return self.safe_stop()
        return pending

    @property
    def feedback(self) -> tuple[JointFeedback, JointFeedback]:
        """Freshest feedback per joint."""
        return self._feedback

    @property
    def supervisor_state(self) -> SupervisorState:
        """What the safety supervisor remembers after the last tick (read-only view)."""
        return self._supervisor

    @property
    def feedback_age_s(self) -> tuple[float, float]:
        """Time since each drive's last fresh feedback at the last tick, s (inf: never)."""
        return self._age_s

    @property
    def holding(self) -> bool:
        """In FAULT with the safe stop holding or supporting the last trusted pose (torque
        commands on the bus, drives enabled), not damping."""
        return self.mode is Mode.FAULT and self._stop != "damp" and not self._fault_disabled

    @property
    def reference_time_s(self) -> float:
        """Time on the reference's clock (since the first armed tick)."""
        return self._t_ref0_s


class _Control(NamedTuple):
    """One tick's reference sample, controller output and torque request (N·m)."""

    reference: RefSample | None
    output: ControlOutput | None
    torque_request_nm: tuple[float, float]


_NO_CONTROL = _Control(None, None, _ZERO2)


class _RefusedError(Exception):
    """An operator request the mode table or a guard refuses (internal)."""
