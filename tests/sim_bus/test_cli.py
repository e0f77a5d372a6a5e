"""``exohil emulate`` and ``exohil fault`` as the bench runs them: real subprocesses.

The emulator process sits alone on a private virtual channel (python-can's ``virtual`` bus
is in-process, so nothing else can reach it): these tests are about the process, its output,
its exit codes and its control socket, not about frames.
"""

import json
import os
import re
import select
import signal
import subprocess
import sys
import time
from collections.abc import Callable, Iterator
from pathlib import Path

import pytest
from sim_bus_support import REPO_ROOT, unique_channel, write_config

WAIT_S = 30.0
"""Upper bound of any wait on a subprocess (a loaded machine is slow, not wrong)."""
SUMMARY = re.compile(
    r"exohil emulate: stopped after (?P<wall>[0-9.]+) s \(emulated (?P<emulated>[0-9.]+) s, "
    r"(?P<late>\d+) late periods\); frames \{.*'rx': 0, 'tx': 0.*\}"
)


def _exohil(*args: str | Path) -> list[str]:
    return [sys.executable, "-m", "exohil", *map(str, args)]


def _env() -> dict[str, str]:
    env = dict(os.environ, PYTHONUNBUFFERED="1")
    env["PYTHONPATH"] = os.pathsep.join(filter(None, [str(REPO_ROOT), env.get("PYTHONPATH")]))
    return env


def _run(tmp_path: Path, *args: str | Path) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        _exohil(*args),
        capture_output=True,
        text=True,
        timeout=WAIT_S,
        cwd=tmp_path,
        env=_env(),
        check=False,
    )


class Emulator:
    """An ``exohil emulate`` subprocess whose first stdout line has been read."""

    def __init__(self, proc: subprocess.Popen[str], start_line: str) -> None:
        self.proc = proc
        self.start_line = start_line

    def stop(self, sig: int = signal.SIGTERM) -> tuple[int, str, str]:
        """Send ``sig``, wait for exit; return (exit code, rest of stdout, stderr)."""
        self.proc.send_signal(sig)
        out, err = self.proc.communicate(timeout=WAIT_S)
        return self.proc.returncode, out, err


EmulatorFactory = Callable[..., Emulator]


@pytest.fixture
def start_emulator(tmp_path: Path) -> Iterator[EmulatorFactory]:
    """``start_emulator(*extra_args)``: run ``exohil emulate`` on a private virtual channel
    and return once it printed its status line; killed after the test if still running."""
    procs: list[subprocess.Popen[str]] = []

    def start(*extra: str | Path) -> Emulator:
        channel = unique_channel()
        config = write_config(tmp_path, channel)
        proc = subprocess.Popen(
            _exohil("emulate", "--config", config, *extra),
            stdout=subprocess.PIPE,
            stderr=subprocess.PIPE,
            text=True,
            cwd=tmp_path,
            env=_env(),
        )
        procs.append(proc)
        assert proc.stdout is not None
        ready, _, _ = select.select([proc.stdout], [], [], WAIT_S)
        assert ready, "exohil emulate printed nothing"
        line = proc.stdout.readline()
        assert line, f"exohil emulate exited: {proc.communicate(timeout=WAIT_S)[1]}"
        assert channel in line
        return Emulator(proc, line)

    yield start
    for proc in procs:
        if proc.poll() is None:
            proc.kill()
            proc.communicate(timeout=WAIT_S)


def _check_start_line(line: str, channel_hint: str = "virtual:") -> None:
    assert line.startswith("exohil emulate: mit drives [1, 2] on ")
    assert channel_hint in line
    assert "physics 2000 Hz" in line
    assert "drive watchdog 20 ms" in line
    assert line.rstrip().endswith("SIGINT/SIGTERM stops")


