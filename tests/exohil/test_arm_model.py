"""The two-link rigid-body model of eq. 42-44, in its ``paper`` and ``textbook`` forms.

Every expected value is computed here from the raw Table 1 quantities (m, L, J, g), never from
the model's own lumped coefficients, so a slip in ``compile_arm`` or in the equations shows.
"""

import math

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from exohil.arm_model import (
    ArmCoefficients,
    ArmParams,
    LinkParams,
    PayloadParams,
    compile_arm,
    coriolis_vector,
    forward_dynamics,
    gravity_vector,
    inverse_mass_norm,
    kinetic_energy_j,
    mass_matrix,
    min_mass_determinant,
    potential_energy_j,
)
from exohil.errors import ConfigError

angles = st.floats(-math.pi, math.pi, allow_nan=False)
speeds = st.floats(-6.0, 6.0, allow_nan=False)
torques = st.floats(-50.0, 50.0, allow_nan=False)

Q2_GRID = np.concatenate([np.linspace(-math.pi, math.pi, 721), [0.0, math.pi / 2]])


def _matrix(m: tuple[float, float, float]) -> np.ndarray:
    return np.array([[m[0], m[1]], [m[1], m[2]]])


def _eq44_mass_matrix(link1: LinkParams, link2: LinkParams, form: str, q2: float) -> np.ndarray:
    """M(q) from the raw parameters: eq. 44 as printed (``paper``) or the Lagrangian model."""
    m1, l1, j1 = link1.mass_kg, link1.length_m, link1.inertia_kg_m2
    m2, l2, j2 = link2.mass_kg, link2.length_m, link2.inertia_kg_m2
    c = math.cos(q2)
    m11 = (m1 + m2) * l1**2 + m2 * l2**2 + 2 * m2 * l1 * l2 * c + j1
    k = 2.0 if form == "paper" else 1.0
    m12 = m2 * l2**2 + k * m2 * l1 * l2 * c
    m22 = m2 * l2**2 + j2
    return np.array([[m11, m12], [m12, m22]])


def _eq44_min_det(link1: LinkParams, link2: LinkParams, form: str) -> float:
    return min(float(np.linalg.det(_eq44_mass_matrix(link1, link2, form, q))) for q in Q2_GRID)


def _numeric_dm_dq2(c: ArmCoefficients, q2: float, h: float = 1e-6) -> np.ndarray:
    derivative: np.ndarray = _matrix(mass_matrix(c, q2 + h)) - _matrix(mass_matrix(c, q2 - h))
    return derivative / (2 * h)


def _christoffel_coriolis(c: ArmCoefficients, q2: float, w: np.ndarray) -> np.ndarray:
    """C(q, q̇) q̇ of the Lagrangian: c_i = Σ_jk (∂_k M_ij − ½ ∂_i M_jk) q̇_j q̇_k."""
    dm = np.stack([np.zeros((2, 2)), _numeric_dm_dq2(c, q2)])  # dm[k] = ∂M/∂q_k
    first = np.einsum("kij,j,k->i", dm, w, w)
    second = 0.5 * np.einsum("ijk,j,k->i", dm, w, w)
    result: np.ndarray = first - second
    return result


def test_mass_matrix_is_symmetric_positive_definite_over_q2(valid_arm: ArmParams) -> None:
    """M(q) equals eq. 44 built from the raw parameters and has two positive eigenvalues for
    every q2 on a fine grid (Table 1 in both forms, the human arm in the textbook form)."""
    c = compile_arm(valid_arm)
    for q2 in Q2_GRID:
        m = _matrix(mass_matrix(c, float(q2)))
        expected = _eq44_mass_matrix(
            valid_arm.link1, valid_arm.link2, valid_arm.dynamics_form, float(q2)
        )
        np.testing.assert_allclose(m, expected, rtol=1e-12)
        np.testing.assert_array_equal(m, m.T)
        assert np.all(np.linalg.eigvalsh(m) > 0.0), f"M not positive definite at q2={q2}"
        np.linalg.cholesky(m)


def test_paper_form_with_small_inertias_is_rejected(
    human_links: tuple[LinkParams, LinkParams],
) -> None:
    """The printed M12 (factor 2) makes M indefinite for a real arm; ArmParams refuses it with
    key ``dynamics_form`` while the textbook form of the same arm is accepted."""
    assert _eq44_min_det(*human_links, "textbook") > 0.0
    assert _eq44_min_det(*human_links, "paper") < 0.0
    textbook = ArmParams(*human_links, dynamics_form="textbook")
    assert min_mass_determinant(compile_arm(textbook)) == pytest.approx(
        _eq44_min_det(*human_links, "textbook"), rel=1e-9
    )
    with pytest.raises(ConfigError) as info:
        ArmParams(*human_links, dynamics_form="paper")
    assert info.value.key == "dynamics_form"
    assert "positive definite" in info.value.message


