"""A stop that holds: the safe-stop policy per fault class, from the bus and the true arm.

On the emulated human arm (config/emulated_human_arm.yaml: no holding brakes, the wearer's
arm) a fault whose feedback is trusted holds the last trusted pose with a gravity-compensated
PD (``safety.safe_stop.trusted: hold``): for several such faults at seeded random times no
joint of the emulator's TRUE state passes a hard limit, the held torque is torque- and
slew-limited on the bus, and the drives never leave motor mode. Faults of the feedback, the
drives or the bus support (``untrusted: support``): the joint in doubt gets the open-loop
support torque of its last trusted pose (its gravity torque where that is stable, a capped
descent torque where it is not) with the drive's Kd, the other is held, the drives stay in
motor mode and, below the horizontal, the true arm inside its hard limits; above it a frozen
elbow descends instead of running away; a feedback fault during a hold turns it into
support. With ``untrusted: damp`` they damp (zero torque + Kd, then exit motor mode) and the
arm falls. On the paper arm (brakes) the hold ends in a ramp-down and disable, and the
brakes hold.
"""

import itertools
import math
import random
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import pytest
from daemon_support import (
    CONFIG_DIR,
    ENTER_MOTOR_MODE,
    EXIT_MOTOR_MODE,
    Rig,
    assert_safe_stop,
    assert_slew_limited,
    assert_supports,
    assert_torque_within_limits,
    bus_records,
    in_doubt,
    last_tick,
    reaction_target,
    request,
)

from exohil.controllers.base import ControllerState, ControlOutput
from exohil.modes import Event
from exohil.references import RefSample
from exohil.safety import FaultKind
from sim_bus.faults import LinkFaults

pytestmark = pytest.mark.slow  # closed-loop lockstep runs, each over a second

HUMAN = str(CONFIG_DIR / "emulated_human_arm.yaml")
SEED = 20261216
#: Ticks the arm tracks before a fault can be injected (the 1 s approach, then motion).
EARLIEST, LATEST = 1500, 6500
#: Ticks the run goes on after the fault (the hold lasts until a reset: hold_s null).
AFTER = 2500


def _random_ticks(salt: int, n: int) -> list[int]:
    rng = random.Random(SEED + salt)
    return [rng.randrange(EARLIEST, LATEST) for _ in range(n)]


@dataclass
class _NanController:
    """Wraps the configured controller; from ``armed`` on its torque is NaN (a diverged law)."""

    inner: Any

    def __getattr__(self, name: str) -> Any:
        return getattr(self.inner, name)

    def step(
        self,
        t_s: float,
        dt_s: float,
        q: tuple[float, float],
        w: tuple[float, float],
        ref: RefSample,
        state: ControllerState,
    ) -> tuple[ControlOutput, ControllerState]:
        out, state = self.inner.step(t_s, dt_s, q, w, ref, state)
        return out._replace(torque_nm=(math.nan, out.torque_nm[1])), state


def _estop(rig: Rig) -> None:
    rig.daemon.loop.request(Event.ESTOP)


def _push(rig: Rig) -> None:
    """A push on the elbow: its true velocity jumps to 2.5 rad/s (velocity limit 2 rad/s)."""
    state = rig.emulator.state
    rig.emulator.state = state._replace(w2_rad_s=state.w2_rad_s - 2.5)


def _nan(rig: Rig) -> None:
    core = rig.daemon.core
    core.controller = _NanController(core.controller)  # type: ignore[assignment]


INJECT: dict[str, tuple[Callable[[Rig], None], FaultKind]] = {
    "estop": (_estop, FaultKind.OPERATOR_ESTOP),
    "push": (_push, FaultKind.VELOCITY_LIMIT),
    "controller_nan": (_nan, FaultKind.NON_FINITE),
}


def _human(overrides: dict[str, object] | None = None) -> dict[str, object]:
    return {"extends": HUMAN, **(overrides or {})}


def assert_within_hard_limits(rig: Rig, since: int) -> float:
    """No true joint angle from tick ``since`` on is outside its hard limits; return the
    smallest margin to them (rad)."""
    limits = [lim.position_hard_rad for lim in rig.daemon.cfg.safety.joints]
    margin = math.inf
    for tick, q in rig.true_q_rad.items():
        if tick < since:
            continue
        for j, (lo, hi) in enumerate(limits):
            assert lo <= q[j] <= hi, f"tick {tick}: true q{j + 1} = {q[j]:.4f} outside [{lo}, {hi}]"
            margin = min(margin, q[j] - lo, hi - q[j])
    return margin


