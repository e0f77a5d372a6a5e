"""Bring-up on the emulator: ``exohil zero`` (MIT set-zero, CiA 402 homing, the drive's own
reading), ``exohil monitor`` (never arms, zero torque, the guided sign check), and the
calibration they write making the daemon read the true joint angles.

These run the in-process emulator in real time (the commands' own threads), a second or two
each.
"""

import math
import uuid
from pathlib import Path

import pytest
import yaml
from daemon_support import CONFIG_DIR, SimClock

from drives.cia402_homing import HomingStatus, homing_outcome
from drives.mit import MitCodec
from exohil.app import build_daemon, check_config
from exohil.calibration_file import read_calibration
from exohil.config import ExohilConfig, load_config
from exohil.daemon.monitor import MonitorOptions, run_monitor
from exohil.daemon.zeroing import zero_joint
from exohil.errors import ConfigError
from exohil.modes import Event, Mode

PI_2 = math.pi / 2


def _config(tmp_path: Path, base: str, extra: dict[str, object] | None = None) -> Path:
    path = tmp_path / "bringup.yaml"
    data: dict[str, object] = {
        "extends": str(CONFIG_DIR / base),
        "bus": {"interface": "virtual", "channel": f"bringup-{uuid.uuid4().hex[:8]}"},
        "daemon": {"control_socket": None},
        **(extra or {}),
    }
    path.write_text(yaml.safe_dump(data), encoding="utf-8")
    return path


@pytest.mark.slow
def test_mit_set_zero_reaches_the_drive(tmp_path: Path) -> None:
    """With ``drive_zero`` the set-zero frame goes out: the drive reads its zero pose as 0
    afterwards (it read -0.671 rad = -pi/2 + 0.9 before), and the offset is the pose."""
    path = _config(
        tmp_path, "emulated_bringup.yaml", {"emulator": {"mit": {"zero_silence_s": 0.2}}}
    )
    cfg = load_config(path)
    result = zero_joint(cfg, tmp_path, 0, None, True, "test")
    assert result.before_rad == pytest.approx(-PI_2 + 0.9, abs=1e-3)
    assert result.after_rad == pytest.approx(0.0, abs=1e-3)
    assert result.entry_offset_rad == pytest.approx(-PI_2, abs=1e-3)
    entry = read_calibration(result.path).joints[0]
    assert entry.zeroed_utc is not None and entry.zero_pose_rad == pytest.approx(-PI_2)


@pytest.mark.slow
def test_cia402_homing_on_the_current_position(tmp_path: Path) -> None:
    """CiA 402: homing method 37 over SDO; the emulated drive then reports the home offset
    (0) at the pose; its identity object goes into the file."""
    path = _config(
        tmp_path,
        "emulated_human_arm_cia402.yaml",
        {
            "drives": {"calibration": {"file": "cal.yaml", "zero_pose_rad": [-1.4, 0.6]}},
            "emulator": {
                "mounting": [{"zero_rad": -1.0}, {"sign": 1}],
                "support": {"enabled": True},  # a person holds the arm still
            },
        },
    )
    cfg = load_config(path)
    result = zero_joint(cfg, tmp_path, 0, None, True, "test")
    assert result.before_rad == pytest.approx(-0.4, abs=1e-3)  # q = -1.4 read from -1.0
    assert result.after_rad == pytest.approx(0.0, abs=1e-3)
    assert result.identity.serial is not None and result.identity.serial.endswith("E0000001")
    assert result.entry_offset_rad == pytest.approx(-1.4, abs=1e-3)


def test_homing_outcome_reads_the_statusword() -> None:
    attained = int(HomingStatus.HOMING_ATTAINED | HomingStatus.TARGET_REACHED)
    assert homing_outcome(0x0027 | attained) is True
    assert homing_outcome(0x0027 | int(HomingStatus.HOMING_ERROR)) is False
    assert homing_outcome(0x0027 | int(HomingStatus.HOMING_ATTAINED)) is None


def _true_and_read(
    cfg: ExohilConfig, config_dir: Path
) -> tuple[tuple[float, float], tuple[float, float]]:
    clock = SimClock()
    daemon = build_daemon(cfg, config_dir, None, clock, clock.wait)
    try:
        daemon.loop.run(max_ticks=200)
        assert daemon.emulator_runner is not None
        x = daemon.emulator_runner.emulator.state
        fb = daemon.core.feedback
        return (x.q1_rad, x.q2_rad), (fb[0].position_rad, fb[1].position_rad)
    finally:
        daemon.close()