@pytest.mark.slow
def test_emulate_with_duration_prints_status_and_summary_and_exits_0(tmp_path: Path) -> None:
    """``--duration 0.5``: the status line, then a summary with ≈ 0.5 s emulated, exit 0."""
    channel = unique_channel()
    result = _run(
        tmp_path, "emulate", "--config", write_config(tmp_path, channel), "--duration", "0.5"
    )
    assert result.returncode == 0, result.stderr
    lines = result.stdout.splitlines()
    assert len(lines) == 2
    _check_start_line(lines[0], f"virtual:{channel}")
    assert "control socket none" in lines[0]
    summary = SUMMARY.fullmatch(lines[1])
    assert summary, lines[1]
    assert 0.4 <= float(summary["emulated"]) <= 0.7
    assert "Traceback" not in result.stderr


@pytest.mark.slow
def test_emulate_stops_on_sigterm_with_the_summary(start_emulator: EmulatorFactory) -> None:
    """No --duration: it runs until SIGTERM (sent after ~1 s), then prints the summary, exit 0."""
    emulator = start_emulator()
    _check_start_line(emulator.start_line)
    time.sleep(1.0)  # real time is the point: the process must keep running on its own
    assert emulator.proc.poll() is None, "exited without a signal"
    code, out, err = emulator.stop()
    assert code == 0, err
    summary = SUMMARY.fullmatch(out.strip())
    assert summary, out
    assert float(summary["emulated"]) >= 0.8
    assert "Traceback" not in err


@pytest.mark.slow
def test_fault_cli_talks_to_a_running_emulator(
    start_emulator: EmulatorFactory, tmp_path: Path
) -> None:
    """``exohil fault --socket P status`` against ``emulate --control-socket P``: ok JSON;
    a fault is applied and shows in the next status; a bad one exits 2 with ok false; the
    socket is mode 0600 while running and removed on exit."""
    sock = tmp_path / "emu.sock"
    emulator = start_emulator("--control-socket", sock)
    assert f"control socket {sock}" in emulator.start_line
    assert oct(sock.stat().st_mode & 0o777) == oct(0o600)

    status = _run(tmp_path, "fault", "--socket", sock, "status")
    assert status.returncode == 0, status.stderr
    report = json.loads(status.stdout)
    assert report["ok"] is True
    assert [j["silent"] for j in report["status"]["joints"]] == [False, False]

    applied = _run(tmp_path, "fault", "--socket", sock, "silent", "--joint", "2")
    assert applied.returncode == 0, applied.stderr
    assert json.loads(applied.stdout) == {"ok": True, "applied": "silent"}
    after = json.loads(_run(tmp_path, "fault", "--socket", sock, "status").stdout)
    assert [j["silent"] for j in after["status"]["joints"]] == [False, True]

    bad = _run(tmp_path, "fault", "--socket", sock, "drive_fault", "--joint", "1", "--kind", "x")
    assert bad.returncode == 2
    reply = json.loads(bad.stdout)
    assert reply["ok"] is False
    assert reply["error"].startswith("kind:")

    code, _, err = emulator.stop()
    assert code == 0, err
    assert not sock.exists()


def test_fault_cli_without_an_emulator_exits_1_with_a_clear_message(tmp_path: Path) -> None:
    """A missing control socket: exit 1, stderr names the socket and says it is unreachable."""
    missing = tmp_path / "nobody.sock"
    result = _run(tmp_path, "fault", "--socket", missing, "status")
    assert result.returncode == 1
    assert f"cannot reach the emulator's control socket {missing}" in result.stderr
    assert "Traceback" not in result.stderr
    assert result.stdout == ""


def test_emulate_with_an_unknown_motor_model_exits_2_naming_the_key(tmp_path: Path) -> None:
    """A config whose first joint names no preset: exit 2, the message names
    ``drives.mit.joints[0].model`` and the model; nothing is run."""
    config = write_config(
        tmp_path,
        unique_channel(),
        drives={
            "mit": {
                "joints": [
                    {"driver_id": 1, "model": "AK99-1"},
                    {"driver_id": 2, "model": "AK10-9-v1.1"},
                ]
            }
        },
    )
    result = _run(tmp_path, "emulate", "--config", config, "--duration", "0.5")
    assert result.returncode == 2
    assert "drives.mit.joints[0].model" in result.stderr
    assert "AK99-1" in result.stderr
    assert "Traceback" not in result.stderr
    assert "exohil emulate:" not in result.stdout
