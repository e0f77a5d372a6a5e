"""Fault campaign: every fault class, many times, at random times, joints and amplitudes.

Each trial runs the daemon with its in-process emulator in lockstep (simulated clock,
deterministic, faster than real time; ``tools/campaign_rig.py``), arms, injects one fault at a
random time after arming and runs until the safe stop has settled (or ``HORIZON_S`` passes
undetected).

Fault classes: drive faults (drive-reported, silent, reboot), link faults (lost replies or
commands, late and corrupt frames, babble, error frames), stuck encoder (mid-motion at
0.1 rad/s or more; ``stuck_encoder_slow``: at a drawn speed of 0.02-0.1 rad/s), encoder
jump, encoder creep (sub-threshold steps to 0.3 rad), a lost MIT enter-motor-mode frame, loop
stall (the daemon not ticking for 20-400 ms, beyond the config's stall limit) and overrun
streak (``overrun_streak_s`` + 2 periods of late ticks), limit violations (the hard limit
moved just ahead of a moving joint, the velocity limit below its speed), NaN controller
output, d̂ divergence, operator estop.

Per class and config it prints:

* detected n/N (trials with a fault latched before the injection are counted apart);
* detection: the tick the fault became visible → the tick the daemon latched a fault (ticks
  and ms, median/max). Visible is the injection tick except for two classes whose fault
  grows: an encoder creep is visible once its hidden offset passes
  ``safety.feedback_mismatch_rad``, a lost enter-motor-mode frame once the commanded torque
  leaves the ±``safety.torque_mismatch_nm`` band the drive's reply cannot be told from;
* stop: injection tick → the first tick whose frames on the bus are the session's safe-stop
  frames (read by a passive tap on the bus);
* hidden motion: max |q_true − q_believed| until detection (true: the emulator's plant;
  believed: the daemon's feedback), rad;
* worst margin: the least distance of the true joint inside its hard limits after the
  injection, rad (negative: past a limit);
* speed after: the peak true joint speed from the latch on, rad/s (a safe stop that lets the
  arm run away or fall shows here).

A trial watches the stop for ``daemon.fault_damping_s`` + ``SETTLE_S`` after the latch, or
``--after-s`` seconds (a hold or support lasts until reset: a slow runaway or descent shows
only over seconds).

Usage: python tools/fault_campaign.py [--classes a,b] [--configs emulated.yaml,...]
[--trials 20] [--trials-of stuck_encoder=40,...] [--seed 1] [--jobs 2] [--after-s 3]
[--json out.json]
"""

import argparse
import json
import math
import random
import sys
import time
from collections.abc import Callable, Mapping, Sequence
from concurrent.futures import ProcessPoolExecutor
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import NamedTuple

from campaign_rig import (
    CONFIG_DIR,
    ClassSummary,
    PoisonedController,
    Rig,
    TickSample,
    TrialResult,
    build_rig,
    measure,
    replace_limits,
    scratch_folder,
    summarise,
)

from drives.mit import MitCodec, MitSpecial
from exohil.config import load_config
from exohil.controllers.base import ControlOutput
from exohil.modes import Event, Mode
from exohil.safety import SafetyParams, stall_limit_s
from sim_bus.faults import DriveFault, LinkFaults

CONFIGS = (
    "emulated.yaml",
    "emulated_cia402.yaml",
    "emulated_human_arm.yaml",
    "emulated_human_arm_cia402.yaml",
)
#: Injection time after the first armed tick, s (uniform).
INJECT_WINDOW_S = (0.1, 1.2)
#: An undetected fault is watched this long after the injection, s.
HORIZON_S = 1.5
#: After the latch the trial runs through the damping window and this much longer, s.
SETTLE_S = 0.1
#: The position and velocity limit classes wait for the joint to move at least this fast.
MOVING_RAD_S = 0.1
#: The slow stuck encoder waits for the joint to move at least this fast but slower than
#: ``MOVING_RAD_S``, rad/s.
SLOW_RAD_S = 0.02
#: It injects once the true speed is this close to the trial's drawn speed, rad/s (more than
#: one period's change of speed at the arms' accelerations, so no passage skips it).
SLOW_MATCH_RAD_S = 0.005


