"""A Unix-domain socket (mode 0600, no network port) serving :func:`apply_command`.

One JSON object per line in, one JSON reply per line out. Runs in a daemon thread; every
command is applied under the bus runner's lock.
"""

import contextlib
import json
import logging
import os
import socket
import threading
from pathlib import Path

from sim_bus.bus_runner import BusRunner
from sim_bus.control import ControlError, apply_command

log = logging.getLogger(__name__)


class ControlServer:
    """Accepts fault-injection commands on ``path`` until :meth:`close`."""

    def __init__(self, path: Path, runner: BusRunner) -> None:
        self.path = path
        self.runner = runner
        path.parent.mkdir(parents=True, exist_ok=True)
        with contextlib.suppress(FileNotFoundError):
            path.unlink()
        self._sock = socket.socket(socket.AF_UNIX, socket.SOCK_STREAM)
        old_umask = os.umask(0o177)
        try:
            self._sock.bind(str(path))
        finally:
            os.umask(old_umask)
        os.chmod(path, 0o600)
        self._sock.listen(4)
        self._sock.settimeout(0.2)
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._serve, name="emulator-control", daemon=True)
        self._thread.start()

    def _serve(self) -> None:
        while not self._stop.is_set():
            try:
                conn, _ = self._sock.accept()
            except TimeoutError:
                continue
            except OSError:
                return
            with conn:
                self._handle(conn)

    def _handle(self, conn: socket.socket) -> None:
        conn.settimeout(2.0)
        with conn.makefile("rwb") as stream:
            for line in stream:
                try:
                    with self.runner.lock:
                        reply = apply_command(self.runner.emulator, json.loads(line))
                except (ControlError, json.JSONDecodeError, UnicodeDecodeError) as exc:
                    reply = {"ok": False, "error": str(exc)}
                log.info(
                    "control: %s -> %s",
                    line.strip()[:200],
                    reply.get("applied", reply.get("error")),
                )
                stream.write(json.dumps(reply).encode() + b"\n")
                stream.flush()

    def close(self) -> None:
        """Stop serving and remove the socket file; safe to call twice."""
        self._stop.set()
        self._sock.close()
        self._thread.join(timeout=2.0)
        with contextlib.suppress(FileNotFoundError):
            self.path.unlink()


def send_command(
    path: Path, command: dict[str, object], timeout_s: float = 5.0
) -> dict[str, object]:
    """Send one command to the control socket at ``path`` and return the reply."""
    with socket.socket(socket.AF_UNIX, socket.SOCK_STREAM) as sock:
        sock.settimeout(timeout_s)
        sock.connect(str(path))
        sock.sendall(json.dumps(command).encode() + b"\n")
        with sock.makefile("rb") as stream:
            reply: dict[str, object] = json.loads(stream.readline())
    return reply
