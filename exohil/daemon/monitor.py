"""``exohil monitor``: look before driving (the shell around a core that never arms).

The daemon's own loop, session and supervisor run with ``DaemonCore.monitor`` set: arm is
refused, the drives stay disabled and polled (``read``), or with ``--enable`` are enabled at
zero torque (MIT: Kp = Kd = 0; CiA 402: OPERATION ENABLED, target torque 0), so an arm with
holding brakes can be moved by hand. Every ``print_period_s`` a line shows each joint's
calibrated position, velocity, torque and temperature and the mode; ``--rerun`` adds the
dashboard (the daemon's, :mod:`exohil.telemetry`). With ``--sign-check`` the operator is
guided joint by joint (:mod:`exohil.sign_check`), and with ``--write`` the verdicts go into
the calibration file (a reversed sign flipped, every checked joint dated). With the
in-process emulator and a person holding the arm (``emulator.support``),
``--emulate-hand`` has the emulated person make each requested motion.
"""

import dataclasses
import signal
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from types import FrameType
from typing import Literal

from exohil.app import build_daemon
from exohil.calibration_file import (
    CalibrationParams,
    calibration_path,
    fresh_file,
    read_calibration,
    utc_now,
    with_sign,
    write_calibration,
)
from exohil.config import ExohilConfig
from exohil.daemon.loop import ControlLoop
from exohil.errors import ConfigError, ExohilError
from exohil.modes import Mode
from exohil.sign_check import STEPS, SignCheck, Verdict, advance, describe
from exohil.telemetry.live import TelemetryOptions, attach

HAND_MOTION_RAD = 0.3
"""How far the emulated person moves a joint for the sign check, rad (joint angle)."""
HAND_MOTION_S = 1.0


@dataclass(frozen=True, slots=True)
class MonitorOptions:
    """The command line of ``exohil monitor``."""

    enable: bool = False
    duration_s: float | None = None
    print_period_s: float = 0.25
    sign_check: bool = False
    write: bool = False
    emulate_hand: bool = False
    telemetry: TelemetryOptions = field(default_factory=lambda: TelemetryOptions(enabled=False))


@dataclass
class _State:
    check: SignCheck | None
    start_s: float | None = None
    next_print_s: float = 0.0


def relaxed(cfg: ExohilConfig) -> ExohilConfig:
    """``cfg`` with its calibration applied but not required (monitoring commands nothing)."""
    params = dataclasses.replace(cfg.drives.calibration, required=False)
    return dataclasses.replace(cfg, drives=dataclasses.replace(cfg.drives, calibration=params))


def _line(loop: ControlLoop, t_s: float) -> str:
    core = loop.core
    parts = [f"t {t_s:6.2f} s  {core.mode.value:<11}"]
    for j, fb in enumerate(core.feedback):
        temp = "  -- °C" if fb.temperature_c is None else f"{fb.temperature_c:4.0f} °C"
        parts.append(
            f"q{j + 1} {fb.position_rad:+7.3f} rad {fb.velocity_rad_s:+6.2f} rad/s "
            f"{fb.torque_nm:+6.2f} N·m {temp}"
        )
    if core.faults:
        parts.append("faults: " + ", ".join(f.kind.value for f in core.faults))
    return " | ".join(parts)


