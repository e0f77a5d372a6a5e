"""The daemon-side transport and the plant emulator as separate processes on a real vcan0.

``exohil emulate`` runs as its own process; this test process is the daemon side, with the
daemon's own :class:`~exohil.transport.Transport` and MIT codec; candump is the independent
observer whose capture must decode to exactly the frames both sides counted. The guest kernel
runs emulated (no KVM): everything is functional, generous in time, and asserts no timing.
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

from drives.mit import MitCodec, MitSpecial, recognise_special
from exohil.config import load_config
from exohil.protocols import build_codec
from exohil.transport import Transport

pytestmark = pytest.mark.vcan

REPO = Path(__file__).resolve().parents[2]
CONFIG_DIR = REPO / "config"
EXOHIL = [sys.executable, "-m", "exohil"]
SENDER = Path(__file__).with_name("command_sender.py")


def _config(tmp_path: Path) -> Path:
    path = tmp_path / "vcan-test.yaml"
    # Light for the emulated guest: physics at 200 Hz, and a 100 ms drive watchdog — a 100 Hz
    # sender there sometimes takes over 20 ms per loop, which would trip the shipped 20 ms one
    # while it is alive (the 20 ms target is asserted in lockstep, tests/exohil/daemon).
    light = {
        "extends": str(CONFIG_DIR / "vcan.yaml"),
        "emulator": {"physics_rate_hz": 200, "drive": {"command_timeout_s": 0.1}},
        "drives": {"mit": {"command_timeout_s": 0.1}},  # declared, as the daemon must
    }
    path.write_text(yaml.safe_dump(light), encoding="utf-8")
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
        status = json.loads(out.stdout)["status"]
        assert isinstance(status, dict)
        return status

    def close(self) -> None:
        if self.proc.poll() is None:
            self.proc.send_signal(signal.SIGTERM)
            try:
                self.proc.communicate(timeout=WAIT_S)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.communicate()
        self._log.close()


@pytest.fixture
def emulator(tmp_path: Path) -> Iterator[Emulator]:
    emu = Emulator(_config(tmp_path), tmp_path / "emu.sock", tmp_path / "emu.stderr")
    try:
        yield emu
    finally:
        emu.close()


def test_the_emulator_answers_the_daemon_transport_and_candump_agrees(
    tmp_path: Path, emulator: Emulator, capture: Capture
) -> None:
    """Enter motor mode, then 200 torque commands: every command answered by an 8-byte MIT
    reply from the right drive; candump's capture is exactly those frames, both sides' counts
    agree, and the drives report applying the commanded torque."""
    cfg = load_config(_config(tmp_path))
    codec = build_codec(cfg.drives, CONFIG_DIR)
    assert isinstance(codec, MitCodec)
    transport = Transport.open(cfg.bus, codec.feedback_ids)
    sent, received = [], []
    try:
        batches = [[codec.encode_special(j, MitSpecial.ENTER_MOTOR_MODE) for j in (0, 1)]]
        batches += [list(codec.encode_torques((5.0, -3.0)).frames) for _ in range(200)]
        for batch in batches:
            transport.send_batch(batch)
            sent += batch
            received += transport.drain(transport.clock() + WAIT_S, expected=len(batch))
    finally:
        transport.shutdown()
    frames = capture.stop()

    assert len(received) == len(sent)
    for reply in received:
        decoded = codec.decode_reply(reply)
        assert decoded.driver_id in codec.drive_ids
    assert [f for f in frames if f.arbitration_id in codec.command_ids] == sent
    assert [f for f in frames if f.arbitration_id in codec.feedback_ids] == received
    assert len(frames) == len(sent) + len(received)
    for frame in sent:
        if recognise_special(frame.data) is None:
            codec.decode_request(frame)
    counts = emulator.status()["frames"]
    assert isinstance(counts, dict)
    assert counts["rx"] == len(sent) and counts["tx"] == len(received)
    # The drives report the torque they apply in every reply (the status query would come too
    # late under emulation: the drive watchdog zeroes torque 20 ms after the last command).
    last = {codec.decode_reply(r).driver_id: codec.decode_reply(r).torque_nm for r in received[-2:]}
    assert last[codec.drive_ids[0]] == pytest.approx(5.0, abs=0.1)
    assert last[codec.drive_ids[1]] == pytest.approx(-3.0, abs=0.1)


def test_a_killed_sender_leaves_the_drives_at_zero_torque(
    tmp_path: Path, emulator: Emulator
) -> None:
    """A separate process drives the arm with the daemon's transport and is SIGKILLed: no safe
    stop can come from it, and the emulated drives' own watchdog takes the torque to zero."""
    sender = subprocess.Popen(
        [sys.executable, str(SENDER), str(_config(tmp_path)), str(CONFIG_DIR)],
        stdout=subprocess.PIPE,
        stderr=subprocess.DEVNULL,
        text=True,
        cwd=REPO,
    )
    try:
        assert sender.stdout is not None
        assert sender.stdout.readline().strip() == "READY"
        joints = emulator.status()["joints"]
        assert isinstance(joints, list)
        assert any(abs(j["applied_torque_nm"]) > 1.0 for j in joints)
        sender.send_signal(signal.SIGKILL)
        sender.wait(timeout=WAIT_S)
        time.sleep(1.0)  # far above the 100 ms drive watchdog, even under emulation
        joints = emulator.status()["joints"]
        assert isinstance(joints, list)
        assert all(j["applied_torque_nm"] == 0.0 for j in joints)
        assert all(j["watchdog_trips"] >= 1 for j in joints)
    finally:
        if sender.poll() is None:
            sender.kill()
            sender.wait()
        if sender.stdout is not None:
            sender.stdout.close()


