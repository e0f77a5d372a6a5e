"""The drive sessions: each received frame decoded once, folded as the codec folds it; the
frames each action writes.

The fold is checked against :func:`drives.codec.collect_feedback` (the codec's own per-joint
fold) on arbitrary frame sequences, valid and malformed, on the drives' feedback ids.
"""

from collections.abc import Sequence

from daemon_support import CONFIG_DIR
from hypothesis import given, settings
from hypothesis import strategies as st

from drives.canopen_ids import CobFunction, cob_id
from drives.cia402 import Cia402Codec
from drives.cia402_state import Cia402Command, Cia402State, StatusBits, statusword_for
from drives.codec import FeedbackPart, JointFeedback, collect_feedback
from drives.errors import DecodeError
from drives.frame import CanFrame
from drives.mit import MitCodec, MitCommand, MitSpecial, safe_stop_command
from exohil.config import load_config
from exohil.daemon.session import Cia402Session, DriveAction, MitSession
from exohil.protocols import build_codec

_MIT = build_codec(load_config(CONFIG_DIR / "emulated.yaml").drives, CONFIG_DIR)
_CIA = build_codec(load_config(CONFIG_DIR / "emulated_cia402.yaml").drives, CONFIG_DIR)
assert isinstance(_MIT, MitCodec) and isinstance(_CIA, Cia402Codec)


class CountingCia402Codec(Cia402Codec):
    """A CiA 402 codec that counts its decode calls."""

    def __init__(self, codec: Cia402Codec) -> None:
        super().__init__(codec.drives)
        self.decodes = 0

    def decode_tpdo1(self, frame: CanFrame):  # type: ignore[no-untyped-def]
        self.decodes += 1
        return super().decode_tpdo1(frame)

    def decode_feedback(self, frame: CanFrame) -> FeedbackPart:
        self.decodes += 1
        return super().decode_feedback(frame)


def _cia_frames() -> st.SearchStrategy[list[CanFrame]]:
    """Frames on the CiA 402 feedback ids (and one foreign id): valid statuswords, random
    payloads of the right and of wrong lengths."""
    ids = [*sorted(_CIA.feedback_ids), 0x123]
    tpdo1 = [cob_id(CobFunction.TPDO1, node) for node in _CIA.drive_ids]
    words = [statusword_for(s) for s in Cia402State]
    words += [w | int(StatusBits.WARNING) for w in words]
    valid_tpdo1 = st.builds(
        lambda i, w, t: CanFrame(i, w.to_bytes(2, "little") + t.to_bytes(2, "little", signed=True)),
        st.sampled_from(tpdo1),
        st.sampled_from(words),
        st.integers(-1000, 1000),
    )
    anything = st.builds(
        CanFrame,
        st.sampled_from(ids),
        st.one_of(
            st.binary(min_size=4, max_size=4),
            st.binary(min_size=8, max_size=8),
            st.binary(max_size=8),
        ),
    )
    return st.lists(st.one_of(valid_tpdo1, anything), max_size=12)


@settings(max_examples=300, deadline=None)
@given(ticks=st.lists(_cia_frames(), min_size=1, max_size=4))
def test_cia402_read_folds_as_the_codec_and_decodes_each_frame_once(
    ticks: list[list[CanFrame]],
) -> None:
    """Tick after tick, the session's feedback and undecodable count equal ``collect_feedback``'s,
    each frame is decoded exactly once, and each drive's tracked state is the one its last
    decodable TPDO1 reported."""
    codec = CountingCia402Codec(_CIA)
    session = Cia402Session(codec)
    previous: Sequence[JointFeedback] = (JointFeedback(), JointFeedback())
    states = [Cia402State.SWITCH_ON_DISABLED] * 2
    for frames in ticks:
        before = codec.decodes
        feedback = session.read(frames)
        assert codec.decodes - before == len(frames)
        expected = collect_feedback(_CIA, frames, previous)
        assert feedback.joints == expected.joints
        assert feedback.undecodable == len(expected.errors)
        previous = expected.joints
        for frame in frames:
            try:
                status = _CIA.decode_tpdo1(frame)
            except DecodeError:
                continue
            states[status.joint] = status.state
        assert session._states == states


def test_cia402_drive_enabled_is_unknown_until_operation_enabled_was_reached() -> None:
    """``drive_enabled`` is None while enabling, True once the drive reported OPERATION
    ENABLED and the daemon held it there, False when it then leaves."""
    session = Cia402Session(_CIA)
    enabled = statusword_for(Cia402State.OPERATION_ENABLED)
    disabled = statusword_for(Cia402State.SWITCH_ON_DISABLED)

    def tpdo1(word: int) -> list[CanFrame]:
        return [_CIA.encode_tpdo1(j, word, 0.0).frame for j in range(2)]

    assert session.read(tpdo1(enabled)).drive_enabled == (None, None)
    session.write(DriveAction.TORQUE, (0.0, 0.0))
    assert session.read(tpdo1(enabled)).drive_enabled == (True, True)
    assert session.read(tpdo1(disabled)).drive_enabled == (False, False)
    session.write(DriveAction.POLL)
    assert session.read(tpdo1(disabled)).drive_enabled == (None, None)


