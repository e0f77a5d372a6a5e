"""``exohil emulate``: the emulator as its own process on a CAN bus, in real time.

Opens the configured bus (filtered to the drives' command ids), runs the emulated drives on
the wall clock until SIGINT/SIGTERM (or ``duration_s``), serves fault injection on a control
socket if asked, and prints a one-line status on start and a summary on exit.
"""

import logging
import signal
import threading
import time
from collections.abc import Callable
from pathlib import Path
from types import FrameType

from drives.codec import DriveCodec
from exohil.config import ExohilConfig
from exohil.transport import open_bus
from sim_bus.bus_runner import BusRunner
from sim_bus.control import status
from sim_bus.control_server import ControlServer
from sim_bus.emulator import PlantEmulator

log = logging.getLogger(__name__)


def run_emulator(
    cfg: ExohilConfig,
    codec: DriveCodec,
    emulator: PlantEmulator,
    listen_ids: frozenset[int],
    out: Callable[[str], None],
    control_socket: Path | None = None,
    duration_s: float | None = None,
) -> int:
    """Run ``emulator`` (drives speaking ``codec``, the bus filtered to ``listen_ids``) until a
    signal (or ``duration_s``); return the number of late physics periods."""
    bus = open_bus(cfg.bus, listen_ids)
    runner = BusRunner(emulator, bus)
    server = ControlServer(control_socket, runner) if control_socket is not None else None
    stop = threading.Event()

    def on_signal(signum: int, frame: FrameType | None) -> None:
        stop.set()

    previous = {s: signal.signal(s, on_signal) for s in (signal.SIGINT, signal.SIGTERM)}
    if duration_s is not None:
        timer = threading.Timer(duration_s, stop.set)
        timer.daemon = True
        timer.start()
    watchdog = cfg.emulator.drive.command_timeout_s
    out(
        f"exohil emulate: {codec.protocol} drives {list(codec.drive_ids)} on "
        f"{cfg.bus.interface}:{cfg.bus.channel}, physics {cfg.emulator.physics_rate_hz:g} Hz, "
        f"drive watchdog {'off' if watchdog is None else f'{watchdog * 1000:g} ms'}, "
        f"control socket {control_socket or 'none'}; SIGINT/SIGTERM stops"
    )
    started = time.monotonic()
    try:
        late = runner.run_realtime(stop)
    finally:
        for s, handler in previous.items():
            signal.signal(s, handler)
        if server is not None:
            server.close()
        bus.shutdown()
    frames = status(emulator)["frames"]
    out(
        f"exohil emulate: stopped after {time.monotonic() - started:.1f} s "
        f"(emulated {emulator.now_s:.1f} s, {late} late periods); frames {frames}"
    )
    return late
