"""A lockstep rig: the daemon and the in-process emulator on a virtual bus, in simulated time.

The daemon's own loop (``ControlLoop``) runs with a simulated clock; a passive tap on the same
virtual channel records every frame that went onto the bus, tick by tick, so tests assert on
what the drives actually received.
"""

import dataclasses
import itertools
import re
import uuid
from collections.abc import Callable
from concurrent.futures import Future
from dataclasses import dataclass, field
from pathlib import Path
from typing import NamedTuple

import can
import pytest
import yaml

from drives.errors import DecodeError
from drives.frame import CanFrame
from drives.mit import KD_BITS, MitCodec, MitSpecial, recognise_special
from exohil.app import Daemon, build_daemon
from exohil.arm_model import compile_arm
from exohil.config import ExohilConfig, load_config
from exohil.daemon.core import FaultRecord, TickRecord
from exohil.daemon.loop import ControlLoop
from exohil.daemon.recorder import TraceRecorder
from exohil.modes import Event, Mode, TransitionError
from exohil.safe_stop import ALWAYS_DAMP, TRUSTED_FEEDBACK, support_torque
from exohil.safety import FaultKind
from exohil.transport import from_message

REPO = Path(__file__).resolve().parents[3]
CONFIG_DIR = REPO / "config"
_ids = itertools.count()


def load_targets() -> dict[str, tuple[int | None, int | None]]:
    """The targets table of docs/safety.md: fault → (detection ticks, reaction ticks)."""
    table: dict[str, tuple[int | None, int | None]] = {}
    text = (REPO / "docs" / "safety.md").read_text(encoding="utf-8")
    for line in text.splitlines():
        cells = [c.strip() for c in line.strip().strip("|").split("|")]
        if len(cells) == 4 and re.fullmatch(r"[a-z_]+", cells[0]):
            det = int(cells[2]) if cells[2].isdigit() else None
            rea = int(cells[3]) if cells[3].isdigit() else None
            table[cells[0]] = (det, rea)
    return table


TARGETS = load_targets()


class SimClock:
    """Simulated monotonic time; ``wait`` jumps to the deadline (plus any injected delay)."""

    def __init__(self) -> None:
        self.now = 0.0
        self.extra_delay_s = 0.0

    def __call__(self) -> float:
        return self.now

    def wait(self, deadline: float, clock: Callable[[], float], stop: object) -> None:
        self.now = max(self.now, deadline) + self.extra_delay_s


@dataclass
class TickFrames:
    """What went onto the bus during one tick."""

    tick: int
    mode: str
    commands: dict[int, tuple[float, float]] = field(default_factory=dict)
    specials: list[tuple[int, int]] = field(default_factory=list)
    replies: list[CanFrame] = field(default_factory=list)
    error_frames: int = 0


