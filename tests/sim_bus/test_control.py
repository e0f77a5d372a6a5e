"""The bench control path: ``apply_command`` validation and the Unix-socket fault server
(:func:`exohil.app.serve_emulator_control`, as ``exohil emulate`` serves it)."""

import contextlib
import copy
import json
import math
import os
import socket
import stat
import threading
import time
from collections.abc import Callable, Iterator
from pathlib import Path

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from sim_bus_support import Rig

from drives.mit import MitError, MitSpecial
from exohil.app import serve_emulator_control
from exohil.jsonline import JsonLineServer, request
from sim_bus.control import ControlError, apply_command, status
from sim_bus.emulator import PlantEmulator
from sim_bus.faults import DriveFault, LinkFaults


def _snapshot(emulator: PlantEmulator) -> dict[str, object]:
    """Everything a command could change, for "nothing changed" checks."""
    return {
        "status": copy.deepcopy(status(emulator)),
        "joints": [
            (
                d.hw.fault,
                d.hw.stuck_encoder,
                d.hw.silent,
                d.hw.silent_until_s,
                d.hw.sensor.counts,
                getattr(d, "motor_mode", None),
                getattr(d, "zero_offset_rad", None),
            )
            for d in emulator.drives
        ],
        "link": emulator.link,
    }


# -- apply_command: every good command --------------------------------------------------


def test_stuck_encoder_command_freezes_and_releases(rig: Rig) -> None:
    """``stuck_encoder`` (default on) freezes joint N's reading; ``on: false`` releases it."""
    emulator = rig.emulator
    assert apply_command(emulator, {"fault": "stuck_encoder", "joint": 2}) == {
        "ok": True,
        "applied": "stuck_encoder",
    }
    assert [d.hw.stuck_encoder for d in emulator.drives] == [False, True]
    apply_command(emulator, {"fault": "stuck_encoder", "joint": 2, "on": False})
    assert not emulator.drives[1].hw.stuck_encoder


def test_encoder_jump_command_shifts_the_reading(rig: Rig) -> None:
    """``encoder_jump`` moves joint N's encoder by delta_rad (shows in the next reply)."""
    before = rig.by_joint(rig.special(MitSpecial.EXIT_MOTOR_MODE))[0][0].position_rad
    apply_command(rig.emulator, {"fault": "encoder_jump", "joint": 1, "delta_rad": -0.2})
    after = rig.by_joint(rig.special(MitSpecial.EXIT_MOTOR_MODE))[0][0].position_rad
    assert after - before == pytest.approx(-0.2, abs=1e-3)


def test_encoder_creep_and_drop_frame_commands(rig: Rig) -> None:
    """``encoder_creep`` starts a creep on joint N (``steps`` 0 stops it); ``drop_frame``
    queues the loss of the next frame with those bytes to joint N's drive; ``clear`` stops
    both."""
    emulator = rig.emulator
    command = {"fault": "encoder_creep", "joint": 2, "step_rad": 0.01, "interval_s": 0.02}
    assert apply_command(emulator, {**command, "steps": 30})["ok"] is True
    hw = emulator.drives[1].hw
    assert (hw.creep_steps_left, hw.creep_step_rad, hw.creep_interval_s) == (30, 0.01, 0.02)
    apply_command(emulator, {**command, "steps": 0})
    assert hw.creep_steps_left == 0
    apply_command(emulator, {"fault": "drop_frame", "joint": 1, "data": "fffffffffffffffc"})
    assert emulator._drop_next == [(0, bytes.fromhex("fffffffffffffffc"))]
    apply_command(emulator, {**command, "steps": 3})
    apply_command(emulator, {"fault": "clear"})
    assert emulator._drop_next == [] and hw.creep_steps_left == 0


@pytest.mark.parametrize("kind", [f.value for f in DriveFault])
def test_drive_fault_command_sets_each_kind(rig: Rig, kind: str) -> None:
    """``drive_fault`` with each kind puts that fault on the wire (``none`` clears it)."""
    apply_command(rig.emulator, {"fault": "drive_fault", "joint": 1, "kind": "over_current"})
    apply_command(rig.emulator, {"fault": "drive_fault", "joint": 1, "kind": kind})
    assert rig.emulator.drives[0].hw.fault is DriveFault(kind)
    (reply,), _ = rig.by_joint(rig.special(MitSpecial.EXIT_MOTOR_MODE))
    assert reply.error is MitError[DriveFault(kind).name]