@given(
    m1=st.floats(0.1, 5.0),
    l1=st.floats(0.1, 1.5),
    j1=st.floats(0.0, 6.0),
    m2=st.floats(0.1, 5.0),
    l2=st.floats(0.1, 1.5),
    j2=st.floats(0.0, 6.0),
    form=st.sampled_from(["paper", "textbook"]),
)
def test_arm_params_accepts_exactly_the_positive_definite_arms(
    m1: float, l1: float, j1: float, m2: float, l2: float, j2: float, form: str
) -> None:
    """ArmParams accepts a parameter set iff det M(q) > 0 on the whole q2 grid (numpy), i.e.
    ``min_mass_determinant`` finds the true minimum of det M over q2."""
    links = (LinkParams(m1, l1, j1), LinkParams(m2, l2, j2))
    grid_min = _eq44_min_det(*links, form)
    scale = float(np.linalg.det(_eq44_mass_matrix(*links, form, math.pi / 2))) + 1.0
    if grid_min > 1e-6 * scale:
        arm = ArmParams(*links, dynamics_form=form)  # type: ignore[arg-type]
        assert min_mass_determinant(compile_arm(arm)) == pytest.approx(grid_min, rel=1e-9)
    elif grid_min < -1e-6 * scale:
        with pytest.raises(ConfigError) as info:
            ArmParams(*links, dynamics_form=form)  # type: ignore[arg-type]
        assert info.value.key == "dynamics_form"


@given(q2=angles)
def test_inverse_mass_norm_equals_numpy_spectral_norm(valid_arm: ArmParams, q2: float) -> None:
    """‖M0⁻¹‖ used by eq. 28 is the spectral norm of the inverse inertia matrix."""
    m = mass_matrix(compile_arm(valid_arm), q2)
    expected = np.linalg.norm(np.linalg.inv(_matrix(m)), 2)
    assert inverse_mass_norm(*m) == pytest.approx(expected, rel=1e-10)


@given(
    m11=st.floats(1e-3, 1e3),
    m22=st.floats(1e-3, 1e3),
    shape=st.floats(-0.999, 0.999),
)
def test_inverse_mass_norm_of_any_spd_matrix(m11: float, m22: float, shape: float) -> None:
    """1/λ_min agrees with numpy for any symmetric positive-definite 2x2 matrix."""
    m12 = shape * math.sqrt(m11 * m22)
    expected = np.linalg.norm(np.linalg.inv(_matrix((m11, m12, m22))), 2)
    assert inverse_mass_norm(m11, m12, m22) == pytest.approx(expected, rel=1e-6)


@pytest.mark.parametrize("form", ["paper", "textbook"])
def test_misprint2_dynamics_forms_give_documented_m12_and_coriolis(form: str) -> None:
    """Misprint 2: ``paper`` is eq. 44 as printed (M12 with 2 m2 L1 L2 cos q2, C22 with q̇2²),
    ``textbook`` the Lagrangian model (M12 with m2 L1 L2 cos q2, C q̇ = [−h(2q̇1q̇2+q̇2²), hq̇1²]);
    M11 and M22 are the same in both."""
    m2, l1, l2 = 1.2, 1.0, 0.8
    q2, w1, w2 = 0.7, 1.5, -2.0
    arm = compile_arm(ArmParams(dynamics_form=form))  # type: ignore[arg-type]
    h = m2 * l1 * l2 * math.sin(q2)
    if form == "paper":
        m12 = m2 * l2**2 + 2 * m2 * l1 * l2 * math.cos(q2)
        cq = (-h * (w1**2 + 2 * w1 * w2), h * w2**2)
    else:
        m12 = m2 * l2**2 + m2 * l1 * l2 * math.cos(q2)
        cq = (-h * (2 * w1 * w2 + w2**2), h * w1**2)
    assert mass_matrix(arm, q2)[1] == pytest.approx(m12, rel=1e-12)
    assert coriolis_vector(arm, q2, w1, w2) == pytest.approx(cq, rel=1e-12)
    assert mass_matrix(arm, q2)[0] == pytest.approx(
        (0.4 + m2) * l1**2 + m2 * l2**2 + 2 * m2 * l1 * l2 * math.cos(q2) + 5.0, rel=1e-12
    )
    assert mass_matrix(arm, q2)[2] == pytest.approx(m2 * l2**2 + 5.0, rel=1e-12)


@given(q1=angles, q2=angles)
def test_gravity_matches_eq44(q1: float, q2: float) -> None:
    """G(q) of eq. 44 from the raw Table 1 parameters: q1 from the horizontal."""
    m1, m2, l1, l2, g = 0.4, 1.2, 1.0, 0.8, 9.8
    expected = (
        (m1 + m2) * g * l1 * math.cos(q1) + m2 * g * l2 * math.cos(q1 + q2),
        m2 * g * l2 * math.cos(q1 + q2),
    )
    assert gravity_vector(compile_arm(ArmParams()), q1, q2) == pytest.approx(
        expected, rel=1e-12, abs=1e-12
    )


