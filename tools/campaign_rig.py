"""One fault-campaign trial in lockstep: the daemon and its in-process emulator on a virtual bus.

A trial builds the daemon from a shipped config (on a private virtual channel, simulated
clock), arms, injects one fault at a chosen tick and runs until the safe stop has settled
(or a horizon passes undetected). Every tick a passive tap reads the frames that went onto the
bus; the measurement compares them with the session's own safe-stop frames, and the
emulator's true plant state with what the daemon believed (its feedback).

The drives' start-up (CiA 402: SDO configuration) runs in lockstep too
(:func:`lockstep_start_up`): plant time advances with the start-up's own frames, not with the
wall clock, so a loaded machine's slow start-up does not let the unbraked human arm fall for
seconds before the loop runs, and every trial starts from the same state.

A **loop stall** is the daemon not ticking for S ms: the clock's next wait returns S late, so
the loop skips the periods it missed; the loop itself advances the in-process emulator through
the stall (plant time is loop time), before any frame of the late tick goes out.

Pure pieces (:func:`summarise`) take the per-tick records; the shell (:func:`run_trial`)
builds and drives the rig.
"""

import dataclasses
import itertools
import math
import statistics
import tempfile
import threading
import uuid
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path

import can
import yaml

from exohil.app import Daemon, build_daemon
from exohil.config import load_config
from exohil.controllers.base import Controller, ControllerState, ControlOutput, Pair
from exohil.controllers.live import SetGain
from exohil.daemon.loop import ControlLoop
from exohil.daemon.session import DriveAction
from exohil.references import RefSample
from exohil.safety import JointLimits
from exohil.transport import from_message
from sim_bus.bus_runner import BusRunner
from sim_bus.emulator import PlantEmulator

REPO = Path(__file__).resolve().parents[1]
CONFIG_DIR = REPO / "config"
_ids = itertools.count()
#: The lockstep start-up waits at most this long for a frame before it looks again, s.
STARTUP_POLL_S = 2e-4
#: After a frame to the drives, the lockstep start-up advances the emulator until it answers,
#: at most this many physics periods (an NMT command has no answer).
STARTUP_REPLY_PERIODS = 3


class LockstepClock:
    """Simulated monotonic time; ``wait`` jumps to the deadline, late or stalled on request.

    Attributes:
        now: The time, s.
        late_s: Each of the next ``late_ticks`` waits returns this late (an overrun).
        late_ticks: How many waits are still late.
        stall_s: The next wait returns this much late (a stall).
    """

    def __init__(self) -> None:
        self.now = 0.0
        self.late_s = 0.0
        self.late_ticks = 0
        self.stall_s = 0.0

    def __call__(self) -> float:
        return self.now

    def wait(self, deadline: float, clock: Callable[[], float], stop: threading.Event) -> None:
        """Jump to ``deadline`` (plus a pending stall or lateness)."""
        extra = 0.0
        if self.stall_s > 0.0:
            extra, self.stall_s = self.stall_s, 0.0
        elif self.late_ticks > 0:
            self.late_ticks -= 1
            extra = self.late_s
        self.now = max(self.now, deadline) + extra


@dataclass(frozen=True, slots=True)
class TickSample:
    """What one tick showed: on the bus, in the emulator and in the daemon.

    Attributes:
        tick: Tick index.
        safe: Every frame of the session's safe stop was on the bus this tick, or a command
            to every drive computed while the safe stop held or supported (the frames a tick
            returns go out at the start of the next).
        true_q_rad: The emulator's true joint angles after the tick.
        believed_q_rad: The daemon's feedback positions in the tick.
        faulted: The daemon had latched a fault by the end of the tick.
        commanded_nm: The torque the supervisor decided in the tick (sent at the next).
        true_w_rad_s: The emulator's true joint velocities after the tick.
    """

    tick: int
    safe: bool
    true_q_rad: tuple[float, float]
    believed_q_rad: tuple[float, float]
    faulted: bool
    commanded_nm: tuple[float, float] = (0.0, 0.0)
    true_w_rad_s: tuple[float, float] = (0.0, 0.0)


