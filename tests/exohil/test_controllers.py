"""Control laws of eq. 15, 21, 24, 27-30 and section 5.3, checked by hand computation.

Every expected torque is rebuilt here from the paper's formula with numpy, on the nominal
Table 1 arm (paper form), so a sign, index or exponent slip in a controller shows.
"""

import math
from collections.abc import Callable

import numpy as np
import pytest
from hypothesis import example, given
from hypothesis import strategies as st

from exohil.arm_model import (
    ArmParams,
    compile_arm,
    coriolis_vector,
    forward_dynamics,
    gravity_vector,
    mass_matrix,
)
from exohil.controllers.antsmc import Antsmc
from exohil.controllers.base import Controller, ControllerState, sig_pow
from exohil.controllers.factory import CONTROLLER_NAMES, build_controller
from exohil.controllers.params import (
    AntsmcParams,
    ControllersParams,
    CtcParams,
    GravityParams,
    MobayenParams,
    RntsmcParams,
)
from exohil.errors import ConfigError
from exohil.references import RefSample

NOMINAL = compile_arm(ArmParams())  # Table 1, eq. 44 as printed
RATIO = 7 / 5  # a/b
D_PRINTED = (2.0, 5.0, 9.0)

RefFactory = Callable[..., RefSample]


def _antsmc(**kwargs: object) -> Antsmc:
    return Antsmc.create(NOMINAL, AntsmcParams(**kwargs))  # type: ignore[arg-type]


def _m0(q2: float) -> np.ndarray:
    m11, m12, m22 = mass_matrix(NOMINAL, q2)
    return np.array([[m11, m12], [m12, m22]])


def _c0_g0(q: tuple[float, float], w: tuple[float, float]) -> np.ndarray:
    return np.add(coriolis_vector(NOMINAL, q[1], *w), gravity_vector(NOMINAL, *q))


def _sig(x: np.ndarray, r: float) -> np.ndarray:
    result: np.ndarray = np.sign(x) * np.abs(x) ** r
    return result


def _surface(
    q: tuple[float, float], w: tuple[float, float], ref: RefSample, beta: tuple[float, float]
) -> np.ndarray:
    e1 = np.array([q[0] - ref.q1_rad, q[1] - ref.q2_rad])
    e2 = np.array([w[0] - ref.v1_rad_s, w[1] - ref.v2_rad_s])
    surface: np.ndarray = e1 + np.array(beta) * _sig(e2, RATIO)
    return surface


def _bound(d: tuple[float, float, float], q: tuple[float, float], w: tuple[float, float]) -> float:
    return d[0] + d[1] * math.hypot(*q) + d[2] * (w[0] ** 2 + w[1] ** 2)


# ---------------------------------------------------------------- sig(x)^r (eq. 16)


@pytest.mark.parametrize("r", [0.1, 0.5, 5 / 7, 0.6, 1.4, 2.0])
def test_sig_pow_is_exactly_zero_at_zero(r: float) -> None:
    """sig(0)^r is exactly 0 (also for −0.0), never NaN, for every exponent used."""
    assert sig_pow(0.0, r) == 0.0
    assert sig_pow(-0.0, r) == 0.0


@given(x=st.floats(-1e6, 1e6), r=st.floats(0.05, 3.0))
def test_sig_pow_is_odd_and_matches_its_definition(x: float, r: float) -> None:
    """sig(x)^r = |x|^r sign(x) (eq. 16), an odd function."""
    assert sig_pow(x, r) == pytest.approx(math.copysign(abs(x) ** r, x) if x else 0.0)
    assert sig_pow(-x, r) == -sig_pow(x, r)


# ---------------------------------------------------------------- surface and eq. 21


