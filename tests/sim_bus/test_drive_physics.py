"""Drive physics, unit level and pure: encoder, velocity estimate, torque loop, watchdog.

The watchdog tests drive a :class:`~sim_bus.emulator.PlantEmulator` directly (no bus): frames
go in with ``receive``, time moves one physics step at a time with ``advance``, and the applied
torque is read after every step, so the reaction time is measured to the physics step.
"""

import itertools
import math
import random
from pathlib import Path

import pytest
from hypothesis import given
from hypothesis import strategies as st
from sim_bus_support import TICK_S, load_rig_config

from drives.mit import MitCodec, MitCommand, MitSpecial
from drives.motor_thermal import MotorThermal
from exohil.arm_model import kinetic_energy_j, mass_matrix
from exohil.errors import ConfigError
from sim_bus.config import parse_emulator
from sim_bus.drive_physics import (
    DrivePhysicsParams,
    JointSensor,
    TorqueActuator,
    WindingTemperature,
    noisy,
)
from sim_bus.emulator import PlantEmulator
from sim_bus.factory import build_emulator
from sim_bus.faults import DriveFault
from sim_bus.mit_drive import MitEmulatedDrive

PHYSICS_DT_S = 0.0005
"""One physics step at the shipped 2 kHz."""

# -- encoder ------------------------------------------------------------------------------


@given(
    position_rad=st.floats(-20.0, 20.0, allow_nan=False),
    counts_per_rev=st.integers(4, 1 << 22),
)
def test_sensor_position_is_a_whole_number_of_counts_nearest_the_truth(
    position_rad: float, counts_per_rev: int
) -> None:
    """The reported position is k·2π/counts, within half a count of the true angle."""
    step = 2.0 * math.pi / counts_per_rev
    sensor = JointSensor(DrivePhysicsParams(encoder_counts_per_rev=counts_per_rev), position_rad)
    assert sensor.position_rad == sensor.counts * step
    assert abs(sensor.position_rad - position_rad) <= step / 2 * (1 + 1e-9)


def test_sensor_quantisation_step_is_two_pi_over_counts() -> None:
    """Moving by one count changes the reading by exactly 2π/counts; less than half does not."""
    counts_per_rev = 147456
    step = 2.0 * math.pi / counts_per_rev
    start = 1000 * step
    sensor = JointSensor(DrivePhysicsParams(encoder_counts_per_rev=counts_per_rev), start)
    sensor.update(start + 0.4 * step, 0.0, PHYSICS_DT_S)
    assert sensor.position_rad == pytest.approx(start, abs=1e-15)
    sensor.update(start + step, 0.0, PHYSICS_DT_S)
    assert sensor.position_rad - start == pytest.approx(step, rel=1e-9)
    sensor.update(start + 3 * step, 0.0, PHYSICS_DT_S)
    assert sensor.counts == 1003


@given(velocity_rad_s=st.floats(-30.0, 30.0, allow_nan=False))
def test_velocity_estimate_of_a_constant_velocity_ramp_converges(velocity_rad_s: float) -> None:
    """After the filter settles, every estimate is within one count per step of the true
    velocity and their mean within two counts over the averaging window (the estimate is
    the drive's observer: a low-pass of the joint velocity)."""
    p = DrivePhysicsParams()
    count = 2.0 * math.pi / p.encoder_counts_per_rev
    start = 0.3
    sensor = JointSensor(p, start)
    estimates = []
    for k in range(1, 401):
        sensor.update(start + velocity_rad_s * k * PHYSICS_DT_S, velocity_rad_s, PHYSICS_DT_S)
        estimates.append(sensor.velocity_rad_s)
    settled = estimates[100:]
    assert max(abs(v - velocity_rad_s) for v in settled) <= count / PHYSICS_DT_S
    mean = sum(settled) / len(settled)
    assert abs(mean - velocity_rad_s) <= 2 * count / (len(settled) * PHYSICS_DT_S)


