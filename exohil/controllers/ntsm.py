"""The non-singular terminal sliding surface (eq. 15) and equivalent control (eq. 21).

Shared by ANTSMC, RNTSMC and the section 5.3 comparison law, which all use the same surface
``S = e1 + β sig(e2)^(a/b)`` and the same model-based term

    τ_eq = −M0(q) · ((1/β)(b/a) sig(e2)^(2−a/b)) + M0(q) q̈d + C0(q, q̇) q̇ + G0(q)   (eq. 21)

(misprint 4: the printed ``|e2|^(−a/b+1) M0 e2`` is read as M0 times the element-wise
``|e2|^(2−a/b) sign(e2)``, which is bounded and continuous at e2 = 0 because 2 − a/b > 0; the
``literal`` form multiplies ``|e2|^(1−a/b)`` element-wise onto ``M0 e2``, with |e2| floored).
"""

import math
from dataclasses import dataclass
from typing import NamedTuple

from exohil.arm_model import ArmCoefficients, coriolis_vector, gravity_vector, mass_matrix
from exohil.controllers.base import Pair, sig_pow
from exohil.references import RefSample


class NtsmTerms(NamedTuple):
    """Surface, equivalent control and the nominal inertia at one instant."""

    s1: float
    s2: float
    eq1_nm: float
    eq2_nm: float
    m11: float
    m12: float
    m22: float


@dataclass(frozen=True, slots=True)
class NtsmSurface:
    """Compiled surface parameters.

    Attributes:
        arm: Nominal arm (M0, C0, G0).
        ratio: a/b.
        beta: (β1, β2).
        gain: ((b/a)/β1, (b/a)/β2), the factor of eq. 21.
        literal: Use the printed ``|e2|^(1−a/b) ⊙ (M0 e2)`` form of eq. 21.
        e2_floor_rad_s: Floor on |e2| in the literal form.
    """

    arm: ArmCoefficients
    ratio: float
    beta: Pair
    gain: Pair
    literal: bool
    e2_floor_rad_s: float

    @classmethod
    def create(
        cls, arm: ArmCoefficients, a: int, b: int, beta: Pair, literal: bool, e2_floor: float
    ) -> "NtsmSurface":
        """Compile from the configured a, b, β."""
        k = b / a
        return cls(arm, a / b, beta, (k / beta[0], k / beta[1]), literal, e2_floor)

    def evaluate(self, q: Pair, qdot: Pair, ref: RefSample) -> NtsmTerms:
        """S (eq. 15) and τ_eq (eq. 21) for the measured state and the reference.

        Real-time: plain floats, two cos/sin pairs and four powers.
        """
        q1, q2 = q
        w1, w2 = qdot
        e21 = w1 - ref.v1_rad_s
        e22 = w2 - ref.v2_rad_s
        r = self.ratio
        s1 = q1 - ref.q1_rad + self.beta[0] * sig_pow(e21, r)
        s2 = q2 - ref.q2_rad + self.beta[1] * sig_pow(e22, r)
        m11, m12, m22 = mass_matrix(self.arm, q2)
        h1, h2 = coriolis_vector(self.arm, q2, w1, w2)
        g1, g2 = gravity_vector(self.arm, q1, q2)
        k1, k2 = self.gain
        a1, a2 = ref.a1_rad_s2, ref.a2_rad_s2
        if self.literal:
            floor = self.e2_floor_rad_s
            me1 = m11 * e21 + m12 * e22
            me2 = m12 * e21 + m22 * e22
            f1 = max(abs(e21), floor) ** (1.0 - r)
            f2 = max(abs(e22), floor) ** (1.0 - r)
            eq1 = m11 * a1 + m12 * a2 - k1 * f1 * me1 + h1 + g1
            eq2 = m12 * a1 + m22 * a2 - k2 * f2 * me2 + h2 + g2
        else:
            v1 = a1 - k1 * sig_pow(e21, 2.0 - r)
            v2 = a2 - k2 * sig_pow(e22, 2.0 - r)
            eq1 = m11 * v1 + m12 * v2 + h1 + g1
            eq2 = m12 * v1 + m22 * v2 + h2 + g2
        return NtsmTerms(s1, s2, eq1, eq2, m11, m12, m22)


def uncertainty_bound(d0: float, d1: float, d2: float, q: Pair, qdot: Pair) -> float:
    """``d0 + d1 ‖q‖ + d2 ‖q̇‖²`` of eq. 9/23 (Euclidean norms), N·m."""
    return d0 + d1 * math.hypot(q[0], q[1]) + d2 * (qdot[0] * qdot[0] + qdot[1] * qdot[1])