def test_surface_is_eq15(ref_sample: RefFactory) -> None:
    """S = e1 + β sig(e2)^(a/b) with e1 = q − q_d, e2 = q̇ − q̇_d, per joint."""
    ctrl = _antsmc(beta=(2.0, 0.5))
    q, w = (0.8, 0.9), (0.3, -1.2)
    ref = ref_sample((1.0, 0.5), (-0.2, 0.4), (0.1, 0.2))
    out, _ = ctrl.step(0.0, 1e-3, q, w, ref, (0.0, 0.0, 0.0))
    expected = (-0.2 + 2.0 * 0.5**RATIO, 0.4 - 0.5 * 1.6**RATIO)
    assert out.surface == pytest.approx(expected, rel=1e-12)


@pytest.mark.parametrize("e2", [(0.3, -1.2), (-0.05, 0.0), (2.0, 2.5)])
def test_misprint4_sig_power_equivalent_control(
    ref_sample: RefFactory, e2: tuple[float, float]
) -> None:
    """``sig_power``: τ_eq = M0 (q̈d − (b/a)β⁻¹ sig(e2)^(2−a/b)) + C0 q̇ + G0 (eq. 21)."""
    beta = (2.0, 0.8)
    ctrl = _antsmc(beta=beta, equivalent_control="sig_power")
    q, ref = (0.8, 0.9), ref_sample((1.0, 0.5), (0.1, -0.3), (0.7, -0.4))
    w = (ref.v1_rad_s + e2[0], ref.v2_rad_s + e2[1])
    out, _ = ctrl.step(0.0, 1e-3, q, w, ref, (0.0, 0.0, 0.0))
    v = np.array([0.7, -0.4]) - (5 / 7) / np.array(beta) * _sig(np.array(e2), 2 - RATIO)
    expected = _m0(q[1]) @ v + _c0_g0(q, w)
    np.testing.assert_allclose(out.equivalent_nm, expected, rtol=1e-12, atol=1e-12)


@pytest.mark.parametrize("e2", [(0.3, -1.2), (1e-9, 0.0), (0.0, 0.0), (-2.0, 0.5)])
def test_misprint4_literal_equivalent_control(
    ref_sample: RefFactory, e2: tuple[float, float]
) -> None:
    """``literal``: τ_eq = M0 q̈d − (b/a)β⁻¹ ⊙ max(|e2|, floor)^(1−a/b) ⊙ (M0 e2) + C0 q̇ + G0,
    as printed, with the singular factor floored (finite at e2 = 0)."""
    beta, floor = (2.0, 0.8), 1e-3
    ctrl = _antsmc(beta=beta, equivalent_control="literal", literal_e2_floor_rad_s=floor)
    q, ref = (0.8, 0.9), ref_sample((1.0, 0.5), (0.1, -0.3), (0.7, -0.4))
    w = (ref.v1_rad_s + e2[0], ref.v2_rad_s + e2[1])
    out, _ = ctrl.step(0.0, 1e-3, q, w, ref, (0.0, 0.0, 0.0))
    m0 = _m0(q[1])
    # the e2 actually seen by the controller (ref + e2 − ref in floating point)
    e2_seen = np.array([w[0] - ref.v1_rad_s, w[1] - ref.v2_rad_s])
    factor = np.maximum(np.abs(e2_seen), floor) ** (1 - RATIO)
    expected = m0 @ np.array([0.7, -0.4]) - (5 / 7) / np.array(beta) * factor * (m0 @ e2_seen)
    expected += _c0_g0(q, w)
    np.testing.assert_allclose(out.equivalent_nm, expected, rtol=1e-12, atol=1e-12)
    assert all(math.isfinite(v) for v in out.torque_nm)


