"""Recordings survive a SIGKILL: of the telemetry process (the loop carries on and says what
was lost) and of the daemon (the telemetry process, orphaned, drains the rings and closes its
files). Real ``exohil run`` processes in real time, killed mid-run; files read back with
Rerun's reader and python-can's."""

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
from exohil_support import skip_if_the_machine_stalled_the_loop
from rerun.error_utils import RerunWarning
from telemetry_support import make_config, read_rrd

from exohil.telemetry.canlog import read_can_log, read_tick_index, tick_index_path
from exohil.telemetry.columns import EVENTS, LOOP, WALL_TIME

pytestmark = pytest.mark.slow


def _telemetry_child(pid: int, timeout_s: float = 30.0) -> int:
    """The pid of ``pid``'s telemetry process, once it runs."""
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        for task in Path(f"/proc/{pid}/task").iterdir():
            for child in (task / "children").read_text().split():
                cmdline = Path(f"/proc/{child}/cmdline").read_bytes()
                if b"exohil.telemetry.process" in cmdline:
                    return int(child)
        time.sleep(0.05)
    raise AssertionError("no telemetry process appeared")


def _start(tmp_path: Path, duration_s: float) -> tuple["subprocess.Popen[str]", Path]:
    # what a loaded machine's stalls trip on, relaxed: these tests judge the recordings
    relaxed = {"tracking_error_rad": 0.5, "overrun_streak_s": 0.1, "max_stall_s": 0.045}
    _, config = make_config(tmp_path, {"safety": relaxed})
    out = tmp_path / "runs"
    process = subprocess.Popen(
        [
            sys.executable,
            "-m",
            "exohil",
            "run",
            "--config",
            str(config),
            "--out",
            str(out),
            "--duration",
            str(duration_s),
        ],
        stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT,
        text=True,
    )
    return process, out


def _folder(out: Path) -> Path:
    (folder,) = out.iterdir()
    return folder


def _armed_for(process: "subprocess.Popen[str]", seconds: float) -> None:
    """Wait for the daemon to arm, then ``seconds``."""
    assert process.stdout is not None
    for line in process.stdout:
        if "-> armed" in line:
            break
    else:
        raise AssertionError("the daemon never armed")
    time.sleep(seconds)


def _last_wall_s(folder: Path, killed: bool) -> tuple[float, float]:
    """Wall time of the last tick in the recording and of the last frame in the CAN log, s
    (``killed``: the .rrd was never closed, so it has no footer and is read by a scan)."""
    if killed:
        with pytest.warns(RerunWarning, match="no footer"):
            recording = read_rrd(folder / "recording.rrd")
    else:
        recording = read_rrd(folder / "recording.rrd")
    last_tick_s = recording.entities[LOOP].times(WALL_TIME).max() / 1e9
    frames = list(read_can_log(folder / "can.log"))
    _, entries = read_tick_index(tick_index_path(folder / "can.log"))
    assert entries and entries[-1].frames <= len(frames)
    return float(last_tick_s), frames[-1].t_s


def test_a_killed_telemetry_process_costs_the_run_its_recording_from_then_on_only(
    tmp_path: Path,
) -> None:
    """SIGKILL the telemetry process 2 s after arming: the daemon runs to its end, its summary
    says the process died (signal 9), at which tick, and counts every tick not recorded; the
    .rrd and CAN log written so far are readable up to within a second of the kill."""
    process, out = _start(tmp_path, 5.0)
    try:
        child = _telemetry_child(process.pid)
        _armed_for(process, 2.0)
        try:
            os.kill(child, signal.SIGKILL)
        except ProcessLookupError:  # the run ended already: on a fault, say which
            process.communicate(timeout=120)
            faults = json.loads((_folder(out) / "summary.json").read_text())["faults"]
            skip_if_the_machine_stalled_the_loop(faults, "before the kill")
            raise
        killed_s = time.time()
        output, _ = process.communicate(timeout=120)
    finally:
        process.kill()
    summary = json.loads((_folder(out) / "summary.json").read_text())
    skip_if_the_machine_stalled_the_loop(summary["faults"], "after the kill")
    assert "the telemetry process ended (exit -9)" in output, output
    telemetry = summary["telemetry"]
    assert telemetry["died"] and telemetry["exit_code"] == -9, telemetry
    # every tick from the one that noticed the death on is lost (at least: the ring held
    # some unread ticks when it died); counted in ticks run, which a loaded machine thins
    assert telemetry["died_at_tick"] is not None
    assert telemetry["samples_dropped"] >= summary["loop"]["ticks"] - telemetry["died_at_tick"]
    assert telemetry["samples_sent"] + telemetry["samples_dropped"] == summary["loop"]["ticks"]
    assert "the telemetry process died (exit -9)" in output
    last_tick_s, last_frame_s = _last_wall_s(_folder(out), killed=True)
    assert killed_s - 1.0 <= last_tick_s <= killed_s
    assert killed_s - 1.0 <= last_frame_s <= killed_s


def test_a_killed_daemon_leaves_a_recording_closed_by_the_telemetry_process(
    tmp_path: Path,
) -> None:
    """SIGKILL the daemon 2 s after arming: its telemetry process sees the pipe close, records
    what the rings still hold and closes the files, which end within a second of the kill."""
    process, out = _start(tmp_path, 30.0)
    try:
        child = _telemetry_child(process.pid)
        _armed_for(process, 2.0)
        process.kill()
        killed_s = time.time()
        process.communicate(timeout=10)
        deadline = time.monotonic() + 60
        while Path(f"/proc/{child}").exists() and time.monotonic() < deadline:
            time.sleep(0.1)
        assert not Path(f"/proc/{child}").exists(), "the orphaned telemetry process is still up"
    finally:
        process.kill()
    folder = _folder(out)
    assert not (folder / "summary.json").exists()
    last_tick_s, last_frame_s = _last_wall_s(folder, killed=False)
    assert killed_s - 1.0 <= last_tick_s <= killed_s
    assert killed_s - 1.0 <= last_frame_s <= killed_s
    events = read_rrd(folder / "recording.rrd").entities[EVENTS].texts
    assert any("→ armed" in t for t in events)