def test_silent_and_reboot_commands(rig: Rig) -> None:
    """``silent`` mutes joint N until ``on: false``; ``reboot`` makes it silent for a while."""
    apply_command(rig.emulator, {"fault": "silent", "joint": 1})
    assert [len(r) for r in rig.by_joint(rig.special(MitSpecial.EXIT_MOTOR_MODE))] == [0, 1]
    apply_command(rig.emulator, {"fault": "silent", "joint": 1, "on": False})
    assert [len(r) for r in rig.by_joint(rig.special(MitSpecial.EXIT_MOTOR_MODE))] == [1, 1]
    apply_command(rig.emulator, {"fault": "reboot", "joint": 2})
    assert [len(r) for r in rig.by_joint(rig.special(MitSpecial.EXIT_MOTOR_MODE))] == [1, 0]


def test_link_command_replaces_the_link_faults(rig: Rig) -> None:
    """``link`` sets the given keys and resets the others to 0."""
    apply_command(rig.emulator, {"fault": "link", "latency_s": 0.002, "duplicate_rate": 0.1})
    assert rig.emulator.link == LinkFaults(latency_s=0.002, duplicate_rate=0.1)
    apply_command(rig.emulator, {"fault": "link", "drop_rate_to_daemon": 0.5})
    assert rig.emulator.link == LinkFaults(drop_rate_to_daemon=0.5)


def test_babble_error_frames_clear_and_status_commands(rig: Rig) -> None:
    """``babble``/``error_frames`` set their rates, ``clear`` undoes every fault, ``status``
    reports counters, faults and rates (joints numbered from 1)."""
    emulator = rig.emulator
    apply_command(emulator, {"fault": "babble", "rate_hz": 100})
    apply_command(emulator, {"fault": "error_frames", "rate_hz": 50.5})
    apply_command(emulator, {"fault": "stuck_encoder", "joint": 1})
    apply_command(emulator, {"fault": "silent", "joint": 2})
    apply_command(emulator, {"fault": "drive_fault", "joint": 1, "kind": "under_voltage"})
    apply_command(emulator, {"fault": "link", "jitter_s": 0.001})
    reply = apply_command(emulator, {"fault": "status"})
    assert reply["ok"] is True
    report = reply["status"]
    assert isinstance(report, dict)
    assert report["babble_rate_hz"] == 100.0
    assert report["error_frame_rate_hz"] == 50.5
    assert report["link"] == {
        "drop_rate_to_drive": 0.0,
        "drop_rate_to_daemon": 0.0,
        "latency_s": 0.0,
        "jitter_s": 0.001,
        "duplicate_rate": 0.0,
        "corrupt_rate_to_daemon": 0.0,
    }
    joints = report["joints"]
    assert isinstance(joints, list)
    assert [(j["joint"], j["fault"], j["stuck_encoder"], j["silent"]) for j in joints] == [
        (1, "under_voltage", True, False),
        (2, "none", False, True),
    ]
    json.dumps(reply)  # JSON-able as the socket sends it
    assert apply_command(emulator, {"fault": "clear"}) == {"ok": True, "applied": "clear"}
    assert emulator.link == LinkFaults()
    assert (emulator.babble_rate_hz, emulator.error_frame_rate_hz) == (0.0, 0.0)
    assert [(d.hw.fault, d.hw.stuck_encoder, d.hw.silent) for d in emulator.drives] == [
        (DriveFault.NONE, False, False)
    ] * 2


# -- apply_command: bad commands --------------------------------------------------------