def test_sig_power_equivalent_control_is_continuous_at_zero_velocity_error(
    ref_sample: RefFactory,
) -> None:
    """|τ_eq(e2) − τ_eq(0)| shrinks like |e2|^(2−a/b) → 0 from both sides: bounded and
    continuous, unlike the printed |e2|^(1−a/b) factor."""
    ctrl = _antsmc()
    q, ref = (0.8, 0.9), ref_sample((1.0, 0.5), (0.0, 0.0), (0.3, 0.2))
    at_zero = np.array(ctrl.step(0.0, 1e-3, q, (0.0, 0.0), ref, (0, 0, 0))[0].equivalent_nm)
    assert np.all(np.isfinite(at_zero))
    for eps in (1e-2, 1e-4, 1e-6, 1e-9, 1e-12):
        for sign in (1.0, -1.0):
            out, _ = ctrl.step(0.0, 1e-3, q, (sign * eps, -sign * eps), ref, (0, 0, 0))
            jump = np.max(np.abs(np.array(out.equivalent_nm) - at_zero))
            assert jump < 20.0 * eps ** (2 - RATIO), (eps, sign)


@given(
    q1=st.floats(-1.5, 1.5),
    q2=st.floats(-3.0, 3.0),
    e21=st.floats(1e-3, 3.0),
    e22=st.floats(1e-3, 3.0),
    s1=st.sampled_from([1.0, -1.0]),
    s2=st.sampled_from([1.0, -1.0]),
    v1=st.floats(-2.0, 2.0),
    v2=st.floats(-2.0, 2.0),
    a1=st.floats(-5.0, 5.0),
    a2=st.floats(-5.0, 5.0),
)
def test_equivalent_control_keeps_the_surface_still_on_the_nominal_model(
    q1: float,
    q2: float,
    e21: float,
    e22: float,
    s1: float,
    s2: float,
    v1: float,
    v2: float,
    a1: float,
    a2: float,
) -> None:
    """Eq. 21 is what solves Ṡ = 0 with D = 0: applying τ_eq alone to the nominal model gives
    Ṡ = e2 + β(a/b)|e2|^(a/b−1) ė2 = 0."""
    beta = np.array([2.0, 2.0])
    ctrl = _antsmc()
    ref = RefSample(0.5, 0.7, v1, v2, a1, a2)
    w = (v1 + s1 * e21, v2 + s2 * e22)
    out, _ = ctrl.step(0.0, 1e-3, (q1, q2), w, ref, (0.0, 0.0, 0.0))
    acc = np.array(forward_dynamics(NOMINAL, q1, q2, *w, *out.equivalent_nm))
    e2 = np.array([w[0] - v1, w[1] - v2])
    s_dot = e2 + beta * RATIO * np.abs(e2) ** (RATIO - 1) * (acc - np.array([a1, a2]))
    np.testing.assert_allclose(s_dot, 0.0, atol=1e-9 * (1 + np.max(np.abs(e2))))


def _all_controllers() -> dict[str, Controller]:
    params = ControllersParams(antsmc=AntsmcParams(d_hat_initial=D_PRINTED))
    ctrls = {name: build_controller(name, NOMINAL, params) for name in CONTROLLER_NAMES}
    ctrls["antsmc-unit_vector"] = _antsmc(switching="unit_vector", d_hat_initial=D_PRINTED)
    ctrls["antsmc-literal"] = _antsmc(equivalent_control="literal", d_hat_initial=D_PRINTED)
    ctrls["rntsmc-literal"] = build_controller(
        "rntsmc", NOMINAL, ControllersParams(rntsmc=RntsmcParams(equivalent_control="literal"))
    )
    return ctrls


CONTROLLERS = _all_controllers()
TRACKING = sorted(name for name, ctrl in CONTROLLERS.items() if ctrl.tracks_reference)


@pytest.mark.parametrize("name", TRACKING)
def test_zero_tracking_error_gives_exact_inverse_dynamics(name: str) -> None:
    """At e1 = e2 = 0 (so S = 0) every tracking controller commands the nominal inverse
    dynamics M0 q̈d + C0 q̇ + G0: the nominal model then accelerates exactly as q̈d."""
    ctrl = CONTROLLERS[name]
    ref = RefSample(0.8, 0.9, 0.4, -0.7, 1.3, -2.1)
    q, w = (ref.q1_rad, ref.q2_rad), (ref.v1_rad_s, ref.v2_rad_s)
    out, _ = ctrl.step(0.0, 1e-3, q, w, ref, ctrl.initial_state())
    assert out.surface == (0.0, 0.0)
    assert out.switching_nm == pytest.approx((0.0, 0.0), abs=1e-12)
    acc = forward_dynamics(NOMINAL, *q, *w, *out.torque_nm)
    assert acc == pytest.approx((1.3, -2.1), abs=1e-12)


