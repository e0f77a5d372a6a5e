"""Two-link arm rigid-body model of eq. 42-44 (paper) and its textbook form.

The model is written in plain floats: for 2x2 arithmetic this is ~10x faster than numpy per
call, which matters on the 1 kHz path. All angles in rad, velocities in rad/s, torques in N·m.
Joint angles are measured as in Figure 5 (q1 from the horizontal, q2 relative to link 1), so
``G1 = (m1 + m2) g L1 cos q1 + m2 g L2 cos(q1 + q2)`` (eq. 44).

Two forms (paper misprint 2):
    * ``paper``: eq. 44 as printed, ``M12 = m2 L2^2 + 2 m2 L1 L2 cos q2``,
      ``C(q, q̇) q̇ = [-h (q̇1^2 + 2 q̇1 q̇2), h q̇2^2]`` with ``h = m2 L1 L2 sin q2``
      (the entries of C already contain the velocity products, so eq. 42's C q̇ is [C11, C22]).
    * ``textbook``: the Lagrangian two-link model, ``M12 = m2 L2^2 + m2 L1 L2 cos q2``,
      ``C q̇ = [-h (2 q̇1 q̇2 + q̇2^2), h q̇1^2]``. Only this one conserves energy; it is the
      physically right one for the emulator.

Masses are point masses at the link ends, J1 and J2 the joint (rotor/link) inertias as in
Table 1, and an optional payload is a point mass on the forearm at a given distance from the
elbow.
"""

import math
from dataclasses import dataclass, field
from typing import Literal

from exohil.config_loader import check_non_negative, check_positive
from exohil.errors import ConfigError

DynamicsForm = Literal["paper", "textbook"]

Pair = tuple[float, float]


@dataclass(frozen=True, slots=True)
class LinkParams:
    """One link of Table 1.

    Attributes:
        mass_kg: Point mass at the distal end of the link (m_i).
        length_m: Link length (L_i).
        inertia_kg_m2: Joint inertia (J_i).
    """

    mass_kg: float
    length_m: float
    inertia_kg_m2: float

    def __post_init__(self) -> None:
        check_positive("mass_kg", self.mass_kg)
        check_positive("length_m", self.length_m)
        check_non_negative("inertia_kg_m2", self.inertia_kg_m2)


@dataclass(frozen=True, slots=True)
class PayloadParams:
    """A point mass carried on the forearm (link 2).

    Attributes:
        mass_kg: Payload mass; 0 means no payload.
        distance_from_elbow_m: Distance of the payload from joint 2 along link 2.
    """

    mass_kg: float = 0.0
    distance_from_elbow_m: float = 0.0

    def __post_init__(self) -> None:
        check_non_negative("mass_kg", self.mass_kg)
        check_non_negative("distance_from_elbow_m", self.distance_from_elbow_m)


@dataclass(frozen=True, slots=True)
class ArmParams:
    """Physical parameters of the two-link arm (Table 1 by default).

    Attributes:
        link1: Upper arm (shoulder joint).
        link2: Forearm (elbow joint).
        gravity_m_s2: Gravitational acceleration g.
        dynamics_form: ``paper`` (eq. 44 as printed) or ``textbook`` (see module docstring).
        payload: Optional point mass on the forearm.
    """

    link1: LinkParams = field(default_factory=lambda: LinkParams(0.4, 1.0, 5.0))
    link2: LinkParams = field(default_factory=lambda: LinkParams(1.2, 0.8, 5.0))
    gravity_m_s2: float = 9.8
    dynamics_form: DynamicsForm = "paper"
    payload: PayloadParams = field(default_factory=PayloadParams)

    def __post_init__(self) -> None:
        check_non_negative("gravity_m_s2", self.gravity_m_s2)
        min_det = min_mass_determinant(compile_arm(self))
        if not min_det > 0.0:
            raise ConfigError(
                "dynamics_form",
                f"M(q) is not positive definite for every q2 with these parameters in the "
                f"{self.dynamics_form!r} form (min det M = {min_det:.4g}); the paper's form "
                f"needs large joint inertias (Table 1: J = 5 kg·m²)",
            )
        if self.payload.distance_from_elbow_m > self.link2.length_m * 1.5:
            raise ConfigError(
                "payload.distance_from_elbow_m",
                f"{self.payload.distance_from_elbow_m} m is far beyond the forearm "
                f"(link2.length_m = {self.link2.length_m} m)",
            )


@dataclass(frozen=True, slots=True)
class ArmCoefficients:
    """The arm compiled to the few lumped coefficients the equations use.

    ``p1 = (m1 + m2 + mp) L1^2 + J1``, ``p2 = m2 L2^2 + mp r^2``, ``p3 = (m2 L2 + mp r) L1``,
    ``j2 = J2``, ``g1 = (m1 + m2 + mp) g L1``, ``g2 = (m2 L2 + mp r) g``, and ``k12`` the
    factor on ``p3 cos q2`` in M12 (2 for ``paper``, 1 for ``textbook``).
    """

    p1: float
    p2: float
    p3: float
    j2: float
    g1: float
    g2: float
    textbook: bool

    @property
    def k12(self) -> float:
        """Factor on ``p3 cos q2`` in M12 (eq. 44 prints 2; the textbook model has 1)."""
        return 1.0 if self.textbook else 2.0


