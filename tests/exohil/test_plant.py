"""The simulated plant: energy bookkeeping of the RK4/ZOH integration, friction, torque terms."""

import itertools
import math

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from exohil.arm_model import (
    ArmParams,
    compile_arm,
    coriolis_vector,
    gravity_vector,
    kinetic_energy_j,
    mass_matrix,
    potential_energy_j,
)
from exohil.plant import (
    CompiledPlant,
    FrictionParams,
    MismatchParams,
    PlantParams,
    PlantState,
    brake_engage,
    compile_plant,
    derivative,
    net_torque,
    rk4_advance,
)
from exohil.signals import JointSignals, SineTerm, compile_signal, evaluate

START = PlantState(0.8, 0.9, 0.0, 0.0)
DT_S = 1e-3


def _energy(p: CompiledPlant, x: PlantState) -> float:
    return kinetic_energy_j(p.arm, x[1], x[2], x[3]) + potential_energy_j(p.arm, x[0], x[1])


def _energy_scale(p: CompiledPlant, x: PlantState) -> float:
    """Total energy above the lowest possible (both links hanging down): > 0, never ~0."""
    return _energy(p, x) + p.arm.g1 + p.arm.g2


def _free_plant(arm: ArmParams, **kwargs: object) -> CompiledPlant:
    return compile_plant(arm, PlantParams(dynamics_form=arm.dynamics_form, **kwargs))  # type: ignore[arg-type]


def test_textbook_free_motion_conserves_energy(textbook_arm: ArmParams) -> None:
    """Zero torque, no friction, no disturbance: RK4 with ZOH keeps E = T + V constant over
    5 s of swinging (relative drift < 1e-8), and the arm really moves."""
    p = _free_plant(textbook_arm)
    x = START
    e0, scale = _energy(p, x), _energy_scale(p, x)
    worst = 0.0
    for k in range(5000):
        x = rk4_advance(p, k * DT_S, x, (0.0, 0.0), DT_S, 2)
        worst = max(worst, abs(_energy(p, x) - e0))
    assert worst / scale < 1e-8
    assert abs(x[0] - START[0]) + abs(x[1] - START[1]) > 0.5


def test_paper_form_free_motion_does_not_conserve_energy() -> None:
    """Misprint 2 documented: eq. 44 as printed gains or loses energy with no input at all."""
    p = _free_plant(ArmParams(dynamics_form="paper"))
    x = START
    e0, scale = _energy(p, x), _energy_scale(p, x)
    worst = 0.0
    for k in range(5000):
        x = rk4_advance(p, k * DT_S, x, (0.0, 0.0), DT_S, 2)
        worst = max(worst, abs(_energy(p, x) - e0))
    assert worst / scale > 0.05


def test_textbook_energy_change_equals_work_of_held_torque(textbook_arm: ArmParams) -> None:
    """With a torque held over each period (ZOH), the work is exactly Σ τ_kᵀ (q_k+1 − q_k):
    the energy change must equal it (the torque enters with the right sign and gain)."""
    p = _free_plant(textbook_arm)
    x = START
    e0 = _energy(p, x)
    work = 0.0
    for k in range(2000):
        t = k * DT_S
        tau = (3.0 * math.sin(2.0 * t), -1.5 * math.cos(3.0 * t))
        nxt = rk4_advance(p, t, x, tau, DT_S, 2)
        work += tau[0] * (nxt[0] - x[0]) + tau[1] * (nxt[1] - x[1])
        x = nxt
    assert abs(work) > 0.05
    assert _energy(p, x) - e0 == pytest.approx(work, abs=1e-8 * _energy_scale(p, START))


def test_viscous_friction_dissipates_energy(textbook_arm: ArmParams) -> None:
    """With viscous friction only, energy never increases and the loss equals ∫ F_v q̇² dt."""
    fv = (0.3, 0.2)
    p = _free_plant(textbook_arm, friction=FrictionParams(viscous_nm_s_per_rad=fv))
    x = START
    energies = [_energy(p, x)]
    dissipated = 0.0
    for k in range(2000):
        nxt = rk4_advance(p, k * DT_S, x, (0.0, 0.0), DT_S, 2)
        # trapezoidal ∫ F_v q̇² dt over the step
        dissipated += 0.5 * DT_S * sum(fv[j] * (x[2 + j] ** 2 + nxt[2 + j] ** 2) for j in range(2))
        x = nxt
        energies.append(_energy(p, x))
    assert np.all(np.diff(energies) <= 1e-12)
    assert energies[0] - energies[-1] == pytest.approx(dissipated, rel=1e-4)
    assert dissipated > 1e-3


