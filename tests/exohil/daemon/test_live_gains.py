"""`exohil ctl set` in lockstep: a gain change applies at a tick boundary, refused out of range."""

from collections.abc import Callable

import pytest
from daemon_support import Rig

from exohil.controllers.antsmc import Antsmc
from exohil.controllers.live import SetGain
from exohil.modes import Mode, TransitionError


def _step_torque(rig: Rig, controller: Antsmc) -> tuple[float, float]:
    """The torque ``controller`` gives on the last tick's inputs (feedback, reference, d̂)."""
    core = rig.daemon.core
    last = core.last
    assert last is not None and last.reference is not None and last.control is not None
    fb0, fb1 = last.feedback
    state = last.control.d_hat
    assert state is not None
    out, _ = controller.step(
        last.t_s - core.reference_time_s,
        core.dt_s,
        (fb0.position_rad, fb1.position_rad),
        (fb0.velocity_rad_s, fb1.velocity_rad_s),
        last.reference,
        state,
    )
    return out.torque_nm


def test_a_gain_change_applies_from_the_tick_that_takes_it(
    rig_factory: Callable[..., Rig],
) -> None:
    """Queued between ticks, the change is answered by the next tick, whose torque is already
    the new controller's (the tick before was the old one's); it shows as a same-mode change
    with that tick, and the adaptive state carries over. (The drive's velocity, so the torque
    can be recomputed from the tick's feedback.)"""
    rig = rig_factory({"daemon": {"velocity_estimate": {"kind": "drive"}}})
    rig.run(max_ticks=400)
    core = rig.daemon.core
    assert core.mode is Mode.ARMED
    old = core.controller
    assert isinstance(old, Antsmc) and old.p.beta == (0.5, 0.5)
    assert _step_torque(rig, old) == core.last.control.torque_nm  # type: ignore[union-attr]
    d_hat_before = core.last.control.d_hat  # type: ignore[union-attr]
    future = rig.daemon.loop.request(SetGain("beta[1]", 0.8))
    assert not future.done()
    rig.run_more(1)
    assert future.result(timeout=0) == "set antsmc.beta: [0.5, 0.5] → [0.5, 0.8]"
    new = core.controller
    assert isinstance(new, Antsmc) and new.p.beta == (0.5, 0.8)
    tick = core.last.tick  # type: ignore[union-attr]
    assert _step_torque(rig, new) == core.last.control.torque_nm  # type: ignore[union-attr]
    assert _step_torque(rig, old) != core.last.control.torque_nm  # type: ignore[union-attr]
    change = core.changes[-1]
    assert (change.tick, change.old, change.new) == (tick, Mode.ARMED, Mode.ARMED)
    assert "gain antsmc.beta: [0.5, 0.5] → [0.5, 0.8]" in change.reason
    # d̂ of the new tick continues from the old controller's last step
    assert core.last.control.d_hat != core.controller.initial_state()  # type: ignore[union-attr]
    assert d_hat_before is not None


@pytest.mark.parametrize(
    ("request_", "message"),
    [
        (SetGain("beta", 2.5), r"set antsmc\.beta = 2\.5 is outside its range \[0\.2, 2\]"),
        (SetGain("d_hat_max", 10.0), r"not a live gain \(declared live: alpha2, beta, delta"),
    ],
)
def test_a_gain_outside_its_range_is_refused_and_nothing_changes(
    rig_factory: Callable[..., Rig], request_: SetGain, message: str
) -> None:
    rig = rig_factory()
    rig.run(max_ticks=300)
    core = rig.daemon.core
    before, changes = core.controller, len(core.changes)
    future = rig.daemon.loop.request(request_)
    rig.run_more(1)
    with pytest.raises(TransitionError, match=message):
        future.result(timeout=0)
    assert core.controller is before and len(core.changes) == changes
    assert core.mode is Mode.ARMED


def test_the_dashboard_event_log_shows_the_gain_change(rig_factory: Callable[..., Rig]) -> None:
    """The change reaches telemetry as a mode-change event: the events panel's text names the
    gain, old and new values and the tick, at INFO level."""
    from exohil.telemetry.columns import INFO, describe_event

    rig = rig_factory()
    rig.run(max_ticks=300)
    rig.daemon.loop.request(SetGain("sigma", 150.0))
    rig.run_more(1)
    change = rig.daemon.core.changes[-1]
    text, level = describe_event(change)
    assert level == INFO
    assert text == (
        "mode armed → armed: gain antsmc.sigma: [100, 100, 100] → [150, 150, 150] "
        f"(operator set, tick {change.tick})"
    )
