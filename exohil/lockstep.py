"""The daemon and its in-process emulator in lockstep, faster than real time, for a report.

``exohil paper`` runs the paper's scenario on the emulated bus this way (the daemon's torque
as it goes onto the bus, quantised feedback and all) next to the offline simulation: the
same loop, core, session, codec and emulator as ``exohil run`` with ``config/emulated.yaml``,
on a private virtual channel and a simulated clock (every wait returns at its deadline), so
the run is deterministic and takes no wall-clock time beyond the computation.

Part of the composition root (it builds the daemon through :func:`exohil.app.build_daemon`).
"""

import dataclasses
import itertools
import threading
import uuid
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

from exohil.app import build_daemon
from exohil.config import ExohilConfig
from exohil.daemon.core import FaultRecord
from exohil.daemon.loop import ControlLoop
from exohil.daemon.recorder import TraceRecorder
from exohil.errors import ConfigError
from exohil.sim import SimTrace

_ids = itertools.count()


class SimulatedClock:
    """Monotonic time that a wait advances to its deadline at once."""

    def __init__(self) -> None:
        self.now = 0.0

    def __call__(self) -> float:
        return self.now

    def wait(self, deadline: float, clock: Callable[[], float], stop: threading.Event) -> None:
        """Jump to ``deadline``."""
        self.now = max(self.now, deadline)


@dataclass(frozen=True, slots=True)
class LockstepRun:
    """What a lockstep run produced.

    Attributes:
        trace: The armed ticks (feedback as the daemon saw it, the supervisor's torque as it
            went onto the bus), time on the reference's clock (the approach included).
        faults: Faults the daemon latched (none in a healthy run).
    """

    trace: SimTrace
    faults: tuple[FaultRecord, ...]


def run_lockstep(cfg: ExohilConfig, config_dir: Path, duration_s: float) -> LockstepRun:
    """Run ``cfg``'s daemon with its in-process emulator for ``duration_s`` armed seconds.

    The bus becomes a private virtual channel, the control socket is off and the daemon arms
    itself; everything else is as configured.

    Raises:
        ConfigError: ``cfg`` has no in-process emulator, does not build, or never armed.
    """
    if not cfg.daemon.in_process_emulator:
        raise ConfigError("daemon.in_process_emulator", "a lockstep run needs the emulator")
    channel = f"lockstep-{uuid.uuid4().hex[:8]}-{next(_ids)}"
    cfg = dataclasses.replace(
        cfg,
        bus=dataclasses.replace(cfg.bus, interface="virtual", channel=channel),
        daemon=dataclasses.replace(cfg.daemon, control_socket=None, auto_arm=True),
    )
    clock = SimulatedClock()
    daemon = build_daemon(cfg, config_dir, duration_s, clock, clock.wait)
    recorder = TraceRecorder()

    def on_tick(loop: ControlLoop) -> None:
        recorder.record(loop.core)

    daemon.loop.on_tick = on_tick
    try:
        daemon.start_drives()
        daemon.loop.run()
    finally:
        daemon.close()
    core = daemon.core
    trace = recorder.trace(core.dt_s)
    if trace is None:
        raise ConfigError("daemon", "the lockstep run never armed")
    return LockstepRun(trace, tuple(core.faults))
