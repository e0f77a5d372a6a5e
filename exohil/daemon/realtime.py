"""Real-time settings for the loop: applied when the OS permits them, each refusal with its fix.

``daemon.realtime``: SCHED_FIFO priority, ``mlockall``, CPU affinity. A refused setting is a
WARNING naming what to change (the RLIMIT_RTPRIO / RLIMIT_MEMLOCK limits, systemd's
``LimitRTPRIO=`` / ``LimitMEMLOCK=``, or the capabilities CAP_SYS_NICE / CAP_IPC_LOCK; see
docs/daemon.md for a unit file); with ``require: true`` (the hardware templates) the daemon
refuses to run without every configured setting (:func:`require_granted`).
"""

import ctypes
import ctypes.util
import os
from dataclasses import dataclass

from exohil.daemon.params import RealtimeParams
from exohil.errors import ExohilError

_MCL_CURRENT, _MCL_FUTURE = 1, 2

_FIFO_FIX = (
    "raise the rtprio limit (`ulimit -r 99`; a line `@realtime - rtprio 99` in "
    "/etc/security/limits.d/; LimitRTPRIO=99 in a systemd unit) or grant CAP_SYS_NICE "
    "(AmbientCapabilities=CAP_SYS_NICE)"
)
_MLOCK_FIX = (
    "raise the memlock limit (`ulimit -l unlimited`; `@realtime - memlock unlimited` in "
    "/etc/security/limits.d/; LimitMEMLOCK=infinity in a systemd unit) or grant CAP_IPC_LOCK"
)
_AFFINITY_FIX = "name CPUs this machine has and the cgroup allows (`nproc`, `taskset -p $$`)"


class RealtimeRefusedError(ExohilError):
    """``daemon.realtime.require`` is set and a real-time setting was refused."""


@dataclass(frozen=True, slots=True)
class RealtimeOutcome:
    """What happened to one real-time setting.

    Attributes:
        setting: What was asked (``SCHED_FIFO priority 80``).
        granted: Whether the OS granted it.
        reason: Why not (the OS's error), empty when granted.
        fix: What to change so it is granted, empty when granted.
    """

    setting: str
    granted: bool
    reason: str = ""
    fix: str = ""

    def describe(self) -> str:
        """One line: ``setting: granted`` or ``setting: refused (reason): fix``."""
        if self.granted:
            return f"{self.setting}: granted"
        return f"{self.setting}: refused ({self.reason}): {self.fix}"


def apply_realtime(params: RealtimeParams) -> list[RealtimeOutcome]:
    """Apply what is configured (to the calling thread and process); one outcome per setting."""
    outcomes = []
    if params.cpu_affinity:
        what = f"cpu affinity {sorted(params.cpu_affinity)}"
        try:
            os.sched_setaffinity(0, set(params.cpu_affinity))
            outcomes.append(RealtimeOutcome(what, True))
        except OSError as exc:
            outcomes.append(RealtimeOutcome(what, False, str(exc.strerror), _AFFINITY_FIX))
    if params.sched_fifo_priority is not None:
        what = f"SCHED_FIFO priority {params.sched_fifo_priority}"
        try:
            os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(params.sched_fifo_priority))
            outcomes.append(RealtimeOutcome(what, True))
        except OSError as exc:
            outcomes.append(RealtimeOutcome(what, False, str(exc.strerror), _FIFO_FIX))
    if params.lock_memory:
        libc_name = ctypes.util.find_library("c")
        libc = ctypes.CDLL(libc_name, use_errno=True) if libc_name else None
        if libc is not None and libc.mlockall(_MCL_CURRENT | _MCL_FUTURE) == 0:
            outcomes.append(RealtimeOutcome("mlockall", True))
        else:
            errno = ctypes.get_errno()
            reason = os.strerror(errno) if errno else "no libc"
            outcomes.append(RealtimeOutcome("mlockall", False, reason, _MLOCK_FIX))
    return outcomes


def require_granted(params: RealtimeParams, outcomes: list[RealtimeOutcome]) -> None:
    """With ``require: true``, refuse to run when a setting was refused.

    Raises:
        RealtimeRefusedError: one line naming every refused setting and its fix.
    """
    refused = [o for o in outcomes if not o.granted]
    if params.require and refused:
        raise RealtimeRefusedError(
            "daemon.realtime.require is set and the OS refused "
            + "; ".join(o.describe() for o in refused)
            + " (or set daemon.realtime.require: false to run without real time)"
        )