@dataclass
class Rig:
    """The daemon, its emulator, the clock, the tap and what each tick showed."""

    daemon: Daemon
    clock: LockstepClock
    tap: can.BusABC
    safe_frames: frozenset[tuple[int, bytes]]
    command_ids: frozenset[int]
    samples: list[TickSample] = field(default_factory=list)
    on_tick: Callable[["Rig"], None] | None = None
    _held_before: bool = False

    @property
    def runner(self) -> BusRunner:
        """The in-process emulator's bus runner."""
        runner = self.daemon.emulator_runner
        if runner is None:
            raise RuntimeError("the campaign needs a config with the in-process emulator")
        return runner

    @property
    def emulator(self) -> PlantEmulator:
        """The in-process emulator."""
        return self.runner.emulator

    @property
    def tick(self) -> int:
        """The last tick the loop ran."""
        return self.daemon.loop.tick_index

    def _observe(self, loop: ControlLoop) -> None:
        seen: set[tuple[int, bytes]] = set()
        while (msg := self.tap.recv(timeout=0.0)) is not None:
            if not msg.is_error_frame:
                frame = from_message(msg)
                seen.add((frame.arbitration_id, frame.data))
        state = self.emulator.state
        fb0, fb1 = loop.core.feedback
        last = loop.core.last
        held, self._held_before = self._held_before, loop.core.holding
        self.samples.append(
            TickSample(
                loop.tick_index,
                self.safe_frames <= seen or (held and self.command_ids <= {i for i, _ in seen}),
                (state.q1_rad, state.q2_rad),
                (fb0.position_rad, fb1.position_rad),
                bool(loop.core.faults),
                (0.0, 0.0) if last is None else last.decision.torque_nm,
                (state.w1_rad_s, state.w2_rad_s),
            )
        )
        if self.on_tick is not None:
            self.on_tick(self)

    def run(self, ticks: int) -> None:
        """Run ``ticks`` more ticks."""
        self.daemon.loop.on_tick = self._observe
        self.daemon.loop.run(max_ticks=ticks)

    def close(self) -> None:
        """Close the daemon and the tap."""
        self.daemon.close()
        self.tap.shutdown()


def lockstep_start_up(runner: BusRunner) -> Callable[[threading.Event], None]:
    """The in-process emulator during the drives' start-up, in step with the start-up's frames.

    ``exohil run`` serves the start-up with the emulator in real time
    (:meth:`~sim_bus.bus_runner.BusRunner.run_realtime`): the plant then runs for as long as
    the SDO exchange takes on the wall clock, which on a loaded machine is seconds, and an arm
    without brakes and with its drives not yet enabled falls meanwhile (on the emulated human
    arm, CiA 402: past the velocity limit before the first armed tick). Here plant time
    advances only when a frame reached the drives: each frame in turn, then period by period
    until the emulator has answered (at most ``STARTUP_REPLY_PERIODS``). The start-up's plant
    time is then the same on every machine and every run (deterministic for a seed, as the
    lockstep loop): about one period per transfer, as on an idle 1 Mbit/s bus (58 ms for the
    two CiA 402 drives).

    Returns:
        The ``while_configuring`` function (runs in the start-up's helper thread until its
        event is set).
    """

    def serve(stop: threading.Event) -> None:
        period = runner.emulator.physics_period_s
        while not stop.is_set():
            msg = runner.bus.recv(timeout=STARTUP_POLL_S)
            if msg is None or msg.is_error_frame:
                continue
            with runner.lock:  # one frame at a time: the same plant time whatever the timing
                runner.emulator.receive(from_message(msg))
                for _ in range(STARTUP_REPLY_PERIODS):
                    runner.emulator.advance(period)
                    if runner.flush():
                        break

    return serve


