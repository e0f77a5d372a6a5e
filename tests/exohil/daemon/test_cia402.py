"""The daemon against emulated CiA 402 drives: SDO start-up, state machine, EMCY, watchdog.

Lockstep runs (simulated clock) of config/emulated_cia402.yaml; a passive tap records what
went onto the bus, decoded with the CiA 402 codec.
"""

import contextlib
import itertools
import uuid
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path

import can
import pytest
import yaml
from daemon_support import TARGETS, SimClock

from drives.canopen_ids import CobFunction, classify
from drives.cia402 import Cia402Codec
from drives.cia402_state import Cia402Command
from exohil.app import Daemon, build_daemon
from exohil.config import load_config
from exohil.daemon.loop import ControlLoop
from exohil.modes import Event, Mode
from exohil.safety import FaultKind
from exohil.transport import from_message
from sim_bus.faults import DriveFault

CONFIG_DIR = Path(__file__).resolve().parents[3] / "config"
_ids = itertools.count()


@dataclass
class Cia402Rig:
    """Daemon + in-process CiA 402 emulator + a tap decoding every RPDO1 on the bus."""

    daemon: Daemon
    tap: can.BusABC
    codec: Cia402Codec
    ticks: list[tuple[int, str, dict[int, tuple[int, float]]]] = field(default_factory=list)
    heartbeats: list[int] = field(default_factory=list)

    def _on_tick(self, loop: ControlLoop) -> None:
        setpoints: dict[int, tuple[int, float]] = {}
        while (msg := self.tap.recv(timeout=0.0)) is not None:
            if msg.is_error_frame:
                continue
            frame = from_message(msg)
            if frame.arbitration_id == 0x77F:
                assert frame.data == b"\x05"  # the master heartbeat: node 127, OPERATIONAL
                self.heartbeats.append(loop.tick_index)
            if classify(frame.arbitration_id).function is CobFunction.RPDO1:
                sp = self.codec.decode_rpdo1(frame)
                setpoints[sp.joint] = (sp.controlword, sp.torque_nm)
        self.ticks.append((loop.tick_index, loop.core.mode.value, setpoints))

    def run(self, ticks: int) -> None:
        self.daemon.loop.on_tick = self._on_tick
        self.daemon.loop.run(max_ticks=ticks)

    @property
    def emulator(self):  # type: ignore[no-untyped-def]
        assert self.daemon.emulator_runner is not None
        return self.daemon.emulator_runner.emulator


@pytest.fixture
def cia_rig(tmp_path: Path) -> Iterator[Cia402Rig]:
    """A started CiA 402 rig (SDO start-up done), not yet ticking."""
    with _started_rig(tmp_path, {}) as rig:
        yield rig


@contextlib.contextmanager
def _started_rig(tmp_path: Path, safety: dict[str, object]) -> Iterator[Cia402Rig]:
    """config/emulated_cia402.yaml with ``safety`` merged in, started, not yet ticking."""
    channel = f"cia402-{uuid.uuid4().hex[:8]}-{next(_ids)}"
    path = tmp_path / "cia.yaml"
    path.write_text(
        yaml.safe_dump(
            {
                "extends": str(CONFIG_DIR / "emulated_cia402.yaml"),
                "bus": {"interface": "virtual", "channel": channel},
                "daemon": {"control_socket": None},
                **({"safety": safety} if safety else {}),
            }
        )
    )
    cfg = load_config(path)
    clock = SimClock()
    daemon = build_daemon(cfg, CONFIG_DIR, None, clock, clock.wait)
    tap = can.Bus(interface="virtual", channel=channel, ignore_config=True)
    codec = daemon.core.session.codec
    assert isinstance(codec, Cia402Codec)
    rig = Cia402Rig(daemon, tap, codec)
    try:
        report = daemon.start_drives()
        assert len(report) == 2 and all("CST configured" in line for line in report)
        yield rig
    finally:
        daemon.close()
        tap.shutdown()


@pytest.mark.slow
def test_start_up_arms_through_the_state_machine_and_tracks(cia_rig: Cia402Rig) -> None:
    """After SDO start-up the controlwords walk 0x00 (disabled) → 0x06 → 0x07 → 0x0F; torque
    then flows. (Frames chosen in a tick go out at the start of the next, so the first tick
    recorded as armed still carries the last disabled poll.)"""
    cia_rig.run(1500)
    core = cia_rig.daemon.core
    assert core.faults == []
    assert core.mode is Mode.ARMED
    words = [sp[0][0] for _, mode, sp in cia_rig.ticks if mode == "armed" and 0 in sp]
    first_enable = words.index(int(Cia402Command.ENABLE_OPERATION))
    walk = [int(Cia402Command.SHUTDOWN), int(Cia402Command.SWITCH_ON)]
    assert words[:first_enable] == [int(Cia402Command.DISABLE_VOLTAGE), *walk]
    assert all(w == int(Cia402Command.ENABLE_OPERATION) for w in words[first_enable:])
    assert max(abs(sp[0][1]) for _, _, sp in cia_rig.ticks[-200:] if 0 in sp) > 1.0
    assert all(d.state.applies_torque for d in cia_rig.emulator.drives)