# ---------------------------------------------------------------- switching terms


def test_misprint5_boundary_layer_vs_unit_vector(ref_sample: RefFactory) -> None:
    """Inside the layer (‖S‖ < δ) ``boundary_layer`` uses S/δ and ``unit_vector`` S/‖S‖;
    outside both use S/‖S‖ (eq. 27/30 vs eq. 25 as printed)."""
    q, w = (0.8, 0.9), (0.5, -0.2)
    d = D_PRINTED
    gain = 0.5 / 1.0 * _bound(d, q, w)  # α2/α1 · (d0 + d1‖q‖ + d2‖q̇‖²)
    layer = _antsmc(d_hat_initial=d, switching="boundary_layer", delta=0.015)
    unit = _antsmc(d_hat_initial=d, switching="unit_vector", delta=0.015)
    for e1 in ((0.003, -0.004), (0.3, -0.4)):  # ‖S‖ = 0.005 < δ, then 0.5 > δ (e2 = 0)
        ref = ref_sample((q[0] - e1[0], q[1] - e1[1]), w)
        s = np.array(e1)
        norm = float(np.linalg.norm(s))
        out_layer, _ = layer.step(0.0, 1e-3, q, w, ref, d)
        out_unit, _ = unit.step(0.0, 1e-3, q, w, ref, d)
        np.testing.assert_allclose(out_layer.surface, s, rtol=1e-9)
        np.testing.assert_allclose(out_layer.switching_nm, -gain * s / max(norm, 0.015), rtol=1e-9)
        np.testing.assert_allclose(out_unit.switching_nm, -gain * s / norm, rtol=1e-9)
        for out in (out_layer, out_unit):
            np.testing.assert_allclose(
                out.torque_nm, np.add(out.equivalent_nm, out.switching_nm), rtol=1e-14
            )


def test_boundary_layer_switching_is_continuous_and_saturates(ref_sample: RefFactory) -> None:
    """‖τ_sw‖ rises linearly with ‖S‖ inside the layer and is capped at α2·bound/α1 outside:
    no jump at ‖S‖ = δ (what removes the chatter)."""
    q, w = (0.8, 0.9), (0.0, 0.0)
    ctrl = _antsmc(d_hat_initial=D_PRINTED, delta=0.015)
    cap = 0.5 * _bound(D_PRINTED, q, w)
    for norm in (1e-6, 0.005, 0.0149999, 0.015, 0.0150001, 0.1, 1.0):
        ref = ref_sample((q[0] - 0.6 * norm, q[1] - 0.8 * norm), w)
        out, _ = ctrl.step(0.0, 1e-3, q, w, ref, D_PRINTED)
        magnitude = math.hypot(*out.switching_nm)
        assert magnitude == pytest.approx(cap * min(norm, 0.015) / 0.015, rel=1e-6)


def test_unit_vector_switching_is_zero_at_exactly_zero_surface(ref_sample: RefFactory) -> None:
    """eq. 25 as printed divides by ‖S‖: at S = 0 exactly the switching term is 0, not NaN."""
    q, w = (0.8, 0.9), (0.2, 0.1)
    out, _ = _antsmc(switching="unit_vector", d_hat_initial=D_PRINTED).step(
        0.0, 1e-3, q, w, ref_sample(q, w), D_PRINTED
    )
    assert out.switching_nm == (0.0, 0.0)