@pytest.mark.parametrize(
    ("sign_of", "expected"),
    [
        # q = (0.5, -0.3), q̇ = (-2.0, 4.0), F_c = (1.5, 0.7): τ − F_c ⊙ sign(·)
        ("velocity", (10.0 + 1.5, 20.0 - 0.7)),
        ("position", (10.0 - 1.5, 20.0 + 0.7)),
    ],
)
def test_misprint3_coulomb_sign_of(sign_of: str, expected: tuple[float, float]) -> None:
    """Misprint 3: ``velocity`` uses F_c sign(q̇) (physical), ``position`` F_c sign(q) (eq. 3
    as printed); the two differ whenever q and q̇ have opposite signs."""
    friction = FrictionParams(coulomb_nm=(1.5, 0.7), coulomb_sign_of=sign_of)  # type: ignore[arg-type]
    p = compile_plant(ArmParams(), PlantParams(friction=friction))
    state = PlantState(0.5, -0.3, -2.0, 4.0)
    assert net_torque(p, 0.0, state, (10.0, 20.0)) == pytest.approx(expected, rel=1e-15)


def test_coulomb_friction_vanishes_at_rest_when_signed_by_velocity() -> None:
    """sign(0) = 0: a resting joint feels no Coulomb torque (velocity form) while the printed
    position form still pushes it."""
    state = PlantState(0.5, -0.3, 0.0, 0.0)
    for sign_of, expected in (("velocity", (0.0, 0.0)), ("position", (-1.5, 0.7))):
        friction = FrictionParams(coulomb_nm=(1.5, 0.7), coulomb_sign_of=sign_of)  # type: ignore[arg-type]
        p = compile_plant(ArmParams(), PlantParams(friction=friction))
        assert net_torque(p, 0.0, state, (0.0, 0.0)) == pytest.approx(expected)


@given(
    t=st.floats(0.0, 20.0),
    q1=st.floats(-3.0, 3.0),
    q2=st.floats(-3.0, 3.0),
    w1=st.floats(-10.0, 10.0),
    w2=st.floats(-10.0, 10.0),
    tau1=st.floats(-50.0, 50.0),
    tau2=st.floats(-50.0, 50.0),
)
def test_net_torque_combines_every_term_of_the_plant_equation(
    t: float, q1: float, q2: float, w1: float, w2: float, tau1: float, tau2: float
) -> None:
    """(τ − τ_off) − F_c sign(q̇) − F_v q̇ − τ_ext(t) + τ_d(t), per joint, by hand."""
    plant = PlantParams(
        friction=FrictionParams(coulomb_nm=(0.4, 0.3), viscous_nm_s_per_rad=(0.2, 0.1)),
        amplifier_offset_nm=(0.05, -0.02),
        disturbance=JointSignals(
            (SineTerm(0.2, angular_frequency_rad_s=3.0), SineTerm(0.02, frequency_hz=13.0)),
            (SineTerm(0.1, angular_frequency_rad_s=2.0), SineTerm(0.01, frequency_hz=13.0)),
        ),
        external_torque=JointSignals((SineTerm(1.0, frequency_hz=0.5, phase_rad=0.3),), ()),
    )
    p = compile_plant(ArmParams(), plant)
    sign = (math.copysign(1.0, w1) if w1 else 0.0, math.copysign(1.0, w2) if w2 else 0.0)
    tau_d = (
        0.2 * math.sin(3 * t) + 0.02 * math.sin(26 * math.pi * t),
        0.1 * math.sin(2 * t) + 0.01 * math.sin(26 * math.pi * t),
    )
    tau_ext = (math.sin(math.pi * t + 0.3), 0.0)
    expected = (
        tau1 - 0.05 - 0.4 * sign[0] - 0.2 * w1 - tau_ext[0] + tau_d[0],
        tau2 + 0.02 - 0.3 * sign[1] - 0.1 * w2 - tau_ext[1] + tau_d[1],
    )
    got = net_torque(p, t, PlantState(q1, q2, w1, w2), (tau1, tau2))
    assert got == pytest.approx(expected, abs=1e-9)


def test_paper_disturbance_13_hz_is_26_pi_rad_per_s() -> None:
    """``frequency_hz: 13`` of config/paper.yaml is the paper's sin(26πt)."""
    sig = compile_signal((SineTerm(0.02, frequency_hz=13.0),))
    for t in np.linspace(0.0, 1.0, 101):
        assert evaluate(sig, float(t)) == pytest.approx(
            0.02 * math.sin(26 * math.pi * t), abs=1e-12
        )


