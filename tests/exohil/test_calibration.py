"""The joint calibration: the mapping both ways, the sessions applying it, the file's rules."""

import math
from pathlib import Path

import pytest
from exohil_support import CONFIG_DIR
from hypothesis import given
from hypothesis import strategies as st

from drives.codec import JointFeedback
from drives.mit import MitCodec, MitError, MitReply
from exohil.calibration import Calibration, JointCalibration
from exohil.calibration_file import (
    CalibrationParams,
    DriveIdentity,
    JointEntry,
    fresh_file,
    read_calibration,
    resolve_calibration,
    update_joint,
    with_sign,
    write_calibration,
)
from exohil.config import load_config
from exohil.daemon.session import DriveAction, MitSession, joint_feedback
from exohil.errors import ConfigError
from exohil.protocols import build_codec, configure_drives

signs = st.sampled_from((1, -1))
offsets = st.floats(-2 * math.pi, 2 * math.pi)
ratios = st.floats(0.1, 100.0)
values = st.floats(-100.0, 100.0)


@given(signs, offsets, ratios, values)
def test_position_round_trips_joint_drive_joint(sign: int, q0: float, n: float, q: float) -> None:
    cal = JointCalibration(sign, q0, n)
    assert cal.joint_position_rad(cal.drive_position_rad(q)) == pytest.approx(q, abs=1e-9)


@given(signs, offsets, ratios, values)
def test_velocity_and_torque_round_trip(sign: int, q0: float, n: float, x: float) -> None:
    cal = JointCalibration(sign, q0, n)
    assert cal.joint_velocity_rad_s(cal.drive_velocity_rad_s(x)) == pytest.approx(x, abs=1e-9)
    assert cal.joint_torque_nm(cal.drive_torque_nm(x)) == pytest.approx(x, abs=1e-9)


@given(signs, offsets, ratios, values, values)
def test_power_is_conserved(sign: int, q0: float, n: float, tau: float, w: float) -> None:
    """An ideal transmission: τ_drive·ṗ = τ_joint·q̇ (the torque map is the velocity map's
    dual), whatever the sign: a sign applied to one but not the other would break it."""
    cal = JointCalibration(sign, q0, n)
    drive_power = cal.drive_torque_nm(tau) * cal.drive_velocity_rad_s(w)
    assert drive_power == pytest.approx(tau * w, rel=1e-9, abs=1e-9)


@given(signs, offsets, ratios, st.floats(-1.0, 1.0))
def test_offset_for_makes_the_reading_read_the_pose(
    sign: int, q0: float, n: float, turns: float
) -> None:
    p = turns * math.pi * n  # the drive within half a joint turn of its zero
    cal = JointCalibration(sign, 0.0, n)
    zeroed = JointCalibration(sign, cal.offset_for(q0, p), n)
    assert zeroed.joint_position_rad(p) == pytest.approx(q0, abs=1e-9)


@pytest.mark.parametrize(
    ("kwargs", "key"),
    [({"sign": 0}, "sign"), ({"sign": True}, "sign"), ({"gear_ratio": 0.0}, "gear_ratio")],
)
def test_invalid_mapping_names_the_key(kwargs: dict[str, object], key: str) -> None:
    with pytest.raises(ConfigError) as info:
        JointCalibration(**kwargs)  # type: ignore[arg-type]
    assert info.value.key == key


def _mit() -> MitCodec:
    codec = build_codec(load_config(CONFIG_DIR / "emulated.yaml").drives, CONFIG_DIR)
    assert isinstance(codec, MitCodec)
    return codec


def test_mit_session_maps_feedback_and_commands() -> None:
    """Golden: joint 2 with sign -1, offset 0.5 rad, ratio 2. A reply of p = 1.0 rad,
    v = 2.0 rad/s, τ = 3.0 N·m reads q = 0.5 − 1.0/2 = 0.0 rad, q̇ = −1.0 rad/s,
    τ = −6.0 N·m; a joint torque of 4 N·m goes out as −2 N·m; the safe-stop Kd of 2 at the
    joint is 0.5 at the drive."""
    mit = _mit()
    cal = Calibration((JointCalibration(), JointCalibration(-1, 0.5, 2.0)))
    session = MitSession(mit, 2.0, cal)
    reply = mit.encode_reply(MitReply(mit.drive_ids[1], 1.0, 2.0, 3.0, 30.0, MitError.NONE)).frame
    fb = session.read([reply]).joints[1]
    # the codec's quantisation, in drive units, then mapped
    raw = mit.decode_reply(reply)
    assert fb.position_rad == pytest.approx(0.5 - raw.position_rad / 2.0)
    assert fb.velocity_rad_s == pytest.approx(-raw.velocity_rad_s / 2.0)
    assert fb.torque_nm == pytest.approx(-2.0 * raw.torque_nm)
    assert fb.position_rad == pytest.approx(0.0, abs=1e-3)
    out = session.write(DriveAction.TORQUE, (1.0, 4.0)).frames
    first, second = (mit.decode_command(f) for f in out)
    assert first is not None and second is not None
    assert first.torque_nm == pytest.approx(1.0, abs=0.02)
    assert second.torque_nm == pytest.approx(-2.0, abs=0.02)
    safe = mit.decode_command(session.write(DriveAction.SAFE).frames[1])
    assert safe is not None and safe.kd_nm_s_per_rad == pytest.approx(0.5, abs=0.01)