def compile_arm(params: ArmParams) -> ArmCoefficients:
    """Compile :class:`ArmParams` into :class:`ArmCoefficients` (done once, off the hot path)."""
    m1, l1, j1 = params.link1.mass_kg, params.link1.length_m, params.link1.inertia_kg_m2
    m2, l2, j2 = params.link2.mass_kg, params.link2.length_m, params.link2.inertia_kg_m2
    mp, r = params.payload.mass_kg, params.payload.distance_from_elbow_m
    g = params.gravity_m_s2
    return ArmCoefficients(
        p1=(m1 + m2 + mp) * l1 * l1 + j1,
        p2=m2 * l2 * l2 + mp * r * r,
        p3=(m2 * l2 + mp * r) * l1,
        j2=j2,
        g1=(m1 + m2 + mp) * g * l1,
        g2=(m2 * l2 + mp * r) * g,
        textbook=params.dynamics_form == "textbook",
    )


def min_mass_determinant(c: ArmCoefficients) -> float:
    """Smallest det M(q) over all q2, kg²·m⁴.

    det M is a concave quadratic in cos q2 (its cos² coefficient is −k12² p3² ≤ 0), so the
    minimum lies at cos q2 = ±1; with M11 > 0 (always: it is ≥ m1 L1² + J1 + m2 (L1 − L2)²),
    M(q) is positive definite everywhere iff this is > 0.
    """
    return min(
        (c.p1 + c.p2 + 2.0 * cos2 * c.p3) * (c.p2 + c.j2) - (c.p2 + c.k12 * c.p3 * cos2) ** 2
        for cos2 in (-1.0, 1.0)
    )


def mass_matrix(c: ArmCoefficients, q2: float) -> tuple[float, float, float]:
    """Inertia matrix M(q) of eq. 44 as ``(M11, M12, M22)`` (M21 = M12), kg·m².

    Real-time: three float multiplies and one cosine.
    """
    cos2 = math.cos(q2)
    m22 = c.p2 + c.j2
    m12 = c.p2 + (1.0 if c.textbook else 2.0) * c.p3 * cos2
    m11 = c.p1 + c.p2 + 2.0 * c.p3 * cos2
    return m11, m12, m22


def coriolis_vector(c: ArmCoefficients, q2: float, w1: float, w2: float) -> Pair:
    """Coriolis/centripetal torque vector C(q, q̇) q̇ of eq. 42/44, N·m (misprint 2)."""
    h = c.p3 * math.sin(q2)
    if c.textbook:
        return -h * (2.0 * w1 * w2 + w2 * w2), h * w1 * w1
    return -h * (w1 * w1 + 2.0 * w1 * w2), h * w2 * w2


def gravity_vector(c: ArmCoefficients, q1: float, q2: float) -> Pair:
    """Gravity torque vector G(q) of eq. 44, N·m."""
    g12 = c.g2 * math.cos(q1 + q2)
    return c.g1 * math.cos(q1) + g12, g12


def inverse_mass_norm(m11: float, m12: float, m22: float) -> float:
    """Spectral norm ‖M⁻¹‖₂ = 1 / λ_min(M) of a symmetric positive-definite 2x2 matrix.

    This is the norm used for ‖M0⁻¹‖ in the adaptive law (eq. 28): it is the induced norm of
    the Euclidean vector norm used for ‖S‖, as in the Lyapunov analysis (eq. 37).
    """
    half_trace = 0.5 * (m11 + m22)
    radius = math.sqrt(0.25 * (m11 - m22) ** 2 + m12 * m12)
    return 1.0 / (half_trace - radius)


def forward_dynamics(
    c: ArmCoefficients, q1: float, q2: float, w1: float, w2: float, f1: float, f2: float
) -> Pair:
    """Joint accelerations q̈ = M⁻¹ (f − C q̇ − G), rad/s², for net applied torque f (N·m).

    Real-time: plain floats, explicit 2x2 solve.
    """
    m11, m12, m22 = mass_matrix(c, q2)
    h1, h2 = coriolis_vector(c, q2, w1, w2)
    g1, g2 = gravity_vector(c, q1, q2)
    r1 = f1 - h1 - g1
    r2 = f2 - h2 - g2
    det = m11 * m22 - m12 * m12
    return (m22 * r1 - m12 * r2) / det, (m11 * r2 - m12 * r1) / det


def kinetic_energy_j(c: ArmCoefficients, q2: float, w1: float, w2: float) -> float:
    """Kinetic energy ½ q̇ᵀ M(q) q̇, J."""
    m11, m12, m22 = mass_matrix(c, q2)
    return 0.5 * (m11 * w1 * w1 + 2.0 * m12 * w1 * w2 + m22 * w2 * w2)


def potential_energy_j(c: ArmCoefficients, q1: float, q2: float) -> float:
    """Gravitational potential energy (zero with both links horizontal at the shoulder), J."""
    return c.g1 * math.sin(q1) + c.g2 * math.sin(q1 + q2)
