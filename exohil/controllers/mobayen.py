"""The comparison controller of section 5.3 (Mobayen et al. [24], as printed in the paper)."""

from dataclasses import dataclass

from exohil.arm_model import ArmCoefficients
from exohil.controllers.base import ControllerState, ControlOutput, Pair, sig_pow
from exohil.controllers.live import SetGain, set_gain
from exohil.controllers.ntsm import NtsmSurface
from exohil.controllers.params import MobayenParams
from exohil.references import RefSample


@dataclass(frozen=True, slots=True)
class Mobayen:
    """``τ = τ0 + τ1``, ``τ1 = −M0 (K1 s̃ + K2 sig(s̃)^p)`` on the surface of eq. 15.

    τ0 as printed is ``M0 q̈d + C0 q̇ + G0 − M0 (β⁻¹ (b/a) sig(e2)^(2−a/b))``, i.e. exactly
    eq. 21's τ_eq, so it is computed by the same code.
    """

    surface: NtsmSurface
    p: MobayenParams
    name: str = "mobayen"

    @property
    def adaptive(self) -> bool:
        """False: nothing adapts."""
        return False

    @property
    def tracks_reference(self) -> bool:
        """True: the sliding surface drives e = q − q_d to zero."""
        return True

    @classmethod
    def create(cls, arm: ArmCoefficients, p: MobayenParams) -> "Mobayen":
        """Compile the controller for the nominal arm."""
        return cls(NtsmSurface.create(arm, p.a, p.b, p.beta, False, 1.0), p)

    def initial_state(self) -> ControllerState:
        """Stateless: ()."""
        return ()

    def retune(self, request: SetGain) -> tuple["Mobayen", str]:
        """The section 5.3 law with one gain changed."""
        p, change = set_gain(self.p, self.p.live, request)
        return Mobayen.create(self.surface.arm, p), change

    def step(
        self,
        t_s: float,
        dt_s: float,
        q: Pair,
        qdot: Pair,
        ref: RefSample,
        state: ControllerState,
    ) -> tuple[ControlOutput, ControllerState]:
        """One evaluation of the section 5.3 law."""
        p = self.p
        t = self.surface.evaluate(q, qdot, ref)
        r1 = p.k1_per_s2[0] * t.s1 + p.k2[0] * sig_pow(t.s1, p.p)
        r2 = p.k1_per_s2[1] * t.s2 + p.k2[1] * sig_pow(t.s2, p.p)
        sw1 = -(t.m11 * r1 + t.m12 * r2)
        sw2 = -(t.m12 * r1 + t.m22 * r2)
        tau = (t.eq1_nm + sw1, t.eq2_nm + sw2)
        return ControlOutput(tau, (t.s1, t.s2), (t.eq1_nm, t.eq2_nm), (sw1, sw2), None), state
