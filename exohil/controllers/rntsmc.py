"""Robust non-singular terminal sliding mode control, RNTSMC (eq. 24)."""

import math
from dataclasses import dataclass

from exohil.arm_model import ArmCoefficients
from exohil.controllers.base import ControllerState, ControlOutput, Pair
from exohil.controllers.live import SetGain, set_gain
from exohil.controllers.ntsm import NtsmSurface, uncertainty_bound
from exohil.controllers.params import RntsmcParams
from exohil.references import RefSample


@dataclass(frozen=True, slots=True)
class Rntsmc:
    """RNTSMC: ``τ = τ_eq − S/(α1 ‖S‖) · α2 (d0 + d1‖q‖ + d2‖q̇‖²)`` with fixed d (eq. 24).

    The unit vector S/‖S‖ is discontinuous at S = 0 (this is what chatters); at exactly
    ‖S‖ = 0 the switching term is taken as 0.
    """

    surface: NtsmSurface
    p: RntsmcParams
    name: str = "rntsmc"

    @property
    def adaptive(self) -> bool:
        """False: ``d_hat`` carries the fixed gains (d0, d1, d2), not an estimate."""
        return False

    @property
    def tracks_reference(self) -> bool:
        """True: the sliding surface drives e = q − q_d to zero."""
        return True

    @classmethod
    def create(cls, arm: ArmCoefficients, p: RntsmcParams) -> "Rntsmc":
        """Compile the controller for the nominal arm."""
        literal = p.equivalent_control == "literal"
        return cls(NtsmSurface.create(arm, p.a, p.b, p.beta, literal, p.literal_e2_floor_rad_s), p)

    def initial_state(self) -> ControllerState:
        """Stateless: ()."""
        return ()

    def retune(self, request: SetGain) -> tuple["Rntsmc", str]:
        """RNTSMC with one gain changed."""
        p, change = set_gain(self.p, self.p.live, request)
        return Rntsmc.create(self.surface.arm, p), change

    def step(
        self,
        t_s: float,
        dt_s: float,
        q: Pair,
        qdot: Pair,
        ref: RefSample,
        state: ControllerState,
    ) -> tuple[ControlOutput, ControllerState]:
        """One evaluation of eq. 24."""
        p = self.p
        terms = self.surface.evaluate(q, qdot, ref)
        s1, s2 = terms.s1, terms.s2
        norm_s = math.hypot(s1, s2)
        bound = uncertainty_bound(p.d[0], p.d[1], p.d[2], q, qdot)
        # S/‖S‖ first (each component ≤ 1), then the bound: no overflow for tiny ‖S‖.
        u1, u2 = (s1 / norm_s, s2 / norm_s) if norm_s > 0.0 else (0.0, 0.0)
        gain = p.alpha2 * bound / p.alpha1
        sw1, sw2 = -gain * u1, -gain * u2
        tau = (terms.eq1_nm + sw1, terms.eq2_nm + sw2)
        return ControlOutput(tau, (s1, s2), (terms.eq1_nm, terms.eq2_nm), (sw1, sw2), p.d), state
