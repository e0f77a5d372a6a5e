"""The ``rerun`` executable as a child process: a gRPC server and web viewer on 127.0.0.1.

The Python SDK's own web-viewer server binds every interface; the ``rerun`` CLI takes
``--bind``, so exohil serves through it: ``rerun --serve-web --bind 127.0.0.1`` hosts the gRPC
server (that the recording streams into) and the web viewer, both reachable from this machine
only. The child inherits an environment with Rerun's analytics off
(:mod:`exohil.telemetry.analytics`) and is ended by :meth:`ServedViewer.close`.
"""

import importlib.util
import logging
import shutil
import socket
import subprocess
import time
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

from exohil.telemetry.analytics import analytics_environment
from exohil.telemetry.sinks import LOOPBACK, TelemetryError, grpc_url, web_viewer_url

log = logging.getLogger(__name__)


def rerun_executable() -> Path:
    """The ``rerun`` binary shipped with rerun-sdk (the ``rerun_cli`` package), else on PATH.

    Raises:
        TelemetryError: no ``rerun`` executable was found.
    """
    spec = importlib.util.find_spec("rerun_cli")
    if spec is not None and spec.origin is not None:
        bundled = Path(spec.origin).parent / "rerun"
        if bundled.is_file():
            return bundled
    found = shutil.which("rerun")
    if found is None:
        raise TelemetryError("no rerun executable: install rerun-sdk (exohil[dashboard])")
    return Path(found)


def wait_for_port(port: int, timeout_s: float, host: str = LOOPBACK) -> bool:
    """Wait until something accepts TCP connections on ``host:port``; False on timeout."""
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as probe:
            probe.settimeout(0.2)
            if probe.connect_ex((host, port)) == 0:
                return True
        time.sleep(0.05)
    return False


@dataclass
class ServedViewer:
    """A running ``rerun --serve-web`` child bound to 127.0.0.1.

    Attributes:
        process: The child process.
        grpc_port: Port of its gRPC server.
        web_port: Port of its web viewer.
    """

    process: "subprocess.Popen[bytes]"
    grpc_port: int
    web_port: int

    @property
    def grpc_url(self) -> str:
        """URL a recording stream (or another viewer) connects to."""
        return grpc_url(self.grpc_port)

    @property
    def web_url(self) -> str:
        """Address of the web viewer, connected to the gRPC server."""
        return web_viewer_url(self.grpc_port, self.web_port)

    def close(self, timeout_s: float = 5.0) -> None:
        """End the child (SIGTERM, then SIGKILL after ``timeout_s``); safe to call twice."""
        if self.process.poll() is not None:
            return
        self.process.terminate()
        try:
            self.process.wait(timeout_s)
        except subprocess.TimeoutExpired:
            log.warning("rerun server %d did not stop on SIGTERM: killing it", self.process.pid)
            self.process.kill()
            self.process.wait(timeout_s)


def serve_web(
    grpc_port: int,
    web_port: int,
    recordings: Sequence[Path] = (),
    log_path: Path | None = None,
    timeout_s: float = 20.0,
) -> ServedViewer:
    """Start ``rerun --serve-web`` on 127.0.0.1 and wait until both ports accept connections.

    Args:
        grpc_port: Port of the gRPC server.
        web_port: Port of the web viewer (HTTP).
        recordings: ``.rrd`` files the server serves (empty: it relays what SDKs send it).
        log_path: Where the child's output goes (None: discarded).
        timeout_s: How long to wait for the ports.

    Raises:
        TelemetryError: the executable is missing, or the server did not come up in time.
    """
    command = [
        str(rerun_executable()),
        "--serve-web",
        "--bind",
        LOOPBACK,
        "--port",
        str(grpc_port),
        "--web-viewer-port",
        str(web_port),
        *(str(p) for p in recordings),
    ]
    output = log_path.open("wb") if log_path is not None else subprocess.DEVNULL
    try:
        process = subprocess.Popen(
            command,
            stdin=subprocess.DEVNULL,
            stdout=output,
            stderr=subprocess.STDOUT,
            env=analytics_environment(),
        )
    finally:
        if log_path is not None and not isinstance(output, int):
            output.close()
    served = ServedViewer(process, grpc_port, web_port)
    up = wait_for_port(grpc_port, timeout_s) and wait_for_port(web_port, timeout_s)
    if not up or process.poll() is not None:
        served.close()
        raise TelemetryError(
            f"rerun --serve-web did not listen on {LOOPBACK}:{grpc_port} and :{web_port} within "
            f"{timeout_s:g} s (ports in use?)"
        )
    log.info("rerun server %d: gRPC %s, web viewer %s", process.pid, served.grpc_url, web_port)
    return served
