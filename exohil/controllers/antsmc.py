"""Adaptive non-singular terminal sliding mode control, ANTSMC (eq. 15, 21, 27/30, 28)."""

import math
from dataclasses import dataclass

from exohil.arm_model import ArmCoefficients, inverse_mass_norm
from exohil.controllers.base import ControllerState, ControlOutput, Pair
from exohil.controllers.live import SetGain, set_gain
from exohil.controllers.ntsm import NtsmSurface, uncertainty_bound
from exohil.controllers.params import AntsmcParams
from exohil.references import RefSample


@dataclass(frozen=True, slots=True)
class Antsmc:
    """ANTSMC: ``τ = τ_eq − S/(α1 max(‖S‖, δ)) · α2 (d̂0 + d̂1‖q‖ + d̂2‖q̇‖²)`` (eq. 30).

    The state is (d̂0, d̂1, d̂2), integrated by forward Euler over each control period with
    the adaptive law of eq. 28, ``ḋ0 = σ0 ‖S‖ ‖M0⁻¹‖``, ``ḋ1 = σ1 ‖S‖ ‖M0⁻¹‖ ‖q‖``,
    ``ḋ2 = σ2 ‖S‖ ‖M0⁻¹‖ ‖q̇‖²``. ‖S‖, ‖q‖, ‖q̇‖ are Euclidean norms and ‖M0⁻¹‖ the spectral
    norm 1/λ_min(M0) (the norm induced by the Euclidean one, as in the proof, eq. 37).
    Options beyond the paper (off by default): an upper bound on each d̂_j and leakage
    ``− λ d̂_j`` (σ-modification) so a long-running daemon cannot wind d̂ up.

    The torque at step k uses d̂(k); the returned state is d̂(k+1).
    """

    surface: NtsmSurface
    p: AntsmcParams
    name: str = "antsmc"

    @property
    def adaptive(self) -> bool:
        """True: ``d_hat`` is the adaptive estimate of eq. 28, which the supervisor bounds."""
        return True

    @property
    def tracks_reference(self) -> bool:
        """True: the sliding surface drives e = q − q_d to zero."""
        return True

    @classmethod
    def create(cls, arm: ArmCoefficients, p: AntsmcParams) -> "Antsmc":
        """Compile the controller for the nominal arm."""
        literal = p.equivalent_control == "literal"
        return cls(NtsmSurface.create(arm, p.a, p.b, p.beta, literal, p.literal_e2_floor_rad_s), p)

    def initial_state(self) -> ControllerState:
        """(d̂0(0), d̂1(0), d̂2(0))."""
        return self.p.d_hat_initial

    def retune(self, request: SetGain) -> tuple["Antsmc", str]:
        """ANTSMC with one gain changed (d̂ carries over)."""
        p, change = set_gain(self.p, self.p.live, request)
        return Antsmc.create(self.surface.arm, p), change

    def step(
        self,
        t_s: float,
        dt_s: float,
        q: Pair,
        qdot: Pair,
        ref: RefSample,
        state: ControllerState,
    ) -> tuple[ControlOutput, ControllerState]:
        """One evaluation of eq. 30 and one Euler step of eq. 28.

        Real-time: plain floats; about 5 µs on the benchmark machine.
        """
        p = self.p
        d0, d1, d2 = state
        terms = self.surface.evaluate(q, qdot, ref)
        s1, s2 = terms.s1, terms.s2
        norm_s = math.hypot(s1, s2)
        if p.switching == "boundary_layer":
            denominator = max(norm_s, p.delta)
        else:
            denominator = norm_s if norm_s > 0.0 else math.inf
        # S / denominator first (each component ≤ 1 in magnitude), then the bound.
        gain = p.alpha2 * uncertainty_bound(d0, d1, d2, q, qdot) / p.alpha1
        sw1, sw2 = -gain * (s1 / denominator), -gain * (s2 / denominator)
        tau = (terms.eq1_nm + sw1, terms.eq2_nm + sw2)
        out = ControlOutput(tau, (s1, s2), (terms.eq1_nm, terms.eq2_nm), (sw1, sw2), (d0, d1, d2))

        rate = norm_s * inverse_mass_norm(terms.m11, terms.m12, terms.m22)
        sigma0, sigma1, sigma2 = p.sigma
        # Leakage is integrated exactly (d̂ e^(−λ dt)): it can never flip d̂'s sign.
        decay = math.exp(-p.leakage_per_s * dt_s) if p.leakage_per_s > 0.0 else 1.0
        n0 = d0 * decay + dt_s * sigma0 * rate
        n1 = d1 * decay + dt_s * sigma1 * rate * math.hypot(q[0], q[1])
        n2 = d2 * decay + dt_s * sigma2 * rate * (qdot[0] * qdot[0] + qdot[1] * qdot[1])
        if p.d_hat_max is not None:
            top = p.d_hat_max
            n0, n1, n2 = min(n0, top), min(n1, top), min(n2, top)
        return out, (n0, n1, n2)
