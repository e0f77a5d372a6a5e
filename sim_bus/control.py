"""Fault-injection commands for a running emulator (the bench control path).

A command is a JSON object; :func:`apply_command` validates it and applies it to the
emulator, returning a JSON-able reply. Joints are numbered 1 (shoulder) and 2 (elbow) here,
as a person at the bench names them. Commands:

================  ==========================================  ================================
``fault``         other keys                                  effect
================  ==========================================  ================================
stuck_encoder     joint, on (default true), velocity_live      freeze the reported position
                  (default false: the velocity reads 0 too)
encoder_jump      joint, delta_rad                            encoder jumps by delta_rad
encoder_creep     joint, step_rad, interval_s, steps          ``steps`` jumps of step_rad, one
                                                              every interval_s (0 steps: stop)
drop_frame        joint, data (hex)                           lose the next frame to the drive
                                                              with exactly these data bytes
drive_fault       joint, kind (over_temperature |             the drive faults (``none`` clears)
                  over_current | under_voltage | none)
silent            joint, on (default true)                    drive stops receiving and sending
reboot            joint                                       drive power-cycles
link              drop_rate_to_drive, drop_rate_to_daemon,    replaces the link faults
                  latency_s, jitter_s, duplicate_rate,
                  corrupt_rate_to_daemon
babble            rate_hz                                     garbage frames on the drives' ids
error_frames      rate_hz                                     error frames (virtual bus only)
hand              joint, delta_rad, duration_s (default 1)    the person moves the joint by hand
                                                              (``emulator.support`` enabled)
clear             (none)                                      every fault above cleared
status            (none)                                      counters and active faults
================  ==========================================  ================================
"""

import math
from collections.abc import Mapping

from exohil.errors import ConfigError, ExohilError
from sim_bus.emulator import PlantEmulator
from sim_bus.faults import DriveFault, LinkFaults


class ControlError(ExohilError):
    """A fault-injection command is malformed; the message names the offending key."""


def _joint(cmd: Mapping[str, object], n_joints: int) -> int:
    joint = cmd.get("joint")
    if isinstance(joint, bool) or not isinstance(joint, int) or not 1 <= joint <= n_joints:
        raise ControlError(f"joint: must be an integer in 1..{n_joints}, got {joint!r}")
    return joint - 1


def _number(cmd: Mapping[str, object], key: str, default: float | None = None) -> float:
    value = cmd.get(key, default)
    if isinstance(value, bool) or not isinstance(value, int | float):
        raise ControlError(f"{key}: must be a finite number, got {value!r}")
    try:
        number = float(value)
    except OverflowError:
        raise ControlError(f"{key}: {value} is too large") from None
    if not math.isfinite(number):
        raise ControlError(f"{key}: must be a finite number, got {value!r}")
    return number


def _count(cmd: Mapping[str, object], key: str) -> int:
    value = cmd.get(key)
    if isinstance(value, bool) or not isinstance(value, int) or not 0 <= value <= 1_000_000:
        raise ControlError(f"{key}: must be an integer in 0..1000000, got {value!r}")
    return value


def _hex(cmd: Mapping[str, object], key: str) -> bytes:
    value = cmd.get(key)
    try:
        data = bytes.fromhex(value) if isinstance(value, str) else None
    except ValueError:
        data = None
    if data is None or len(data) > 64:
        raise ControlError(f"{key}: must be up to 64 bytes as a hex string, got {value!r}")
    return data


def _flag(cmd: Mapping[str, object]) -> bool:
    value = cmd.get("on", True)
    if not isinstance(value, bool):
        raise ControlError(f"on: must be true or false, got {value!r}")
    return value


def status(emulator: PlantEmulator) -> dict[str, object]:
    """Counters and active faults of ``emulator``."""
    s = emulator.stats
    return {
        "t_s": emulator.now_s,
        "frames": {
            "rx": s.rx,
            "tx": s.tx,
            "dropped_to_drive": s.dropped_to_drive,
            "dropped_to_daemon": s.dropped_to_daemon,
            "duplicated": s.duplicated,
            "corrupted": s.corrupted,
            "babble": s.babble,
            "error_frames": s.error_frames,
        },
        "joints": [
            {
                "joint": d.hw.joint + 1,
                "fault": d.hw.fault.value,
                "stuck_encoder": d.hw.stuck_encoder,
                "silent": d.hw.silent,
                "applied_torque_nm": d.hw.actuator.applied_nm,
                "watchdog_trips": d.hw.watchdog_trips,
                "malformed_rx": d.hw.malformed_rx,
                "held_by_hand": emulator.support.holding(d.hw.joint),
            }
            for d in emulator.drives
        ],
        "link": {
            "drop_rate_to_drive": emulator.link.drop_rate_to_drive,
            "drop_rate_to_daemon": emulator.link.drop_rate_to_daemon,
            "latency_s": emulator.link.latency_s,
            "jitter_s": emulator.link.jitter_s,
            "duplicate_rate": emulator.link.duplicate_rate,
            "corrupt_rate_to_daemon": emulator.link.corrupt_rate_to_daemon,
        },
        "babble_rate_hz": emulator.babble_rate_hz,
        "error_frame_rate_hz": emulator.error_frame_rate_hz,
    }


