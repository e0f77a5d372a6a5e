"""Viewers: ``--rerun spawn`` starts one that receives the run; a closed reader or browser is a
log line, not a traceback."""

import contextlib
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
from telemetry_support import read_rrd

from exohil.cli import main
from exohil.telemetry import viewer
from exohil.telemetry.sinks import TelemetryError
from exohil.telemetry.viewer import free_port, rerun_executable


def _fake_viewer(tmp_path: Path, saved: Path, pid: Path) -> Path:
    """A stand-in for the native viewer on a machine without a display: the real ``rerun``
    with the arguments exohil passes, saving what it receives to ``saved`` instead of
    drawing it (``--save``)."""
    script = tmp_path / "rerun"
    # Python, not sh: a shell started in the background ignores SIGINT for good, and the
    # test ends the viewer with SIGINT (which makes it finish the file)
    script.write_text(
        f"#!{sys.executable}\n"
        "import os, signal, sys\n"
        f"open({str(pid)!r}, 'w').write(str(os.getpid()))\n"
        "signal.signal(signal.SIGINT, signal.SIG_DFL)\n"
        f"exe = {str(rerun_executable())!r}\n"
        f"os.execv(exe, [exe, *sys.argv[1:], '--save', {str(saved)!r}])\n",
        encoding="utf-8",
    )
    script.chmod(0o755)
    return script


@pytest.mark.slow
# what `rerun --save` streams has no footer (the viewer was interrupted): read by a scan
@pytest.mark.filterwarnings("ignore:RRD file has no footer")
def test_spawn_starts_a_viewer_on_loopback_that_receives_the_run(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    """``exohil sim --rerun spawn=PORT``: a viewer process is started, listens on
    127.0.0.1:PORT, and every tick of the run arrives in it (read back from what it saved)."""
    saved, pid_file = tmp_path / "received.rrd", tmp_path / "viewer.pid"
    fake = _fake_viewer(tmp_path, saved, pid_file)
    monkeypatch.setattr(viewer, "rerun_executable", lambda: fake)
    port = free_port()
    code = main(["sim", "--duration", "0.5", "--rerun", f"spawn={port}"])
    printed = capsys.readouterr().out
    assert code == 0
    assert f"streaming to a spawned native viewer on 127.0.0.1:{port} (viewer pid" in printed
    pid = int(pid_file.read_text().strip())  # the script exec'd rerun: the viewer's pid
    try:
        listening = subprocess.run(
            ["ss", "-ltnH", f"sport = :{port}"], capture_output=True, text=True, check=False
        ).stdout
        if listening:  # ss is there: the viewer listens on loopback only
            local = {line.split()[3] for line in listening.splitlines()}
            assert local == {f"127.0.0.1:{port}"}, listening
    finally:
        os.kill(pid, signal.SIGINT)  # the viewer outlives the run by design: end ours
        deadline = time.monotonic() + 10
        while time.monotonic() < deadline and _alive(pid):
            time.sleep(0.1)
        if _alive(pid):  # never hang the suite on a viewer that did not stop
            os.kill(pid, signal.SIGKILL)
        with contextlib.suppress(ChildProcessError):
            os.waitpid(pid, 0)
    rrd = read_rrd(saved)
    assert len(rrd.entities["joint1/position/q"]) == 500
    assert rrd.blueprints == 1


def _alive(pid: int) -> bool:
    with contextlib.suppress(ChildProcessError):
        if os.waitpid(pid, os.WNOHANG)[0]:
            return False
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    return True


def test_a_viewer_that_cannot_start_is_an_error_naming_why(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """A viewer that exits at once (no display, say) fails the sink with its own last line,
    instead of "streaming to a spawned viewer" that is not there."""
    script = tmp_path / "rerun"
    script.write_text("#!/bin/sh\necho 'neither WAYLAND_DISPLAY nor DISPLAY is set' >&2\nexit 1\n")
    script.chmod(0o755)
    monkeypatch.setattr(viewer, "rerun_executable", lambda: script)
    with pytest.raises(TelemetryError, match="exited: neither WAYLAND_DISPLAY nor DISPLAY"):
        viewer.spawn_viewer(free_port(), timeout_s=5.0)


def test_a_closed_stdout_is_a_log_line_not_a_traceback(tmp_path: Path) -> None:
    """``exohil check F | head``: the reader leaves; exohil says so once on stderr and exits
    as it would have."""
    config = Path(__file__).resolve().parents[3] / "config" / "emulated.yaml"
    with subprocess.Popen(
        [sys.executable, "-m", "exohil", "check", str(config)],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
    ) as child:
        assert child.stdout is not None and child.stderr is not None
        child.stdout.close()  # the reader is gone before the first line
        err = child.stderr.read().decode()
        code = child.wait(30)
    assert "Traceback" not in err and "BrokenPipeError" not in err, err
    assert "stdout was closed by its reader (broken pipe)" in err
    assert code == 0


def test_a_browser_that_disconnects_is_a_log_line(caplog: pytest.LogCaptureFixture) -> None:
    """The web viewer's proxy: a request whose client vanished mid-answer is logged at INFO
    (no traceback from the HTTP server on the daemon's console)."""
    import http.server
    import socket
    import threading

    class Upstream(http.server.BaseHTTPRequestHandler):
        def do_GET(self) -> None:
            body = b"x" * 4_000_000
            self.send_response(200)
            self.send_header("Content-Length", str(len(body)))
            self.end_headers()
            self.wfile.write(body)

        def log_message(self, format: str, *args: object) -> None:
            pass

    upstream = http.server.ThreadingHTTPServer(("127.0.0.1", 0), Upstream)
    threading.Thread(target=upstream.serve_forever, daemon=True).start()
    proxy = viewer._CspProxy(free_port(), upstream.server_address[1], "default-src 'self'")
    threading.Thread(target=proxy.serve_forever, daemon=True).start()
    caplog.set_level("INFO", logger="exohil.telemetry.viewer")
    try:
        with socket.create_connection(proxy.server_address) as client:
            client.setsockopt(socket.SOL_SOCKET, socket.SO_LINGER, b"\1\0\0\0\0\0\0\0")
            client.sendall(b"GET /big HTTP/1.1\r\nHost: x\r\n\r\n")
            client.recv(1)
        deadline = time.monotonic() + 10
        while time.monotonic() < deadline and "disconnected" not in caplog.text:
            time.sleep(0.05)
    finally:
        proxy.shutdown()
        proxy.server_close()
        upstream.shutdown()
        upstream.server_close()
    assert "the browser disconnected during /big" in caplog.text