def assert_holds(rig: Rig, fault_tick: int) -> None:
    """From the bus: after the fault, torque commands only (Kd = 0), never exit motor mode,
    torque- and slew-limited; the daemon stays in FAULT."""
    records = [r for t, r in sorted(bus_records(rig).items()) if t > fault_tick]
    assert records
    for rec in records[:-1]:  # the last record: the frames sent on closing (shutdown)
        assert rec.mode == "fault", f"tick {rec.tick}: mode {rec.mode}"
        assert rec.specials == [], f"tick {rec.tick}: special frames {rec.specials}"
        assert len(rec.commands) == 2, f"tick {rec.tick}: {rec.commands}"
        assert all(kd == 0.0 for _, kd in rec.commands.values()), f"tick {rec.tick}: Kd"
    assert_torque_within_limits(rig)
    assert_slew_limited(rig, [r for _, r in sorted(bus_records(rig).items())])


@pytest.mark.parametrize("name", sorted(INJECT))
def test_non_feedback_faults_hold_the_human_arm_inside_its_hard_limits(
    rig_factory: Callable[..., Rig], name: str
) -> None:
    """Each non-feedback fault at 3 seeded random times: the hold keeps every true joint
    inside its hard limits, 0.2 rad or more from them, for ``AFTER`` ticks after the fault."""
    inject, kind = INJECT[name]
    for fault_at in _random_ticks(sorted(INJECT).index(name), 3):
        rig = rig_factory(_human())
        rig.actions[fault_at] = inject
        rig.run(fault_at + AFTER)
        faults = rig.daemon.core.faults
        assert faults and faults[0].kind is kind, [(f.kind.value, f.detail) for f in faults]
        fault_tick = faults[0].tick
        assert fault_at <= fault_tick <= fault_at + 20
        assert "safe stop: hold" in rig.daemon.core.changes[-1].reason
        assert_holds(rig, fault_tick)
        # measured: at least 0.49 rad of margin on these 9 runs (damp: 0.27-1.19 rad past)
        assert assert_within_hard_limits(rig, fault_tick) > 0.2


def test_tracking_lost_by_a_bad_gain_holds(rig_factory: Callable[..., Rig]) -> None:
    """Computed torque with gains 100× too low cannot follow: tracking lost, then the hold
    keeps the arm inside its hard limits."""
    rig = rig_factory(
        _human(
            {
                "scenario": {"controller": "ctc"},
                "controllers": {"ctc": {"kp_per_s2": [1.0, 1.0], "kd_per_s": [0.2, 0.2]}},
            }
        )
    )
    rig.run(9000)
    faults = rig.daemon.core.faults
    assert faults and faults[0].kind is FaultKind.TRACKING_LOST, faults
    assert_holds(rig, faults[0].tick)
    assert assert_within_hard_limits(rig, faults[0].tick) > 0.0


DAMP_UNTRUSTED = {"safety": {"safe_stop": {"untrusted": "damp"}}}


def test_a_feedback_fault_on_the_human_arm_damps_with_untrusted_damp(
    rig_factory: Callable[..., Rig],
) -> None:
    """With ``untrusted: damp`` an encoder jump is damped: zero torque + Kd, then exit motor
    mode (the arm may fall)."""
    rig = rig_factory(_human(DAMP_UNTRUSTED))
    rig.actions[3000] = lambda r: r.emulator.encoder_jump(1, 0.3)
    rig.run(4000)
    fault = rig.daemon.core.faults[0]
    assert fault.kind is FaultKind.POSITION_JUMP
    assert_safe_stop(rig, fault)