def apply_command(emulator: PlantEmulator, cmd: object) -> dict[str, object]:
    """Validate and apply one command; return ``{"ok": true, ...}``.

    Raises:
        ControlError: unknown command or a bad key; nothing was changed.
    """
    if not isinstance(cmd, Mapping):
        raise ControlError(f"a command is a JSON object, got {type(cmd).__name__}")
    kind = cmd.get("fault")
    n = len(emulator.drives)
    if kind == "status":
        return {"ok": True, "status": status(emulator)}
    if kind == "stuck_encoder":
        live = cmd.get("velocity_live", False)
        if not isinstance(live, bool):
            raise ControlError(f"velocity_live: must be true or false, got {live!r}")
        emulator.set_stuck_encoder(_joint(cmd, n), _flag(cmd), live)
    elif kind == "encoder_jump":
        emulator.encoder_jump(_joint(cmd, n), _number(cmd, "delta_rad"))
    elif kind == "encoder_creep":
        joint = _joint(cmd, n)
        step, steps = _number(cmd, "step_rad"), _count(cmd, "steps")
        interval = _number(cmd, "interval_s")
        if interval <= 0.0:
            raise ControlError(f"interval_s: must be > 0, got {interval!r}")
        emulator.encoder_creep(joint, step, interval, steps)
    elif kind == "drop_frame":
        emulator.drop_next_frame(_joint(cmd, n), _hex(cmd, "data"))
    elif kind == "drive_fault":
        joint = _joint(cmd, n)
        try:
            fault = DriveFault(cmd.get("kind"))
        except ValueError:
            names = ", ".join(f.value for f in DriveFault)
            raise ControlError(f"kind: must be one of {names}, got {cmd.get('kind')!r}") from None
        emulator.set_drive_fault(joint, fault)
    elif kind == "silent":
        emulator.set_silent(_joint(cmd, n), _flag(cmd))
    elif kind == "reboot":
        emulator.reboot(_joint(cmd, n))
    elif kind == "link":
        keys = (
            "drop_rate_to_drive",
            "drop_rate_to_daemon",
            "latency_s",
            "jitter_s",
            "duplicate_rate",
            "corrupt_rate_to_daemon",
        )
        unknown = sorted(set(cmd) - {"fault", *keys})
        if unknown:
            raise ControlError(f"{unknown[0]}: unknown key (known: {', '.join(keys)})")
        try:
            link = LinkFaults(**{k: _number(cmd, k, 0.0) for k in keys})
        except ConfigError as exc:
            raise ControlError(str(exc)) from exc
        emulator.set_link_faults(link)
    elif kind == "babble":
        emulator.set_babble(max(0.0, _number(cmd, "rate_hz")))
    elif kind == "error_frames":
        emulator.set_error_frames(max(0.0, _number(cmd, "rate_hz")))
    elif kind == "hand":
        if not emulator.support.params.enabled:
            raise ControlError("hand: nobody holds the arm (emulator.support.enabled is false)")
        duration = _number(cmd, "duration_s", 1.0)
        if not duration > 0.0:
            raise ControlError(f"duration_s: must be > 0, got {duration!r}")
        emulator.move_by_hand(_joint(cmd, n), _number(cmd, "delta_rad"), duration)
    elif kind == "clear":
        clear_faults(emulator)
    else:
        raise ControlError(f"fault: unknown command {kind!r}")
    return {"ok": True, "applied": kind}


def clear_faults(emulator: PlantEmulator) -> None:
    """Clear every injected fault (a rebooted drive stays in its initial state)."""
    emulator.set_link_faults(LinkFaults())
    emulator.set_babble(0.0)
    emulator.set_error_frames(0.0)
    emulator.clear_frame_drops()
    for joint in range(len(emulator.drives)):
        emulator.set_stuck_encoder(joint, False)
        emulator.set_silent(joint, False)
        emulator.encoder_creep(joint, 0.0, 1.0, 0)
        if emulator.drives[joint].hw.fault is not DriveFault.NONE:
            emulator.set_drive_fault(joint, DriveFault.NONE)