@pytest.mark.slow
def test_the_whole_bring_up_makes_the_daemon_read_the_joints(tmp_path: Path) -> None:
    """emulated_bringup.yaml: the shoulder drive's zero at -0.9 rad, the elbow drive mirrored
    with its zero at 3 rad. Refused at first; the sign check finds the elbow reversed and
    writes it; zero both joints; then check passes, the daemon reads the true angles, and an
    operator arm tracks with no fault."""
    path = _config(tmp_path, "emulated_bringup.yaml")
    cfg = load_config(path)
    with pytest.raises(ConfigError, match=r"does not exist and drives\.calibration\.required"):
        check_config(cfg, tmp_path)
    lines: list[str] = []
    options = MonitorOptions(sign_check=True, write=True, emulate_hand=True, duration_s=30.0)
    code = run_monitor(cfg, path, options, lines.append)
    assert code == 0, lines
    assert any("q1 increased" in line and "sign OK" in line for line in lines), lines
    assert any("q2 moved" in line and "REVERSED" in line for line in lines), lines
    with pytest.raises(ConfigError, match="joint 1 was never zeroed"):
        check_config(cfg, tmp_path)
    for joint in (0, 1):
        zero_joint(cfg, tmp_path, joint, None, False, "test")
    checked = check_config(cfg, tmp_path)
    assert any("joint 2: q = +3.0000 rad - drive" in line for line in checked.calibration)
    true_q, read_q = _true_and_read(cfg, tmp_path)
    assert read_q == pytest.approx(true_q, abs=2e-3)
    clock = SimClock()
    daemon = build_daemon(cfg, tmp_path, None, clock, clock.wait)
    try:
        daemon.loop.run(max_ticks=300)
        future = daemon.loop.request(Event.ARM)
        daemon.loop.run(max_ticks=3000)
        assert future.result(timeout=0) == "armed"
        assert daemon.core.mode is Mode.ARMED and daemon.core.faults == [], daemon.core.faults
    finally:
        daemon.close()


@pytest.mark.slow
def test_a_wrong_sign_left_in_place_is_positive_feedback(tmp_path: Path) -> None:
    """The reason for the refusal: the same bring-up with the elbow's sign left at +1 (zeroed
    but never sign-checked, the check overridden by `required: false`) arms and then runs
    away from its reference until the supervisor trips."""
    path = _config(
        tmp_path, "emulated_bringup.yaml", {"drives": {"calibration": {"required": False}}}
    )
    cfg = load_config(path)
    for joint in (0, 1):
        zero_joint(cfg, tmp_path, joint, None, False, "test")
    clock = SimClock()
    daemon = build_daemon(cfg, tmp_path, None, clock, clock.wait)
    try:
        daemon.loop.run(max_ticks=300)
        daemon.loop.request(Event.ARM)
        daemon.loop.run(max_ticks=3000)
        assert daemon.core.mode is Mode.FAULT
        assert daemon.core.faults
    finally:
        daemon.close()


@pytest.mark.slow
def test_monitor_never_arms_and_commands_no_torque(tmp_path: Path) -> None:
    """``--enable``: the drives enter motor mode and get pure zero-torque commands (MIT
    Kp = Kd = 0); an arm request is refused."""
    path = _config(tmp_path, "emulated_human_arm_manual.yaml")
    clock = SimClock()
    daemon = build_daemon(load_config(path), CONFIG_DIR, None, clock, clock.wait, monitor="enable")
    try:
        daemon.loop.run(max_ticks=300)
        future = daemon.loop.request(Event.ARM)
        daemon.loop.run(max_ticks=2)
        with pytest.raises(Exception, match="exohil monitor never arms"):
            future.result(timeout=0)
        codec = daemon.core.session.codec
        assert isinstance(codec, MitCodec)
        assert daemon.core.last is not None
        lsb = max(d.ranges.command_torque_nm.resolution(12) for d in codec.drives)
        for frame in daemon.core.last.frames_out:
            command = codec.decode_command(frame)
            assert command is not None
            assert (command.torque_nm, command.kp_nm_per_rad, command.kd_nm_s_per_rad) == (
                pytest.approx(0.0, abs=lsb),  # 0 N·m encodes to within one LSB
                0.0,
                0.0,
            )
        assert daemon.emulator_runner is not None
        assert all(d.power_stage_on() for d in daemon.emulator_runner.emulator.drives)
    finally:
        daemon.close()


@pytest.mark.slow
def test_run_refuses_a_cia402_drive_that_is_not_the_calibrated_one(tmp_path: Path) -> None:
    """The start-up reads 0x1018 again: the unit zeroed passes, another unit on the same
    node id (its serial changed in the file, as a swapped drive would) is refused."""
    from exohil.daemon.startup import StartupError

    path = _config(
        tmp_path,
        "emulated_human_arm_cia402.yaml",
        {
            "drives": {"calibration": {"file": "cal.yaml", "zero_pose_rad": [-1.4, 0.6]}},
            "emulator": {"support": {"enabled": True}},
        },
    )
    cfg = load_config(path)
    zero_joint(cfg, tmp_path, 0, None, True, "test")
    daemon = build_daemon(cfg, tmp_path, None)
    try:
        lines = daemon.start_drives()
    finally:
        daemon.close()
    assert any("identity 0x1018" in line and "matches its calibration" in line for line in lines)
    cal_path = tmp_path / "cal.yaml"
    cal_path.write_text(
        cal_path.read_text(encoding="utf-8").replace("E0000001", "E0000099"), encoding="utf-8"
    )
    daemon = build_daemon(cfg, tmp_path, None)
    try:
        with pytest.raises(StartupError, match=r"another drive, zero it \(exohil zero --joint 1\)"):
            daemon.start_drives()
    finally:
        daemon.close()