@dataclass
class Rig:
    """The daemon, its emulator, the tap and the per-tick record."""

    daemon: Daemon
    clock: SimClock
    tap: can.BusABC
    codec: MitCodec
    ticks: list[TickFrames] = field(default_factory=list)
    actions: dict[int, Callable[["Rig"], None]] = field(default_factory=dict)
    recorder: TraceRecorder = field(default_factory=TraceRecorder)
    core_ticks: dict[int, TickRecord] = field(default_factory=dict)
    true_q_rad: dict[int, tuple[float, float]] = field(default_factory=dict)
    lateness_s: dict[int, float] = field(default_factory=dict)

    @property
    def loop(self) -> ControlLoop:
        return self.daemon.loop

    @property
    def emulator(self):  # type: ignore[no-untyped-def]
        assert self.daemon.emulator_runner is not None
        return self.daemon.emulator_runner.emulator

    def _on_tick(self, loop: ControlLoop) -> None:
        self.recorder.record(loop.core)
        self._record(loop.tick_index)
        self._observe(loop)
        action = self.actions.get(loop.tick_index)
        if action is not None:
            action(self)

    def _observe(self, loop: ControlLoop) -> None:
        """Keep the core's record of this tick and the true (emulated) arm angles after it."""
        last = loop.core.last
        if last is not None and last.tick == loop.tick_index:
            self.core_ticks[last.tick] = last
        if loop.stats.lateness_us.count:
            self.lateness_s[loop.tick_index] = loop.stats.lateness_us.last * 1e-6
        runner = self.daemon.emulator_runner
        if runner is not None:
            state = runner.emulator.state
            self.true_q_rad[loop.tick_index] = (state.q1_rad, state.q2_rad)

    def _record(self, tick: int) -> None:
        record = TickFrames(tick, self.loop.core.mode.value)
        while (msg := self.tap.recv(timeout=0.0)) is not None:
            if msg.is_error_frame:
                record.error_frames += 1
                continue
            frame = from_message(msg)
            if frame.arbitration_id in self.codec.command_ids:
                joint = self.codec.joint_of(frame.arbitration_id)
                special = recognise_special(frame.data) if len(frame.data) == 8 else None
                if special is not None:
                    record.specials.append((joint, int(special)))
                else:
                    cmd = self.codec.decode_request(frame).payload
                    record.commands[joint] = (cmd.torque_nm, cmd.kd_nm_s_per_rad)  # type: ignore[union-attr]
            else:
                record.replies.append(frame)
        self.ticks.append(record)

    def run(self, max_ticks: int) -> None:
        """Run up to ``max_ticks``; frames sent on closing are recorded as one more tick."""
        self.loop.on_tick = self._on_tick
        self.loop.run(max_ticks=max_ticks)
        self._record(self.loop.tick_index + 1)

    def run_more(self, ticks: int) -> None:
        self.run(ticks)

    def first_fault_tick(self) -> int:
        assert self.daemon.core.faults, "no fault was latched"
        return self.daemon.core.faults[0].tick

    @property
    def torque_lsb_nm(self) -> float:
        """One MIT command-torque LSB (a commanded 0 N·m decodes to within it)."""
        return max(d.ranges.command_torque_nm.resolution(12) for d in self.codec.drives)

    def is_safe(self, rec: TickFrames) -> bool:
        """Every joint commanded zero torque (within one LSB) in this tick."""
        lsb = self.torque_lsb_nm
        return len(rec.commands) == 2 and all(abs(t) <= lsb for t, _ in rec.commands.values())

    def safe_tick_after(self, tick: int) -> int:
        """First tick > ``tick`` whose bus frames carry zero torque to every joint."""
        for rec in self.ticks:
            if rec.tick > tick and self.is_safe(rec):
                return rec.tick
        raise AssertionError("safe torque never reached the bus")


#: Tracking-lost bound for tests that hold the arm off its reference on purpose (a soft-limit
#: wall, a clamped torque, a fast approach): they test other checks.
LOOSE_TRACKING: dict[str, object] = {"tracking_error_rad": 2.0}


def fast_approach(overrides: dict[str, object] | None = None) -> dict[str, object]:
    """``overrides`` with a fast approach, for tests that need a large early transient.

    The paper's scenario starts with q_d(0) 0.6 rad from the arm (section 5); every arm now
    approaches from the measured pose at a bounded speed, so these tests arm with a 0.23 s
    approach at up to 5 rad/s (the arm, J = 5 kg·m², cannot follow: large errors, high torque,
    clamps, the velocity limit), with ``LOOSE_TRACKING``.
    """
    out = dict(overrides or {})
    out["daemon"] = {
        "approach_velocity_rad_s": 5.0,
        "approach_acceleration_rad_s2": 100.0,
        **dict(out.get("daemon", {})),  # type: ignore[call-overload]
    }
    out["safety"] = {**LOOSE_TRACKING, **dict(out.get("safety", {}))}  # type: ignore[call-overload]
    return out


def make_config(tmp: Path, overrides: dict[str, object] | None = None) -> ExohilConfig:
    """config/emulated.yaml on a fresh virtual channel, with ``overrides`` deep-merged."""
    channel = f"daemon-{uuid.uuid4().hex[:8]}-{next(_ids)}"
    data: dict[str, object] = {
        "extends": str(CONFIG_DIR / "emulated.yaml"),
        "bus": {"interface": "virtual", "channel": channel},
    }
    daemon = dict(overrides.pop("daemon", {})) if overrides and "daemon" in overrides else {}
    data["daemon"] = {"control_socket": None, **daemon}
    data.update(overrides or {})
    path = tmp / f"{channel}.yaml"
    path.write_text(yaml.safe_dump(data), encoding="utf-8")
    return load_config(path)