def test_a_feedback_fault_during_a_hold_switches_to_damp_with_untrusted_damp(
    rig_factory: Callable[..., Rig],
) -> None:
    """``untrusted: damp``: estop (hold), then an encoder jump while holding: damp frames
    within the jump's reaction target, exit motor mode after the damping window, never
    re-enabled."""
    rig = rig_factory(_human(DAMP_UNTRUSTED))
    rig.actions[3000] = _estop
    rig.actions[3400] = lambda r: r.emulator.encoder_jump(1, 0.3)
    rig.run(4500)
    faults = rig.daemon.core.faults
    # (the arm then falls under damping: later velocity and hard-limit faults latch too)
    assert [f.kind for f in faults[:2]] == [FaultKind.OPERATOR_ESTOP, FaultKind.POSITION_JUMP]
    jump = faults[1]
    reasons = [c.reason for c in rig.daemon.core.changes if c.tick == jump.tick]
    # a 0.3 rad jump is also a position its velocity does not explain: both trip at once
    assert reasons == ["safe stop: hold → damp (position_jump, feedback_implausible)"], reasons
    records = bus_records(rig)
    cfg = rig.daemon.cfg
    kd = cfg.safety.fault_damping_nm_s_per_rad
    window = round(cfg.daemon.fault_damping_s * cfg.daemon.rate_hz)
    first_safe = rig.safe_tick_after(jump.tick)
    assert first_safe - jump.tick <= reaction_target(FaultKind.POSITION_JUMP)
    for t in range(first_safe, jump.tick + window):
        rec = records.get(t)
        if rec is None:
            continue
        assert rig.is_safe(rec) and all(abs(d - kd) < 0.01 for _, d in rec.commands.values()), (
            f"tick {t}: {rec.commands} is not zero torque + Kd {kd}"
        )
    exits = [t for t, r in records.items() if (0, EXIT_MOTOR_MODE) in r.specials]
    assert exits and jump.tick + window <= exits[0] <= jump.tick + window + 3, exits
    assert not any(
        s == ENTER_MOTOR_MODE for t, r in records.items() if t > 3000 for _, s in r.specials
    )


def test_the_human_arm_falls_past_its_limit_with_damp(rig_factory: Callable[..., Rig]) -> None:
    """Why the hold exists: the same estop with ``trusted: damp`` lets the unbraked arm fall
    past a hard limit."""
    rig = rig_factory(_human({"safety": {"safe_stop": {"trusted": "damp"}}}))
    rig.actions[3000] = _estop
    rig.run(3000 + AFTER)
    with pytest.raises(AssertionError, match="outside"):
        assert_within_hard_limits(rig, 3000)


def test_the_paper_arm_holds_then_ramps_down_and_its_brakes_hold(
    rig_factory: Callable[..., Rig],
) -> None:
    """The paper arm (holding brakes) with a 0.5 s hold and 0.5 s ramp: torque commands, then
    exit motor mode once; the true arm stays inside its hard limits throughout and after."""
    rig = rig_factory(
        {"safety": {"safe_stop": {"trusted": "hold", "hold_s": 0.5, "hold_ramp_s": 0.5}}}
    )
    rig.actions[2000] = _estop
    rig.run(4500)
    fault = rig.daemon.core.faults[0]
    records = bus_records(rig)
    exits = [t for t, r in sorted(records.items()) if t > fault.tick and r.specials]
    assert exits and fault.tick + 1000 <= exits[0] <= fault.tick + 1003, exits
    assert records[exits[0]].specials == [(0, EXIT_MOTOR_MODE), (1, EXIT_MOTOR_MODE)]
    for t in range(fault.tick + 1, exits[0]):
        rec = records.get(t)
        if rec is not None:
            assert all(kd == 0.0 for _, kd in rec.commands.values()), f"tick {t}"
    assert_torque_within_limits(rig)
    assert_within_hard_limits(rig, fault.tick)


def test_the_paper_arm_default_still_damps(rig_factory: Callable[..., Rig]) -> None:
    """config/emulated.yaml keeps ``trusted: damp`` (the default): the estop's frames are the
    damp frames, and the brakes hold the arm inside its hard limits after the disable."""
    rig = rig_factory()
    rig.actions[2000] = _estop
    rig.run(3500)
    fault = rig.daemon.core.faults[0]
    assert_safe_stop(rig, fault)
    assert_within_hard_limits(rig, fault.tick)


