"""The daemon and the plant emulator as separate processes on a real vcan0, candump watching.

``exohil emulate`` runs in one process, ``exohil run`` in another; candump is the independent
observer whose capture must decode, with the same codecs, to exactly the frames the two
reported sending and receiving. The guest kernel runs emulated (no KVM), so the loop runs at
100 Hz with generous thresholds, and nothing here asserts on timing.
"""

from __future__ import annotations

import json
import signal
import subprocess
import sys
import time
from collections.abc import Iterator
from pathlib import Path

import pytest
import yaml
from vcan_support import WAIT_S, Capture

from drives.mit import MitCodec, recognise_special
from exohil.config import load_config
from exohil.drive_setup import build_codec

pytestmark = pytest.mark.vcan

REPO = Path(__file__).resolve().parents[2]
EXOHIL = [sys.executable, "-m", "exohil"]


def _config(tmp_path: Path) -> Path:
    path = tmp_path / "vcan-test.yaml"
    slow_guest = {
        "extends": str(REPO / "config" / "vcan.yaml"),
        "emulator": {"physics_rate_hz": 500},
        "daemon": {"rate_hz": 100, "control_socket": None, "discovery_timeout_s": 30.0},
        "safety": {"overrun_streak": 1000, "stale_ticks": 50, "stuck_encoder_ticks": 1000},
    }
    path.write_text(yaml.safe_dump(slow_guest), encoding="utf-8")
    return path


class Emulator:
    """``exohil emulate`` as a subprocess with its fault-injection socket."""

    def __init__(self, config: Path, socket_path: Path, log: Path) -> None:
        self.socket = socket_path
        self._log = log.open("w")
        self.proc = subprocess.Popen(
            [*EXOHIL, "emulate", "--config", str(config), "--control-socket", str(socket_path)],
            stdout=subprocess.PIPE,
            stderr=self._log,
            text=True,
            cwd=REPO,
        )
        assert self.proc.stdout is not None
        line = self.proc.stdout.readline()
        assert line.startswith("exohil emulate:"), f"emulator did not start: {line!r}"
        deadline = time.monotonic() + WAIT_S
        while not socket_path.exists():
            assert time.monotonic() < deadline, "control socket never appeared"
            time.sleep(0.05)

    def status(self) -> dict[str, object]:
        out = subprocess.run(
            [*EXOHIL, "fault", "--socket", str(self.socket), "status", "--timeout", "60"],
            capture_output=True,
            text=True,
            timeout=WAIT_S,
            check=True,
        )
        reply = json.loads(out.stdout)
        status = reply["status"]
        assert isinstance(status, dict)
        return status

    def stop(self) -> str:
        self.proc.send_signal(signal.SIGTERM)
        try:
            rest, _ = self.proc.communicate(timeout=WAIT_S)
        finally:
            self._log.close()
        assert self.proc.returncode == 0, f"emulator exited {self.proc.returncode}"
        return rest


@pytest.fixture
def emulator(tmp_path: Path) -> Iterator[Emulator]:
    emu = Emulator(_config(tmp_path), tmp_path / "emu.sock", tmp_path / "emu.stderr")
    try:
        yield emu
    finally:
        if emu.proc.poll() is None:
            emu.proc.kill()
            emu.proc.wait()
        emu._log.close()
        if emu.proc.stdout is not None:
            emu.proc.stdout.close()


def test_closed_loop_over_vcan_and_candump_sees_the_same_frames(
    tmp_path: Path, emulator: Emulator, capture: Capture
) -> None:
    """A 2 s armed run: exit 0 with metrics; candump decodes to the frames both sides counted.

    Telemetry is off here: this stage tests the transport and the emulator over real SocketCAN
    in an emulated guest, where Rerun's native threads make the run needlessly slow.
    """
    config = _config(tmp_path)
    run = subprocess.run(  # noqa: PLW1510 - the return code is asserted below
        [
            *EXOHIL,
            "run",
            "--config",
            str(config),
            "--duration",
            "2",
            "--no-telemetry",
            "--out",
            str(tmp_path / "runs"),
        ],
        capture_output=True,
        text=True,
        timeout=5 * WAIT_S,
        cwd=REPO,
    )
    frames = capture.stop()
    assert run.returncode == 0, run.stdout + run.stderr
    assert "IAE" in run.stdout and "loop:" in run.stdout
    (summary_path,) = (tmp_path / "runs").glob("*/summary.json")
    summary = json.loads(summary_path.read_text())
    assert summary["faults"] == []

    codec = build_codec(load_config(config).drives, REPO / "config")
    assert isinstance(codec, MitCodec)
    commands = [f for f in frames if f.arbitration_id in codec.command_ids]
    replies = [f for f in frames if f.arbitration_id in codec.feedback_ids]
    assert len(commands) + len(replies) == len(frames)  # nothing else on the bus
    for frame in commands:  # every command is a valid MIT frame
        if recognise_special(frame.data) is None:
            codec.decode_request(frame)
    for frame in replies:
        codec.decode_reply(frame)
    assert len(commands) == summary["bus"]["tx"]
    assert len(replies) == summary["bus"]["rx"]
    frame_counts = emulator.status()["frames"]
    assert isinstance(frame_counts, dict)
    assert frame_counts["rx"] == len(commands)
    assert frame_counts["tx"] == len(replies)
    emulator.stop()


def test_a_killed_daemon_leaves_the_drives_at_zero_torque(
    tmp_path: Path, emulator: Emulator
) -> None:
    """SIGKILL the daemon while it drives the arm: the emulated drives' own watchdog takes
    the torque to zero (no safe-stop frame can come from a killed process)."""
    config = _config(tmp_path)
    daemon = subprocess.Popen(
        [
            *EXOHIL,
            "run",
            "--config",
            str(config),
            "--out",
            str(tmp_path / "runs"),
            "--no-telemetry",
        ],
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
        cwd=REPO,
    )
    try:
        deadline = time.monotonic() + 4 * WAIT_S
        while True:
            joints = emulator.status()["joints"]
            assert isinstance(joints, list)
            if any(abs(j["applied_torque_nm"]) > 1.0 for j in joints):
                break
            assert daemon.poll() is None, "the daemon exited before driving the arm"
            assert time.monotonic() < deadline, "the daemon never applied torque"
            time.sleep(0.2)
        daemon.send_signal(signal.SIGKILL)
        daemon.wait(timeout=WAIT_S)
        time.sleep(1.0)  # far above the 20 ms watchdog, even under emulation
        joints = emulator.status()["joints"]
        assert isinstance(joints, list)
        assert all(j["applied_torque_nm"] == 0.0 for j in joints)
        assert all(j["watchdog_trips"] >= 1 for j in joints)
    finally:
        if daemon.poll() is None:
            daemon.kill()
            daemon.wait()
    emulator.stop()
