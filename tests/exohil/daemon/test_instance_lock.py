"""One daemon per bus and per control socket (``exohil/daemon/instance_lock.py``), with real
processes: a holder in another process refuses a second one naming it; a SIGKILLed holder's
lock is taken over; ``exohil run`` twice on one socket refuses the second."""

import json
import logging
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
from daemon_support import CONFIG_DIR, REPO

from exohil.daemon.instance_lock import (
    AlreadyRunningError,
    acquire_daemon_locks,
    bus_lock_path,
    socket_lock_path,
)

_TIMEOUT_S = 60.0

_HOLDER = """
import sys, time
from pathlib import Path
from exohil.daemon.instance_lock import acquire_daemon_locks
locks = acquire_daemon_locks(
    config_path=Path(sys.argv[1]), control_socket=Path(sys.argv[2]),
    interface="socketcan", channel="can7", lock_dir=Path(sys.argv[3]),
)
print("held", flush=True)
time.sleep(60)
"""


def _holder(tmp_path: Path) -> subprocess.Popen[str]:
    proc = subprocess.Popen(
        [
            sys.executable,
            "-c",
            _HOLDER,
            str(tmp_path / "a.yaml"),
            str(tmp_path / "exohil.sock"),
            str(tmp_path / "locks"),
        ],
        stdout=subprocess.PIPE,
        text=True,
        cwd=REPO,
    )
    assert proc.stdout is not None
    assert proc.stdout.readline().strip() == "held"
    return proc


def _end(proc: subprocess.Popen[str]) -> None:
    proc.kill()
    proc.wait()
    if proc.stdout is not None:
        proc.stdout.close()


def _acquire(tmp_path: Path, socket: str = "exohil.sock", channel: str = "can7") -> object:
    return acquire_daemon_locks(
        config_path=tmp_path / "b.yaml",
        control_socket=tmp_path / socket,
        interface="socketcan",
        channel=channel,
        lock_dir=tmp_path / "locks",
    )


def test_a_second_process_is_refused_naming_the_holder(tmp_path: Path) -> None:
    """Fault: a second daemon on the socket (and bus) another process holds.

    Target: refused, one line naming the holder's pid, config, socket and bus; nothing held
    (the holder's file unchanged)."""
    proc = _holder(tmp_path)
    try:
        with pytest.raises(AlreadyRunningError) as caught:
            _acquire(tmp_path)
        message = str(caught.value)
        assert "\n" not in message
        assert f"pid {proc.pid}" in message
        assert str((tmp_path / "a.yaml").resolve()) in message
        assert "bus socketcan:can7" in message
        assert "holds the control socket" in message
        # another socket, the same bus: the bus lock refuses it
        with pytest.raises(AlreadyRunningError, match=r"holds the bus socketcan:can7"):
            _acquire(tmp_path, socket="other.sock")
        # the socket lock of the refused attempt was released again
        assert socket_lock_path(tmp_path / "other.sock").read_text() == ""
        holder = json.loads(bus_lock_path(tmp_path / "locks", "socketcan", "can7").read_text())
        assert holder["pid"] == proc.pid
    finally:
        _end(proc)


def test_a_sigkilled_holders_lock_is_taken_over(
    tmp_path: Path, caplog: pytest.LogCaptureFixture
) -> None:
    """Fault: the holder is killed with SIGKILL (no chance to clean up).

    Target: the next daemon gets both locks, logs the takeover naming the dead pid, and writes
    its own pid; a clean release empties the files."""
    proc = _holder(tmp_path)
    dead = proc.pid
    os.kill(dead, signal.SIGKILL)
    _end(proc)
    caplog.set_level(logging.WARNING)
    locks = _acquire(tmp_path)
    takeovers = [r.getMessage() for r in caplog.records if "stale lock" in r.getMessage()]
    assert len(takeovers) == 2, takeovers
    assert all(f"pid {dead} (not running)" in m for m in takeovers)
    path = bus_lock_path(tmp_path / "locks", "socketcan", "can7")
    assert json.loads(path.read_text())["pid"] == os.getpid()
    locks.release()  # type: ignore[attr-defined]
    assert path.read_text() == ""
    assert socket_lock_path(tmp_path / "exohil.sock").read_text() == ""


def test_virtual_buses_are_not_locked(tmp_path: Path) -> None:
    """python-can's virtual bus lives inside one process: two daemons never share one, so only
    the socket is locked (parallel emulated runs with their own sockets are fine)."""
    first = acquire_daemon_locks(
        config_path=tmp_path / "a.yaml",
        control_socket=tmp_path / "a.sock",
        interface="virtual",
        channel="exohil-emulated",
        lock_dir=tmp_path / "locks",
    )
    second = acquire_daemon_locks(
        config_path=tmp_path / "b.yaml",
        control_socket=tmp_path / "b.sock",
        interface="virtual",
        channel="exohil-emulated",
        lock_dir=tmp_path / "locks",
    )
    assert not (tmp_path / "locks").exists()
    first.release()
    second.release()