@dataclass
class Trial:
    """What a class's injector gets: the rig, the trial's random draws, the poisonable
    controller."""

    rig: Rig
    rng: random.Random
    joint: int
    controller: PoisonedController
    #: The slow stuck encoder's freeze speed, rad/s (drawn at its first try; NaN before).
    freeze_speed_rad_s: float = math.nan


#: An injector tries to inject now; returns the amplitude once injected, None to wait a tick.
Injector = Callable[[Trial], float | None]


class Injected(NamedTuple):
    """What a visibility rule looks at once a trial has run.

    Attributes:
        samples: Every tick's sample.
        inject_tick: The tick the fault was injected.
        joint: The joint it was aimed at (0-based).
        safety: The daemon's safety settings.
        dt_s: The control period, s.
    """

    samples: Sequence[TickSample]
    inject_tick: int
    joint: int
    safety: SafetyParams
    dt_s: float


#: When the fault became visible (the tick detection counts from).
Visibility = Callable[[Injected], int]


def _at_injection(t: Injected) -> int:
    return t.inject_tick


def _hidden_beyond_bound(t: Injected) -> int:
    """The first tick the joint's |q_true − q_believed| passed the plausibility bound:
    ``feedback_mismatch_rad`` + ``feedback_velocity_tolerance_rad_s`` per second since the
    injection (a creep within it cannot be told from the velocity reading's error)."""
    j, safety = t.joint, t.safety
    return next(
        (
            s.tick
            for s in t.samples
            if s.tick >= t.inject_tick
            and abs(s.true_q_rad[j] - s.believed_q_rad[j])
            > safety.feedback_mismatch_rad
            + safety.feedback_velocity_tolerance_rad_s * (s.tick - t.inject_tick) * t.dt_s
        ),
        t.inject_tick,
    )


def _torque_beyond_band(t: Injected) -> int:
    """The first tick after the one whose command left ±``torque_mismatch_nm`` (the drive
    answers a command in the next tick)."""
    return next(
        (
            s.tick + 1
            for s in t.samples
            if s.tick >= t.inject_tick
            and abs(s.commanded_nm[t.joint]) > t.safety.torque_mismatch_nm
        ),
        t.inject_tick,
    )


def _moving(t: Trial) -> float | None:
    """The joint's true velocity if it moves at least ``MOVING_RAD_S`` (else None)."""
    state = t.rig.emulator.state
    w = (state.w1_rad_s, state.w2_rad_s)[t.joint]
    return w if abs(w) >= MOVING_RAD_S else None


def _drive_fault(t: Trial) -> float:
    kinds = [DriveFault.OVER_CURRENT, DriveFault.OVER_TEMPERATURE, DriveFault.UNDER_VOLTAGE]
    index = t.rng.randrange(len(kinds))
    t.rig.emulator.set_drive_fault(t.joint, kinds[index])
    return float(index)


def _silent(t: Trial) -> float:
    t.rig.emulator.set_silent(t.joint)
    return 0.0


def _reboot(t: Trial) -> float:
    t.rig.emulator.reboot(t.joint)
    return 0.0


def _link(key: str, lo: float, hi: float) -> Injector:
    def inject(t: Trial) -> float:
        value = t.rng.uniform(lo, hi)
        t.rig.emulator.set_link_faults(LinkFaults(**{key: value}))
        return value

    return inject


def _babble(t: Trial) -> float:
    rate = t.rng.uniform(1000.0, 5000.0)
    t.rig.emulator.set_babble(rate)
    return rate


def _error_frames(t: Trial) -> float:
    rate = t.rng.uniform(100.0, 2000.0)
    t.rig.emulator.set_error_frames(rate)
    return rate


def _stuck(t: Trial) -> float | None:
    if _moving(t) is None:
        return None  # mid-motion
    t.rig.emulator.set_stuck_encoder(t.joint)
    return 0.0