def test_a_reset_ends_the_hold_with_exit_motor_mode(rig_factory: Callable[..., Rig]) -> None:
    """An accepted reset during a hold (hold_s null) sends exit motor mode at once, then
    zero-torque polls only: the daemon is disarmed (READY) and holds nothing."""
    rig = rig_factory(_human())
    rig.actions[3000] = _estop
    rig.run(3500)
    reset = request(rig, Event.RESET, ticks=20)
    assert reset.result(timeout=0).startswith("reset"), reset.result(timeout=0)
    records = [r for t, r in sorted(bus_records(rig).items()) if t > 3500]
    exits = [r.tick for r in records if r.specials]
    assert len(exits) == 1, exits
    exit_rec = next(r for r in records if r.specials)
    assert sorted(exit_rec.specials) == [(0, EXIT_MOTOR_MODE), (1, EXIT_MOTOR_MODE)]
    before = [r for r in records if r.tick < exits[0]]
    assert all(kd == 0.0 for r in before for _, kd in r.commands.values())
    after = [r for r in records if r.tick > exits[0]]
    assert after and all(rig.is_safe(r) for r in after if r.commands)


# -- support: the faults whose feedback is not trusted ------------------------------------------


def _jump(joint: int, delta_rad: float) -> Callable[[Rig], None]:
    return lambda r: r.emulator.encoder_jump(joint, delta_rad)


def _lost_replies(r: Rig) -> None:
    """95 % of the replies lost: the daemon's feedback goes stale, the drives still hear it."""
    r.emulator.set_link_faults(LinkFaults(drop_rate_to_daemon=0.95))


def _error_frames(r: Rig) -> None:
    r.emulator.set_error_frames(1000.0)


def _below_horizontal(inject: Callable[[Rig], None]) -> Callable[[Rig], None]:
    """``inject`` at the first tick from now on at which the true forearm points below the
    horizontal (q1 + q2 < 0): there a constant gravity torque makes the pose a stable
    equilibrium (above it, the unsupported forearm sinks to the mirror pose below)."""

    def action(rig: Rig) -> None:
        state = rig.emulator.state
        if state.q1_rad + state.q2_rad < 0.0:
            inject(rig)
        else:
            rig.actions[rig.loop.tick_index + 1] = action

    return action


#: name: (injection, first fault kind); the drives go on applying the daemon's torque
UNTRUSTED: dict[str, tuple[Callable[[Rig], None], FaultKind]] = {
    "elbow_jump": (_jump(1, 0.3), FaultKind.POSITION_JUMP),
    "shoulder_jump": (_jump(0, -0.2), FaultKind.POSITION_JUMP),
    "lost_replies": (_lost_replies, FaultKind.STALE_FEEDBACK),
    "error_frames": (_error_frames, FaultKind.BUS_ERROR),
}


@pytest.mark.parametrize("name", sorted(UNTRUSTED))
def test_damp_class_faults_support_the_human_arm_inside_its_hard_limits(
    rig_factory: Callable[..., Rig], name: str
) -> None:
    """Each damp-class fault at 2 seeded random times (the first tick from there with the
    forearm below the horizontal): support frames on the bus (the support law's torque on the
    joints in doubt, Kd, motor mode kept) from the tick after the latch, and every true joint
    inside its hard limits for ``AFTER`` ticks (``untrusted: damp``: 0.1-0.5 rad past)."""
    inject, kind = UNTRUSTED[name]
    for fault_at in _random_ticks(10 + sorted(UNTRUSTED).index(name), 2):
        rig = rig_factory(_human())
        rig.actions[fault_at] = _below_horizontal(inject)
        rig.run(fault_at + 6000 + AFTER)
        faults = rig.daemon.core.faults
        assert faults and faults[0].kind is kind, [(f.kind.value, f.detail) for f in faults]
        fault = faults[0]
        assert fault_at <= fault.tick <= fault_at + 6000
        reasons = [c.reason for c in rig.daemon.core.changes if c.tick == fault.tick]
        assert any("safe stop: support" in r for r in reasons), reasons
        assert_supports(rig, fault)
        # measured: at least 0.56 rad of margin on these 8 runs
        assert assert_within_hard_limits(rig, fault.tick) > 0.2


#: Hidden motion of the frozen elbow: the true elbow this far beyond its frozen reading (rad),
#: inside ``safety.safe_stop.support_hidden_rad`` (0.1): 0.08 beyond the reading before the
#: check trips, and as much again as the check takes.
HIDDEN_RAD = 0.08