def build_rig(config: str, overrides: dict[str, object], folder: Path) -> Rig:
    """The daemon of ``config/<config>`` on a fresh virtual channel, ``overrides`` merged.

    Raises:
        ConfigError: the config does not build.
    """
    channel = f"campaign-{uuid.uuid4().hex[:8]}-{next(_ids)}"
    daemon_section = {"control_socket": None, **dict(overrides.pop("daemon", {}))}  # type: ignore[call-overload]
    data: dict[str, object] = {
        "extends": str(CONFIG_DIR / config),
        "bus": {"interface": "virtual", "channel": channel},
        "daemon": daemon_section,
        **overrides,
    }
    path = folder / f"{channel}.yaml"
    path.write_text(yaml.safe_dump(data), encoding="utf-8")
    cfg = load_config(path)
    clock = LockstepClock()
    daemon = build_daemon(cfg, CONFIG_DIR, None, clock, clock.wait)
    tap = can.Bus(interface="virtual", channel=channel, ignore_config=True)
    safe = daemon.drives.session(cfg.safety).write(DriveAction.SAFE).frames
    safe_ids = frozenset((f.arbitration_id, f.data) for f in safe)
    command_ids = frozenset(f.arbitration_id for f in safe)
    rig = Rig(daemon, clock, tap, safe_ids, command_ids)
    try:
        daemon.drives.start_up(daemon.loop.transport.bus, lockstep_start_up(rig.runner))
    except BaseException:
        rig.close()
        raise
    return rig


@dataclass(frozen=True, slots=True)
class TrialResult:
    """One trial, measured.

    Attributes:
        fault_class: The campaign's fault class.
        config: The config file.
        trial: Trial number.
        joint: Joint (1-based) the fault was aimed at (None: system-wide).
        amplitude: The class's amplitude (its unit in the class's description).
        inject_tick: The tick the fault was injected (after it ran).
        visible_tick: The first tick the fault could be seen from the bus and the daemon's
            inputs (the class decides: the injection tick, or e.g. the tick a creep's hidden
            offset passed the plausibility bound); detection counts from it.
        fault_kind: The first fault latched (None: none); after the injection unless
            ``false_trip``.
        latch_tick: Its tick.
        safe_tick: First tick after the injection whose bus frames were the safe stop.
        hidden_rad: max |q_true − q_believed| over the joints, from the injection tick to the
            tick before the latch (to the end when undetected).
        margin_rad: min over the joints and the ticks after injection of the true joint's
            distance inside its hard limits (negative: past a limit).
        speed_after_rad_s: max over the joints and the ticks from the latch on of the true
            |q̇| (rad/s; NaN when undetected): how fast the safe stop lets the arm move.
        false_trip: A fault latched before the injection (the trial measured nothing).
        rate_hz: The control rate (ticks → ms).
    """

    fault_class: str
    config: str
    trial: int
    joint: int | None
    amplitude: float
    inject_tick: int
    visible_tick: int
    fault_kind: str | None
    latch_tick: int | None
    safe_tick: int | None
    hidden_rad: float
    margin_rad: float
    speed_after_rad_s: float
    false_trip: bool
    rate_hz: float

    @property
    def detected(self) -> bool:
        """A fault latched after the injection."""
        return self.fault_kind is not None and not self.false_trip

    @property
    def detection_ticks(self) -> int | None:
        """Visible → latch, ticks."""
        return None if self.latch_tick is None else self.latch_tick - self.visible_tick

    @property
    def stop_ticks(self) -> int | None:
        """Injection → safe-stop frames on the bus, ticks."""
        return None if self.safe_tick is None else self.safe_tick - self.inject_tick


def measure(
    samples: Sequence[TickSample],
    inject_tick: int,
    latch_tick: int | None,
    limits: Sequence[JointLimits],
) -> tuple[int | None, float, float, float]:
    """From the per-tick samples: the first safe tick after the injection, the hidden motion
    (rad, until the latch), the worst hard-limit margin (rad, after the injection) and the
    peak true speed from the latch on (rad/s; NaN without a latch)."""
    safe_tick = next((s.tick for s in samples if s.tick > inject_tick and s.safe), None)
    hidden = 0.0
    margin = math.inf
    speed = math.nan if latch_tick is None else 0.0
    for s in samples:
        if s.tick < inject_tick:
            continue
        if latch_tick is None or s.tick < latch_tick:
            for q, b in zip(s.true_q_rad, s.believed_q_rad, strict=True):
                if math.isfinite(b):
                    hidden = max(hidden, abs(q - b))
        else:
            speed = max(speed, abs(s.true_w_rad_s[0]), abs(s.true_w_rad_s[1]))
        for q, lim in zip(s.true_q_rad, limits, strict=True):
            lo, hi = lim.position_hard_rad
            margin = min(margin, q - lo, hi - q)
    return safe_tick, hidden, margin, speed