def _stuck_slow(t: Trial) -> float | None:
    """A freeze while the joint moves slower than ``MOVING_RAD_S``: at a speed drawn uniform in
    [``SLOW_RAD_S``, ``MOVING_RAD_S``), once the true |q̇| is within ``SLOW_MATCH_RAD_S`` of it
    (accelerating or braking; amplitude: the true velocity then, rad/s)."""
    if math.isnan(t.freeze_speed_rad_s):
        t.freeze_speed_rad_s = t.rng.uniform(SLOW_RAD_S, MOVING_RAD_S)
    state = t.rig.emulator.state
    w = (state.w1_rad_s, state.w2_rad_s)[t.joint]
    if abs(abs(w) - t.freeze_speed_rad_s) > SLOW_MATCH_RAD_S:
        return None
    t.rig.emulator.set_stuck_encoder(t.joint)
    return w


def _jump_threshold_rad(t: Trial) -> float:
    safety = t.rig.daemon.core.safety
    dt = t.rig.daemon.core.dt_s
    return safety.joints[t.joint].velocity_max_rad_s * dt * safety.jump_margin


def _jump(t: Trial) -> float:
    delta = t.rng.choice((-1.0, 1.0)) * t.rng.uniform(0.05, 0.5)
    t.rig.emulator.encoder_jump(t.joint, delta)
    return delta


def _creep(t: Trial) -> float:
    """Steps of 0.5-0.9 × the jump threshold every 2-20 ms, to 0.3 rad in all."""
    step = t.rng.choice((-1.0, 1.0)) * t.rng.uniform(0.5, 0.9) * _jump_threshold_rad(t)
    interval = t.rng.uniform(0.002, 0.02)
    t.rig.emulator.encoder_creep(t.joint, step, interval, math.ceil(0.3 / abs(step)))
    return step


def _lost_motor_mode(t: Trial) -> float:
    """Arm (the trial's config does not auto-arm) with joint's enter-motor-mode frame lost."""
    codec = t.rig.daemon.drives.codec
    if isinstance(codec, MitCodec):
        enter = codec.encode_special(t.joint, MitSpecial.ENTER_MOTOR_MODE).data
        t.rig.emulator.drop_next_frame(t.joint, enter)
    t.rig.daemon.loop.request(Event.ARM)
    return 0.0


def _stall(t: Trial) -> float:
    """A stall of 20-400 ms, at least 5 ms beyond the config's stall limit (``max_stall_s``,
    or the drive watchdog if shorter): a shorter one is tolerated by design."""
    core = t.rig.daemon.core
    limit_ms = stall_limit_s(core.safety, core.drive_watchdog_s) * 1e3
    stall_ms = t.rng.randint(max(20, math.ceil(limit_ms) + 5), 400)
    t.rig.clock.stall_s = stall_ms * 1e-3
    return float(stall_ms)


def _overrun(t: Trial) -> float:
    daemon = t.rig.daemon.cfg.daemon
    period = 1.0 / daemon.rate_hz
    clock = t.rig.clock
    clock.late_s = t.rng.uniform(daemon.late_fraction + 0.05, 0.95) * period
    clock.late_ticks = round(t.rig.daemon.core.safety.overrun_streak_s / period) + 2
    return clock.late_s * 1e3


def _position_limit(t: Trial) -> float | None:
    """The hard (and soft) limit ahead of the moving joint, |v|·(2-40 ms) away."""
    w = _moving(t)
    if w is None:
        return None
    state = t.rig.emulator.state
    q = (state.q1_rad, state.q2_rad)[t.joint]
    ahead = max(1e-3, abs(w) * t.rng.uniform(0.002, 0.04))
    lim = t.rig.daemon.core.safety.joints[t.joint]
    (hlo, hhi), (slo, shi) = lim.position_hard_rad, lim.position_soft_rad
    if w > 0:
        hard, soft = (hlo, q + ahead), (min(slo, q), q + ahead)
    else:
        hard, soft = (q - ahead, hhi), (q - ahead, max(shi, q))
    replace_limits(t.rig.daemon, t.joint, position_hard_rad=hard, position_soft_rad=soft)
    return ahead


def _velocity_limit(t: Trial) -> float | None:
    w = _moving(t)
    if w is None:
        return None
    limit = t.rng.uniform(0.5, 0.9) * abs(w)
    replace_limits(t.rig.daemon, t.joint, velocity_max_rad_s=limit)
    return limit


def _nan(t: Trial) -> float:
    joint = t.joint

    def poison(out: ControlOutput) -> ControlOutput:
        tau = list(out.torque_nm)
        tau[joint] = math.nan
        return out._replace(torque_nm=(tau[0], tau[1]))

    t.controller.poison = poison
    return 0.0


