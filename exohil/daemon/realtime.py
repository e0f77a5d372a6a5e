"""Optional real-time settings for the loop, applied when the OS permits them."""

import ctypes
import ctypes.util
import os

from exohil.daemon.params import RealtimeParams

_MCL_CURRENT, _MCL_FUTURE = 1, 2


def apply_realtime(params: RealtimeParams) -> list[str]:
    """Apply what is configured; return one line per setting saying granted or refused."""
    report = []
    if params.cpu_affinity:
        try:
            os.sched_setaffinity(0, set(params.cpu_affinity))
            report.append(f"cpu affinity {sorted(params.cpu_affinity)}: granted")
        except OSError as exc:
            report.append(f"cpu affinity {sorted(params.cpu_affinity)}: refused ({exc.strerror})")
    if params.sched_fifo_priority is not None:
        try:
            os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(params.sched_fifo_priority))
            report.append(f"SCHED_FIFO priority {params.sched_fifo_priority}: granted")
        except OSError as exc:
            report.append(
                f"SCHED_FIFO priority {params.sched_fifo_priority}: refused ({exc.strerror})"
            )
    if params.lock_memory:
        libc_name = ctypes.util.find_library("c")
        libc = ctypes.CDLL(libc_name, use_errno=True) if libc_name else None
        if libc is not None and libc.mlockall(_MCL_CURRENT | _MCL_FUTURE) == 0:
            report.append("mlockall: granted")
        else:
            errno = ctypes.get_errno()
            report.append(f"mlockall: refused ({os.strerror(errno) if errno else 'no libc'})")
    return report