@given(q1=angles, q2=angles)
def test_gravity_is_gradient_of_potential_energy(
    valid_arm: ArmParams, q1: float, q2: float
) -> None:
    """G(q) = ∂V/∂q, checked by central differences of ``potential_energy_j``."""
    c = compile_arm(valid_arm)
    h = 1e-6
    dv1 = (potential_energy_j(c, q1 + h, q2) - potential_energy_j(c, q1 - h, q2)) / (2 * h)
    dv2 = (potential_energy_j(c, q1, q2 + h) - potential_energy_j(c, q1, q2 - h)) / (2 * h)
    scale = c.g1 + c.g2
    g1, g2 = gravity_vector(c, q1, q2)
    assert g1 == pytest.approx(dv1, abs=1e-7 * scale)
    assert g2 == pytest.approx(dv2, abs=1e-7 * scale)


@given(q2=angles, w1=speeds, w2=speeds)
def test_textbook_coriolis_equals_christoffel_symbols(
    textbook_arm: ArmParams, q2: float, w1: float, w2: float
) -> None:
    """The textbook C q̇ equals the Christoffel-symbol vector of its own M(q), computed from
    numerical derivatives of M."""
    c = compile_arm(textbook_arm)
    expected = _christoffel_coriolis(c, q2, np.array([w1, w2]))
    scale = c.p3 * (w1 * w1 + w2 * w2) + 1e-9
    np.testing.assert_allclose(coriolis_vector(c, q2, w1, w2), expected, atol=1e-7 * scale)


def test_paper_coriolis_is_not_the_lagrangian_one() -> None:
    """Misprint 2 documented: eq. 44's C q̇ is not derived from eq. 44's M(q)."""
    c = compile_arm(ArmParams(dynamics_form="paper"))
    q2, w = 1.0, np.array([1.0, 0.5])
    expected = _christoffel_coriolis(c, q2, w)
    assert np.max(np.abs(np.array(coriolis_vector(c, q2, *w)) - expected)) > 0.1


def _power_imbalance(
    c: ArmCoefficients, state: tuple[float, ...], tau: tuple[float, float]
) -> float:
    """dE/dt − q̇ᵀτ along the free dynamics driven by τ (dE/dt by central differences)."""
    q1, q2, w1, w2 = state
    a1, a2 = forward_dynamics(c, q1, q2, w1, w2, *tau)

    def energy(s: float) -> float:
        return kinetic_energy_j(c, q2 + s * w2, w1 + s * a1, w2 + s * a2) + potential_energy_j(
            c, q1 + s * w1, q2 + s * w2
        )

    h = 1e-6
    de_dt = (energy(h) - energy(-h)) / (2 * h)
    return de_dt - (w1 * tau[0] + w2 * tau[1])


@given(q1=angles, q2=angles, w1=speeds, w2=speeds, t1=torques, t2=torques)
def test_textbook_power_balance(
    textbook_arm: ArmParams, q1: float, q2: float, w1: float, w2: float, t1: float, t2: float
) -> None:
    """Textbook form: the rate of change of total energy equals the input power q̇ᵀτ (this is
    what makes C q̇ the Lagrangian one: q̇ᵀ(Ṁ/2 − C)q̇ = 0)."""
    c = compile_arm(textbook_arm)
    scale = abs(w1 * t1) + abs(w2 * t2) + c.p3 * (abs(w1) + abs(w2)) ** 3 + 1.0
    assert abs(_power_imbalance(c, (q1, q2, w1, w2), (t1, t2))) < 1e-5 * scale


def test_paper_form_violates_power_balance() -> None:
    """Paper form: dE/dt ≠ q̇ᵀτ (energy is created or destroyed by the printed C q̇)."""
    c = compile_arm(ArmParams(dynamics_form="paper"))
    assert abs(_power_imbalance(c, (0.3, 1.0, 2.0, -1.0), (1.0, 0.5))) > 0.5


def test_payload_at_the_wrist_equals_a_heavier_forearm() -> None:
    """A point payload at the end of link 2 is the same arm as adding its mass to m2."""
    loaded = ArmParams(payload=PayloadParams(mass_kg=0.7, distance_from_elbow_m=0.8))
    heavier = ArmParams(link2=LinkParams(1.2 + 0.7, 0.8, 5.0))
    a, b = compile_arm(loaded), compile_arm(heavier)
    for name in ("p1", "p2", "p3", "j2", "g1", "g2"):
        assert getattr(a, name) == pytest.approx(getattr(b, name), rel=1e-12), name


def test_payload_too_far_from_the_elbow_is_rejected() -> None:
    """A payload beyond 1.5 forearm lengths is a configuration error naming its key."""
    with pytest.raises(ConfigError) as info:
        ArmParams(payload=PayloadParams(mass_kg=0.1, distance_from_elbow_m=1.3))
    assert info.value.key == "payload.distance_from_elbow_m"