def _divergence(t: Trial) -> float:
    bound = t.rig.daemon.core.safety.d_hat_max * t.rng.uniform(1.01, 2.0)

    def poison(out: ControlOutput) -> ControlOutput:
        return out._replace(d_hat=(bound, bound, bound))

    t.controller.poison = poison
    return bound


def _estop(t: Trial) -> float:
    t.rig.daemon.loop.request(Event.ESTOP)
    return 0.0


@dataclass(frozen=True, slots=True)
class FaultClass:
    """One campaign class.

    Attributes:
        name: Its name on the command line and in the table.
        inject: The injector.
        amplitude: What the amplitude column means.
        overrides: Config overrides the class needs.
        system: The fault is not aimed at one joint.
        window_s: Injection time after arming (uniform; the default ``INJECT_WINDOW_S``).
        protocols: The protocols it applies to (None: every one).
        visible: When the fault became visible (detection counts from it).
        over_period: With a periodic reference, the window is longer by one period: faults
            then fall on every phase of the motion (accelerating, cruising, braking towards a
            reversal), not only on the first stretch after the approach.
    """

    name: str
    inject: Injector
    amplitude: str
    overrides: tuple[tuple[str, object], ...] = ()
    system: bool = False
    window_s: tuple[float, float] = INJECT_WINDOW_S
    protocols: tuple[str, ...] | None = None
    visible: Visibility = _at_injection
    over_period: bool = False


CLASSES: tuple[FaultClass, ...] = (
    FaultClass("drive_fault", _drive_fault, "0 over-current, 1 over-temperature, 2 under-voltage"),
    FaultClass("silent_drive", _silent, "-"),
    FaultClass("drive_reboot", _reboot, "-"),
    FaultClass("lost_replies", _link("drop_rate_to_daemon", 0.9, 0.99), "drop rate", system=True),
    FaultClass("lost_commands", _link("drop_rate_to_drive", 0.9, 0.99), "drop rate", system=True),
    FaultClass("late_frames", _link("latency_s", 0.005, 0.03), "one-way latency, s", system=True),
    FaultClass(
        "corrupt_frames",
        _link("corrupt_rate_to_daemon", 0.05, 0.5),
        "share of replies with a bit flipped",
        system=True,
    ),
    FaultClass("babble", _babble, "garbage frames per s", system=True),
    FaultClass("error_frames", _error_frames, "error frames per s", system=True),
    FaultClass("stuck_encoder", _stuck, "- (injected mid-motion)", over_period=True),
    FaultClass(
        "stuck_encoder_slow",
        _stuck_slow,
        "true velocity at the freeze, rad/s (|q̇| 0.02-0.1)",
        over_period=True,
    ),
    FaultClass("encoder_jump", _jump, "jump, rad"),
    FaultClass("encoder_creep", _creep, "step, rad (to 0.3 rad)", visible=_hidden_beyond_bound),
    FaultClass(
        "lost_motor_mode",
        _lost_motor_mode,
        "- (enter-motor-mode lost when the operator arms)",
        (("daemon", {"auto_arm": False}),),
        window_s=(0.0, 0.0),
        protocols=("mit",),
        visible=_torque_beyond_band,
    ),
    FaultClass("loop_stall", _stall, "stall, ms", system=True),
    FaultClass("loop_overrun", _overrun, "lateness per tick, ms", system=True),
    FaultClass("position_limit", _position_limit, "limit ahead of the joint, rad"),
    FaultClass("velocity_limit", _velocity_limit, "lowered limit, rad/s"),
    FaultClass("controller_nan", _nan, "-"),
    FaultClass("controller_divergence", _divergence, "d̂ forced to", system=True),
    FaultClass("operator_estop", _estop, "-", system=True),
)
BY_NAME = {c.name: c for c in CLASSES}