def test_an_emcy_drive_fault_gives_quick_stop_at_once(cia_rig: Cia402Rig) -> None:
    """An over-current EMCY is detected within the target; QUICK STOP with zero torque follows."""
    cia_rig.run(600)
    cia_rig.emulator.set_drive_fault(0, DriveFault.OVER_CURRENT)
    injected = cia_rig.ticks[-1][0]
    cia_rig.run(100)
    core = cia_rig.daemon.core
    detection, reaction = TARGETS["drive_fault"]
    assert detection is not None and reaction is not None
    # The TPDO1 statusword (FAULT: drive_state) and the EMCY (drive_fault) may come in either
    # order; both must be within the detection target.
    fault = core.faults[0]
    kinds = {f.kind: f.tick for f in core.faults}
    assert FaultKind.DRIVE_FAULT in kinds
    assert fault.kind in (FaultKind.DRIVE_FAULT, FaultKind.DRIVE_STATE)
    assert max(kinds[FaultKind.DRIVE_FAULT], fault.tick) - injected <= detection
    after = [(t, sp) for t, _, sp in cia_rig.ticks if t > fault.tick]
    first_safe = next(
        t for t, sp in after if all(sp[j] == (int(Cia402Command.QUICK_STOP), 0.0) for j in (0, 1))
    )
    assert first_safe - fault.tick <= reaction
    assert core.mode is Mode.FAULT


def test_reset_sends_the_fault_reset_edge_and_rearms_from_zero(cia_rig: Cia402Rig) -> None:
    """Reset is refused while the drive is still faulted but sends the bit-7 edge; once the
    condition has cleared the drive leaves FAULT, reset succeeds and arm starts at 0 N·m."""
    cia_rig.run(300)
    cia_rig.emulator.set_drive_fault(1, DriveFault.UNDER_VOLTAGE)
    cia_rig.run(700)  # past the damping window: drives disabled
    cia_rig.emulator.set_drive_fault(1, DriveFault.NONE)
    reset = cia_rig.daemon.loop.request(Event.RESET)
    cia_rig.run(5)
    assert reset.exception() is not None
    edges = [sp[1][0] for _, _, sp in cia_rig.ticks[-5:] if 1 in sp]
    assert int(Cia402Command.FAULT_RESET) in edges
    cia_rig.run(20)
    reset = cia_rig.daemon.loop.request(Event.RESET)
    cia_rig.run(5)
    assert reset.result(timeout=0).startswith("reset")
    arm = cia_rig.daemon.loop.request(Event.ARM)
    cia_rig.run(50)
    assert arm.result(timeout=0) == "armed"
    armed = [sp for t, mode, sp in cia_rig.ticks[-50:] if mode == "armed" and 0 in sp]
    assert abs(armed[0][0][1]) < 1e-9  # the first armed setpoint is zero torque


def test_a_silent_daemon_trips_the_drives_rpdo_watchdog(cia_rig: Cia402Rig) -> None:
    """The daemon stops (as if killed): each drive faults on its 20 ms RPDO timeout, sends EMCY
    0x8250 and stops applying torque."""
    cia_rig.run(800)
    runner = cia_rig.daemon.emulator_runner
    assert runner is not None
    emulator = runner.emulator
    assert max(abs(t) for t in emulator.applied_torques_nm()) > 1.0
    last_command_s = max(d.hw.last_command_s or 0.0 for d in emulator.drives)
    timeout_s = cia_rig.daemon.cfg.drives.cia402.rpdo_timeout_ms / 1000.0
    zero_at = None
    for _ in range(100):
        runner.service(0.001)
        if zero_at is None and all(t == 0.0 for t in emulator.applied_torques_nm()):
            zero_at = emulator.now_s
    assert zero_at is not None
    assert zero_at - last_command_s <= timeout_s + 2 * emulator.physics_period_s
    assert all(not d.state.applies_torque for d in emulator.drives)