# -- fault-injection helpers (tests/exohil/daemon/test_faults_*.py) ------------------------------
#
# Every assertion below reads what went onto the bus (the tap's per-tick records) or the
# emulator; targets come from docs/safety.md (TARGETS), limits from the rig's own config.

EXIT_MOTOR_MODE = int(MitSpecial.EXIT_MOTOR_MODE)
ENTER_MOTOR_MODE = int(MitSpecial.ENTER_MOTOR_MODE)


def detection_target(kind: FaultKind) -> int:
    """Detection target of ``kind`` in ticks, from docs/safety.md."""
    detection, _ = TARGETS[kind.value]
    assert detection is not None, f"docs/safety.md gives no detection target for {kind.value}"
    return detection


def reaction_target(kind: FaultKind) -> int:
    """Reaction target of ``kind`` in ticks (detection → safe torque on the bus)."""
    _, reaction = TARGETS[kind.value]
    assert reaction is not None, f"docs/safety.md gives no reaction target for {kind.value}"
    return reaction


def joint_limits(changes: dict[int, dict[str, object]]) -> list[dict[str, object]]:
    """``safety.joints`` of config/emulated.yaml as an override (YAML lists are replaced whole),
    with ``changes[j]`` merged into joint ``j`` (0-based)."""
    cfg = load_config(CONFIG_DIR / "emulated.yaml")
    joints: list[dict[str, object]] = []
    for j, lim in enumerate(cfg.safety.joints):
        limits = {
            k: list(v) if isinstance(v, tuple) else v for k, v in dataclasses.asdict(lim).items()
        }
        limits.update(changes.get(j, {}))
        joints.append(limits)
    return joints


def build_rig(tmp: Path, overrides: dict[str, object] | None, duration_s: float | None) -> Rig:
    """A rig as ``rig_factory`` builds it (the caller shuts it down with :func:`close_rig`)."""
    cfg = make_config(tmp, dict(overrides or {}))
    clock = SimClock()
    daemon = build_daemon(cfg, CONFIG_DIR, duration_s, clock, clock.wait)
    tap = can.Bus(interface="virtual", channel=cfg.bus.channel, ignore_config=True)
    codec = daemon.core.session.codec
    assert isinstance(codec, MitCodec)
    return Rig(daemon, clock, tap, codec)


def close_rig(rig: Rig) -> None:
    """Close the daemon (disable frames, buses) and the tap."""
    rig.daemon.close()
    rig.tap.shutdown()


#: Length of the shared undisturbed run the link-fault tests compare the true arm against.
UNDISTURBED_TICKS = 1500


def bus_records(rig: Rig) -> dict[int, TickFrames]:
    """The bus records by tick (a resumed run leaves an empty record at its first tick: merged)."""
    merged: dict[int, TickFrames] = {}
    for rec in rig.ticks:
        have = merged.get(rec.tick)
        if have is None:
            merged[rec.tick] = TickFrames(
                rec.tick,
                rec.mode,
                dict(rec.commands),
                list(rec.specials),
                list(rec.replies),
                rec.error_frames,
            )
        else:
            have.mode = rec.mode
            have.commands.update(rec.commands)
            have.specials.extend(rec.specials)
            have.replies.extend(rec.replies)
            have.error_frames += rec.error_frames
    return merged


class Reply(NamedTuple):
    """What one drive's reply on the bus said."""

    position_rad: float
    velocity_rad_s: float
    fault_code: int


def replies(rig: Rig, rec: TickFrames) -> dict[int, Reply]:
    """The newest decodable reply of each joint (0-based) among one tick's bus frames."""
    parts: dict[int, Reply] = {}
    for frame in rec.replies:
        try:
            part = rig.codec.decode_feedback(frame)
        except DecodeError:
            continue
        if part.position_rad is not None and part.velocity_rad_s is not None:
            parts[part.joint] = Reply(part.position_rad, part.velocity_rad_s, part.fault_code or 0)
    return parts