@pytest.mark.parametrize("name", ["rntsmc", "antsmc-unit_vector"])
@pytest.mark.parametrize("w2", [1e-200, 1e-225])
def test_unit_vector_switching_is_finite_for_a_tiny_surface(name: str, w2: float) -> None:
    """S/‖S‖ is a unit vector however small S ≠ 0 is: with e1 = 0 and e2 = (0, w2),
    S = (0, 2 w2^(7/5)) and τ_sw must be (0, −α2/α1 · bound), not NaN/−Inf (a subnormal ‖S‖
    must not overflow the gain bound/‖S‖)."""
    q, w = (0.8, 0.9), (0.0, w2)
    ref = RefSample(*q, 0.0, 0.0, 0.0, 0.0)
    out, _ = CONTROLLERS[name].step(0.0, 1e-3, q, w, ref, D_PRINTED)
    assert out.surface[1] > 0.0
    expected = (0.0, -0.5 / 1.0 * _bound(D_PRINTED, q, w))
    assert out.switching_nm == pytest.approx(expected, rel=1e-12), out.switching_nm


@pytest.mark.parametrize("norm", [1e-9, 0.005, 0.5])
def test_rntsmc_is_eq24(ref_sample: RefFactory, norm: float) -> None:
    """τ = τ_eq − S/(α1‖S‖) α2 (d0 + d1‖q‖ + d2‖q̇‖²): full gain however small S is."""
    q, w = (0.8, 0.9), (0.5, -0.2)
    ctrl = build_controller("rntsmc", NOMINAL, ControllersParams())
    ref = ref_sample((q[0] - 0.6 * norm, q[1] + 0.8 * norm), w)
    out, state = ctrl.step(0.0, 1e-3, q, w, ref, ctrl.initial_state())
    s = np.array(out.surface)
    np.testing.assert_allclose(s, [0.6 * norm, -0.8 * norm], rtol=1e-6)
    expected = -0.5 / 1.0 * _bound(D_PRINTED, q, w) * s / np.linalg.norm(s)
    np.testing.assert_allclose(out.switching_nm, expected, rtol=1e-9)
    assert out.d_hat == D_PRINTED
    assert state == ()


def test_mobayen_is_section_5_3(ref_sample: RefFactory) -> None:
    """τ1 = −M0 (K1 s̃ + K2 sig(s̃)^p) on the eq. 15 surface, τ0 = eq. 21's τ_eq."""
    p = MobayenParams(k1_per_s2=(1.5, 0.5), k2=(4.0, 3.0), p=0.5)
    ctrl = build_controller("mobayen", NOMINAL, ControllersParams(mobayen=p))
    q, w = (0.8, 0.9), (0.5, -0.2)
    ref = ref_sample((0.6, 1.0), (0.1, 0.3), (0.2, 0.1))
    out, _ = ctrl.step(0.0, 1e-3, q, w, ref, ())
    s = _surface(q, w, ref, (2.0, 2.0))
    np.testing.assert_allclose(out.surface, s, rtol=1e-12)
    expected = -_m0(q[1]) @ (np.array([1.5, 0.5]) * s + np.array([4.0, 3.0]) * _sig(s, 0.5))
    np.testing.assert_allclose(out.switching_nm, expected, rtol=1e-12)
    antsmc_eq = _antsmc().step(0.0, 1e-3, q, w, ref, (0, 0, 0))[0].equivalent_nm
    np.testing.assert_allclose(out.equivalent_nm, antsmc_eq, rtol=1e-14)


