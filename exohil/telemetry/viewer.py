"""The ``rerun`` executable as a child process: a gRPC server and web viewer on 127.0.0.1.

The Python SDK's own web-viewer server binds every interface; the ``rerun`` CLI takes
``--bind``, so exohil serves through it: ``rerun --serve-web --bind 127.0.0.1`` hosts the gRPC
server (that the recording streams into) and the web viewer, both reachable from this machine
only. The child inherits an environment with Rerun's analytics off
(:mod:`exohil.telemetry.analytics`) and is ended by :meth:`ServedViewer.close`.

The web viewer runs in the operator's browser, where that environment means nothing: Rerun
0.41's page posts usage analytics to ``tel.rerun.io`` and asks ``api.github.com`` and
``app.rerun.io`` for releases and examples whatever its URL says (seen in Chromium's request
log). So the page is not served directly: :class:`_CspProxy` relays it from the child on
127.0.0.1 and adds a Content-Security-Policy that lets the page connect to this machine only;
the browser then never makes those requests.
"""

import http.client
import http.server
import importlib.util
import logging
import os
import shutil
import signal
import socket
import subprocess
import sys
import tempfile
import threading
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path

from exohil.telemetry.analytics import analytics_environment
from exohil.telemetry.params import DEFAULT_SERVER_MEMORY_LIMIT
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


def free_port() -> int:
    """A TCP port on 127.0.0.1 nothing listens on (now)."""
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as probe:
        probe.bind((LOOPBACK, 0))
        port: int = probe.getsockname()[1]
        return port


def content_security_policy(grpc_port: int) -> str:
    """The policy the web viewer is served with: this machine only."""
    here = f"http://{LOOPBACK}:{grpc_port} http://localhost:{grpc_port}"
    return (
        "default-src 'self'; "
        "script-src 'self' 'unsafe-inline' 'wasm-unsafe-eval'; "
        "style-src 'self' 'unsafe-inline'; font-src 'self' data:; img-src 'self' data: blob:; "
        f"connect-src 'self' {here} data: blob:; worker-src 'self' blob:"
    )


class _CspProxy(http.server.ThreadingHTTPServer):
    """Relays GET requests on 127.0.0.1 to the child's web server, adding the policy."""

    daemon_threads = True

    def __init__(self, port: int, upstream: int, policy: str) -> None:
        self.upstream = upstream
        self.policy = policy
        super().__init__((LOOPBACK, port), _CspHandler)

    def handle_error(self, request: object, client_address: object) -> None:
        """A failed request is one log line, not a traceback on the daemon's console (a
        closed browser tab is routine)."""
        error = sys.exc_info()[1]
        log.info("web viewer proxy: request from %s failed: %r", client_address, error)


class _CspHandler(http.server.BaseHTTPRequestHandler):
    server: _CspProxy

    def do_GET(self) -> None:
        connection = http.client.HTTPConnection(LOOPBACK, self.server.upstream, timeout=30)
        try:
            connection.request("GET", self.path)
            reply = connection.getresponse()
            body = reply.read()
        except OSError as exc:
            self.send_error(502, f"rerun web viewer: {exc}")
            return
        finally:
            connection.close()
        self.send_response(reply.status)
        for name, value in reply.getheaders():
            if name.lower() not in ("content-length", "connection", "transfer-encoding"):
                self.send_header(name, value)
        try:
            self.send_header("Content-Security-Policy", self.server.policy)
            self.send_header("Content-Length", str(len(body)))
            self.end_headers()
            self.wfile.write(body)
        except (BrokenPipeError, ConnectionResetError) as exc:
            log.info("web viewer proxy: the browser disconnected during %s (%s)", self.path, exc)

    def log_message(self, format: str, *args: object) -> None:
        log.debug("web viewer proxy: " + format, *args)


