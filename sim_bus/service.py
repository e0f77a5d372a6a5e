"""``exohil emulate``: the emulator as its own process on a CAN bus, in real time.

Runs the emulated drives on the wall clock until SIGINT/SIGTERM (or ``duration_s``) and prints
a one-line status on start and a summary on exit. Its collaborators — the emulator on its open
bus (filtered to the drives' command ids) and the fault-injection socket, if asked for — are
built by the composition root (``exohil.app.build_emulator_process``) and handed in.
"""

import signal
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from types import FrameType

from drives.codec import DriveCodec
from sim_bus.bus_runner import BusRunner
from sim_bus.config import EmulatorParams
from sim_bus.control import status


@dataclass(frozen=True, slots=True)
class EmulatorProcess:
    """What ``exohil emulate`` runs, wired by the composition root.

    Attributes:
        runner: The emulator on its open bus.
        codec: The drives' codec (protocol and ids, for the status line).
        params: The emulator's validated config section.
        bus_name: ``interface:channel`` of the bus, for the status line.
        control_socket: The fault-injection socket being served (None: none).
        close: Closes the fault-injection socket, then the bus; called once at the end.
    """

    runner: BusRunner
    codec: DriveCodec
    params: EmulatorParams
    bus_name: str
    control_socket: Path | None
    close: Callable[[], None]


def run_emulator(
    process: EmulatorProcess, out: Callable[[str], None], duration_s: float | None = None
) -> int:
    """Run until a signal (or ``duration_s``), then close; return the late physics periods."""
    runner, codec = process.runner, process.codec
    stop = threading.Event()

    def on_signal(signum: int, frame: FrameType | None) -> None:
        stop.set()

    previous = {s: signal.signal(s, on_signal) for s in (signal.SIGINT, signal.SIGTERM)}
    if duration_s is not None:
        timer = threading.Timer(duration_s, stop.set)
        timer.daemon = True
        timer.start()
    watchdog = process.params.drive.command_timeout_s
    out(
        f"exohil emulate: {codec.protocol} drives {list(codec.drive_ids)} on "
        f"{process.bus_name}, physics {process.params.physics_rate_hz:g} Hz, "
        f"drive watchdog {'off' if watchdog is None else f'{watchdog * 1000:g} ms'}, "
        f"control socket {process.control_socket or 'none'}; SIGINT/SIGTERM stops"
    )
    started = time.monotonic()
    try:
        late = runner.run_realtime(stop)
    finally:
        for s, handler in previous.items():
            signal.signal(s, handler)
        process.close()
    frames = status(runner.emulator)["frames"]
    out(
        f"exohil emulate: stopped after {time.monotonic() - started:.1f} s "
        f"(emulated {runner.emulator.now_s:.1f} s, {late} late periods); frames {frames}"
    )
    return late