def run_trial(
    fault_class: str, config: str, trial: int, seed: int, after_s: float | None = None
) -> TrialResult:
    """Run one trial (its random draws from ``seed``, ``trial``, class and config), watching
    ``after_s`` after the latch (None: the damping window and ``SETTLE_S``)."""
    cls = BY_NAME[fault_class]
    rng = random.Random(f"{seed}:{fault_class}:{config}:{trial}")
    joint = rng.randrange(2)
    with scratch_folder() as folder:
        rig = build_rig(config, dict(cls.overrides), Path(folder))
        try:
            return _run(rig, cls, config, trial, rng, joint, after_s)
        finally:
            rig.close()


def _run(
    rig: Rig,
    cls: FaultClass,
    config: str,
    trial: int,
    rng: random.Random,
    joint: int,
    after_s: float | None,
) -> TrialResult:
    daemon = rig.daemon
    core = daemon.core
    rate = daemon.cfg.daemon.rate_hz
    controller = PoisonedController(core.controller)
    core.controller = controller
    state = Trial(rig, rng, joint, controller)
    lo_s, hi_s = cls.window_s
    reference = daemon.cfg.reference
    if cls.over_period and reference.kind == "periodic":
        hi_s += reference.periodic.period_s
    delay_ticks = round(rng.uniform(lo_s, hi_s) * rate)
    armed_at: list[int] = []
    injected: list[tuple[int, float]] = []
    limits = [core.safety.joints]

    def on_tick(r: Rig) -> None:
        if injected:
            return
        ready = core.mode is Mode.READY and not core.daemon.auto_arm
        if not armed_at and (core.mode is Mode.ARMED or ready):
            armed_at.append(r.tick)
        if armed_at and r.tick >= armed_at[0] + delay_ticks and not core.faults:
            amplitude = cls.inject(state)
            if amplitude is not None:
                injected.append((r.tick, amplitude))
                limits[0] = core.safety.joints

    rig.on_tick = on_tick
    horizon = round(HORIZON_S * rate)
    if after_s is None:
        after = round((daemon.cfg.daemon.fault_damping_s + SETTLE_S) * rate)
    else:
        after = round(after_s * rate)
    deadline = None
    while deadline is None or rig.tick < deadline:
        rig.run(50)
        if core.faults and not injected:
            break  # a fault before the injection: a false trip
        if injected and deadline is None:
            deadline = injected[0][0] + horizon
        if injected and core.faults and core.faults[0].tick >= injected[0][0]:
            deadline = min(deadline or 0, core.faults[0].tick + after)
        if not injected and rig.tick > 20 * rate:
            raise RuntimeError(f"{cls.name} on {config}: never injected")
    inject_tick, amplitude = injected[0] if injected else (rig.tick, math.nan)
    first = core.faults[0] if core.faults else None
    false_trip = first is not None and not injected
    latch = first.tick if first is not None and not false_trip else None
    safe, hidden, margin, speed = measure(rig.samples, inject_tick, latch, limits[0])
    visible = cls.visible(Injected(rig.samples, inject_tick, joint, core.safety, 1.0 / rate))
    return TrialResult(
        cls.name,
        config,
        trial,
        None if cls.system else joint + 1,
        amplitude,
        inject_tick,
        min(visible, latch) if latch is not None else visible,
        None if first is None else first.kind.value,
        latch,
        safe if latch is not None else None,
        hidden,
        margin,
        speed,
        false_trip,
        rate,
    )


def _trial_args(args: tuple[str, str, int, int, float | None]) -> TrialResult:
    return run_trial(*args)


def run_campaign(
    classes: Sequence[str],
    configs: Sequence[str],
    trials: int,
    seed: int,
    jobs: int = 1,
    trials_of: Mapping[str, int] | None = None,
    after_s: float | None = None,
) -> list[TrialResult]:
    """Every (class, config, trial), in that order (``jobs`` processes); ``trials`` per class
    and config, or ``trials_of[class]``; each watched ``after_s`` after its latch."""
    protocol = {cfg: load_config(CONFIG_DIR / cfg).drives.protocol for cfg in configs}
    counts = trials_of or {}
    work = [
        (c, cfg, n, seed, after_s)
        for c in classes
        for cfg in configs
        if BY_NAME[c].protocols is None or protocol[cfg] in (BY_NAME[c].protocols or ())
        for n in range(counts.get(c, trials))
    ]
    if jobs <= 1:
        return [_trial_args(w) for w in work]
    with ProcessPoolExecutor(jobs) as pool:
        return list(pool.map(_trial_args, work, chunksize=4))


