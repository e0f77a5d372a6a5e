"""Thermal protection closed loop: the emulated winding heats by I²R under the controller's
torque, the drive reports it (MIT reply byte 6, whole °C), the supervisor derates the torque
limit from ``safety.thermal.warning_c`` and faults at ``limit_c``.

A warm start (``emulator.drive.initial_temperature_c``) and a short thermal time constant (a
thermal presets file of the test's own) make it happen in a second of simulated time; the
shoulder of the paper's arm holds 10-50 N·m against gravity.
"""

from collections.abc import Callable
from pathlib import Path

import pytest
import yaml
from daemon_support import (
    Rig,
    TickFrames,
    assert_detected,
    assert_safe_stop,
    assert_torque_within_limits,
    first_tick,
    reaction_target,
)

from drives.mit import MitReply
from exohil.daemon.ctl import status
from exohil.modes import Event, Mode, TransitionError
from exohil.safety import FaultKind
from exohil.thermal import ThermalLimits, torque_scale

_FAST_SHOULDER = {
    "loss_resistance_ohm": 0.15,
    "torque_constant_nm_per_a": 0.86,
    "thermal_resistance_k_per_w": 2.0,
    "thermal_time_constant_s": 1.0,
    "max_winding_c": 100.0,
}


def _overrides(tmp_path: Path) -> dict[str, object]:
    path = tmp_path / "thermal.yaml"
    path.write_text(
        yaml.safe_dump(
            {"AK10-9-v1.1": {"source": "test: 1 s time constant", "thermal": _FAST_SHOULDER}}
        ),
        encoding="utf-8",
    )
    return {
        "drives": {"thermal_presets_file": str(path)},
        "emulator": {"drive": {"initial_temperature_c": 60.0}},
        "safety": {"thermal": {"warning_c": 62.0, "limit_c": 66.0}},
    }


def _temperatures(rig: Rig, rec: TickFrames) -> dict[int, float]:
    """The temperatures the drives' replies carried on the bus in one tick."""
    out = {}
    for frame in rec.replies:
        reply = rig.codec.decode_reply(frame)
        assert isinstance(reply, MitReply) and reply.temperature_c is not None
        out[rig.codec.drive_ids.index(reply.driver_id)] = reply.temperature_c
    return out


def test_a_heating_shoulder_is_derated_then_faults(
    rig_factory: Callable[..., Rig], tmp_path: Path
) -> None:
    """Fault: the shoulder's winding heats under load (60 °C at power-on, R_th 2 K/W, 1 s).

    Target: above 62 °C the torque the daemon commands on the shoulder stays within
    scale(T)·torque_max, scale = (66 − T) / 4, T the temperature the drive last reported
    (decided from the reply of tick k, on the bus at tick k + 1); the fault latches within
    TARGETS["motor_over_temperature"] of the first reply at 66 °C and safe torque follows within
    the reaction target; a reset is refused until the winding cooled below 62 °C."""
    rig = rig_factory(_overrides(tmp_path))
    core = rig.daemon.core
    rig.run(100)
    while not core.faults and len(rig.ticks) < 5000:
        rig.run_more(10)
    # still hot: a reset is refused naming the temperature, until it cooled below warning_c
    reset = rig.daemon.loop.request(Event.RESET)
    rig.run_more(3)
    still = r"joint 1: winding still 6\d\.0 °C \(a reset needs it below safety.thermal.warning_c 62"
    with pytest.raises(TransitionError, match=still):
        reset.result(timeout=0)
    rig.run_more(1000)
    limits = core.safety.thermal
    assert limits == ThermalLimits(62.0, 66.0)
    top = core.safety.joints[0].torque_max_nm
    hot = first_tick(rig, 0, lambda rec: _temperatures(rig, rec).get(0, 0.0) >= 66.0)
    fault = assert_detected(rig, FaultKind.MOTOR_OVER_TEMPERATURE, hot, joint=1)
    assert "winding 66.0 °C at or above safety.thermal.limit_c 66 °C" in fault.detail
    assert_safe_stop(rig, fault, until=None)
    assert rig.safe_tick_after(fault.tick) - fault.tick <= reaction_target(
        FaultKind.MOTOR_OVER_TEMPERATURE
    )
    # derating, from the bus: the command sent at tick k + 1 was decided on tick k's reply
    derated = 0
    reported: float | None = None
    by_tick = {rec.tick: rec for rec in rig.ticks}
    for k in range(min(by_tick) + 1, fault.tick):
        reported = _temperatures(rig, by_tick[k - 1]).get(0, reported)
        sent = by_tick[k].commands.get(0)
        if reported is None or sent is None or by_tick[k].mode != "armed":
            continue
        scale = torque_scale(limits, reported)
        assert abs(sent[0]) <= scale * top + 2 * rig.torque_lsb_nm, (k, reported, sent)
        if scale < 1.0:
            derated += 1
    assert derated > 20, "the shoulder was never derated before the fault"
    assert core.counters.thermal_derate_ticks >= derated
    scales = [r.decision.torque_scale[0] for r in rig.core_ticks.values() if r.tick < fault.tick]
    assert min(scales) < 0.5 and max(scales) == 1.0
    peak = core.counters.peak_temperature_c[0]
    assert peak is not None and peak >= 66.0
    assert_torque_within_limits(rig)
    assert core.mode is Mode.FAULT
    assert core.feedback[0].temperature_c is not None and core.feedback[0].temperature_c < 62.0
    reset = rig.daemon.loop.request(Event.RESET)
    rig.run_more(3)
    assert reset.result(timeout=0).startswith("reset")


def test_a_cool_run_is_never_derated(rig_factory: Callable[..., Rig]) -> None:
    """Normal running on the shipped presets (AK10-9: R_th 1 K/W, 300 s) from 25 °C: the
    windings warm by a fraction of a kelvin in a second, nothing is derated."""
    rig = rig_factory()
    rig.run(1200)
    core = rig.daemon.core
    assert core.faults == []
    assert core.counters.thermal_derate_ticks == 0
    p0, p1 = core.counters.peak_temperature_c
    assert p0 is not None and p1 is not None and 25.0 <= p0 < 27.0 and 25.0 <= p1 < 27.0


def test_status_reports_the_temperature_and_the_derating(
    rig_factory: Callable[..., Rig], tmp_path: Path
) -> None:
    """``exohil ctl status`` (its handler, in lockstep): each joint's reported temperature and
    the torque scale the supervisor applied in the last tick, and the thermal limits."""
    overrides = _overrides(tmp_path)
    overrides["emulator"] = {"drive": {"initial_temperature_c": 64.0}}
    rig = rig_factory(overrides)
    rig.run(40)
    answer = status(rig.daemon)
    assert answer["thermal"] == {"warning_c": 62.0, "limit_c": 66.0}
    joints = answer["joints"]
    assert isinstance(joints, list)
    shoulder = joints[0]
    assert 64.0 <= shoulder["temperature_c"] < 66.0
    limits = rig.daemon.core.safety.thermal
    assert shoulder["torque_scale"] == pytest.approx(
        torque_scale(limits, shoulder["temperature_c"])
    )
    assert 0.0 < shoulder["torque_scale"] <= 0.5
