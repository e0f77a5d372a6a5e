"""The emulated CiA 402 drive's heartbeat consumer (0x1016:01) and its 0x6007 reaction.

Golden frames: the master heartbeat of node 127 is COB-ID 0x700 + 0x7F = 0x77F carrying the
NMT state OPERATIONAL (0x05); the heartbeat EMCY of node 1 is COB-ID 0x081, ``<HB5s``: code
0x8130 little-endian (30 81), error register generic | communication (0x11), five zeros.
"""

import random
from pathlib import Path

import pytest

from drives.cia301 import NmtCommand, NmtState, encode_heartbeat, encode_nmt
from drives.cia402 import AbortConnectionOption, Cia402Codec, ObjectIndex
from drives.cia402_state import Cia402Command, Cia402State
from drives.frame import CanFrame
from exohil.config import load_config
from exohil.protocols import build_codec
from sim_bus.cia402_drive import Cia402EmulatedDrive
from sim_bus.drive_physics import DrivePhysicsParams
from sim_bus.hardware import DriveHardware

CONFIG_DIR = Path(__file__).resolve().parents[2] / "config"
MASTER_HEARTBEAT = CanFrame(0x77F, bytes([0x05]))
HEARTBEAT_EMCY_NODE1 = CanFrame(0x081, bytes([0x30, 0x81, 0x11, 0, 0, 0, 0, 0]))
SYNC = CanFrame(0x080, b"")
CONSUMER_MS = 150


def test_golden_master_heartbeat_frame() -> None:
    assert encode_heartbeat(127, NmtState.OPERATIONAL) == MASTER_HEARTBEAT
    assert encode_nmt(NmtCommand.START_REMOTE_NODE, 2) == CanFrame(0x000, bytes([0x01, 0x02]))
    assert encode_nmt(NmtCommand.ENTER_PRE_OPERATIONAL, 1) == CanFrame(0x000, bytes([0x80, 1]))


def _enabled_drive(option: AbortConnectionOption) -> Cia402EmulatedDrive:
    """Node 1, OPERATIONAL, consuming node 127 within 150 ms, in OPERATION ENABLED with a
    target torque; the RPDO watchdog off (so only the heartbeat can stop it)."""
    codec = build_codec(load_config(CONFIG_DIR / "emulated_cia402.yaml").drives, CONFIG_DIR)
    assert isinstance(codec, Cia402Codec)
    params = DrivePhysicsParams(command_timeout_s=None)
    drive = Cia402EmulatedDrive(DriveHardware(0, params, 0.0, random.Random(1)), codec)
    store = drive.store.values
    store[(ObjectIndex.CONSUMER_HEARTBEAT_TIME, 1)] = (127 << 16) | CONSUMER_MS
    store[(ObjectIndex.ABORT_CONNECTION_OPTION_CODE, 0)] = int(option)
    drive.on_frame(0.0, encode_nmt(NmtCommand.START_REMOTE_NODE, 1))
    t = 0.0
    for word in (Cia402Command.SHUTDOWN, Cia402Command.SWITCH_ON, Cia402Command.ENABLE_OPERATION):
        t += 0.001
        drive.on_frame(t, codec.encode_torques((5.0, 5.0), [int(word)] * 2).frames[0])
        drive.on_frame(t, SYNC)
    assert drive.state is Cia402State.OPERATION_ENABLED
    assert drive.torque_demand(t) == pytest.approx(5.0, abs=0.05)
    return drive


def _emcys(frames: list[CanFrame]) -> list[CanFrame]:
    return [f for f in frames if 0x081 <= f.arbitration_id <= 0x0FF]


@pytest.mark.parametrize(
    ("option", "state"),
    [
        (AbortConnectionOption.FAULT, Cia402State.FAULT),
        (AbortConnectionOption.QUICK_STOP, Cia402State.QUICK_STOP_ACTIVE),
        (AbortConnectionOption.DISABLE_VOLTAGE, Cia402State.SWITCH_ON_DISABLED),
    ],
)
def test_a_silent_master_stops_the_drive_within_the_consumer_time(
    option: AbortConnectionOption, state: Cia402State
) -> None:
    """Fault: the master's heartbeats stop at t = 1.0 s (the last one at 1.0 s).

    Target: EMCY 0x8130 and torque off at the first step after 1.0 s + 150 ms, not before; the
    state 0x6007 asks for."""
    drive = _enabled_drive(option)
    last_beat_s = 1.0
    stopped_at = None
    t = 0.0
    for k in range(1, 4000):
        t = k * 0.0005
        if k % 100 == 0 and t <= last_beat_s + 1e-9:
            drive.on_frame(t, MASTER_HEARTBEAT)
        frames = drive.periodic(t)
        if frames and HEARTBEAT_EMCY_NODE1 in frames:
            stopped_at = t
            break
        assert drive.torque_demand(t) > 1.0, f"torque off at {t:.4f} s, before the timeout"
    assert stopped_at is not None
    assert last_beat_s + CONSUMER_MS / 1000 < stopped_at <= last_beat_s + 0.1505 + 1e-9
    assert drive.torque_demand(t) == 0.0 and drive.hw.actuator.applied_nm == 0.0
    assert drive.heartbeat_losses == 1
    assert _emcys(drive.periodic(t + 0.01)) == []  # reported once
    assert drive.state is state  # (FAULT after the fault reaction's step)


def test_no_reaction_before_the_first_heartbeat_and_a_disabled_drive_only_reports() -> None:
    """CiA 301: monitoring starts with the first heartbeat. A drive that is not enabled sends the
    EMCY and stays where it is (nothing to stop); a later heartbeat resumes monitoring."""
    drive = _enabled_drive(AbortConnectionOption.FAULT)
    assert [f for t in range(1, 1000) for f in _emcys(drive.periodic(t * 0.001))] == []
    assert drive.state is Cia402State.OPERATION_ENABLED
    codec = drive.codec
    drive.on_frame(
        1.0, codec.encode_torques((0.0, 0.0), [int(Cia402Command.DISABLE_VOLTAGE)] * 2).frames[0]
    )
    drive.on_frame(1.0, SYNC)
    assert drive.state is Cia402State.SWITCH_ON_DISABLED
    drive.on_frame(1.0, MASTER_HEARTBEAT)
    assert _emcys(drive.periodic(1.1)) == []
    assert _emcys(drive.periodic(1.2)) == [HEARTBEAT_EMCY_NODE1]
    assert drive.state is Cia402State.SWITCH_ON_DISABLED
    drive.on_frame(1.3, MASTER_HEARTBEAT)
    assert not drive.master_lost
    assert _emcys(drive.periodic(1.5)) == [HEARTBEAT_EMCY_NODE1]
    assert drive.heartbeat_losses == 2


def test_other_nodes_heartbeats_do_not_feed_the_consumer() -> None:
    drive = _enabled_drive(AbortConnectionOption.FAULT)
    drive.on_frame(0.01, MASTER_HEARTBEAT)
    other = encode_heartbeat(5, NmtState.OPERATIONAL)
    assert drive.accepts(other)
    assert not drive.accepts(encode_heartbeat(1, NmtState.OPERATIONAL))  # its own
    for k in range(2, 200):
        drive.on_frame(k * 0.001, other)
    assert HEARTBEAT_EMCY_NODE1 in drive.periodic(0.2)
    drive.periodic(0.201)
    assert drive.state is Cia402State.FAULT