def test_rk4_is_fourth_order() -> None:
    """Halving the RK4 step divides the one-period error by ≈16 (fourth-order accuracy)."""
    p = _free_plant(ArmParams(dynamics_form="textbook"))
    x0 = PlantState(0.3, 1.2, 1.5, -2.0)
    tau = (4.0, -2.0)
    exact = np.array(rk4_advance(p, 0.0, x0, tau, 0.2, 512))
    errors = [
        np.max(np.abs(np.array(rk4_advance(p, 0.0, x0, tau, 0.2, n)) - exact)) for n in (2, 4, 8)
    ]
    for coarse, fine in itertools.pairwise(errors):
        assert 10.0 < coarse / fine < 25.0


def test_mass_mismatch_reaches_the_true_plant() -> None:
    """The paper's +10 % mass variation scales the plant's masses (gravity torque and the
    mass part of the inertia), not the joint inertias J."""
    nominal = ArmParams()
    plant = compile_plant(nominal, PlantParams(mismatch=MismatchParams(mass_scale=1.1)))
    c0 = compile_arm(nominal)
    assert plant.arm.g1 == pytest.approx(1.1 * c0.g1)
    assert plant.arm.g2 == pytest.approx(1.1 * c0.g2)
    assert plant.arm.p3 == pytest.approx(1.1 * c0.p3)
    assert plant.arm.j2 == pytest.approx(c0.j2)
    assert plant.arm.p1 == pytest.approx(1.1 * (0.4 + 1.2) * 1.0**2 + 5.0)


def test_a_locked_joint_holds_and_the_free_one_follows_its_own_row() -> None:
    """Joint 1 braked: q̈1 = 0 and q̈2 = (f2 − h2 − g2)/M22 (eq. 42 with q̈1 = 0)."""
    p = _free_plant(ArmParams(), friction=FrictionParams(coulomb_nm=(0.5, 0.3)))
    state = PlantState(0.4, 0.9, 0.0, 0.7)
    d = derivative(p, 0.0, state, (3.0, 2.0), (True, False))
    _, f2 = net_torque(p, 0.0, state, (3.0, 2.0))
    _, _, m22 = mass_matrix(p.arm, state.q2_rad)
    _, h2 = coriolis_vector(p.arm, state.q2_rad, 0.0, state.w2_rad_s)
    _, g2 = gravity_vector(p.arm, state.q1_rad, state.q2_rad)
    assert (d.q1_rad, d.w1_rad_s) == (0.0, 0.0)
    assert d.q2_rad == state.w2_rad_s
    assert d.w2_rad_s == pytest.approx((f2 - h2 - g2) / m22, rel=1e-12)
    both = rk4_advance(p, 0.0, state._replace(w2_rad_s=0.0), (3.0, 2.0), 0.01, 2, (True, True))
    assert both == state._replace(w2_rad_s=0.0)


@given(
    q2=st.floats(-3.0, 3.0),
    w1=st.floats(-5.0, 5.0),
    w2=st.floats(-5.0, 5.0),
    locked=st.sampled_from([(True, False), (False, True), (True, True)]),
)
def test_an_engaging_brake_keeps_the_free_joints_momentum_and_never_adds_energy(
    q2: float, w1: float, w2: float, locked: tuple[bool, bool]
) -> None:
    """Ideal brakes: locked joints stop; a free joint's generalized momentum (its row of M q̇)
    is conserved, so the kinetic energy cannot grow."""
    p = _free_plant(ArmParams())
    before = PlantState(0.3, q2, w1, w2)
    after = brake_engage(p, before, locked)
    assert (after.q1_rad, after.q2_rad) == (before.q1_rad, before.q2_rad)
    m11, m12, m22 = mass_matrix(p.arm, q2)
    if locked[0]:
        assert after.w1_rad_s == 0.0
    else:
        assert m11 * after.w1_rad_s + m12 * after.w2_rad_s == pytest.approx(m11 * w1 + m12 * w2)
    if locked[1]:
        assert after.w2_rad_s == 0.0
    else:
        assert m12 * after.w1_rad_s + m22 * after.w2_rad_s == pytest.approx(m12 * w1 + m22 * w2)
    e_before = kinetic_energy_j(p.arm, q2, w1, w2)
    e_after = kinetic_energy_j(p.arm, q2, after.w1_rad_s, after.w2_rad_s)
    assert e_after <= e_before * (1 + 1e-12) + 1e-12
