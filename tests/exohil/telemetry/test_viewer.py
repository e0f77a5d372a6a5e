"""Viewers: ``--rerun spawn`` starts one that receives the run; the served viewer's server is
bounded and ends when told to; waiting for Ctrl-C; a closed reader or browser is a log line, not
a traceback."""

import contextlib
import json
import os
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest
from telemetry_support import read_rrd

from exohil.cli import main
from exohil.errors import ConfigError
from exohil.telemetry import viewer
from exohil.telemetry.params import TelemetryParams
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


#: Serves a web viewer from a process whose signals are set as the telemetry process's, and
#: reports how the server was started and how it ended.
_SERVE_AS_TELEMETRY = """
import json, time
from pathlib import Path
from exohil.telemetry.process import ignore_stop_signals
from exohil.telemetry.viewer import free_port, serve_web
ignore_stop_signals()
served = serve_web(free_port(), free_port(), server_memory_limit="64MiB")
pid = served.process.pid
argv = Path(f"/proc/{pid}/cmdline").read_bytes().split(b"\\0")
status = Path(f"/proc/{pid}/status").read_text().splitlines()
ignored = int(next(x for x in status if x.startswith("SigIgn:")).split()[1], 16)
started = time.monotonic()
served.close(timeout_s=5.0)
print(json.dumps({
    "limit": argv[argv.index(b"--server-memory-limit") + 1].decode(),
    "sigint_ignored": bool(ignored >> 1 & 1),
    "sigterm_ignored": bool(ignored >> 14 & 1),
    "close_s": time.monotonic() - started,
    "returncode": served.process.returncode,
}))
"""


@pytest.mark.slow
def test_the_served_viewer_is_bounded_and_ends_on_sigterm_from_the_telemetry_process() -> None:
    """Started by the telemetry process, ``rerun --serve-web`` gets the memory limit, keeps
    ignoring SIGINT (a Ctrl-C at the terminal does not end the viewer the daemon lingers
    with) but ends on the SIGTERM of ``ServedViewer.close``, not on the SIGKILL after it."""
    done = subprocess.run(
        [sys.executable, "-c", _SERVE_AS_TELEMETRY],
        capture_output=True,
        text=True,
        timeout=120,
        check=True,
    )
    report = json.loads(done.stdout.strip().splitlines()[-1])
    assert report["limit"] == "64MiB"
    assert report["sigint_ignored"] and not report["sigterm_ignored"]
    assert report["returncode"] == -signal.SIGTERM
    assert report["close_s"] < 5.0


def test_the_served_viewer_memory_limit_is_a_size_rerun_reads() -> None:
    """``telemetry.server_memory_limit`` takes what ``--server-memory-limit`` takes."""
    for good in ("256MiB", "2GB", "5%", "1.5GiB"):
        assert TelemetryParams(server_memory_limit=good).server_memory_limit == good
    for bad in ("", "lots", "256", "-1GB", "1 GB"):
        with pytest.raises(ConfigError, match="server_memory_limit"):
            TelemetryParams(server_memory_limit=bad)


def test_waiting_for_ctrl_c_ends_on_sigint_and_restores_the_handler() -> None:
    """The linger's wait returns on SIGINT, with the previous handler back in place."""
    previous = signal.getsignal(signal.SIGINT)
    timer = threading.Timer(0.2, os.kill, (os.getpid(), signal.SIGINT))
    timer.start()
    try:
        viewer.wait_for_sigint(lambda: True, poll_s=0.02)
    finally:
        timer.cancel()
    assert signal.getsignal(signal.SIGINT) is previous


def test_waiting_for_ctrl_c_ends_when_the_viewer_stops_serving() -> None:
    """No SIGINT needed once ``serving()`` turns false."""
    answers = iter([True, True, False])
    viewer.wait_for_sigint(lambda: next(answers), poll_s=0.001)