def assert_feedback_is_newest_reply(rig: Rig) -> None:
    """The controller acts on the newest reply on the bus: every tick, each joint's feedback in
    the core is its last decodable reply among that tick's bus frames (fresh), or the previous
    feedback carried over (not fresh) when none arrived."""
    records = bus_records(rig)
    checked = 0
    for tick, core_rec in sorted(rig.core_ticks.items()):
        parts = replies(rig, records[tick])
        for joint, fb in enumerate(core_rec.feedback):
            part = parts.get(joint)
            if part is None:
                assert not fb.fresh, f"tick {tick}: joint {joint + 1} fresh without a reply"
                continue
            checked += 1
            assert fb.fresh and (fb.position_rad, fb.velocity_rad_s) == (
                part.position_rad,
                part.velocity_rad_s,
            ), (
                f"tick {tick}: joint {joint + 1} feedback ({fb.position_rad:.5f} rad, "
                f"{fb.velocity_rad_s:.4f} rad/s) is not the newest reply on the bus "
                f"({part.position_rad:.5f} rad, {part.velocity_rad_s:.4f} rad/s)"
            )
    assert checked > 0


def assert_tracks_like_undisturbed(rig: Rig, undisturbed: Rig) -> None:
    """The true (emulated) arm stays within ``metrics.converge_threshold_rad`` of the
    undisturbed run at every common tick."""
    threshold = rig.daemon.cfg.metrics.converge_threshold_rad
    common = sorted(set(rig.true_q_rad) & set(undisturbed.true_q_rad))
    assert len(common) > 1000
    worst = max(
        (abs(a - b), t, j)
        for t in common
        for j, (a, b) in enumerate(zip(rig.true_q_rad[t], undisturbed.true_q_rad[t], strict=True))
    )
    assert worst[0] <= threshold, (
        f"true joint {worst[2] + 1} is {worst[0]:.4f} rad off the undisturbed run at tick "
        f"{worst[1]} (threshold {threshold} rad)"
    )


def malformed_on_bus(rig: Rig, rec: TickFrames) -> int:
    """Frames on the drives' reply id in one tick that do not decode."""
    count = 0
    for frame in rec.replies:
        try:
            rig.codec.decode_feedback(frame)
        except DecodeError:
            count += 1
    return count


def first_tick(rig: Rig, after: int, predicate: Callable[[TickFrames], bool]) -> int:
    """First bus-record tick > ``after`` satisfying ``predicate``."""
    for tick, rec in sorted(bus_records(rig).items()):
        if tick > after and predicate(rec):
            return tick
    raise AssertionError(f"no tick after {after} shows the condition on the bus")


def last_reply_tick(rig: Rig, joint: int, before: int) -> int:
    """Last tick < ``before`` whose bus frames carry a decodable reply from ``joint`` (0-based)."""
    found = [
        tick
        for tick, rec in bus_records(rig).items()
        if tick < before and joint in replies(rig, rec)
    ]
    assert found, f"joint {joint + 1} never replied before tick {before}"
    return max(found)


def assert_torque_within_limits(rig: Rig) -> None:
    """(c) No command on the bus in the whole run asked for more than ``torque_max_nm`` + 1 LSB."""
    lsb = rig.torque_lsb_nm
    limits = [lim.torque_max_nm for lim in rig.daemon.cfg.safety.joints]
    commands = 0
    for rec in rig.ticks:
        for joint, (tau, _) in rec.commands.items():
            commands += 1
            assert abs(tau) <= limits[joint] + lsb, (
                f"tick {rec.tick}: joint {joint + 1} commanded {tau:.3f} N·m, "
                f"limit ±{limits[joint]} N·m"
            )
    assert commands > 0, "no command went onto the bus"