@dataclass
class ServedViewer:
    """A running ``rerun --serve-web`` child bound to 127.0.0.1, its page behind the proxy.

    Attributes:
        process: The child process.
        grpc_port: Port of its gRPC server.
        web_port: Port the web viewer is served on (the proxy).
        proxy: The policy-adding proxy in front of the child's web server.
    """

    process: "subprocess.Popen[bytes]"
    grpc_port: int
    web_port: int
    proxy: _CspProxy | None = None

    @property
    def grpc_url(self) -> str:
        """URL a recording stream (or another viewer) connects to."""
        return grpc_url(self.grpc_port)

    @property
    def web_url(self) -> str:
        """Address of the web viewer, connected to the gRPC server."""
        return web_viewer_url(self.grpc_port, self.web_port)

    def close(self, timeout_s: float = 5.0) -> None:
        """Stop the proxy, end the child (SIGTERM, then SIGKILL after ``timeout_s``); safe to
        call twice."""
        if self.proxy is not None:
            self.proxy.shutdown()
            self.proxy.server_close()
            self.proxy = None
        if self.process.poll() is not None:
            return
        self.process.terminate()
        try:
            self.process.wait(timeout_s)
        except subprocess.TimeoutExpired:
            log.warning("rerun server %d did not stop on SIGTERM: killing it", self.process.pid)
            self.process.kill()
            self.process.wait(timeout_s)


def wait_for_sigint(serving: Callable[[], bool], poll_s: float = 0.2) -> None:
    """Wait on the main thread until SIGINT (Ctrl-C) arrives or ``serving()`` turns false.

    The handler only appends to a list: a handler that sets a ``threading.Event`` can
    deadlock the thread it interrupts, when the signal lands while that thread holds the
    event's lock inside ``Event.wait`` (the handler then waits for a lock its own thread
    holds: seen as a process hung in a futex wait after ``exohil run --rerun serve`` wrote its
    summary; reproduced with a 0.5 ms wait loop, py-spy showing ``Event.set`` blocked in
    ``Condition.__enter__`` under ``Condition._acquire_restore``).
    """
    received: list[int] = []
    previous = signal.signal(signal.SIGINT, lambda signum, frame: received.append(signum))
    try:
        while not received and serving():
            time.sleep(poll_s)
    finally:
        signal.signal(signal.SIGINT, previous)


