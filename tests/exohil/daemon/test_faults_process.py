"""``exohil run`` as a process, in real time: a timed run, SIGTERM, SIGKILL.

Real time on a shared machine: only loose assertions (exit code, output lines, the run
folder's summary). The config is config/emulated.yaml with the control socket off.
"""

import json
import os
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest
from daemon_support import CONFIG_DIR, REPO
from exohil_support import skip_if_the_machine_stalled_the_loop

_TIMEOUT_S = 60.0


def _config(tmp_path: Path) -> Path:
    path = tmp_path / "run.yaml"
    path.write_text(
        f"extends: {CONFIG_DIR / 'emulated.yaml'}\ndaemon: {{control_socket: null}}\n",
        encoding="utf-8",
    )
    return path


def _command(tmp_path: Path, duration_s: float) -> list[str]:
    return [
        sys.executable,
        "-m",
        "exohil",
        "run",
        "--config",
        str(_config(tmp_path)),
        "--duration",
        str(duration_s),
        "--out",
        str(tmp_path / "runs"),
    ]


def _summary(tmp_path: Path) -> dict[str, object]:
    (folder,) = (tmp_path / "runs").iterdir()
    data = json.loads((folder / "summary.json").read_text(encoding="utf-8"))
    assert isinstance(data, dict)
    return data


def _env() -> dict[str, str]:
    return {**os.environ, "PYTHONUNBUFFERED": "1"}


def _start(tmp_path: Path, duration_s: float) -> "subprocess.Popen[str]":
    """``exohil run --duration duration_s`` started in the background, its output piped."""
    return subprocess.Popen(
        _command(tmp_path, duration_s),
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        cwd=REPO,
        env=_env(),
    )


def _skip_if_the_machine_stalled_the_loop(summary: dict[str, object]) -> None:
    faults = summary["faults"]
    assert isinstance(faults, list)
    skip_if_the_machine_stalled_the_loop(faults, "exohil run")


def _assert_summary_printed(out: str) -> None:
    lines = out.splitlines()
    assert lines[0].startswith("exohil run: antsmc at 1000 Hz"), out
    assert any(line.startswith("controller antsmc") for line in lines), out
    assert any("IAE" in line and "ISE" in line for line in lines), out
    assert any(line.startswith("loop: ") and " ticks, " in line for line in lines), out
    assert any(line.startswith("frames: ") for line in lines), out
    assert any(
        line.startswith("thermal: joint 1 peak ") and "derated 0 ticks" in line for line in lines
    ), out
    assert any(line.startswith("run folder: ") for line in lines), out


@pytest.mark.slow
def test_a_one_second_run_exits_cleanly_with_metrics_and_loop_statistics(
    tmp_path: Path,
) -> None:
    """Fault: none (a 1 s armed run in real time, in-process emulator).

    Target: exit code 0 with no FAULT line; the metrics table, the loop statistics (ticks,
    overruns, missed, lateness and compute percentiles) and the run folder are printed, and
    the summary says the daemon stopped with no fault.
    """
    done = subprocess.run(
        _command(tmp_path, 1.0),
        capture_output=True,
        text=True,
        timeout=_TIMEOUT_S,
        cwd=REPO,
        env=_env(),
        check=False,
    )
    _skip_if_the_machine_stalled_the_loop(_summary(tmp_path))
    faults = [line for line in done.stdout.splitlines() if line.startswith("FAULT")]
    assert (done.returncode, faults) == (0, []), done.stdout + done.stderr
    _assert_summary_printed(done.stdout)
    summary = _summary(tmp_path)
    assert (summary["mode"], summary["error"], summary["faults"]) == ("stopped", None, [])
    thermal = summary["thermal"]
    assert isinstance(thermal, dict)
    assert (thermal["derated_ticks"], thermal["warning_c"], thermal["limit_c"]) == (0, 70.0, 90.0)
    peaks = thermal["peak_temperature_c"]
    assert isinstance(peaks, list) and all(25.0 <= p < 30.0 for p in peaks)  # whole °C, MIT


@pytest.mark.slow
def test_sigterm_gives_a_controlled_stop(tmp_path: Path) -> None:
    """Fault: SIGTERM to an ``exohil run --duration 30`` half a second after it started.

    Target: a controlled stop (ramp down, disable, exit) well before the 30 s: exit code 0,
    summary and loop statistics printed, the run folder's summary says stopped, no fault.
    """
    with _start(tmp_path, 30.0) as proc:
        assert proc.stdout is not None
        first = proc.stdout.readline()
        time.sleep(0.5)
        started = time.monotonic()
        proc.send_signal(signal.SIGTERM)
        out, err = proc.communicate(timeout=_TIMEOUT_S)
        stopped_in_s = time.monotonic() - started
    out = first + out
    _skip_if_the_machine_stalled_the_loop(_summary(tmp_path))
    faults = [line for line in out.splitlines() if line.startswith("FAULT")]
    assert (proc.returncode, faults) == (0, []), out + err
    assert stopped_in_s < 10.0
    _assert_summary_printed(out)
    summary = _summary(tmp_path)
    assert (summary["mode"], summary["error"], summary["faults"]) == ("stopped", None, [])


@pytest.mark.skip(
    reason="SIGKILL leaves the daemon nothing to observe in-process; the drive-side watchdog "
    "that covers it is tested from the emulator in "
    "test_faults_loop.py::test_killed_daemon_drive_watchdog_zeroes_torque"
)
def test_sigkill_of_a_running_daemon() -> None:
    """Fault: SIGKILL of ``exohil run --duration 30``. Not observable from the process itself:
    the emulator-side kill test asserts the drives' watchdog reaction instead."""


@pytest.mark.slow
def test_sigstop_for_150_ms_is_a_loop_stall(tmp_path: Path) -> None:
    """Fault: SIGSTOP of an armed ``exohil run --duration 2`` for 150 ms, then SIGCONT (the
    issue's finding: no fault, exit 0).

    Target: the run ends in FAULT with ``loop_stall`` (its evidence: the loop did not run for
    about the 150 ms it was stopped), printed as a FAULT line and in the run folder's summary;
    exit code 1.
    """
    with _start(tmp_path, 2.0) as proc:
        assert proc.stderr is not None
        err_lines: list[str] = []
        armed = threading.Event()

        def read_log() -> None:
            assert proc.stderr is not None
            for line in proc.stderr:
                err_lines.append(line)
                if "-> armed" in line:
                    armed.set()

        reader = threading.Thread(target=read_log, name="exohil-run-log", daemon=True)
        reader.start()
        assert armed.wait(timeout=_TIMEOUT_S), "".join(err_lines)
        time.sleep(0.2)  # armed and tracking (the approach takes 2.25 s)
        proc.send_signal(signal.SIGSTOP)
        time.sleep(0.15)
        proc.send_signal(signal.SIGCONT)
        out = proc.communicate(timeout=_TIMEOUT_S)[0]
        reader.join(timeout=_TIMEOUT_S)
    err = "".join(err_lines)
    assert proc.returncode == 1, out + err
    stalls = [
        line for line in out.splitlines() if line.startswith("FAULT") and "loop_stall" in line
    ]
    assert stalls, out + err
    summary = _summary(tmp_path)
    faults = summary["faults"]
    assert isinstance(faults, list)
    stall = next(f for f in faults if f["kind"] == "loop_stall")
    stalled_ms = float(stall["detail"].split("did not run for ")[1].split(" ms")[0])
    assert stalled_ms >= 140.0, stall