def test_ctc_and_gravity_baselines(ref_sample: RefFactory) -> None:
    """CTC: τ − (M0 q̈d + C0 q̇ + G0) = M0 (−Kd e2 − Kp e1); gravity: τ = scale · G0(q)."""
    q, w = (0.8, 0.9), (0.5, -0.2)
    ref = ref_sample((0.7, 1.1), (0.3, 0.1), (0.2, -0.1))
    ctc = build_controller(
        "ctc", NOMINAL, ControllersParams(ctc=CtcParams((100.0, 50.0), (20.0, 10.0)))
    )
    out, _ = ctc.step(0.0, 1e-3, q, w, ref, ())
    e1, e2 = np.array([0.1, -0.2]), np.array([0.2, -0.3])
    np.testing.assert_allclose(
        out.switching_nm, _m0(q[1]) @ (-np.array([20.0, 10.0]) * e2 - np.array([100.0, 50.0]) * e1)
    )
    grav = build_controller("gravity", NOMINAL, ControllersParams(gravity=GravityParams(0.8)))
    out, _ = grav.step(0.0, 1e-3, q, w, ref, ())
    np.testing.assert_allclose(out.torque_nm, 0.8 * np.array(gravity_vector(NOMINAL, *q)))


# ---------------------------------------------------------------- adaptive law (eq. 28)

box = st.floats(-2.5, 2.5)
speed = st.floats(-8.0, 8.0)
dts = st.floats(5e-5, 1e-2)
d_hats = st.tuples(st.floats(0.0, 20.0), st.floats(0.0, 20.0), st.floats(0.0, 20.0))


@given(q1=box, q2=box, w1=speed, w2=speed, r1=box, r2=box, v1=speed, v2=speed, dt=dts, d=d_hats)
def test_adaptive_increment_is_eq28(
    q1: float,
    q2: float,
    w1: float,
    w2: float,
    r1: float,
    r2: float,
    v1: float,
    v2: float,
    dt: float,
    d: tuple[float, float, float],
) -> None:
    """One Euler step of eq. 28: Δd̂_j = σ_j ‖S‖ ‖M0⁻¹‖₂ {1, ‖q‖, ‖q̇‖²} dt, with the torque of
    this step using d̂(k) (the state passed in)."""
    sigma = (0.1, 0.7, 3.0)
    ctrl = _antsmc(sigma=sigma)
    ref = RefSample(r1, r2, v1, v2, 0.0, 0.0)
    q, w = (q1, q2), (w1, w2)
    out, nxt = ctrl.step(0.0, dt, q, w, ref, d)
    rate = float(np.linalg.norm(_surface(q, w, ref, (2.0, 2.0)))) * float(
        np.linalg.norm(np.linalg.inv(_m0(q2)), 2)
    )
    factors = (1.0, math.hypot(q1, q2), w1 * w1 + w2 * w2)
    for j in range(3):
        assert nxt[j] == pytest.approx(
            d[j] + sigma[j] * rate * factors[j] * dt, rel=1e-9, abs=1e-14
        )
    assert out.d_hat == d


@given(q1=box, q2=box, w1=speed, w2=speed, r1=box, r2=box, v1=speed, v2=speed, dt=dts, d=d_hats)
def test_d_hat_never_decreases_without_leakage(
    q1: float,
    q2: float,
    w1: float,
    w2: float,
    r1: float,
    r2: float,
    v1: float,
    v2: float,
    dt: float,
    d: tuple[float, float, float],
) -> None:
    """Eq. 28 has non-negative right-hand sides: d̂ is non-decreasing along any trajectory."""
    ctrl = _antsmc(sigma=(0.1, 1.0, 10.0))
    _, nxt = ctrl.step(0.0, dt, (q1, q2), (w1, w2), RefSample(r1, r2, v1, v2, 0.0, 0.0), d)
    assert all(n >= old for n, old in zip(nxt, d, strict=True))


@given(
    d_max=st.floats(0.5, 50.0),
    w=st.lists(st.tuples(speed, speed), min_size=1, max_size=40),
    dt=dts,
)
def test_d_hat_respects_d_hat_max(d_max: float, w: list[tuple[float, float]], dt: float) -> None:
    """With ``d_hat_max`` set, no step ever produces d̂_j above it, however large S is."""
    ctrl = _antsmc(sigma=(100.0, 100.0, 100.0), d_hat_max=d_max)
    state: ControllerState = (0.0, 0.0, 0.0)
    for w1, w2 in w:
        out, state = ctrl.step(0.0, dt, (2.0, -1.0), (w1, w2), RefSample(0, 0, 0, 0, 0, 0), state)
        assert out.d_hat is not None
        assert max(out.d_hat) <= d_max
        assert max(state) <= d_max