@pytest.mark.parametrize(
    ("command", "key"),
    [
        ({"fault": "explode"}, "fault"),
        ({}, "fault"),
        ({"fault": "silent", "joint": 0}, "joint"),
        ({"fault": "silent", "joint": 3}, "joint"),
        ({"fault": "silent", "joint": "1"}, "joint"),
        ({"fault": "silent", "joint": True}, "joint"),
        ({"fault": "silent", "joint": 1.0}, "joint"),
        ({"fault": "reboot"}, "joint"),
        ({"fault": "stuck_encoder", "joint": 1, "on": "yes"}, "on"),
        ({"fault": "encoder_jump", "joint": 1, "delta_rad": math.nan}, "delta_rad"),
        ({"fault": "encoder_jump", "joint": 1, "delta_rad": math.inf}, "delta_rad"),
        ({"fault": "encoder_jump", "joint": 1}, "delta_rad"),
        (
            {"fault": "encoder_creep", "joint": 1, "step_rad": 0.1, "interval_s": 0.0, "steps": 1},
            "interval_s",
        ),
        (
            {"fault": "encoder_creep", "joint": 1, "step_rad": 0.1, "interval_s": 1, "steps": -1},
            "steps",
        ),
        ({"fault": "drop_frame", "joint": 1, "data": "xyz"}, "data"),
        ({"fault": "drop_frame", "joint": 1}, "data"),
        ({"fault": "drive_fault", "joint": 1, "kind": "meltdown"}, "kind"),
        ({"fault": "drive_fault", "joint": 1}, "kind"),
        ({"fault": "link", "latency_s": 0.01, "latency_ms": 10}, "latency_ms"),
        ({"fault": "link", "jitter_s": math.nan}, "jitter_s"),
        ({"fault": "link", "drop_rate_to_drive": 1.5}, "drop_rate_to_drive"),
        ({"fault": "link", "latency_s": -0.001}, "latency_s"),
        ({"fault": "babble", "rate_hz": "fast"}, "rate_hz"),
        ({"fault": "error_frames", "rate_hz": math.nan}, "rate_hz"),
        ({"fault": "encoder_jump", "joint": 1, "delta_rad": 10**400}, "delta_rad"),
    ],
)
def test_bad_command_names_the_key_and_changes_nothing(
    rig: Rig, command: dict[str, object], key: str
) -> None:
    """Each malformed command raises ControlError whose message starts with the key, and the
    emulator is exactly as before."""
    rig.emulator.set_link_faults(LinkFaults(latency_s=0.001))
    before = _snapshot(rig.emulator)
    with pytest.raises(ControlError) as info:
        apply_command(rig.emulator, command)
    assert str(info.value).startswith(f"{key}:")
    assert _snapshot(rig.emulator) == before


@pytest.mark.parametrize("command", [[], "status", 3, None])
def test_a_command_that_is_no_object_is_rejected(rig: Rig, command: object) -> None:
    """A JSON value that is not an object is a ControlError."""
    with pytest.raises(ControlError, match="JSON object"):
        apply_command(rig.emulator, command)


_JSON_VALUES = st.one_of(
    st.none(),
    st.booleans(),
    st.integers(-5, 5),
    st.floats(allow_nan=True, allow_infinity=True),
    st.text(max_size=12),
    st.sampled_from([f.value for f in DriveFault]),
)
_COMMANDS = st.dictionaries(
    st.sampled_from(
        [
            "joint",
            "on",
            "kind",
            "delta_rad",
            "rate_hz",
            "latency_s",
            "jitter_s",
            "drop_rate_to_drive",
            "duplicate_rate",
            "other",
        ]
    ),
    _JSON_VALUES,
    max_size=4,
).flatmap(
    lambda rest: st.sampled_from(
        [
            "stuck_encoder",
            "encoder_jump",
            "drive_fault",
            "silent",
            "reboot",
            "link",
            "babble",
            "error_frames",
            "bogus",
        ]
    ).map(lambda fault: {"fault": fault, **rest})
)


@settings(max_examples=300, deadline=None)
@given(command=_COMMANDS)
def test_any_command_is_applied_or_rejected_cleanly(
    shared_rig: Rig, command: dict[str, object]
) -> None:
    """Whatever the keys and values, apply_command either succeeds or raises ControlError
    (never anything else), and a rejected command changes nothing."""
    emulator = shared_rig.emulator
    before = _snapshot(emulator)
    try:
        reply = apply_command(emulator, command)
    except ControlError:
        assert _snapshot(emulator) == before
    else:
        assert reply == {"ok": True, "applied": command["fault"]}
    apply_command(emulator, {"fault": "clear"})