def test_exohil_run_against_exohil_emulate(
    tmp_path: Path, emulator: Emulator, capture: Capture
) -> None:
    """`exohil run` (the daemon process, 100 Hz for the emulated guest, telemetry off) against
    `exohil emulate`, started before it (the daemon process takes seconds to start in the
    guest; the emulator's brakes hold the arm meanwhile): it arms, runs 2 s, tracks, stops with
    no fault, prints metrics and loop statistics; candump agrees with the daemon's frame counts.
    The supervisor's timing thresholds are relaxed for the emulated guest (TCG: ~10x slow), by
    the named overrides that allows; its checks are asserted in lockstep in tests/exohil/daemon."""
    config = tmp_path / "vcan-run.yaml"
    config.write_text(
        yaml.safe_dump(
            {
                "extends": str(_config(tmp_path)),
                "daemon": {"rate_hz": 100, "control_socket": None, "discovery_timeout_s": 60.0},
                "safety": {
                    "overrun_streak_s": 10.0,
                    "stale_feedback_s": 0.5,
                    # a loop there sometimes takes over 20 ms: a stall only when it nears the
                    # guest's 100 ms drive watchdog (below it: no override needed)
                    "max_stall_s": 0.09,
                    "stuck_encoder_ticks": 1000,
                    # the guest's emulator process falls behind the wall clock (TCG): a new
                    # torque shows in its replies some ticks late, and its positions advance
                    # less than the ticks' time (both under slow_feedback_checks)
                    "torque_mismatch_s": 0.5,
                    "feedback_mismatch_rad": 0.5,
                    # 100 Hz: the shipped slew (20 N·m per ms) is more than full torque per tick
                    "overrides": [
                        "slow_feedback_checks",
                        "long_overrun_streak",
                        "unbounded_torque_slew",
                    ],
                },
            }
        ),
        encoding="utf-8",
    )
    runs = tmp_path / "runs"
    run = subprocess.run(
        [
            *EXOHIL,
            "run",
            "--config",
            str(config),
            "--duration",
            "2",
            "--out",
            str(runs),
            "--no-telemetry",
        ],
        capture_output=True,
        text=True,
        timeout=5 * WAIT_S,
        cwd=REPO,
        check=False,
    )
    frames = capture.stop()
    assert run.returncode == 0, run.stdout + run.stderr
    assert "IAE" in run.stdout and "loop:" in run.stdout
    (summary_path,) = runs.glob("*/summary.json")
    summary = json.loads(summary_path.read_text())
    assert summary["faults"] == []
    assert summary["mode"] == "stopped"
    iae = [j["iae"] for j in summary["metrics"]["joints"]]
    assert all(0.0 < v < 1.0 for v in iae), iae  # 0.64 / 0.55 rad·s measured in the guest
    codec = build_codec(load_config(config).drives, CONFIG_DIR)
    commands = [f for f in frames if f.arbitration_id in codec.command_ids]
    replies = [f for f in frames if f.arbitration_id in codec.feedback_ids]
    # Every frame the daemon sent is on the bus. The emulator answers each command once; the
    # daemon counts the replies it drained, so the few answering its last frames (disable, after
    # its final drain) are on the bus but not in its count.
    assert len(commands) == summary["bus"]["tx"]
    assert summary["bus"]["rx"] <= len(replies) <= len(commands)
    assert summary["bus"]["rx"] >= 0.9 * len(commands)