def test_d_hat_max_is_reached_and_held() -> None:
    """The bound is active: a large persistent S drives every d̂_j up to d_hat_max, not past."""
    ctrl = _antsmc(sigma=(100.0, 100.0, 100.0), d_hat_max=7.5)
    state: ControllerState = (0.0, 0.0, 0.0)
    ref = RefSample(0.0, 0.0, 0.0, 0.0, 0.0, 0.0)
    for _ in range(200):
        _, state = ctrl.step(0.0, 1e-2, (1.0, 1.0), (1.0, 1.0), ref, state)
    assert state == (7.5, 7.5, 7.5)


def test_leakage_decays_d_hat_when_the_surface_is_zero(ref_sample: RefFactory) -> None:
    """σ-modification: with S = 0 every step multiplies d̂ by e^{−λ dt} (exact integration of
    the leakage term), so d̂ decays toward 0 like e^{−λt}."""
    leak, dt = 0.5, 1e-3
    ctrl = _antsmc(leakage_per_s=leak)
    q, w = (0.8, 0.9), (0.3, -0.1)
    ref = ref_sample(q, w)
    state: ControllerState = (2.0, 5.0, 9.0)
    history = [state]
    for _ in range(2000):
        out, state = ctrl.step(0.0, dt, q, w, ref, state)
        assert out.surface == (0.0, 0.0)
        history.append(state)
    arr = np.array(history)
    assert np.all(np.diff(arr, axis=0) < 0.0)
    np.testing.assert_allclose(arr[1], np.array(D_PRINTED) * math.exp(-leak * dt), rtol=1e-14)
    np.testing.assert_allclose(arr[-1], np.array(D_PRINTED) * math.exp(-leak * 2.0), rtol=1e-12)


def test_leakage_never_drives_d_hat_negative(ref_sample: RefFactory) -> None:
    """d̂ estimates upper bounds of ‖τ_d‖: it must stay ≥ 0 for every accepted configuration.

    λ = 500 /s and a 100 Hz control rate are both accepted by the config; a forward-Euler
    leakage step d̂(1 − λ dt) = d̂(1 − 5) would turn d̂ negative (and then grow in magnitude),
    flipping the sign of the switching gain."""
    ctrl = _antsmc(leakage_per_s=500.0)
    q, w = (0.8, 0.9), (0.0, 0.0)
    state: ControllerState = D_PRINTED
    for _ in range(3):
        _, state = ctrl.step(0.0, 1.0 / 100.0, q, w, ref_sample(q, w), state)
        assert min(state) >= 0.0, f"d̂ became negative: {state}"


# ---------------------------------------------------------------- numerics


def _maybe_zero(s: st.SearchStrategy[float]) -> st.SearchStrategy[float]:
    return st.one_of(st.just(0.0), st.just(-0.0), s)