def test_start_up_addresses_nmt_to_each_node_and_configures_the_heartbeat_consumer(
    cia_rig: Cia402Rig,
) -> None:
    """A shared bus: NMT goes to node 1 and node 2 by id, never to node 0 (all nodes); each drive
    consumes the daemon's heartbeat (0x1016:01 = node 127 << 16 | 150 ms), which the loop
    produces every 50 ms on COB-ID 0x77F; the winding temperature arrives by TPDO3."""
    nmt = []
    while (msg := cia_rig.tap.recv(timeout=0.0)) is not None:
        if msg.arbitration_id == 0x000:
            nmt.append(bytes(msg.data))
    assert nmt == [b"\x80\x01", b"\x80\x02", b"\x01\x01", b"\x01\x02"]
    for drive in cia_rig.emulator.drives:
        assert drive.store.get(0x1016, 1) == (127 << 16) | 150 == 0x007F0096
    cia_rig.run(1000)
    # TPDO3, every 100th SYNC: the emulated windings' temperature (0x2100) reaches the core
    for fb, drive in zip(cia_rig.daemon.core.feedback, cia_rig.emulator.drives, strict=True):
        assert fb.temperature_c is not None
        assert 25.0 <= fb.temperature_c < 26.0
        assert abs(fb.temperature_c - drive.hw.temperature_c()) < 0.1
    beats = cia_rig.heartbeats
    assert len(beats) in (19, 20)  # one every 50 ticks, the first 50 ticks after the start
    assert {b - a for a, b in itertools.pairwise(beats)} == {50}


def test_a_silent_daemon_stops_the_drives_through_the_heartbeat_consumer(
    cia_rig: Cia402Rig,
) -> None:
    """Fault: the daemon falls silent while armed (killed or SIGSTOPped: its loop sends nothing,
    heartbeat included), with the drives' RPDO watchdog made too long to act (65 s), so that
    the heartbeat consumer is the drives' only line.

    Target: each drive sends EMCY 0x8130 and stops applying torque once 150 ms (0x1016) have
    passed since the last heartbeat it heard (not before), so within 150 ms of the kill."""
    cia_rig.run(800)
    runner = cia_rig.daemon.emulator_runner
    assert runner is not None
    emulator = runner.emulator
    assert cia_rig.daemon.core.mode is Mode.ARMED
    assert min(abs(t) for t in emulator.applied_torques_nm()) > 0.1
    for drive in emulator.drives:
        drive.store.values[(0x1400, 5)] = 0xFFFF
    killed_s = emulator.now_s
    heard = [d.master_heard_s for d in emulator.drives]
    assert all(h is not None and killed_s - h < 0.05 + 1e-9 for h in heard)
    while cia_rig.tap.recv(timeout=0.0) is not None:
        pass
    stopped: dict[int, float] = {}
    h = emulator.physics_period_s
    while emulator.now_s < killed_s + 0.3:
        runner.service(h)
        for j, drive in enumerate(emulator.drives):
            if j not in stopped and not drive.power_stage_on():
                stopped[j] = emulator.now_s
                assert emulator.applied_torques_nm()[j] == 0.0
    for j, drive in enumerate(emulator.drives):
        last = heard[j]
        assert last is not None
        assert last + 0.150 < stopped[j] <= last + 0.150 + 2 * h, (j, stopped[j] - last)
        assert stopped[j] - killed_s <= 0.150 + 2 * h
        assert drive.heartbeat_losses == 1
    emcys = []
    while (msg := cia_rig.tap.recv(timeout=0.0)) is not None:
        if 0x081 <= msg.arbitration_id <= 0x0FF:
            emcys.append((msg.arbitration_id, bytes(msg.data[:3])))
    assert sorted(emcys) == [(0x081, b"\x30\x81\x11"), (0x082, b"\x30\x81\x11")]


@pytest.mark.slow
def test_a_hold_keeps_the_state_machine_enabled(tmp_path: Path) -> None:
    """With ``safety.safe_stop.trusted: hold`` an estop keeps ENABLE OPERATION and torque
    flowing (no quick stop, no drive-state trip) for the hold, then ramps down and disables."""
    stop = {"trusted": "hold", "hold_s": 0.3, "hold_ramp_s": 0.2}
    with _started_rig(tmp_path, {"safe_stop": stop}) as rig:
        rig.run(1500)
        rig.daemon.loop.request(Event.ESTOP)
        rig.run(800)
        core = rig.daemon.core
        assert [f.kind for f in core.faults] == [FaultKind.OPERATOR_ESTOP]
        fault = core.faults[0].tick
        held = [sp for t, _, sp in rig.ticks if fault < t <= fault + 490 and 0 in sp]
        assert len(held) > 400
        enable = int(Cia402Command.ENABLE_OPERATION)
        assert all(sp[j][0] == enable for sp in held for j in (0, 1))
        assert max(abs(sp[0][1]) for sp in held) > 1.0  # gravity held at the shoulder
        after = [sp for t, _, sp in rig.ticks if t > fault + 510 and 0 in sp]
        assert after and all(sp[0][0] == int(Cia402Command.DISABLE_VOLTAGE) for sp in after)