def assert_detected(rig: Rig, kind: FaultKind, visible_tick: int, joint: int | None) -> FaultRecord:
    """(a) The first latched fault is ``kind`` on ``joint`` (1-based; None: system), latched no
    earlier than ``visible_tick`` and within the docs/safety.md detection target of it."""
    faults = rig.daemon.core.faults
    assert faults, f"{kind.value} was never detected (visible from tick {visible_tick})"
    first = faults[0]
    assert (first.kind, first.joint) == (kind, joint), (
        f"first fault {first.kind.value} joint {first.joint} at tick {first.tick} "
        f"({first.detail}); expected {kind.value} joint {joint}"
    )
    latency = first.tick - visible_tick
    target = detection_target(kind)
    assert 0 <= latency <= target, (
        f"{kind.value} latched at tick {first.tick}, {latency} ticks after it became visible "
        f"at tick {visible_tick}; target {target}"
    )
    return first


def assert_safe_stop(rig: Rig, fault: FaultRecord, until: int | None = None) -> None:
    """(b) and (d) from the bus: safe torque within the reaction target, zero torque with Kd
    damping for ``daemon.fault_damping_s``, then exit motor mode; latched in FAULT with safe
    frames only (no enter-motor-mode) until tick ``until`` (None: the end of the run; pass the
    last tick before a reset when the test goes on to reset). A damp-class fault on a config
    with ``safety.safe_stop.untrusted: support`` (the human arm) is supported instead
    (:func:`assert_supports`), except the kinds that always damp (a loop stall)."""
    cfg = rig.daemon.cfg
    if (
        cfg.safety.safe_stop.untrusted == "support"
        and fault.kind.value not in TRUSTED_FEEDBACK
        and fault.kind.value not in ALWAYS_DAMP
    ):
        assert_supports(rig, fault, until)
        return
    records = {t: r for t, r in bus_records(rig).items() if until is None or t <= until}
    tick = fault.tick
    reaction = reaction_target(fault.kind)
    # Reaction 0 (loop_stall): the loop sends the safe stop at the start of the very tick that
    # detects it, in place of the frames chosen before the stall.
    safe = tick if reaction == 0 and rig.is_safe(records[tick]) else rig.safe_tick_after(tick)
    # counted in ticks the loop ran: a skipped (missed) period sends nothing
    ran_until_safe = sum(1 for t in rig.core_ticks if tick < t <= safe)
    assert ran_until_safe <= reaction, (
        f"safe torque on the bus at tick {safe}, {ran_until_safe} ticks run after detection "
        f"(target {reaction})"
    )
    window = max(1, round(cfg.daemon.fault_damping_s * cfg.daemon.rate_hz))
    end = max(records)
    # the first tick the loop runs once the window is over chooses the disable frames; they
    # go onto the bus at the start of the next tick that runs (ticks may be skipped)
    ran = sorted(t for t in rig.core_ticks if until is None or t <= until)
    chooses = next((t for t in ran if t >= tick + window), None)
    assert chooses is not None and chooses < end, (
        f"the run (to tick {end}) must outlast the damping window"
    )
    exit_tick = min(t for t in records if t > chooses)
    kd = cfg.safety.fault_damping_nm_s_per_rad
    kd_lsb = max(d.ranges.kd_nm_s_per_rad.resolution(KD_BITS) for d in rig.codec.drives)
    for t in range(tick + 1, exit_tick):
        rec = records.get(t)
        if rec is None:
            continue  # a skipped (missed) tick sends nothing
        assert rig.is_safe(rec), f"tick {t} (damping window): {rec.commands} is not zero torque"
        for joint, (_, d) in rec.commands.items():
            assert d > 0.0 and abs(d - kd) <= kd_lsb, (
                f"tick {t}: joint {joint + 1} Kd {d:.4f}, expected {kd} N·m·s/rad"
            )
        assert rec.specials == [], f"tick {t}: special frames {rec.specials} in the damping window"
    exit_rec = records.get(exit_tick)
    exits = sorted(exit_rec.specials) if exit_rec is not None else []
    assert exits == [(0, EXIT_MOTOR_MODE), (1, EXIT_MOTOR_MODE)], (
        f"expected exit motor mode for both drives at tick {exit_tick} (detection at {tick}, "
        f"{window} damping ticks, chosen at tick {chooses}); got {exits}; special frames in the "
        f"run: {[(t, r.specials) for t, r in records.items() if r.specials]}"
    )
    for t, rec in records.items():
        if t <= tick:
            continue
        assert rec.mode == "fault", f"tick {t}: mode {rec.mode}, the fault must stay latched"
        assert rec.commands == {} or rig.is_safe(rec), f"tick {t}: torque {rec.commands}"
        assert all(s != ENTER_MOTOR_MODE for _, s in rec.specials), f"tick {t}: re-enabled"
        if t > exit_tick:
            assert all(d == 0.0 for _, d in rec.commands.values()), f"tick {t}: {rec.commands}"


