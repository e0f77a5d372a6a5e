"""``exohil ctl``: the operator's local control channel into a running daemon.

Requests (JSON objects on the daemon's Unix socket, mode 0600):
``{"cmd": "status"}`` (times in it run-relative: s since the daemon started),
``{"cmd": "arm"}``, ``{"cmd": "stop"}``, ``{"cmd": "estop"}``,
``{"cmd": "reset"}`` (``"acknowledge": true`` accepts it although a joint's feedback has not
been shown healthy after a feedback-class fault: logged at WARNING),
``{"cmd": "set", "key": "beta[0]", "value": 0.8}`` (a live gain change of the running
controller within the range its config section declares, applied at the next tick:
:mod:`exohil.controllers.live`), and
``{"cmd": "fault", ...}`` which forwards an emulator fault-injection command (see
``sim_bus.control``) to the in-process emulator.
"""

import dataclasses
import logging
import math
from concurrent.futures import TimeoutError as FutureTimeout

from exohil.app import Daemon
from exohil.controllers.live import SetGain
from exohil.daemon.requests import AcknowledgeReset, Request
from exohil.errors import ExohilError
from exohil.modes import Event

log = logging.getLogger(__name__)

_EVENTS = {"arm": Event.ARM, "stop": Event.STOP, "estop": Event.ESTOP, "reset": Event.RESET}


def status(daemon: Daemon) -> dict[str, object]:
    """Mode, latched faults, feedback (temperatures and thermal derating included), loop and
    bus statistics; times run-relative (s since the daemon started, as the run prints them and
    its folder records them)."""
    core = daemon.core
    changes = list(core.changes)
    origin = changes[0].t_s if changes else 0.0
    last = changes[-1] if changes else None
    t_s = (daemon.loop.clock() - origin) if changes else 0.0
    record = core.last
    scale = (1.0, 1.0) if record is None else record.decision.torque_scale
    thermal = core.safety.thermal
    return {
        "mode": core.mode.value,
        "t_s": t_s,
        "tick": daemon.loop.tick_index,
        "faults": [
            {
                "kind": f.kind.value,
                "joint": f.joint,
                "detail": f.detail,
                "t_s": f.t_s - origin,
                "tick": f.tick,
            }
            for f in list(core.faults)
        ],
        "last_transition": None
        if last is None
        else {
            "from": last.old.value,
            "to": last.new.value,
            "reason": last.reason,
            "t_s": last.t_s - origin,
            "tick": last.tick,
        },
        "joints": [
            {
                "joint": j + 1,
                "position_rad": f.position_rad,
                "velocity_rad_s": f.velocity_rad_s,
                "torque_nm": f.torque_nm,
                "fault_code": f.fault_code,
                # the drive's reported winding temperature (null: not reported), and the
                # fraction of torque_max_nm the thermal derating leaves
                "temperature_c": f.temperature_c,
                "torque_scale": scale[j],
                # never heard from: null (JSON has no infinity)
                "feedback_age_s": age if math.isfinite(age := core.feedback_age_s[j]) else None,
            }
            for j, f in enumerate(core.feedback)
        ],
        "thermal": {"warning_c": thermal.warning_c, "limit_c": thermal.limit_c},
        "loop": daemon.loop.stats.summary(),
        "bus": dataclasses.asdict(daemon.loop.transport.stats),
    }


def _gain_request(message: dict[str, object]) -> SetGain | str:
    """The :class:`SetGain` of a ``set`` request, or what is wrong with it."""
    key, value = message.get("key"), message.get("value")
    if not isinstance(key, str):
        return "set: 'key' must be a string (e.g. \"beta[0]\")"
    if isinstance(value, bool) or not isinstance(value, int | float) or not math.isfinite(value):
        return f"set {key}: 'value' must be a finite number, got {value!r}"
    return SetGain(key, float(value))


def _submit(daemon: Daemon, request: Request) -> dict[str, object]:
    """Queue ``request`` for the next tick and wait (2 s at most) for its answer."""
    future = daemon.loop.request(request)
    try:
        result = future.result(timeout=2.0)
    except FutureTimeout:
        return {"ok": False, "error": "the control loop did not answer within 2 s"}
    except ExohilError as exc:
        return {"ok": False, "error": str(exc)}
    return {"ok": True, "result": result}


def handle(daemon: Daemon, message: object) -> dict[str, object]:
    """Answer one control request."""
    if not isinstance(message, dict):
        return {"ok": False, "error": "a request is a JSON object with a 'cmd' key"}
    cmd = message.get("cmd")
    if cmd == "status":
        return {"ok": True, "status": status(daemon)}
    if cmd == "set":
        request = _gain_request(message)
        if isinstance(request, str):
            return {"ok": False, "error": request}
        return _submit(daemon, request)
    if cmd in _EVENTS:
        acknowledge = message.get("acknowledge", False)
        if not isinstance(acknowledge, bool) or (acknowledge and cmd != "reset"):
            return {"ok": False, "error": "acknowledge: true or false, and only with reset"}
        if acknowledge:  # a request of its own, in the same tick as the reset (recorded)
            daemon.loop.request(AcknowledgeReset())
        reply = _submit(daemon, _EVENTS[str(cmd)])
        result = reply.get("result")
        if acknowledge and isinstance(result, str) and result.startswith("reset (acknowledged)"):
            changes = daemon.core.changes
            log.warning("%s", changes[-1].reason if changes else result)
        return reply
    if cmd == "fault":
        runner = daemon.emulator_runner
        if runner is None:
            return {
                "ok": False,
                "error": "no in-process emulator: use `exohil fault` on `exohil emulate`",
            }
        return runner.inject_fault({k: v for k, v in message.items() if k != "cmd"})
    return {
        "ok": False,
        "error": f"cmd: unknown command {cmd!r} (status, arm, stop, estop, reset, set, fault)",
    }