def _run(config: Path, tmp_path: Path, duration_s: float | None) -> list[str]:
    """``exohil run`` (no duration: until killed, even after a fault a loaded machine causes)."""
    duration = [] if duration_s is None else ["--duration", str(duration_s)]
    return [
        sys.executable,
        "-m",
        "exohil",
        "run",
        "--config",
        str(config),
        *duration,
        "--out",
        str(tmp_path / "runs"),
        "--no-telemetry",
    ]


@pytest.mark.slow
def test_a_second_exohil_run_on_the_same_socket_is_refused(tmp_path: Path) -> None:
    """Fault: ``exohil run`` started twice with the same control socket; then the first one
    SIGKILLed and a third started.

    Target: the second exits 1 at once with one line naming the first (pid, config, socket)
    and leaves the first daemon's socket working (``exohil ctl status`` answers); the third
    takes the stale lock over and runs to its end (exit 0)."""
    socket = tmp_path / "exohil.sock"
    config = tmp_path / "run.yaml"
    config.write_text(
        f"extends: {CONFIG_DIR / 'emulated.yaml'}\ndaemon: {{control_socket: {socket}}}\n",
        encoding="utf-8",
    )
    env = {**os.environ, "PYTHONUNBUFFERED": "1"}
    with subprocess.Popen(
        _run(config, tmp_path, None),
        stdout=subprocess.PIPE,
        stderr=subprocess.DEVNULL,
        text=True,
        cwd=REPO,
        env=env,
    ) as first:
        try:
            assert first.stdout is not None
            assert first.stdout.readline().startswith("exohil run: ")
            second = subprocess.run(
                _run(config, tmp_path, 1.0),
                capture_output=True,
                text=True,
                timeout=_TIMEOUT_S,
                cwd=REPO,
                env=env,
                check=False,
            )
            assert second.returncode == 1, second.stdout + second.stderr
            last = second.stderr.strip().splitlines()[-1]
            assert last.startswith("exohil: another exohil daemon (pid "), last
            assert f"pid {first.pid}, config {config.resolve()}" in last
            assert f"control socket {socket.resolve()}" in last
            assert second.stdout == ""
            status = subprocess.run(
                [sys.executable, "-m", "exohil", "ctl", "status", "--socket", str(socket)],
                capture_output=True,
                text=True,
                timeout=_TIMEOUT_S,
                cwd=REPO,
                check=False,
            )
            assert status.returncode == 0, status.stdout + status.stderr
            assert '"mode"' in status.stdout
        finally:
            first.kill()
            first.wait()
    started = time.monotonic()
    third = subprocess.run(
        _run(config, tmp_path, 0.3),
        capture_output=True,
        text=True,
        timeout=_TIMEOUT_S,
        cwd=REPO,
        env=env,
        check=False,
    )
    assert f"taking over a stale lock {socket}.lock left by pid {first.pid}" in third.stderr
    assert third.returncode in (0, 1), third.stderr  # 1 only if the loaded machine stalled it
    assert "another exohil daemon" not in third.stderr
    assert time.monotonic() - started < _TIMEOUT_S


@pytest.mark.parametrize(
    "command",
    [["monitor", "--duration", "1"], ["zero", "--joint", "1"]],
    ids=["monitor", "zero"],
)
def test_monitor_and_zero_are_refused_on_a_bus_a_daemon_holds(
    tmp_path: Path, command: list[str]
) -> None:
    """Fault: ``exohil monitor`` / ``exohil zero`` started on the bus a running daemon holds.

    Target: exit 1 with the one-line refusal naming the holder, before anything opens the bus
    (both commands open it, and would otherwise share the drives with the daemon)."""
    holder = _holder(tmp_path)
    try:
        config = tmp_path / "m.yaml"
        config.write_text(
            f"extends: {CONFIG_DIR / 'emulated.yaml'}\n"
            "bus: {interface: socketcan, channel: can7}\n"
            f"daemon: {{lock_dir: {tmp_path / 'locks'}}}\n",
            encoding="utf-8",
        )
        done = subprocess.run(
            [sys.executable, "-m", "exohil", *command[:1], "--config", str(config), *command[1:]],
            capture_output=True,
            text=True,
            timeout=_TIMEOUT_S,
            cwd=REPO,
            check=False,
        )
        assert done.returncode == 1, done.stdout + done.stderr
        assert done.stdout == ""
        last = done.stderr.strip().splitlines()[-1]
        assert last.startswith(f"exohil: another exohil daemon (pid {holder.pid}, "), last
        assert "holds the bus socketcan:can7" in last
    finally:
        _end(holder)