def run_monitor(
    cfg: ExohilConfig, config_path: Path, options: MonitorOptions, out: Callable[[str], None]
) -> int:
    """Run the monitor until ``duration_s``, the end of the sign check, or a signal.

    Returns:
        0; 1 when a sign check found a reversed or unchecked joint and did not write it.

    Raises:
        ConfigError: the config (or, with ``--write``, the calibration section) is unusable.
    """
    if options.write and cfg.drives.calibration.file is None:
        raise ConfigError("drives.calibration.file", "names no file for --write to write")
    if options.emulate_hand and not cfg.daemon.in_process_emulator:
        raise ConfigError("--emulate-hand", "needs the in-process emulator")
    mode: Literal["read", "enable"] = "enable" if options.enable else "read"
    daemon = build_daemon(relaxed(cfg), config_path.parent, None, monitor=mode)
    live = None
    try:
        if options.telemetry.enabled:
            folder = Path("runs") / "monitor"
            live = attach(daemon, folder, options.telemetry)
    except BaseException:
        daemon.close()
        raise
    runner = daemon.emulator_runner
    if options.emulate_hand and (runner is None or not runner.emulator.support.params.enabled):
        daemon.close()
        raise ConfigError("--emulate-hand", "nobody holds the arm: emulator.support.enabled")
    what = "enabled at zero torque" if options.enable else "disabled, only read"
    resolved = daemon.drives.calibration
    out(f"exohil monitor: drives {what}; Ctrl-C ends")
    out(f"calibration: {resolved.calibration.source}")
    for warning in resolved.warnings:
        out(f"calibration: {warning}")
    state = _State(SignCheck() if options.sign_check else None)

    def on_tick(loop: ControlLoop) -> None:
        now = loop.next_deadline_s
        if state.start_s is None:
            state.start_s = now
        t_s = now - state.start_s
        if live is not None:
            live.on_tick(loop)
        if options.duration_s is not None and t_s >= options.duration_s:
            loop.core.request_exit()
        if t_s < state.next_print_s:
            return
        state.next_print_s = t_s + options.print_period_s
        out(_line(loop, t_s))
        before = state.check
        if before is None or loop.core.mode is Mode.DISCOVERING:
            return
        q = (loop.core.feedback[0].position_rad, loop.core.feedback[1].position_rad)
        check = state.check = advance(before, t_s, q)
        if check.step != before.step:
            step = STEPS[before.step]
            verdict, moved = check.verdicts[-1]
            out(f"sign check: {describe(step, verdict, moved)}")
        if check.start_rad is not None and before.start_rad is None:
            step = STEPS[check.step]
            out(f"sign check, joint {step.joint + 1}: {step.instruction}")
            if options.emulate_hand and runner is not None:
                out(f"(emulated person: moving joint {step.joint + 1} by {HAND_MOTION_RAD} rad)")
                runner.inject_fault(
                    {
                        "fault": "hand",
                        "joint": step.joint + 1,
                        "delta_rad": HAND_MOTION_RAD,
                        "duration_s": HAND_MOTION_S,
                    }
                )
        if check.done:
            loop.core.request_exit()

    daemon.loop.on_tick = on_tick

    def on_signal(signum: int, frame: FrameType | None) -> None:
        daemon.core.request_exit()

    previous = {s: signal.signal(s, on_signal) for s in (signal.SIGINT, signal.SIGTERM)}
    error: str | None = None
    try:
        for line in daemon.start_drives():
            out(f"start-up: {line}")
        daemon.loop.run()
    except ExohilError as exc:
        error = str(exc)
    finally:
        for s, handler in previous.items():
            signal.signal(s, handler)
        daemon.close()
        if live is not None:
            live.close()
    if error is not None:
        out(f"exohil monitor: stopped by an error: {error}")
        return 1
    if state.check is None:
        return 0
    return _finish_sign_check(cfg, config_path, state.check, options.write, out)


def _finish_sign_check(
    cfg: ExohilConfig,
    config_path: Path,
    check: SignCheck,
    write: bool,
    out: Callable[[str], None],
) -> int:
    verdicts = dict(zip((s.joint for s in STEPS), check.verdicts, strict=False))
    unchecked = [
        j + 1 for j in range(2) if verdicts.get(j, (Verdict.NO_MOTION, 0.0))[0] is Verdict.NO_MOTION
    ]
    reversed_ = [j + 1 for j in range(2) if j in verdicts and verdicts[j][0] is Verdict.REVERSED]
    found = []
    if reversed_:
        found.append(f"reversed: joint {', '.join(map(str, reversed_))}")
    if unchecked:
        found.append(f"not checked: joint {', '.join(map(str, unchecked))}")
    out("sign check: " + ("; ".join(found) if found else "every sign right"))
    if not write:
        if reversed_:
            out("sign check: nothing written (--write flips the reversed signs in the calibration)")
        return 1 if reversed_ or unchecked else 0
    params: CalibrationParams = cfg.drives.calibration
    path = calibration_path(params, config_path.parent)
    if path is None:
        raise ConfigError("drives.calibration.file", "names no file for --write to write")
    identities = cfg.drives.identities()
    cal = read_calibration(path) if path.exists() else fresh_file(identities, "exohil monitor")
    now = utc_now()
    joints = list(cal.joints)
    for j, (verdict, _moved) in verdicts.items():
        if verdict is Verdict.NO_MOTION:
            continue
        entry = joints[j]
        sign = -entry.sign if verdict is Verdict.REVERSED else entry.sign
        joints[j] = with_sign(entry, sign, now)
        if verdict is Verdict.OK:
            after = "unchanged"
        elif joints[j].zeroed_utc is not None:
            after = "flipped; its offset recomputed from the recorded zero"
        else:
            after = f"flipped; zero it now: exohil zero --joint {j + 1}"
        out(f"calibration: joint {j + 1}: sign {joints[j].sign:+d} {after} (checked {now})")
    first, second = joints
    write_calibration(
        path,
        dataclasses.replace(
            cal,
            written_utc=now,
            written_by="exohil monitor --sign-check --write",
            joints=(first, second),
        ),
    )
    out(f"calibration written: {path}")
    return 1 if unchecked else 0
