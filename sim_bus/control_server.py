"""The emulator's fault-injection socket: :func:`apply_command` behind a JSON-line server."""

from pathlib import Path

from exohil.jsonline import JsonLineServer, request
from sim_bus.bus_runner import BusRunner
from sim_bus.control import ControlError, apply_command


class ControlServer(JsonLineServer):
    """Applies fault-injection commands under the bus runner's lock (mode 0600 socket)."""

    def __init__(self, path: Path, runner: BusRunner) -> None:
        def handle(command: object) -> dict[str, object]:
            try:
                with runner.lock:
                    return apply_command(runner.emulator, command)
            except ControlError as exc:
                return {"ok": False, "error": str(exc)}

        super().__init__(path, handle, "emulator-control")
        self.runner = runner


def send_command(
    path: Path, command: dict[str, object], timeout_s: float = 5.0
) -> dict[str, object]:
    """Send one fault-injection command to a running emulator and return its reply."""
    return request(path, command, timeout_s)