#: Ticks after the fault before the support torque must equal g(q*): the slew from the last
#: command (at most a few N·m at 1000 N·m/s) is over.
SLEWED = 20


def in_doubt(rig: Rig) -> dict[int, tuple[int, float]]:
    """Per joint (0-based) a damp-class fault named (None: every joint), the first such
    fault's tick and the joint's reading in the tick before it (its last trusted angle)."""
    doubt: dict[int, tuple[int, float]] = {}
    for fault in rig.daemon.core.faults:
        if fault.kind.value in TRUSTED_FEEDBACK:
            continue
        for j in (0, 1) if fault.joint is None else (fault.joint - 1,):
            if j not in doubt:
                before = rig.core_ticks[fault.tick - 1].feedback[j].position_rad
                doubt[j] = (fault.tick, before)
    return doubt


def assert_supports(rig: Rig, fault: FaultRecord, until: int | None = None) -> None:
    """From the bus, from the tick after the latch of ``fault`` (the first of the damp class)
    to ``until`` (None: the end of the run): a command to both drives every tick, Kd = the
    fault damping, no special frame (the drives stay in motor mode), the daemon in FAULT,
    torque- and slew-limited; once slewed, each joint in doubt carries the support law's torque
    (``support_torque``: g_j of the nominal arm where that is stable, else its capped descent
    torque) at the believed pose (its last trusted angle, the other joint's reading in the tick
    the command was computed) within one torque LSB."""
    cfg = rig.daemon.cfg
    arm = compile_arm(cfg.arm)
    kd = cfg.safety.fault_damping_nm_s_per_rad
    kd_lsb = max(d.ranges.kd_nm_s_per_rad.resolution(KD_BITS) for d in rig.codec.drives)
    lsb = rig.torque_lsb_nm
    dt = 1.0 / cfg.daemon.rate_hz
    steps = [lim.torque_slew_nm_per_s * dt for lim in cfg.safety.joints]
    doubt = in_doubt(rig)
    assert fault.tick in {tick for tick, _ in doubt.values()}
    records = [
        r
        for t, r in sorted(bus_records(rig).items())
        if t > fault.tick and (until is None or t <= until)
    ]
    if until is None:
        records = records[:-1]  # the frames sent on closing (shutdown)
    assert records
    previous = records[0].commands
    for rec in records:
        assert rec.mode == "fault", f"tick {rec.tick}: mode {rec.mode}"
        assert rec.specials == [], f"tick {rec.tick}: special frames {rec.specials}"
        assert len(rec.commands) == 2, f"tick {rec.tick}: {rec.commands}"
        computed = rig.core_ticks[rec.tick - 1].feedback
        believed = [
            doubt[j][1] if j in doubt and doubt[j][0] < rec.tick else computed[j].position_rad
            for j in range(2)
        ]
        flags = (
            0 in doubt and doubt[0][0] < rec.tick,
            1 in doubt and doubt[1][0] < rec.tick,
        )
        support = support_torque(
            cfg.safety.safe_stop, arm, (believed[0], believed[1]), flags
        ).torque_nm
        for j, (tau, d) in rec.commands.items():
            assert abs(d - kd) <= kd_lsb, f"tick {rec.tick}: joint {j + 1} Kd {d}, not {kd}"
            limits = cfg.safety.joints[j]
            assert abs(tau) <= limits.torque_max_nm + lsb, f"tick {rec.tick}: {tau} N·m"
            assert abs(tau - previous[j][0]) <= steps[j] + lsb, (
                f"tick {rec.tick}: joint {j + 1} {previous[j][0]:.3f} → {tau:.3f} N·m"
            )
            if j in doubt and rec.tick > doubt[j][0] + SLEWED:
                assert abs(tau - support[j]) <= lsb, (
                    f"tick {rec.tick}: joint {j + 1} τ {tau:.3f} N·m, support {support[j]:.3f}"
                )
        previous = rec.commands