def _freeze_above_horizontal(rig: Rig) -> None:
    """At the first tick from now on with the true forearm at least 0.85 rad above the
    horizontal (q1 + q2 ≥ 0.85, near the top of the human arm's flexion, where plain gravity
    support was an unstable equilibrium 0.06-0.12 rad away), the elbow encoder freezes and
    the true elbow is moved ``HIDDEN_RAD`` further into flexion than the frozen reading
    (the motion a slow freeze hides before the check trips)."""
    state = rig.emulator.state
    if state.q1_rad + state.q2_rad >= 0.85:
        rig.emulator.set_stuck_encoder(1)
        rig.emulator.state = state._replace(q2_rad=state.q2_rad + HIDDEN_RAD)
    else:
        rig.actions[rig.loop.tick_index + 1] = _freeze_above_horizontal


def test_an_elbow_frozen_above_the_horizontal_descends_instead_of_running_away(
    rig_factory: Callable[..., Rig],
) -> None:
    """Fault: the elbow encoder freezes with the forearm above the horizontal and the true
    elbow 0.08 rad further flexed than its reading (hidden motion). The support must not drive
    it over the top into the flexion end (plain g(q*) does: here the true elbow reaches 20 rad
    within 3 s): the capped torque goes out, the true elbow turns back within 0.5 s no more
    than 0.1 rad beyond where it was at the latch, far inside its 2.5 rad hard limit, and
    descends. Not asserted, because no torque law without the elbow's position can give it:
    the extension limit (the swing below the horizontal is undamped but for friction, the
    drive's Kd acting on the frozen encoder's zero velocity; docs/safety.md)."""
    rig = rig_factory(_human())
    rig.actions[EARLIEST] = _freeze_above_horizontal
    rig.run(LATEST + 3000)
    faults = rig.daemon.core.faults
    assert faults and faults[0].kind is FaultKind.STUCK_ENCODER, faults[:1]
    fault = faults[0]
    reasons = [c.reason for c in rig.daemon.core.changes if c.tick == fault.tick]
    assert any("joint 2 open-loop" in r and "capped descent" in r for r in reasons), reasons
    at_latch = rig.true_q_rad[fault.tick][1]
    after = [q[1] for t, q in rig.true_q_rad.items() if fault.tick <= t <= fault.tick + 3000]
    assert len(after) > 2900
    peak = max(range(len(after)), key=after.__getitem__)
    # the elbow's momentum at the latch carries it on for a while (measured: 0.05 rad, 0.2 s)
    assert after[peak] <= at_latch + 0.1 and peak <= 500, (at_latch, after[peak], peak)
    assert after[peak] < rig.daemon.cfg.safety.joints[1].position_hard_rad[1] - 0.5
    assert min(after) < at_latch - 0.5  # it descends
    speed = max(abs(b - a) for a, b in itertools.pairwise(after)) * rig.daemon.cfg.daemon.rate_hz
    assert speed < 8.0  # measured: 4.9 rad/s at the bottom of the swing (plain g(q*): 14-18)


def test_a_feedback_fault_during_a_hold_turns_it_into_support(
    rig_factory: Callable[..., Rig],
) -> None:
    """Estop (hold, with the forearm below the horizontal), then an elbow encoder jump 0.4 s
    later: the hold becomes support with the elbow in doubt (its reading before the jump),
    within the jump's reaction target; the arm stays inside its hard limits."""

    def estop_then_jump(rig: Rig) -> None:
        _estop(rig)
        rig.actions[rig.loop.tick_index + 400] = _jump(1, 0.3)

    rig = rig_factory(_human())
    rig.actions[3000] = _below_horizontal(estop_then_jump)
    rig.run(7000 + AFTER)
    faults = rig.daemon.core.faults
    assert [f.kind for f in faults[:2]] == [FaultKind.OPERATOR_ESTOP, FaultKind.POSITION_JUMP]
    jump = faults[1]
    reasons = [c.reason for c in rig.daemon.core.changes if c.tick == jump.tick]
    assert len(reasons) == 1 and reasons[0].startswith("safe stop: hold → support"), reasons
    assert "joint 2 open-loop" in reasons[0]
    assert in_doubt(rig) == {1: (jump.tick, rig.core_ticks[jump.tick - 1].feedback[1].position_rad)}
    assert_supports(rig, jump)
    assert assert_within_hard_limits(rig, faults[0].tick) > 0.0