@pytest.fixture(scope="module")
def shared_rig(tmp_path_factory: pytest.TempPathFactory) -> Iterator[Rig]:
    """One rig for every hypothesis example (the commands are cleared after each)."""
    from sim_bus_support import load_rig_config

    cfg, codec = load_rig_config(tmp_path_factory.mktemp("control"))
    rig = Rig(cfg, codec)
    yield rig
    rig.close()


# -- the fault server --------------------------------------------------------------------


@pytest.fixture
def socket_path(tmp_path: Path) -> Path:
    """A control socket path short enough for AF_UNIX."""
    path = tmp_path / "ctl.sock"
    assert len(str(path)) < 100
    return path


@pytest.fixture
def server(rig: Rig, socket_path: Path) -> Iterator[JsonLineServer]:
    """A control server for ``rig``'s emulator (closed after the test)."""
    srv = serve_emulator_control(socket_path, rig.runner)
    yield srv
    srv.close()


def _raw_exchange(path: Path, line: bytes, timeout_s: float = 5.0) -> dict[str, object]:
    """Send raw bytes, return the decoded reply line."""
    with socket.socket(socket.AF_UNIX, socket.SOCK_STREAM) as sock:
        sock.settimeout(timeout_s)
        sock.connect(str(path))
        sock.sendall(line)
        with sock.makefile("rb") as stream:
            answer = stream.readline()
    assert answer, "the server closed the connection without a reply"
    reply: dict[str, object] = json.loads(answer)
    return reply


def test_socket_file_is_private(server: JsonLineServer, socket_path: Path) -> None:
    """The socket exists with mode 0600 (only the bench user may inject faults)."""
    mode = os.stat(socket_path).st_mode
    assert stat.S_ISSOCK(mode)
    assert stat.S_IMODE(mode) == 0o600


def test_send_command_round_trip_applies_a_fault(
    server: JsonLineServer, socket_path: Path, rig: Rig
) -> None:
    """A command over the socket is applied to the emulator and answered with ok."""
    reply = request(socket_path, {"fault": "silent", "joint": 2})
    assert reply == {"ok": True, "applied": "silent"}
    assert rig.emulator.drives[1].hw.silent
    assert [len(r) for r in rig.by_joint(rig.special(MitSpecial.EXIT_MOTOR_MODE))] == [1, 0]
    report = request(socket_path, {"fault": "status"})
    assert report["ok"] is True


def test_several_lines_on_one_connection_get_one_reply_each(
    server: JsonLineServer, socket_path: Path, rig: Rig
) -> None:
    """One JSON object per line in, one reply per line out, on the same connection."""
    with socket.socket(socket.AF_UNIX, socket.SOCK_STREAM) as sock:
        sock.settimeout(5.0)
        sock.connect(str(socket_path))
        sock.sendall(b'{"fault": "babble", "rate_hz": 7}\n{"fault": "nope"}\n')
        with sock.makefile("rb") as stream:
            first, second = json.loads(stream.readline()), json.loads(stream.readline())
    assert first == {"ok": True, "applied": "babble"}
    assert second["ok"] is False
    assert rig.emulator.babble_rate_hz == 7.0


@pytest.mark.parametrize(
    ("line", "mentions"),
    [
        (b"{not json\n", "Expecting"),
        (b"\xff\xfe\n", ""),
        (b'{"fault": "silent", "joint": 9}\n', "joint"),
        (b"[1, 2]\n", "JSON object"),
    ],
)
def test_malformed_request_gets_an_error_reply(
    server: JsonLineServer, socket_path: Path, rig: Rig, line: bytes, mentions: str
) -> None:
    """Bad JSON, bad bytes or a bad command: ``{"ok": false, "error": ...}``, nothing
    applied, and the server keeps serving."""
    before = _snapshot(rig.emulator)
    reply = _raw_exchange(socket_path, line)
    assert reply["ok"] is False
    assert isinstance(reply["error"], str)
    assert mentions in reply["error"]
    assert _snapshot(rig.emulator) == before
    assert request(socket_path, {"fault": "status"})["ok"] is True