@dataclass(frozen=True, slots=True)
class ClassSummary:
    """One row of the campaign table (one class on one config)."""

    fault_class: str
    config: str
    trials: int
    detected: int
    false_trips: int
    kinds: tuple[str, ...]
    false_trip_kinds: tuple[str, ...]
    detection_median_ticks: float | None
    detection_max_ticks: int | None
    stop_median_ticks: float | None
    stop_max_ticks: int | None
    hidden_median_rad: float
    hidden_max_rad: float
    margin_min_rad: float
    speed_after_max_rad_s: float
    rate_hz: float


def summarise(results: Sequence[TrialResult]) -> list[ClassSummary]:
    """Group by (class, config) in first-seen order; medians and maxima over the trials."""
    groups: dict[tuple[str, str], list[TrialResult]] = {}
    for r in results:
        groups.setdefault((r.fault_class, r.config), []).append(r)
    rows = []
    for (cls, config), trials in groups.items():
        valid = [r for r in trials if not r.false_trip]
        det = [d for r in valid if (d := r.detection_ticks) is not None]
        stop = [d for r in valid if (d := r.stop_ticks) is not None]
        kinds = sorted({r.fault_kind for r in valid if r.fault_kind is not None})
        false_kinds = sorted(
            {r.fault_kind for r in trials if r.false_trip and r.fault_kind is not None}
        )
        hidden = [r.hidden_rad for r in valid] or [0.0]
        rows.append(
            ClassSummary(
                cls,
                config,
                len(valid),
                sum(r.detected for r in valid),
                len(trials) - len(valid),
                tuple(kinds),
                tuple(false_kinds),
                statistics.median(det) if det else None,
                max(det) if det else None,
                statistics.median(stop) if stop else None,
                max(stop) if stop else None,
                statistics.median(hidden),
                max(hidden),
                min((r.margin_rad for r in valid), default=math.inf),
                max((r.speed_after_rad_s for r in valid if r.detected), default=math.nan),
                trials[0].rate_hz,
            )
        )
    return rows


def replace_limits(daemon: Daemon, joint: int, **changes: object) -> tuple[JointLimits, ...]:
    """Change joint ``joint``'s (0-based) limits in the running core; return the new limits."""
    core = daemon.core
    joints = list(core.safety.joints)
    joints[joint] = dataclasses.replace(joints[joint], **changes)  # type: ignore[arg-type]
    core.safety = dataclasses.replace(core.safety, joints=(joints[0], joints[1]))
    return core.safety.joints


def scratch_folder() -> tempfile.TemporaryDirectory[str]:
    """A temporary folder for the trial configs."""
    return tempfile.TemporaryDirectory(prefix="exohil-campaign-")


class PoisonedController:
    """The daemon's controller with its output replaced once ``poison`` is set."""

    def __init__(self, inner: Controller) -> None:
        self.inner = inner
        self.poison: Callable[[ControlOutput], ControlOutput] | None = None

    @property
    def name(self) -> str:
        """The wrapped controller's name."""
        return self.inner.name

    @property
    def adaptive(self) -> bool:
        """The wrapped controller's adaptivity."""
        return self.inner.adaptive

    @property
    def tracks_reference(self) -> bool:
        """Whether the wrapped controller tracks the reference."""
        return self.inner.tracks_reference

    def initial_state(self) -> ControllerState:
        """The wrapped controller's initial state."""
        return self.inner.initial_state()

    def retune(self, request: SetGain) -> tuple[Controller, str]:
        """The wrapped controller retuned (the poison stays with this wrapper)."""
        inner, change = self.inner.retune(request)
        self.inner = inner
        return self, change

    def step(
        self, t_s: float, dt_s: float, q: Pair, qdot: Pair, ref: RefSample, state: ControllerState
    ) -> tuple[ControlOutput, ControllerState]:
        """The wrapped step, poisoned once ``poison`` is set."""
        out, state = self.inner.step(t_s, dt_s, q, qdot, ref, state)
        return (out if self.poison is None else self.poison(out)), state
