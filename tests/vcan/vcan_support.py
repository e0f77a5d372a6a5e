"""Helpers of the real-SocketCAN tests: a candump observer and an echo-peer process handle.

A plain module beside the tests (imported as ``vcan_support``: ``tests/vcan`` is on ``sys.path``
under pytest's default import mode), so test functions can be annotated with these types.
The guest runs emulated (no KVM): every wait here is generous and none is asserted on.
"""

from __future__ import annotations

import select
import subprocess
import time
from pathlib import Path
from typing import Protocol

import can

from drives.frame import MAX_STANDARD_ID, CanFrame

CHANNEL = "vcan0"
"""The interface every test here uses; the stage creates it inside the guest."""
MARKER_ID = 0x7FF
"""11-bit id reserved for the capture's sync markers; no test may use it."""
WAIT_S = 120.0
"""Upper bound of any single wait (process start-up under emulation is slow, not wrong)."""
PEER_SCRIPT = Path(__file__).with_name("echo_peer.py")


def wire(arbitration_id: int) -> str:
    """candump notation of an id, as :mod:`echo_peer` parses it (29-bit above 0x7FF)."""
    return f"{arbitration_id:03X}" if arbitration_id <= MAX_STANDARD_ID else f"{arbitration_id:08X}"


def reply_payload(data: bytes) -> bytes:
    """What the echo peer answers: the request's bytes reversed, each XOR 0xFF.

    Deliberately restated here rather than imported from ``echo_peer``: the test's expectation
    should not share code with the process it checks.
    """
    return bytes(b ^ 0xFF for b in reversed(data))


def _to_frame(msg: can.Message) -> CanFrame:
    if msg.is_error_frame or msg.is_remote_frame:
        raise AssertionError(f"candump captured a non-data frame: {msg}")
    return CanFrame(msg.arbitration_id, bytes(msg.data), msg.is_extended_id, msg.is_fd)


class Capture:
    """``candump -L`` on the channel, as an observer independent of every party under test.

    :meth:`start` returns once candump provably receives (a sync marker it sent came back in
    the log); :meth:`stop` sends an end marker and waits for it, so every frame put on the bus
    before :meth:`stop` is in the log (SocketCAN delivers to each socket in order).
    """

    def __init__(self, log_path: Path) -> None:
        self.log_path = log_path
        self._stderr_path = log_path.with_suffix(".stderr")
        self._proc: subprocess.Popen[bytes] | None = None
        self._bus: can.BusABC | None = None

    def start(self) -> None:
        """Start candump and wait until it captures."""
        with self.log_path.open("wb") as out, self._stderr_path.open("wb") as err:
            self._proc = subprocess.Popen(["candump", "-L", CHANNEL], stdout=out, stderr=err)
        # Send-only socket for the markers; its filter matches nothing anybody else sends.
        self._bus = can.Bus(
            interface="socketcan",
            channel=CHANNEL,
            can_filters=[{"can_id": MARKER_ID, "can_mask": 0x7FF, "extended": False}],
            ignore_config=True,
        )
        deadline = time.monotonic() + WAIT_S
        while True:
            self._send_marker(b"SYNC")
            if self._wait_for_marker(b"SYNC", min(0.5, deadline - time.monotonic())):
                return
            if time.monotonic() > deadline:
                raise AssertionError(f"candump captured no sync marker within {WAIT_S} s")

    def stop(self) -> list[CanFrame]:
        """Stop capturing; return every data frame captured, in bus order, markers removed."""
        self._send_marker(b"END")
        if not self._wait_for_marker(b"END", WAIT_S):
            raise AssertionError(f"candump did not capture the end marker within {WAIT_S} s")
        self.close()
        with can.io.CanutilsLogReader(self.log_path) as reader:
            messages = list(reader)
        return [
            _to_frame(m)
            for m in messages
            if not (m.arbitration_id == MARKER_ID and not m.is_extended_id)
        ]

    def close(self) -> None:
        """Terminate candump and release the marker socket (idempotent)."""
        if self._proc is not None and self._proc.poll() is None:
            self._proc.terminate()
            try:
                self._proc.wait(timeout=30)
            except subprocess.TimeoutExpired:
                self._proc.kill()
                self._proc.wait()
        if self._bus is not None:
            self._bus.shutdown()
            self._bus = None

    def _send_marker(self, payload: bytes) -> None:
        assert self._bus is not None
        self._bus.send(
            can.Message(arbitration_id=MARKER_ID, data=payload, is_extended_id=False), timeout=10.0
        )

    def _wait_for_marker(self, payload: bytes, timeout_s: float) -> bool:
        needle = f" {CHANNEL} {MARKER_ID:03X}#{payload.hex().upper()}"
        deadline = time.monotonic() + max(timeout_s, 0.0)
        while True:
            if needle in self.log_path.read_text(encoding="ascii", errors="replace"):
                return True
            assert self._proc is not None
            if self._proc.poll() is not None:
                err = self._stderr_path.read_text(errors="replace").strip()
                raise AssertionError(f"candump exited with {self._proc.returncode}: {err}")
            if time.monotonic() >= deadline:
                return False
            time.sleep(0.05)


class Peer:
    """A running ``echo_peer.py`` process (see its docstring for the protocol)."""

    def __init__(self, proc: subprocess.Popen[str], stderr_path: Path, count: int) -> None:
        self.proc = proc
        self.stderr_path = stderr_path
        self.count = count

    def _stderr(self) -> str:
        return self.stderr_path.read_text(errors="replace").strip()

    def wait_ready(self) -> None:
        """Block until the peer's socket is bound."""
        assert self.proc.stdout is not None
        ready, _, _ = select.select([self.proc.stdout], [], [], WAIT_S)
        line = self.proc.stdout.readline() if ready else ""
        if line.strip() != "READY":
            raise AssertionError(
                f"echo peer not ready within {WAIT_S} s (got {line!r}, "
                f"exit {self.proc.poll()}): {self._stderr()}"
            )

    def finish(self) -> None:
        """Wait for the peer to exit and check it answered every request."""
        try:
            out, _ = self.proc.communicate(timeout=WAIT_S)
        except subprocess.TimeoutExpired:
            self.proc.kill()
            self.proc.communicate()
            raise AssertionError(f"echo peer still running after {WAIT_S} s") from None
        if self.proc.returncode != 0 or out.split() != ["DONE", str(self.count)]:
            raise AssertionError(
                f"echo peer exit {self.proc.returncode}, stdout {out!r}: {self._stderr()}"
            )

    def kill(self) -> None:
        """Kill the peer if it still runs (teardown)."""
        if self.proc.poll() is None:
            self.proc.kill()
        self.proc.communicate()


class PeerFactory(Protocol):
    """Type of the ``start_peer`` fixture (conftest.py)."""

    def __call__(
        self, request: str, reply: str, count: int, noise: tuple[str, ...] = ()
    ) -> Peer: ...