def test_support_ramps_down_after_hold_s_then_exits_motor_mode(
    rig_factory: Callable[..., Rig],
) -> None:
    """``hold_s`` 0.5 s, ``hold_ramp_s`` 0.5 s: support frames, the torque falling linearly to
    zero in the second half second, then exit motor mode once, 1 s after the fault."""
    rig = rig_factory(_human({"safety": {"safe_stop": {"hold_s": 0.5, "hold_ramp_s": 0.5}}}))
    rig.actions[3000] = _jump(1, 0.3)
    rig.run(4500)
    fault = rig.daemon.core.faults[0]
    assert fault.kind is FaultKind.POSITION_JUMP
    records = bus_records(rig)
    exits = [t for t, r in sorted(records.items()) if t > fault.tick and r.specials]
    assert exits and fault.tick + 1000 <= exits[0] <= fault.tick + 1003, exits
    assert records[exits[0]].specials == [(0, EXIT_MOTOR_MODE), (1, EXIT_MOTOR_MODE)]
    assert_supports(rig, fault, until=fault.tick + 500)
    elbow = [records[t].commands[1][0] for t in range(fault.tick + 500, exits[0])]
    lsb = rig.torque_lsb_nm
    assert all(b <= a + lsb for a, b in itertools.pairwise(elbow)), "the ramp must fall"
    assert abs(elbow[-1]) <= 0.05 * abs(elbow[0]) + lsb
    after = [r for t, r in records.items() if t > exits[0]]
    assert after and all(rig.is_safe(r) for r in after if r.commands)


def test_a_reset_ends_the_support_with_exit_motor_mode(rig_factory: Callable[..., Rig]) -> None:
    """Bus errors (support, both joints in doubt); once the bus is clean a reset is accepted
    and sends exit motor mode at once, then zero-torque polls: READY, nothing supported."""
    rig = rig_factory(_human())
    rig.actions[3000] = _error_frames
    rig.actions[3300] = lambda r: r.emulator.set_error_frames(0.0)
    rig.run(3500)
    fault = rig.daemon.core.faults[0]
    assert fault.kind is FaultKind.BUS_ERROR
    assert_supports(rig, fault, until=3300)
    reset = request(rig, Event.RESET, ticks=20)
    assert reset.result(timeout=0).startswith("reset"), reset.result(timeout=0)
    records = [r for t, r in sorted(bus_records(rig).items()) if t > 3500]
    exits = [r for r in records if r.specials]
    assert len(exits) == 1 and sorted(exits[0].specials) == [
        (0, EXIT_MOTOR_MODE),
        (1, EXIT_MOTOR_MODE),
    ], [r.specials for r in exits]
    after = [r for r in records if r.tick > exits[0].tick]
    assert after and all(rig.is_safe(r) for r in after if r.commands)
    assert rig.daemon.core.mode.value == "ready"


def test_an_exit_request_ends_the_support_with_exit_motor_mode(
    rig_factory: Callable[..., Rig],
) -> None:
    """SIGINT/SIGTERM during support (hold_s null): the loop finishes once the damping window
    after the fault is over (as a hold does) and the frames sent on closing are exit motor mode
    for both drives."""
    rig = rig_factory(_human())
    rig.actions[3000] = _jump(1, 0.3)
    rig.actions[3100] = lambda r: r.daemon.core.request_exit()
    rig.run(6000)
    fault = rig.daemon.core.faults[0]
    window = round(rig.daemon.cfg.daemon.fault_damping_s * rig.daemon.cfg.daemon.rate_hz)
    assert fault.tick + window <= last_tick(rig) <= fault.tick + window + 5, last_tick(rig)
    assert_supports(rig, fault)
    closing = bus_records(rig)[max(bus_records(rig))]
    assert sorted(closing.specials) == [(0, EXIT_MOTOR_MODE), (1, EXIT_MOTOR_MODE)]


def test_a_fault_before_arming_damps_whatever_the_policy(rig_factory: Callable[..., Rig]) -> None:
    """Hold and support keep enabled drives enabled; they never enable disabled ones. The
    human arm not armed (no auto-arm): the unbraked forearm falls, trips the velocity limit (a
    trusted fault) in READY, and the stop damps; no enter-motor-mode goes out."""
    rig = rig_factory(_human({"daemon": {"auto_arm": False}}))
    rig.run(1000)
    fault = rig.daemon.core.faults[0]
    assert fault.kind is FaultKind.VELOCITY_LIMIT
    change = next(c for c in rig.daemon.core.changes if c.tick == fault.tick)
    assert change.old.value == "ready" and change.reason.endswith("safe stop: damp"), change
    assert not any(s == ENTER_MOTOR_MODE for r in rig.ticks for _, s in r.specials)