def test_identity_feedback_passes_through() -> None:
    fb = JointFeedback(1.0, 2.0, 3.0, fresh=True)
    assert joint_feedback(fb, JointCalibration()) is fb


_IDS = (DriveIdentity("mit", 1, "AK10-9-v1.1"), DriveIdentity("mit", 2, "AK10-9-v1.1"))


def _write(tmp_path: Path, **changes: object) -> Path:
    cal = fresh_file(_IDS, "test")
    cal = update_joint(cal, 1, "test", **changes)
    path = tmp_path / "calibration.yaml"
    write_calibration(path, cal)
    return path


def test_file_round_trips(tmp_path: Path) -> None:
    path = _write(tmp_path, sign=-1, offset_rad=0.25, zeroed_utc="2026-01-01T00:00:00Z")
    cal = read_calibration(path)
    assert cal.joints[1].sign == -1 and cal.joints[1].offset_rad == 0.25
    assert path.read_text(encoding="utf-8").startswith("# Joint calibration, written by `test`")
    resolved = resolve_calibration(CalibrationParams(file=path.name), tmp_path, _IDS)
    assert resolved.calibration.joints[1] == JointCalibration(-1, 0.25, 1.0)


def test_another_drive_is_refused(tmp_path: Path) -> None:
    path = _write(tmp_path, sign=-1)
    other = (_IDS[0], DriveIdentity("mit", 3, "AK10-9-v1.1"))
    with pytest.raises(ConfigError, match=r"joint 2 was calibrated on mit drive 2 .*drive 3"):
        resolve_calibration(CalibrationParams(file=path.name), tmp_path, other)


def test_required_refuses_missing_file_and_unchecked_joints(tmp_path: Path) -> None:
    with pytest.raises(ConfigError, match=r"does not exist and drives\.calibration\.required"):
        resolve_calibration(CalibrationParams("calibration.yaml", required=True), tmp_path, _IDS)
    with pytest.raises(ConfigError, match=r"required \(drives.calibration.required\) but no file"):
        resolve_calibration(CalibrationParams(None, required=True), tmp_path, _IDS)
    path = _write(tmp_path, zeroed_utc="2026-01-01T00:00:00Z")
    with pytest.raises(ConfigError, match="joint 1 was never sign-checked or zeroed"):
        resolve_calibration(CalibrationParams(path.name, required=True), tmp_path, _IDS)


def test_a_missing_optional_file_warns(tmp_path: Path) -> None:
    resolved = resolve_calibration(CalibrationParams("calibration.yaml"), tmp_path, _IDS)
    assert resolved.calibration.is_identity
    assert "does not exist yet" in resolved.warnings[0]


def test_bad_key_in_the_file_is_named(tmp_path: Path) -> None:
    path = _write(tmp_path)
    path.write_text(path.read_text(encoding="utf-8").replace("gear_ratio", "gear"), "utf-8")
    with pytest.raises(ConfigError) as info:
        read_calibration(path)
    assert info.value.key == "drives.calibration.file"
    assert "calibration.joints[0].gear: unknown key" in str(info.value)


def test_drive_ranges_are_held_in_joint_units(tmp_path: Path) -> None:
    """The limits check sees the drive's torque range times the ratio, its position range
    through the mapping."""
    cfg = load_config(CONFIG_DIR / "emulated.yaml")
    plain = configure_drives(cfg.drives, CONFIG_DIR).drive_ranges
    _write(tmp_path, sign=-1, offset_rad=0.5, gear_ratio=2.0)
    params = cfg.drives.__class__(
        protocol=cfg.drives.protocol,
        mit=cfg.drives.mit,
        cia402=cfg.drives.cia402,
        calibration=CalibrationParams("calibration.yaml"),
    )
    # presets resolve beside the config, else in the shipped folder
    mapped = configure_drives(params, tmp_path).drive_ranges
    assert mapped[1].torque_nm == pytest.approx(2.0 * plain[1].torque_nm)
    lo, hi = plain[1].position_rad
    assert mapped[1].position_rad == pytest.approx((0.5 - hi / 2.0, 0.5 - lo / 2.0))
    assert mapped[0] == plain[0]


def test_a_flipped_sign_recomputes_the_offset_from_the_recorded_zero() -> None:
    """Zeroed at q = 1.5 rad where the drive read 0.2 rad (offset 1.3 with sign +1): flipped
    to -1, the offset becomes 1.5 + 0.2 = 1.7, so the zero pose still reads 1.5; without a
    recorded zero the joint must be zeroed again."""
    entry = JointEntry(_IDS[0], 1, 1.3, 1.0, zeroed_utc="t", zero_pose_rad=1.5, zero_drive_rad=0.2)
    flipped = with_sign(entry, -1, "now")
    assert flipped.offset_rad == pytest.approx(1.7)
    assert flipped.mapping().joint_position_rad(0.2) == pytest.approx(1.5)
    assert flipped.zeroed_utc == "t" and flipped.sign_checked_utc == "now"
    bare = with_sign(JointEntry(_IDS[0], 1, 1.3, zeroed_utc="t"), -1, "now")
    assert bare.zeroed_utc is None and bare.sign == -1
    assert with_sign(entry, 1, "now").offset_rad == 1.3