def test_an_out_of_range_number_gets_an_error_reply_and_the_server_survives(
    server: JsonLineServer, socket_path: Path
) -> None:
    """A JSON integer too large for a float is a bad value like any other: an error reply,
    and the next command is still served."""
    reply = _raw_exchange(
        socket_path, b'{"fault": "encoder_jump", "joint": 1, "delta_rad": 1' + b"0" * 400 + b"}\n"
    )
    assert reply["ok"] is False
    assert request(socket_path, {"fault": "status"}, timeout_s=2.0)["ok"] is True


def _wait_for(condition: Callable[[], object], timeout_s: float = 5.0) -> bool:
    """Poll ``condition`` until true or the deadline (for effects of the server thread)."""
    deadline = time.monotonic() + timeout_s
    while not condition():
        if time.monotonic() > deadline:
            return False
        time.sleep(0.005)
    return True


def test_a_client_that_hangs_up_without_reading_does_not_stop_the_server(
    server: JsonLineServer, socket_path: Path, rig: Rig
) -> None:
    """A client that sends a command and disconnects at once still gets it applied, and the
    server goes on serving the next client."""

    def babble_is(rate_hz: float) -> Callable[[], bool]:
        return lambda: rig.emulator.babble_rate_hz == rate_hz

    for rate in (1.0, 2.0, 3.0):
        with socket.socket(socket.AF_UNIX, socket.SOCK_STREAM) as rude:
            rude.connect(str(socket_path))
            rude.sendall(json.dumps({"fault": "babble", "rate_hz": rate}).encode() + b"\n")
        assert _wait_for(babble_is(rate))
    assert request(socket_path, {"fault": "status"}, timeout_s=2.0)["ok"] is True


def test_send_command_waits_for_a_busy_server_within_its_timeout(
    server: JsonLineServer, socket_path: Path
) -> None:
    """While the server is busy with another client and its listen backlog is full,
    request waits (up to timeout_s) for its turn instead of failing at once."""
    busy = socket.socket(socket.AF_UNIX, socket.SOCK_STREAM)
    busy.settimeout(5.0)
    busy.connect(str(socket_path))
    queued: list[socket.socket] = []
    try:
        busy.sendall(b'{"fault": "status"}\n')
        with busy.makefile("rb") as stream:  # answered: the server now waits on ``busy``
            assert json.loads(stream.readline())["ok"] is True
        while len(queued) < 64:
            sock = socket.socket(socket.AF_UNIX, socket.SOCK_STREAM)
            sock.setblocking(False)
            try:
                sock.connect(str(socket_path))
            except BlockingIOError:
                sock.close()
                break
            queued.append(sock)
        assert queued, "the backlog took no connection"

        def release_all() -> None:
            for sock in (busy, *queued):
                sock.close()

        release = threading.Timer(0.3, release_all)
        release.start()
        try:
            reply = request(socket_path, {"fault": "status"}, timeout_s=5.0)
        finally:
            release.join()
        assert reply["ok"] is True
    finally:
        for sock in (busy, *queued):
            sock.close()


def test_close_twice_is_safe_and_removes_the_socket(rig: Rig, socket_path: Path) -> None:
    """``close`` stops serving and removes the file; a second ``close`` does nothing."""
    srv = serve_emulator_control(socket_path, rig.runner)
    assert socket_path.exists()
    srv.close()
    assert not socket_path.exists()
    srv.close()
    assert not socket_path.exists()
    with pytest.raises(OSError):  # FileNotFoundError (or ConnectionRefusedError)
        request(socket_path, {"fault": "status"}, timeout_s=1.0)


def test_a_stale_socket_file_is_replaced(rig: Rig, socket_path: Path) -> None:
    """A socket file left by a crashed emulator does not stop a new server from binding."""
    stale = socket.socket(socket.AF_UNIX, socket.SOCK_STREAM)
    stale.bind(str(socket_path))
    stale.close()
    assert socket_path.exists()
    with contextlib.closing(serve_emulator_control(socket_path, rig.runner)):
        assert request(socket_path, {"fault": "status"})["ok"] is True
