"""Signals to ``exohil run``: the first SIGINT is a controlled stop, a second one stops now; a
real process in real time."""

import json
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
from telemetry_support import make_config

pytestmark = pytest.mark.slow


def test_a_second_sigint_stops_the_run_now_and_it_exits(tmp_path: Path) -> None:
    """Armed, with no duration: SIGINT starts the controlled stop, a second SIGINT right after
    ends the loop at once (set by the stop thread the handler wakes); the daemon writes its
    summary and exits within seconds."""
    _, config = make_config(tmp_path, {"safety": {"tracking_error_rad": 0.5}})
    out = tmp_path / "runs"
    process = subprocess.Popen(
        [sys.executable, "-m", "exohil", "run", "--config", str(config), "--out", str(out)],
        stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT,
        text=True,
    )
    try:
        assert process.stdout is not None
        for line in process.stdout:
            if "-> armed" in line:
                break
        else:
            raise AssertionError("the daemon never armed")
        time.sleep(0.5)
        process.send_signal(signal.SIGINT)
        time.sleep(0.05)
        process.send_signal(signal.SIGINT)
        output, _ = process.communicate(timeout=60)
    finally:
        process.kill()
    assert "second signal 2: stopping now" in output, output
    (folder,) = out.iterdir()
    summary = json.loads((folder / "summary.json").read_text())
    assert summary["requests"] >= 1  # the first signal's exit request reached the core