def test_velocity_estimate_is_low_passed_at_the_configured_cut_off() -> None:
    """A velocity step reaches the estimate through a first-order filter at velocity_filter_hz."""
    p = DrivePhysicsParams(encoder_counts_per_rev=1 << 24, velocity_filter_hz=100.0)
    sensor = JointSensor(p, 0.0)
    velocity = 2.0
    sensor.update(velocity * PHYSICS_DT_S, velocity, PHYSICS_DT_S)
    blend = 1.0 - math.exp(-2.0 * math.pi * 100.0 * PHYSICS_DT_S)
    assert sensor.velocity_rad_s == pytest.approx(blend * velocity, rel=1e-3)
    assert sensor.velocity_rad_s < 0.5 * velocity


def test_encoder_jump_shifts_the_count() -> None:
    """``jump`` moves the reading by delta, to the nearest count."""
    p = DrivePhysicsParams()
    sensor = JointSensor(p, 0.5)
    before = sensor.position_rad
    sensor.jump(0.25)
    assert sensor.position_rad - before == pytest.approx(0.25, abs=2 * math.pi / 147456)


# -- torque loop --------------------------------------------------------------------------


@given(demand_nm=st.floats(-1000.0, 1000.0, allow_nan=False))
def test_torque_saturates_at_the_limit_and_counts_saturations(demand_nm: float) -> None:
    """Applied torque is the demand clipped to ±limit; each clipped step is counted."""
    limit = 40.0
    actuator = TorqueActuator(
        DrivePhysicsParams(torque_limit_nm=limit, current_loop_time_constant_s=0.0)
    )
    for _ in range(3):
        applied = actuator.step(demand_nm, PHYSICS_DT_S)
    assert applied == max(-limit, min(limit, demand_nm))
    assert actuator.saturations == (3 if abs(demand_nm) > limit else 0)


def test_saturation_with_lag_settles_at_the_limit() -> None:
    """With the current loop lag, an excessive demand converges to the limit, not beyond."""
    actuator = TorqueActuator(DrivePhysicsParams(torque_limit_nm=50.0))
    for _ in range(200):
        actuator.step(-80.0, PHYSICS_DT_S)
    assert actuator.applied_nm == pytest.approx(-50.0, rel=1e-9)
    assert actuator.applied_nm >= -50.0
    assert actuator.saturations == 200


def test_current_loop_reaches_63_percent_after_one_time_constant() -> None:
    """First-order lag: 1 − e⁻¹ of a step after τ, not yet one sub-step before."""
    tau = 0.0003
    steps = 30
    actuator = TorqueActuator(DrivePhysicsParams(current_loop_time_constant_s=tau))
    history = [actuator.step(10.0, tau / steps) for _ in range(steps)]
    assert history[-1] / 10.0 == pytest.approx(1.0 - math.exp(-1.0), rel=1e-12)
    assert history[-1] / 10.0 >= 0.632
    assert history[-2] / 10.0 < 0.632
    assert all(b > a for a, b in itertools.pairwise(history))


def test_zero_time_constant_applies_the_demand_at_once_and_reset_zeroes() -> None:
    """τ = 0: applied = demand in one step; ``reset`` drops the torque to 0."""
    actuator = TorqueActuator(DrivePhysicsParams(current_loop_time_constant_s=0.0))
    assert actuator.step(7.5, PHYSICS_DT_S) == 7.5
    actuator.reset()
    assert actuator.applied_nm == 0.0


# -- noise and validation -----------------------------------------------------------------


def test_noise_is_off_without_a_draw_and_gaussian_with_a_sigma() -> None:
    """σ = 0 returns the value and leaves the generator untouched; σ > 0 has that spread."""
    rng = random.Random(3)
    state = rng.getstate()
    assert noisy(1.25, 0.0, rng) == 1.25
    assert rng.getstate() == state
    draws = [noisy(1.0, 0.01, rng) - 1.0 for _ in range(4000)]
    mean = sum(draws) / len(draws)
    std = math.sqrt(sum((d - mean) ** 2 for d in draws) / len(draws))
    assert abs(mean) < 0.001
    assert std == pytest.approx(0.01, rel=0.05)