def assert_slew_limited(rig: Rig, records: list[TickFrames]) -> None:
    """Consecutive torque commands on the bus differ by at most ``slew · dt`` + 1 LSB per joint,
    starting from zero (the drop to zero of a safe stop, Kd > 0, is exempt)."""
    cfg = rig.daemon.cfg
    lsb = rig.torque_lsb_nm
    dt = 1.0 / cfg.daemon.rate_hz
    steps = [lim.torque_slew_nm_per_s * dt for lim in cfg.safety.joints]
    previous = [0.0, 0.0]
    for rec in records:
        for joint, (tau, kd) in sorted(rec.commands.items()):
            if kd > 0.0:
                previous[joint] = 0.0
                continue
            assert abs(tau - previous[joint]) <= steps[joint] + lsb, (
                f"tick {rec.tick}: joint {joint + 1} torque {previous[joint]:.3f} → {tau:.3f} N·m, "
                f"slew limit {steps[joint]:.3f} N·m per tick"
            )
            previous[joint] = tau


def last_tick(rig: Rig) -> int:
    """The last tick the loop has run."""
    return rig.loop.tick_index


def request(rig: Rig, event: Event, ticks: int = 3) -> Future[str]:
    """Queue an operator request and run ``ticks`` ticks (it is answered at the next tick)."""
    future = rig.daemon.loop.request(event)
    rig.run_more(ticks)
    assert future.done(), f"{event.value} was not answered within {ticks} ticks"
    return future


def _mode(rig: Rig) -> Mode:
    return rig.daemon.core.mode


def _fault_list(rig: Rig) -> list[tuple[str, int | None, int]]:
    return [(f.kind.value, f.joint, f.tick) for f in rig.daemon.core.faults]


def assert_reset_refused(rig: Rig, match: str) -> None:
    """A reset while the fault condition persists is refused (the reason matching ``match``);
    the daemon stays in FAULT."""
    future = request(rig, Event.RESET)
    try:
        answer = future.result(timeout=0)
    except TransitionError as exc:
        assert re.search(match, str(exc)), f"refused for another reason: {exc}"
    else:
        pytest.fail(
            f"reset accepted ({answer!r}) while unhealthy; now mode "
            f"{rig.daemon.core.mode.value}, faults {_fault_list(rig)}"
        )
    assert rig.daemon.core.mode is Mode.FAULT


def assert_reset_and_rearm_from_zero(rig: Rig, armed_ticks: int = 60) -> None:
    """Reset is accepted once healthy (READY, faults cleared, zero-torque polls only); an
    explicit ARM enters motor mode and the torque on the bus starts from zero, slew-limited,
    with no new fault."""
    core = rig.daemon.core
    ticks_after = 3
    reset = request(rig, Event.RESET, ticks=ticks_after)
    assert reset.result(timeout=0).startswith("reset"), reset.result(timeout=0)
    assert core.mode is Mode.READY and core.faults == [], (
        f"{ticks_after} ticks after an accepted reset: mode {core.mode.value}, "
        f"faults {_fault_list(rig)}"
    )
    start = len(rig.ticks)
    arm = request(rig, Event.ARM, ticks=armed_ticks)
    assert arm.result(timeout=0) == "armed"
    assert _mode(rig) is Mode.ARMED and core.faults == [], (
        f"{armed_ticks} ticks after re-arming: mode {core.mode.value}, faults {_fault_list(rig)}"
    )
    after = rig.ticks[start:]
    enter = [
        rec.tick
        for rec in after
        if sorted(rec.specials) == [(0, ENTER_MOTOR_MODE), (1, ENTER_MOTOR_MODE)]
    ]
    assert len(enter) == 1, f"enter motor mode sent at ticks {enter}"
    before_enter = [rec for rec in after if rec.tick < enter[0]]
    assert all(rec.commands == {} or rig.is_safe(rec) for rec in before_enter)
    torques = [rec for rec in after if rec.tick > enter[0] and rec.commands]
    assert torques, "no torque after re-arming"
    assert_slew_limited(rig, after)
