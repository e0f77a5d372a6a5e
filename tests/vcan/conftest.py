"""Fixtures of the real-SocketCAN tests: skip logic, a candump observer, echo peer processes.

These tests need the ``vcan0`` interface of a kernel with CAN support. Where there is none (a
developer's machine, the normal ``pytest`` run) every test here is skipped with the reason. The
guest-kernel stage (``tools/vcan_stage.sh``) sets ``EXOHIL_REQUIRE_VCAN=1``, which turns a
missing ``vcan0`` or ``candump`` into a failure, so the stage can never pass by skipping.
"""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
from collections.abc import Iterator
from pathlib import Path

import pytest
from vcan_support import CHANNEL, PEER_SCRIPT, Capture, Peer, PeerFactory

REQUIRE_ENV = "EXOHIL_REQUIRE_VCAN"


def _missing_prerequisite() -> str | None:
    if not Path(f"/sys/class/net/{CHANNEL}").exists():
        return (
            f"no {CHANNEL} interface (/sys/class/net/{CHANNEL} absent): real-SocketCAN tests "
            "run in the guest-kernel stage, `bash tools/vcan_stage.sh`"
        )
    if shutil.which("candump") is None:
        return "candump not found (apt-get install can-utils)"
    return None


@pytest.fixture(autouse=True)
def _require_vcan() -> None:
    """Skip (or, under the stage, fail) when this machine has no vcan0 or no candump."""
    reason = _missing_prerequisite()
    if reason is None:
        return
    if os.environ.get(REQUIRE_ENV) == "1":
        pytest.fail(f"{REQUIRE_ENV}=1 but {reason}", pytrace=False)
    pytest.skip(reason)


@pytest.fixture
def capture(tmp_path: Path) -> Iterator[Capture]:
    """A running candump observer of vcan0 (see :class:`vcan_support.Capture`)."""
    cap = Capture(tmp_path / "candump.log")
    try:
        cap.start()
        yield cap
    finally:
        cap.close()


@pytest.fixture
def start_peer(tmp_path: Path) -> Iterator[PeerFactory]:
    """Start an echo peer process on vcan0 and wait until it listens.

    Call as ``start_peer(request="101", reply="181", count=300, noise=("182",))`` with ids in
    candump notation (3 hex digits: 11-bit, 8: 29-bit; :func:`vcan_support.wire`).
    """
    peers: list[Peer] = []

    def start(request: str, reply: str, count: int, noise: tuple[str, ...] = ()) -> Peer:
        stderr_path = tmp_path / f"peer-{len(peers)}.stderr"
        # -S: the peer needs the standard library only, and starts faster without site.
        cmd = [sys.executable, "-S", str(PEER_SCRIPT), "--channel", CHANNEL]
        cmd += ["--request", request, "--reply", reply, "--count", str(count)]
        for wire_id in noise:
            cmd += ["--noise", wire_id]
        with stderr_path.open("wb") as err:
            proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=err, text=True)
        peer = Peer(proc, stderr_path, count)
        peers.append(peer)
        peer.wait_ready()
        return peer

    try:
        yield start
    finally:
        for peer in peers:
            peer.kill()