def test_cia402_write_sends_the_actions_controlwords_then_sync() -> None:
    """SAFE: QUICK STOP at zero torque; DISABLE: DISABLE VOLTAGE; POLL from SWITCH ON DISABLED:
    DISABLE VOLTAGE; ENABLE: SHUTDOWN (first step of the walk); each batch ends with SYNC."""
    session = Cia402Session(_CIA)
    expected = {
        DriveAction.SAFE: Cia402Command.QUICK_STOP,
        DriveAction.DISABLE: Cia402Command.DISABLE_VOLTAGE,
        DriveAction.POLL: Cia402Command.DISABLE_VOLTAGE,
        DriveAction.ENABLE: Cia402Command.SHUTDOWN,
    }
    for action, word in expected.items():
        frames = session.write(action, (5.0, -5.0)).frames
        assert len(frames) == 3 and frames[-1].arbitration_id == 0x080
        for frame in frames[:2]:
            setpoint = _CIA.decode_rpdo1(frame)
            assert (setpoint.controlword, setpoint.torque_nm) == (int(word), 0.0)


def test_mit_write_matches_the_codec_and_read_folds_as_the_codec() -> None:
    """The fixed frames are the codec's (passive poll, enter/exit motor mode, Kd-damped zero
    torque); TORQUE encodes the torques; read equals ``collect_feedback``."""
    session = MitSession(_MIT, 2.0)
    joints = range(2)
    assert session.write(DriveAction.POLL).frames == tuple(
        _MIT.encode_command(j, MitCommand()).frame for j in joints
    )
    assert session.write(DriveAction.ENABLE).frames == tuple(
        _MIT.encode_special(j, MitSpecial.ENTER_MOTOR_MODE) for j in joints
    )
    assert session.write(DriveAction.DISABLE).frames == tuple(
        _MIT.encode_special(j, MitSpecial.EXIT_MOTOR_MODE) for j in joints
    )
    assert session.write(DriveAction.SAFE).frames == tuple(
        _MIT.encode_command(j, safe_stop_command(2.0)).frame for j in joints
    )
    assert session.write(DriveAction.TORQUE, (1.0, -2.0)) == _MIT.encode_torques((1.0, -2.0))
    frames = [CanFrame(_MIT.drive_ids[0], bytes(3)), CanFrame(0, bytes(8))]
    feedback = session.read(frames)
    expected = collect_feedback(_MIT, frames, (JointFeedback(), JointFeedback()))
    assert feedback.joints == expected.joints
    assert feedback.undecodable == len(expected.errors)
    assert feedback.drive_enabled == (None, None)


def test_mit_support_is_feed_forward_torque_with_kd_and_no_stiffness() -> None:
    """SUPPORT on the AK10-9 v1.1 (p ±12.5 rad, v ±50 rad/s, Kp 0..500, Kd 0..5, τ ±65 N·m),
    Kd = 1 N·m·s/rad, τ = (3, −5) N·m: p = 0x8000 and v = 0x800 (zero), Kp = 0; kd =
    round(1·4095/5) = 819 = 0x333; t = (3 + 65)·4095/130 = 2142 = 0x85E, (−5 + 65)·4095/130 =
    1890 = 0x762. b5 = kd>>4 = 0x33, b6 = (kd&0xF)<<4 | t>>8 = 0x38 / 0x37, b7 = t&0xFF."""
    session = MitSession(_MIT, 1.0)
    batch = session.write(DriveAction.SUPPORT, (3.0, -5.0))
    assert batch.frames == (
        CanFrame(1, bytes.fromhex("80 00 80 00 00 33 38 5E")),
        CanFrame(2, bytes.fromhex("80 00 80 00 00 33 37 62")),
    )
    assert batch.clamped == frozenset()
    command = _MIT.decode_request(batch.frames[0]).payload
    assert isinstance(command, MitCommand) and command.kp_nm_per_rad == 0.0
    clamped = session.write(DriveAction.SUPPORT, (80.0, 0.0)).clamped
    assert clamped == frozenset({(0, "torque_nm")})


def test_cia402_support_keeps_operation_enabled_with_the_target_torque() -> None:
    """SUPPORT on drives in OPERATION ENABLED: ENABLE OPERATION (0x000F, never QUICK STOP) with
    the torque in ‰ of 1.3 N·m · 50 (1 ‰ = 65 mN·m): 6.5 N·m = 100 ‰ = 64 00, −1.3 N·m =
    −20 ‰ = EC FF; then SYNC. From SWITCH ON DISABLED it walks as TORQUE does (SHUTDOWN)."""
    session = Cia402Session(_CIA)
    first = session.write(DriveAction.SUPPORT, (6.5, -1.3)).frames
    assert [_CIA.decode_rpdo1(f).controlword for f in first[:2]] == [0x0006, 0x0006]
    enabled = statusword_for(Cia402State.OPERATION_ENABLED)
    session.read([_CIA.encode_tpdo1(j, enabled, 0.0).frame for j in range(2)])
    frames = session.write(DriveAction.SUPPORT, (6.5, -1.3)).frames
    assert frames == (
        CanFrame(0x201, bytes.fromhex("0F 00 64 00")),
        CanFrame(0x202, bytes.fromhex("0F 00 EC FF")),
        CanFrame(0x080, b""),
    )