@pytest.mark.parametrize(
    ("kwargs", "key"),
    [
        ({"encoder_counts_per_rev": 3}, "encoder_counts_per_rev"),
        ({"velocity_filter_hz": 0.0}, "velocity_filter_hz"),
        ({"position_noise_rad": -1e-3}, "position_noise_rad"),
        ({"velocity_noise_rad_s": math.nan}, "velocity_noise_rad_s"),
        ({"torque_limit_nm": 0.0}, "torque_limit_nm"),
        ({"current_loop_time_constant_s": -1.0}, "current_loop_time_constant_s"),
        ({"command_timeout_s": 0.0}, "command_timeout_s"),
    ],
)
def test_invalid_drive_physics_names_the_key(kwargs: dict[str, float], key: str) -> None:
    """Each invalid ``emulator.drive`` value raises ConfigError with its key."""
    with pytest.raises(ConfigError) as info:
        DrivePhysicsParams(**kwargs)  # type: ignore[arg-type]
    assert info.value.key == key


# -- drive-side watchdog ------------------------------------------------------------------


def _emulator_with(tmp_path: Path, drive: dict[str, object]) -> tuple[PlantEmulator, MitCodec]:
    """The rig's emulator at rest with ``emulator.drive`` settings overridden."""
    cfg, codec = load_rig_config(tmp_path, {"drive": drive})
    sc = cfg.scenario
    emulator = build_emulator(
        codec,
        MitEmulatedDrive.from_params,
        parse_emulator(cfg.emulator),
        cfg.arm,
        cfg.plant,
        sc.initial_position_rad,
        (0.0, 0.0),
    )
    return emulator, codec


def _instant_torque_emulator(
    tmp_path: Path, timeout_s: float | None
) -> tuple[PlantEmulator, MitCodec]:
    """An emulator whose torque loop has no lag, so applied torque is the drive's demand."""
    return _emulator_with(
        tmp_path, {"current_loop_time_constant_s": 0.0, "command_timeout_s": timeout_s}
    )


def _command(emulator: PlantEmulator, codec: MitCodec, torque_nm: float) -> float:
    """Deliver a torque command to joint 0 now; return the torque the drive decodes."""
    frame = codec.encode_command(0, MitCommand(torque_nm=torque_nm)).frame
    emulator.receive(frame)
    payload = codec.decode_request(frame).payload
    assert isinstance(payload, MitCommand)
    return payload.torque_nm


def test_watchdog_zeroes_torque_within_one_physics_step_after_the_timeout(
    tmp_path: Path,
) -> None:
    """No command for command_timeout_s: the first step with zero torque starts in
    (timeout, timeout + one physics period] after the last command, and the torque is held
    at the command until then; the next command restores it without re-entering motor mode."""
    timeout_s = 0.02
    emulator, codec = _instant_torque_emulator(tmp_path, timeout_s)
    h = emulator.physics_period_s
    emulator.receive(codec.encode_special(0, MitSpecial.ENTER_MOTOR_MODE))
    emulator.advance(TICK_S)
    commanded_at = emulator.now_s
    torque = _command(emulator, codec, 5.0)
    zero_at = None
    held = []
    while emulator.now_s < commanded_at + 3 * timeout_s:
        step_start = emulator.now_s
        emulator.advance(h)
        applied = emulator.applied_torques_nm()[0]
        if applied == 0.0:
            zero_at = step_start
            break
        held.append(applied)
    assert zero_at is not None, "the watchdog never zeroed the torque"
    reaction_s = zero_at - commanded_at
    assert timeout_s < reaction_s <= timeout_s + h + 1e-9
    assert held and all(a == torque for a in held)
    assert emulator.drives[0].hw.watchdog_trips == 1
    for _ in range(5):
        emulator.advance(h)
        assert emulator.applied_torques_nm()[0] == 0.0
    torque = _command(emulator, codec, -3.0)
    emulator.advance(h)
    assert emulator.applied_torques_nm()[0] == torque
    drive = emulator.drives[0]
    assert isinstance(drive, MitEmulatedDrive)
    assert drive.motor_mode


