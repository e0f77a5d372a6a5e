"""`exohil ctl` against a running `exohil run` (real time, in-process emulator), end to end."""

import json
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
import yaml
from exohil_support import skip_if_the_machine_stalled_the_loop

REPO = Path(__file__).resolve().parents[3]
EXOHIL = [sys.executable, "-m", "exohil"]


def _ctl(socket_path: Path, cmd: str) -> tuple[int, dict[str, object]]:
    out = subprocess.run(
        [*EXOHIL, "ctl", cmd, "--socket", str(socket_path)],
        capture_output=True,
        text=True,
        timeout=60,
        check=False,
    )
    return out.returncode, json.loads(out.stdout)


def _skip_if_stalled_since_reset(socket_path: Path) -> None:
    """In FAULT again after the reset on loop timing only: the machine stalled the daemon."""
    status = _status(socket_path)
    faults = status["faults"]
    assert isinstance(faults, list)
    if status["mode"] == "fault":
        skip_if_the_machine_stalled_the_loop(faults, "exohil run under exohil ctl")


def _status(socket_path: Path) -> dict[str, object]:
    rc, reply = _ctl(socket_path, "status")
    assert rc == 0 and reply["ok"] is True
    status = reply["status"]
    assert isinstance(status, dict)
    return status


@pytest.mark.slow
def test_status_estop_reset_arm_and_sigterm(tmp_path: Path) -> None:
    """status shows the mode; estop latches operator_estop with safe stop; arm is refused while
    faulted; reset (healthy) returns to ready; arm re-arms; SIGTERM ends the process with its
    summary and removes the socket."""
    socket_path = tmp_path / "ctl.sock"
    config = tmp_path / "ctl.yaml"
    config.write_text(
        yaml.safe_dump(
            {
                "extends": str(REPO / "config" / "emulated.yaml"),
                "bus": {"interface": "virtual", "channel": "ctl-cli-test"},
                "daemon": {"control_socket": str(socket_path)},
                # Without gravity the torque-free arm stays inside its limits after the estop
                # (the emulator models no mechanical end stops), so a reset can be healthy.
                "arm": {"gravity_m_s2": 0.0},
            }
        )
    )
    proc = subprocess.Popen(
        [*EXOHIL, "run", "--config", str(config), "--out", str(tmp_path / "runs")],
        stdout=subprocess.PIPE,
        stderr=subprocess.DEVNULL,
        text=True,
        cwd=REPO,
    )
    try:
        deadline = time.monotonic() + 60
        while not socket_path.exists():
            assert proc.poll() is None, "exohil run exited early"
            assert time.monotonic() < deadline, "control socket never appeared"
            time.sleep(0.05)
        assert socket_path.stat().st_mode & 0o777 == 0o600
        status = _status(socket_path)
        assert status["mode"] in ("discovering", "ready", "armed", "fault")
        assert "loop" in status and "bus" in status
        assert status["thermal"] == {"warning_c": 70.0, "limit_c": 90.0}
        joints = status["joints"]
        assert isinstance(joints, list)
        for joint in joints:  # the emulated AK windings, reported in whole °C (MIT byte 6)
            assert joint["temperature_c"] is None or 25.0 <= joint["temperature_c"] < 30.0
            assert joint["torque_scale"] == 1.0

        rc, reply = _ctl(socket_path, "estop")
        assert rc == 0 and reply["ok"] is True, reply
        status = _status(socket_path)
        assert status["mode"] == "fault"
        faults = status["faults"]
        assert isinstance(faults, list)
        assert "operator_estop" in [f["kind"] for f in faults]

        rc, reply = _ctl(socket_path, "arm")
        assert rc == 1 and reply["ok"] is False and "arm needs mode ready" in str(reply["error"])

        time.sleep(0.7)  # past the damping window
        rc, reply = _ctl(socket_path, "reset")
        assert rc == 0 and reply["ok"] is True, reply
        _skip_if_stalled_since_reset(socket_path)
        assert _status(socket_path)["mode"] == "ready"
        rc, reply = _ctl(socket_path, "arm")
        if rc != 0:
            _skip_if_stalled_since_reset(socket_path)
        assert rc == 0 and reply["result"] == "armed", reply
    finally:
        proc.send_signal(signal.SIGTERM)
        out, _ = proc.communicate(timeout=60)
    assert "loop:" in out and "run folder:" in out
    assert not socket_path.exists()