@pytest.mark.parametrize("name", sorted(CONTROLLERS))
@given(
    q1=_maybe_zero(st.floats(-math.pi, math.pi)),
    q2=_maybe_zero(st.floats(-math.pi, math.pi)),
    w1=_maybe_zero(st.floats(-10.0, 10.0)),
    w2=_maybe_zero(st.floats(-10.0, 10.0)),
    e1=st.tuples(_maybe_zero(st.floats(-1.0, 1.0)), _maybe_zero(st.floats(-1.0, 1.0))),
    e2=st.tuples(_maybe_zero(st.floats(-5.0, 5.0)), _maybe_zero(st.floats(-5.0, 5.0))),
    acc=st.tuples(st.floats(-50.0, 50.0), st.floats(-50.0, 50.0)),
    dt=dts,
    d=d_hats,
)
# S = (0, 2e-315): a subnormal ‖S‖ (from a velocity error of 1e-225 rad/s at zero position error)
@example(
    q1=0.8,
    q2=0.9,
    w1=0.0,
    w2=1e-225,
    e1=(0.0, 0.0),
    e2=(0.0, 1e-225),
    acc=(0.0, 0.0),
    dt=1e-3,
    d=D_PRINTED,
)
def test_controllers_give_finite_outputs_for_finite_inputs(
    name: str,
    q1: float,
    q2: float,
    w1: float,
    w2: float,
    e1: tuple[float, float],
    e2: tuple[float, float],
    acc: tuple[float, float],
    dt: float,
    d: tuple[float, float, float],
) -> None:
    """No NaN/Inf anywhere in the output or the next state, in a bounded box that often hits
    e = 0, S = 0 and q̇ = 0 exactly."""
    ctrl = CONTROLLERS[name]
    ref = RefSample(q1 - e1[0], q2 - e1[1], w1 - e2[0], w2 - e2[1], *acc)
    state = d if ctrl.name == "antsmc" else ctrl.initial_state()
    out, nxt = ctrl.step(0.0, dt, (q1, q2), (w1, w2), ref, state)
    values = [*out.torque_nm, *out.surface, *out.equivalent_nm, *out.switching_nm, *nxt]
    if out.d_hat is not None:
        values += list(out.d_hat)
    assert all(math.isfinite(v) for v in values), values


@pytest.mark.parametrize("name", sorted(CONTROLLERS))
def test_controllers_at_exact_rest_on_the_reference(name: str) -> None:
    """e = 0, S = 0 and q̇ = q̇d = 0 exactly: finite torque equal to static gravity holding
    (plus M0 q̈d, here 0), zero switching."""
    ctrl = CONTROLLERS[name]
    q = (0.8, 0.9)
    ref = RefSample(*q, 0.0, 0.0, 0.0, 0.0)
    state = D_PRINTED if ctrl.name == "antsmc" else ctrl.initial_state()
    out, nxt = ctrl.step(0.0, 1e-3, q, (0.0, 0.0), ref, state)
    assert all(math.isfinite(v) for v in (*out.torque_nm, *nxt))
    assert out.switching_nm == pytest.approx((0.0, 0.0), abs=1e-15)
    np.testing.assert_allclose(out.torque_nm, gravity_vector(NOMINAL, *q), rtol=1e-14)
    if ctrl.name == "antsmc":
        assert nxt == D_PRINTED  # ‖S‖ = 0: no adaptation


def test_unknown_controller_name_is_a_config_error() -> None:
    """The factory refuses a name it does not know, with key ``controller``."""
    with pytest.raises(ConfigError) as info:
        build_controller("pid", NOMINAL, ControllersParams())
    assert info.value.key == "controller"


@pytest.mark.parametrize("name", CONTROLLER_NAMES)
def test_only_antsmc_is_adaptive(name: str) -> None:
    """``adaptive`` (the supervisor bounds ``d_hat``) holds for ANTSMC's d̂ only (alone or
    inside assist-as-needed): RNTSMC's ``d_hat`` is its fixed gains, the others report none."""
    ctrl = build_controller(name, NOMINAL, ControllersParams())
    assert ctrl.adaptive is (name in ("antsmc", "assist"))


@pytest.mark.parametrize("name", CONTROLLER_NAMES)
def test_every_controller_but_the_wearer_led_modes_tracks_a_reference(name: str) -> None:
    """``tracks_reference`` (the supervisor checks tracking lost) holds for every controller
    that drives q towards q_d; gravity compensation and transparency follow no reference,
    assist-as-needed lets the wearer lead within its deadband."""
    ctrl = build_controller(name, NOMINAL, ControllersParams())
    assert ctrl.tracks_reference is (name not in ("gravity", "transparent", "assist"))