def test_watchdog_counts_one_trip_per_expiry(tmp_path: Path) -> None:
    """Two silences of the daemon, two trips; commands in between keep the torque on."""
    emulator, codec = _instant_torque_emulator(tmp_path, 0.01)
    emulator.receive(codec.encode_special(0, MitSpecial.ENTER_MOTOR_MODE))
    for _ in range(2):
        for _ in range(20):
            _command(emulator, codec, 2.0)
            emulator.advance(TICK_S)
            assert emulator.applied_torques_nm()[0] != 0.0
        emulator.advance(0.03)
        assert emulator.applied_torques_nm()[0] == 0.0
    assert emulator.drives[0].hw.watchdog_trips == 2


@pytest.mark.parametrize("stall_s", [0.15, 0.4])
def test_one_long_advance_is_the_same_physics_as_many_steps(tmp_path: Path, stall_s: float) -> None:
    """A stalled daemon's loop advances its in-process emulator by the whole stall in one call:
    it sub-steps the physics at the physics rate, and the drive watchdog trips inside the
    advance (one trip, zero torque at the end), exactly as when the same time passes one
    physics step at a time (same plant state to rounding, same emulator time)."""
    runs = []
    for one_call in (True, False):
        emulator, codec = _instant_torque_emulator(tmp_path, 0.02)
        emulator.receive(codec.encode_special(0, MitSpecial.ENTER_MOTOR_MODE))
        emulator.advance(TICK_S)
        _command(emulator, codec, 5.0)
        h = emulator.physics_period_s
        if one_call:
            emulator.advance(stall_s)
        else:
            for _ in range(round(stall_s / h)):
                emulator.advance(h)
        assert emulator.drives[0].hw.watchdog_trips == 1
        assert emulator.applied_torques_nm()[0] == 0.0
        runs.append((emulator.now_s, emulator.state))
    (t_one, x_one), (t_steps, x_steps) = runs
    assert t_one == pytest.approx(t_steps, abs=1e-12)
    assert x_one.q1_rad == pytest.approx(x_steps.q1_rad, abs=1e-9)
    assert x_one.q2_rad == pytest.approx(x_steps.q2_rad, abs=1e-9)
    assert x_one.w1_rad_s == pytest.approx(x_steps.w1_rad_s, abs=1e-9)


def test_watchdog_disabled_holds_the_last_command(tmp_path: Path) -> None:
    """``command_timeout_s: null`` turns the watchdog off: the torque stays on."""
    emulator, codec = _instant_torque_emulator(tmp_path, None)
    emulator.receive(codec.encode_special(0, MitSpecial.ENTER_MOTOR_MODE))
    emulator.advance(TICK_S)
    torque = _command(emulator, codec, 4.0)
    emulator.advance(0.2)
    assert emulator.applied_torques_nm()[0] == torque
    assert emulator.drives[0].hw.watchdog_trips == 0


# -- holding brake ------------------------------------------------------------------------


def _braked_emulator(tmp_path: Path, brake: bool) -> tuple[PlantEmulator, MitCodec]:
    return _emulator_with(tmp_path, {"holding_brake": brake})


def test_without_a_brake_an_undriven_arm_falls_under_gravity(tmp_path: Path) -> None:
    emulator, _ = _braked_emulator(tmp_path, brake=False)
    start = emulator.state
    emulator.advance(0.5)
    assert abs(emulator.state.q1_rad - start.q1_rad) > 0.05


