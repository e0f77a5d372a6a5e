"""A local JSON-lines request/reply server on a Unix-domain socket (mode 0600, no network).

One JSON object per line in, one JSON reply per line out, handled in a daemon thread. Used by
``exohil run`` (``exohil ctl``) and ``exohil emulate`` (``exohil fault``).
"""

import contextlib
import json
import logging
import os
import socket
import threading
import time
from collections.abc import Callable
from pathlib import Path

log = logging.getLogger(__name__)

Handler = Callable[[object], dict[str, object]]


class JsonLineServer:
    """Serves ``handler`` on ``path`` until :meth:`close`.

    ``handler`` gets the decoded request and returns the reply; a ``ValueError`` it raises
    (or undecodable JSON) becomes ``{"ok": false, "error": ...}``.
    """

    def __init__(self, path: Path, handler: Handler, name: str) -> None:
        self.path = path
        self.handler = handler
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
        self._sock.listen(16)
        self._sock.settimeout(0.2)
        self._stop = threading.Event()
        self._closed = False
        self._thread = threading.Thread(target=self._serve, name=name, daemon=True)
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
        conn.settimeout(5.0)
        try:
            with conn.makefile("rwb") as stream:
                for line in stream:
                    try:
                        reply = self.handler(json.loads(line))
                    except (ValueError, UnicodeDecodeError) as exc:
                        reply = {"ok": False, "error": str(exc)}
                    except Exception as exc:  # a handler bug must not kill the server thread
                        log.exception("%s: request failed", self._thread.name)
                        reply = {"ok": False, "error": f"internal error: {type(exc).__name__}"}
                    text = line.decode(errors="replace").strip()[:200]
                    log.info("%s: %s -> %s", self._thread.name, text, reply.get("error", "ok"))
                    stream.write(json.dumps(reply).encode() + b"\n")
                    stream.flush()
        except OSError as exc:
            log.warning("%s: connection failed: %s", self._thread.name, exc)

    def close(self) -> None:
        """Stop serving and remove the socket file; safe to call twice."""
        if self._closed:
            return
        self._closed = True
        self._stop.set()
        self._sock.close()
        self._thread.join(timeout=2.0)
        with contextlib.suppress(FileNotFoundError):
            self.path.unlink()


def request(path: Path, message: dict[str, object], timeout_s: float = 5.0) -> dict[str, object]:
    """Send one request to the server at ``path`` and return its reply.

    Raises:
        OSError: the socket is missing or does not answer.
    """
    deadline = time.monotonic() + timeout_s
    with socket.socket(socket.AF_UNIX, socket.SOCK_STREAM) as sock:
        sock.settimeout(timeout_s)
        while True:
            try:
                sock.connect(str(path))
                break
            except BlockingIOError:  # the server's backlog is full: wait for it
                if time.monotonic() >= deadline:
                    raise
                time.sleep(0.01)
        sock.sendall(json.dumps(message).encode() + b"\n")
        with sock.makefile("rb") as stream:
            reply: dict[str, object] = json.loads(stream.readline())
    return reply
