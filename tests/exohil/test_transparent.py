"""Transparency (gravity + friction compensation) and assist-as-needed."""

import math

import pytest

from exohil.arm_model import ArmParams, compile_arm, gravity_vector
from exohil.controllers.antsmc import Antsmc
from exohil.controllers.factory import build_controller
from exohil.controllers.live import LiveRange, SetGain
from exohil.controllers.params import (
    AntsmcParams,
    AssistParams,
    ControllersParams,
    TransparentParams,
)
from exohil.controllers.transparent import AssistAsNeeded, Transparent, assistance_weight
from exohil.errors import ConfigError
from exohil.references import RefSample

ARM = compile_arm(ArmParams())
FRICTION = TransparentParams(coulomb_nm=(0.3, 0.2), viscous_nm_s_per_rad=(0.2, 0.1))


def test_transparent_is_gravity_at_rest_and_adds_the_plant_friction_when_moving() -> None:
    ctl = Transparent(ARM, FRICTION)
    q = (0.7, 0.4)
    g = gravity_vector(ARM, *q)
    out, state = ctl.step(0.0, 1e-3, q, (0.0, 0.0), RefSample(0, 0, 0, 0, 0, 0), ())
    assert out.torque_nm == g and state == ()
    fast = ctl.torque(q, (2.0, -3.0))  # |q̇| = 40 v_s: tanh = 1 to 1e-34
    assert fast[0] == pytest.approx(g[0] + 0.3 + 0.2 * 2.0, abs=1e-12)
    assert fast[1] == pytest.approx(g[1] - 0.2 - 0.1 * 3.0, abs=1e-12)
    slow = ctl.torque(q, (0.05, 0.0))  # at v_s: tanh(1) of F_c
    assert slow[0] == pytest.approx(g[0] + 0.3 * math.tanh(1.0) + 0.2 * 0.05, abs=1e-12)
    assert not ctl.tracks_reference and not ctl.adaptive


def test_transparent_scales_and_checks_its_scales() -> None:
    half = Transparent(ARM, TransparentParams(coulomb_nm=(1.0, 1.0), friction_scale=0.5))
    g = gravity_vector(ARM, 0.7, 0.4)
    assert half.torque((0.7, 0.4), (10.0, 10.0))[0] == pytest.approx(g[0] + 0.5, abs=1e-12)
    with pytest.raises(ConfigError, match="friction_scale"):
        TransparentParams(friction_scale=1.2)


@pytest.mark.parametrize(
    ("error", "weight"),
    [(0.0, 0.0), (0.05, 0.0), (-0.05, 0.0), (0.075, 0.5), (-0.075, 0.5), (0.1, 1.0), (3.0, 1.0)],
)
def test_assistance_weight_is_a_smoothstep_beyond_the_deadband(error: float, weight: float) -> None:
    assert assistance_weight(error, 0.05, 0.05) == pytest.approx(weight, abs=1e-15)


def _assist(level: float = 1.0) -> AssistAsNeeded:
    antsmc = Antsmc.create(ARM, AntsmcParams(d_hat_initial=(2.0, 5.0, 9.0), sigma=(10.0,) * 3))
    p = AssistParams(level=level, live=(LiveRange("level", 0.0, 1.0),))
    return AssistAsNeeded.create(ARM, FRICTION, antsmc, p)


def test_within_the_deadband_the_wearer_leads_and_d_hat_stays() -> None:
    ctl = _assist()
    q, w = (0.7, 0.4), (0.3, -0.2)
    ref = RefSample(0.7 + 0.03, 0.4 - 0.04, 0.0, 0.0, 0.0, 0.0)
    out, state = ctl.step(0.0, 1e-3, q, w, ref, ctl.initial_state())
    assert out.torque_nm == Transparent(ARM, FRICTION).torque(q, w)
    assert state == ctl.initial_state() and out.switching_nm == (0.0, 0.0)


def test_far_outside_at_full_level_it_is_antsmc() -> None:
    ctl = _assist()
    q, w = (0.7, 0.4), (0.3, -0.2)
    ref = RefSample(0.9, 0.1, 0.1, 0.1, 0.5, -0.5)
    out, state = ctl.step(0.0, 1e-3, q, w, ref, ctl.initial_state())
    expect, expect_state = ctl.antsmc.step(0.0, 1e-3, q, w, ref, ctl.initial_state())
    assert out.torque_nm == pytest.approx(expect.torque_nm, abs=1e-12)
    assert state == expect_state and out.d_hat == expect.d_hat


def test_the_level_scales_the_assistance_and_can_change_live() -> None:
    full, half = _assist(1.0), _assist(0.5)
    q, w = (0.7, 0.4), (0.3, -0.2)
    ref = RefSample(0.9, 0.1, 0.1, 0.1, 0.5, -0.5)
    base = Transparent(ARM, FRICTION).torque(q, w)
    a, _ = full.step(0.0, 1e-3, q, w, ref, full.initial_state())
    b, state = half.step(0.0, 1e-3, q, w, ref, half.initial_state())
    for j in range(2):
        assert b.torque_nm[j] - base[j] == pytest.approx(0.5 * (a.torque_nm[j] - base[j]))
    # d̂ integrates over half the period
    d0 = half.antsmc.step(0.0, 0.5e-3, q, w, ref, half.initial_state())[1]
    assert state == d0
    retuned, change = half.retune(SetGain("level", 0.0))
    assert change == "level: 0.5 → 0" and retuned.p.level == 0.0
    c, _ = retuned.step(0.0, 1e-3, q, w, ref, retuned.initial_state())
    assert c.torque_nm == base


def test_factory_builds_both_modes() -> None:
    params = ControllersParams(transparent=FRICTION)
    assert isinstance(build_controller("transparent", ARM, params), Transparent)
    assist = build_controller("assist", ARM, params)
    assert isinstance(assist, AssistAsNeeded) and assist.adaptive and not assist.tracks_reference