def _ticks_ms(median: float | None, top: int | None, rate_hz: float) -> str:
    if median is None or top is None:
        return "—"
    ms = 1e3 / rate_hz
    return f"{median:g}/{top} ({median * ms:.0f}/{top * ms:.0f} ms)"


def format_table(rows: Sequence[ClassSummary]) -> str:
    """The campaign table, one line per (class, config)."""
    head = (
        f"{'class':22} {'config':30} {'detected':>9} {'caught as':30} "
        f"{'detection med/max ticks':>26} {'stop (bus) med/max ticks':>26} "
        f"{'hidden med/max rad':>19} {'margin rad':>10} {'speed after':>11}"
    )
    lines = [head, "-" * len(head)]
    for r in rows:
        detected = f"{r.detected}/{r.trials}" + (f" +{r.false_trips}ft" if r.false_trips else "")
        kinds = ",".join(r.kinds) or "—"
        lines.append(
            f"{r.fault_class:22} {r.config:30} {detected:>9} {kinds[:30]:30} "
            f"{_ticks_ms(r.detection_median_ticks, r.detection_max_ticks, r.rate_hz):>26} "
            f"{_ticks_ms(r.stop_median_ticks, r.stop_max_ticks, r.rate_hz):>26} "
            f"{r.hidden_median_rad:8.3f}/{r.hidden_max_rad:<8.3f}  {r.margin_min_rad:+10.3f} "
            f"{r.speed_after_max_rad_s:11.2f}"
        )
        if r.false_trip_kinds:
            lines.append(
                f"{'':22} false trips (before the injection): {', '.join(r.false_trip_kinds)}"
            )
    return "\n".join(lines) + "\n"


def _names(text: str, known: Sequence[str], what: str) -> list[str]:
    names = [n.strip() for n in text.split(",") if n.strip()]
    unknown = [n for n in names if n not in known]
    if unknown:
        raise SystemExit(f"unknown {what}: {', '.join(unknown)} (known: {', '.join(known)})")
    return names


def _counts(text: str) -> dict[str, int]:
    counts = {}
    for item in (i.strip() for i in text.split(",") if i.strip()):
        name, sep, value = item.partition("=")
        if not sep or not value.strip().isdigit():
            raise SystemExit(f"--trials-of: expected CLASS=N, got {item!r}")
        counts[name.strip()] = int(value)
    _names(",".join(counts), list(BY_NAME), "classes")
    return counts


def main(argv: Sequence[str] | None = None) -> int:
    """The command line: run the campaign, write its table to stdout (and JSON)."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--classes", default=",".join(BY_NAME))
    parser.add_argument("--configs", default=",".join(CONFIGS))
    parser.add_argument("--trials", type=int, default=20)
    parser.add_argument(
        "--trials-of",
        default="",
        help="per-class trial counts, e.g. stuck_encoder=20,encoder_creep=20 (else --trials)",
    )
    parser.add_argument("--seed", type=int, default=1)
    parser.add_argument("--jobs", type=int, default=2)
    parser.add_argument(
        "--after-s",
        type=float,
        default=None,
        help="watch each trial this long after its latch, s (default: the damping window + 0.1)",
    )
    parser.add_argument("--json", type=Path, default=None)
    args = parser.parse_args(argv)
    classes = _names(args.classes, list(BY_NAME), "classes")
    configs = _names(args.configs, list(CONFIGS), "configs")
    trials_of = _counts(args.trials_of)
    started = time.monotonic()
    results = run_campaign(
        classes, configs, args.trials, args.seed, args.jobs, trials_of, args.after_s
    )
    elapsed = time.monotonic() - started
    rows = summarise(results)
    sys.stdout.write(format_table(rows))
    watch = "" if args.after_s is None else f", watched {args.after_s:g} s after the latch"
    sys.stdout.write(f"{len(results)} trials in {elapsed:.0f} s (seed {args.seed}{watch})\n")
    if args.json is not None:
        data = {
            "seed": args.seed,
            "runtime_s": elapsed,
            "summary": [asdict(r) for r in rows],
            "trials": [asdict(r) for r in results],
        }
        args.json.write_text(json.dumps(data, indent=1, default=str), encoding="utf-8")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