def serve_web(
    grpc_port: int,
    web_port: int,
    recordings: Sequence[Path] = (),
    log_path: Path | None = None,
    timeout_s: float = 20.0,
    server_memory_limit: str = DEFAULT_SERVER_MEMORY_LIMIT,
) -> ServedViewer:
    """Start ``rerun --serve-web`` on 127.0.0.1 and wait until both ports accept connections.

    Args:
        grpc_port: Port of the gRPC server.
        web_port: Port of the web viewer (HTTP).
        recordings: ``.rrd`` files the server serves (empty: it relays what SDKs send it).
        log_path: Where the child's output goes (None: discarded).
        timeout_s: How long to wait for the ports.
        server_memory_limit: How much the gRPC server keeps for viewers that connect later
            (``--server-memory-limit``: ``"256MiB"``, ``"2GB"``, ``"5%"``); past it the oldest
            data is dropped.

    Raises:
        TelemetryError: the executable is missing, or the server did not come up in time.
    """
    inner_port = free_port()
    command = [
        str(rerun_executable()),
        "--serve-web",
        "--bind",
        LOOPBACK,
        "--port",
        str(grpc_port),
        "--web-viewer-port",
        str(inner_port),
        "--server-memory-limit",
        server_memory_limit,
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
    up = wait_for_port(grpc_port, timeout_s) and wait_for_port(inner_port, timeout_s)
    if not up or process.poll() is not None:
        served.close()
        raise TelemetryError(
            f"rerun --serve-web did not listen on {LOOPBACK}:{grpc_port} and :{inner_port} "
            f"within {timeout_s:g} s (ports in use?)"
        )
    try:
        served.proxy = _CspProxy(web_port, inner_port, content_security_policy(grpc_port))
    except OSError as exc:
        served.close()
        raise TelemetryError(
            f"cannot serve the web viewer on {LOOPBACK}:{web_port}: {exc}"
        ) from exc
    threading.Thread(target=served.proxy.serve_forever, name="rerun-web-proxy", daemon=True).start()
    log.info("rerun server %d: gRPC %s, web viewer %s", process.pid, served.grpc_url, web_port)
    return served


@dataclass(frozen=True)
class SpawnedViewer:
    """A native viewer exohil started (``--rerun spawn``); it outlives the run by design.

    Attributes:
        pid: The viewer's process id (its own session: Ctrl-C in the daemon's terminal does
            not close it, and exohil keeps no handle that would wait for it).
        grpc_port: Port its gRPC server listens on (127.0.0.1).
    """

    pid: int
    grpc_port: int

    @property
    def grpc_url(self) -> str:
        """URL the recording streams to."""
        return grpc_url(self.grpc_port)


def spawn_viewer(grpc_port: int, timeout_s: float = 15.0) -> SpawnedViewer:
    """Start the native viewer (``rerun --port PORT --bind 127.0.0.1``) and wait until it
    listens.

    Rerun's own ``rr.spawn`` ignores the call unless the recording stream is the global one,
    binds every interface and only warns when the viewer never comes up; this starts the
    same executable bound to 127.0.0.1, in the analytics-off environment, and fails loudly.

    Raises:
        TelemetryError: no executable, or the viewer exited or did not listen in time (its
            last output line says why, e.g. no display).
    """
    executable = str(rerun_executable())
    argv = [
        executable,
        "--port",
        str(grpc_port),
        "--bind",
        LOOPBACK,
        "--memory-limit",
        "75%",
        "--expect-data-soon",
        "--hide-welcome-screen",
    ]
    with tempfile.TemporaryFile() as output:
        devnull = os.open(os.devnull, os.O_RDONLY)
        try:
            pid = os.posix_spawn(
                executable,
                argv,
                analytics_environment(),
                file_actions=[
                    (os.POSIX_SPAWN_DUP2, devnull, 0),
                    (os.POSIX_SPAWN_DUP2, output.fileno(), 1),
                    (os.POSIX_SPAWN_DUP2, output.fileno(), 2),
                ],
                setsid=True,
            )
        except OSError as exc:
            raise TelemetryError(f"cannot start the Rerun viewer {executable}: {exc}") from exc
        finally:
            os.close(devnull)
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            done, status = os.waitpid(pid, os.WNOHANG)
            if done:
                output.seek(0)
                lines = output.read().decode(errors="replace").strip().splitlines()
                why = lines[-1] if lines else f"exit status {os.waitstatus_to_exitcode(status)}"
                raise TelemetryError(f"the spawned Rerun viewer exited: {why}")
            if wait_for_port(grpc_port, 0.2):
                log.info("rerun viewer %d listening on %s", pid, grpc_url(grpc_port))
                return SpawnedViewer(pid, grpc_port)
    os.kill(pid, signal.SIGTERM)
    raise TelemetryError(
        f"the spawned Rerun viewer did not listen on {LOOPBACK}:{grpc_port} within "
        f"{timeout_s:g} s (port in use?)"
    )


def optimize_rrd(path: Path, timeout_s: float = 120.0) -> bool:
    """Compact a finished ``.rrd`` in place (``rerun rrd optimize``): the many small chunks a
    live recording is made of become few large ones, so a viewer opens it in a fraction of
    the time. Best effort: on failure the file is left as it was (logged), False returned."""
    compact = path.with_name(f".{path.name}.optimized")
    try:
        result = subprocess.run(
            [str(rerun_executable()), "rrd", "optimize", str(path), "-o", str(compact)],
            stdin=subprocess.DEVNULL,
            capture_output=True,
            timeout=timeout_s,
            env=analytics_environment(),
            check=False,
        )
    except (OSError, subprocess.TimeoutExpired, TelemetryError) as exc:
        log.warning("rerun rrd optimize %s failed: %s", path, exc)
        compact.unlink(missing_ok=True)
        return False
    if result.returncode != 0 or not compact.is_file():
        log.warning(
            "rerun rrd optimize %s failed (%d): %s",
            path,
            result.returncode,
            result.stderr.decode(errors="replace").strip()[-500:],
        )
        compact.unlink(missing_ok=True)
        return False
    compact.replace(path)
    return True