def test_a_holding_brake_holds_the_arm_until_its_drive_is_enabled(tmp_path: Path) -> None:
    """Both brakes engaged (no motor mode): the pose is held exactly. Joint 1's drive enters
    motor mode: joint 1 moves (gravity, zero torque) while joint 2 stays held. Leaving motor
    mode engages the brake again: joint 1 stops at once and stays where it is."""
    emulator, codec = _braked_emulator(tmp_path, brake=True)
    start = emulator.state
    emulator.advance(2.0)
    assert emulator.state == start
    emulator.receive(codec.encode_special(0, MitSpecial.ENTER_MOTOR_MODE))
    for _ in range(300):
        _command(emulator, codec, 0.0)
        emulator.advance(TICK_S)
    moved = emulator.state
    assert abs(moved.q1_rad - start.q1_rad) > 0.01 and moved.w1_rad_s != 0.0
    assert (moved.q2_rad, moved.w2_rad_s) == (start.q2_rad, 0.0)
    emulator.receive(codec.encode_special(0, MitSpecial.EXIT_MOTOR_MODE))
    emulator.advance(PHYSICS_DT_S)
    stopped = emulator.state
    assert stopped.w1_rad_s == 0.0
    emulator.advance(1.0)
    assert emulator.state == stopped


def test_one_brake_engaging_on_a_moving_arm_keeps_the_other_joints_momentum(
    tmp_path: Path,
) -> None:
    """Both joints swinging, then joint 1's drive faults (its brake engages): joint 1 stops and
    joint 2's generalized momentum m12·w1 + m22·w2 carries over — no energy from nowhere."""
    emulator, codec = _braked_emulator(tmp_path, brake=True)
    for j in (0, 1):
        emulator.receive(codec.encode_special(j, MitSpecial.ENTER_MOTOR_MODE))
    for _ in range(200):
        for j in (0, 1):
            emulator.receive(codec.encode_command(j, MitCommand(torque_nm=0.0)).frame)
        emulator.advance(TICK_S)
    x = emulator.state
    assert x.w1_rad_s != 0.0 and x.w2_rad_s != 0.0
    arm = emulator.plant.arm
    _, m12, m22 = mass_matrix(arm, x.q2_rad)
    emulator.set_drive_fault(0, DriveFault.OVER_CURRENT)
    emulator.advance(PHYSICS_DT_S * 1e-6)  # one physics step of negligible length
    y = emulator.state
    assert y.w1_rad_s == 0.0
    assert y.w2_rad_s == pytest.approx(x.w2_rad_s + m12 / m22 * x.w1_rad_s, rel=1e-3)
    assert kinetic_energy_j(arm, y.q2_rad, 0.0, y.w2_rad_s) <= kinetic_energy_j(
        arm, x.q2_rad, x.w1_rad_s, x.w2_rad_s
    )


def test_the_winding_heats_by_i2r_and_the_drive_trips_itself_with_hysteresis() -> None:
    """The emulated winding follows the motor's first-order model (drives.motor_thermal) under
    the applied torque; at max_winding_c the drive's own protection trips (True once), and
    clears (False once) only 10 K below it; without a model it stays at ambient."""
    motor = MotorThermal(0.15, 0.86, 2.0, 1.0, 100.0)
    params = DrivePhysicsParams(initial_temperature_c=95.0)
    winding = WindingTemperature(params, motor)
    events = []
    for _ in range(2000):  # 1 s at 40 N·m: towards 25 + 2 * 0.15 * (40 / 0.86)² ≈ 674 °C
        event = winding.step(40.0, 0.0005)
        if event is not None:
            events.append(event)
    assert events == [True] and winding.tripped
    expected = motor.step_c(95.0, 25.0, 40.0, 1.0)
    assert winding.temperature_c == pytest.approx(expected, rel=1e-9)
    while winding.temperature_c >= 90.0:
        assert winding.step(0.0, 0.001) in (None, False)
    assert not winding.tripped
    still = WindingTemperature(DrivePhysicsParams(ambient_temperature_c=30.0), None)
    assert still.step(50.0, 1.0) is None and still.temperature_c == 30.0
