"""Transparency and assist-as-needed: modes in which the wearer leads.

* :class:`Transparent` (``transparent``): gravity and friction compensation,
  ``τ = g_s G0(q) + f_s (F_c tanh(q̇/v_s) + F_v q̇)`` (the plant's friction model, eq. 3 with
  the sign smoothed): the exoskeleton carries its own and the arm's weight and its joints'
  friction, and otherwise lets the wearer move.
* :class:`AssistAsNeeded` (``assist``): transparency plus ANTSMC's assistance toward the
  reference, only where the wearer falls behind: per joint ``τ = τ_tr + λ w(|e1|) (τ_antsmc −
  τ_tr)`` with a smooth deadband weight w and an assistance level λ an operator can change
  live (``exohil ctl set level 0.5`` with ``controllers.assist.live``).

Neither holds the arm to the reference (the wearer may be anywhere within the deadband, or
anywhere at all in transparency), so both declare ``tracks_reference = False``: the safety
supervisor's rules that measure |q_d − q| (tracking lost, the stuck-encoder error-growth rule)
do not apply to them, while every check on the feedback itself and the model-based
stuck-encoder check (:mod:`exohil.reachable`) do.
"""

import math
from dataclasses import dataclass, replace

from exohil.arm_model import ArmCoefficients, gravity_vector
from exohil.controllers.antsmc import Antsmc
from exohil.controllers.base import ControllerState, ControlOutput, Pair
from exohil.controllers.live import SetGain, set_gain
from exohil.controllers.params import AssistParams, TransparentParams
from exohil.references import RefSample

_NO_SURFACE = (0.0, 0.0)


@dataclass(frozen=True, slots=True)
class Transparent:
    """Gravity + friction compensation (see the module docstring)."""

    arm: ArmCoefficients
    p: TransparentParams
    name: str = "transparent"

    @property
    def adaptive(self) -> bool:
        """False: nothing adapts."""
        return False

    @property
    def tracks_reference(self) -> bool:
        """False: the wearer leads; the reference is ignored."""
        return False

    def initial_state(self) -> ControllerState:
        """Stateless: ()."""
        return ()

    def retune(self, request: SetGain) -> tuple["Transparent", str]:
        """Transparency with one gain changed (e.g. ``friction_scale``)."""
        p, change = set_gain(self.p, self.p.live, request)
        return replace(self, p=p), change

    def torque(self, q: Pair, qdot: Pair) -> Pair:
        """``g_s G0(q) + f_s F̂(q̇)``, N·m.

        Real-time: plain floats, one cos pair and two tanh.
        """
        p = self.p
        g1, g2 = gravity_vector(self.arm, q[0], q[1])
        v_s = p.coulomb_smoothing_rad_s
        f1 = p.coulomb_nm[0] * math.tanh(qdot[0] / v_s) + p.viscous_nm_s_per_rad[0] * qdot[0]
        f2 = p.coulomb_nm[1] * math.tanh(qdot[1] / v_s) + p.viscous_nm_s_per_rad[1] * qdot[1]
        gs, fs = p.gravity_scale, p.friction_scale
        return (gs * g1 + fs * f1, gs * g2 + fs * f2)

    def step(
        self,
        t_s: float,
        dt_s: float,
        q: Pair,
        qdot: Pair,
        ref: RefSample,
        state: ControllerState,
    ) -> tuple[ControlOutput, ControllerState]:
        """The compensation torque at the measured state; the reference is ignored."""
        tau = self.torque(q, qdot)
        return ControlOutput(tau, _NO_SURFACE, tau, (0.0, 0.0), None), state


def assistance_weight(error_rad: float, deadband_rad: float, ramp_rad: float) -> float:
    """0 for |e| ≤ deadband, smoothstep up to 1 at deadband + ramp (C1 at both ends)."""
    x = (abs(error_rad) - deadband_rad) / ramp_rad
    if x <= 0.0:
        return 0.0
    if x >= 1.0:
        return 1.0
    return x * x * (3.0 - 2.0 * x)


@dataclass(frozen=True, slots=True)
class AssistAsNeeded:
    """Transparency plus ANTSMC's assistance beyond a tracking deadband, scaled by a level.

    The state is ANTSMC's d̂ (eq. 28), integrated over ``λ · max_j w_j · Δt``.
    """

    base: Transparent
    antsmc: Antsmc
    p: AssistParams
    name: str = "assist"

    @property
    def adaptive(self) -> bool:
        """True: ANTSMC's d̂, which the supervisor bounds."""
        return True

    @property
    def tracks_reference(self) -> bool:
        """False: within the deadband the wearer leads (see the module docstring)."""
        return False

    @classmethod
    def create(
        cls, arm: ArmCoefficients, base: TransparentParams, antsmc: Antsmc, p: AssistParams
    ) -> "AssistAsNeeded":
        """Compile from the transparent and assist sections and a compiled ANTSMC."""
        return cls(Transparent(arm, base), antsmc, p)

    def initial_state(self) -> ControllerState:
        """ANTSMC's d̂(0)."""
        return self.antsmc.initial_state()

    def retune(self, request: SetGain) -> tuple["AssistAsNeeded", str]:
        """Assist-as-needed with one of its own gains changed (``level``, ``deadband_rad``,
        ``ramp_rad``)."""
        p, change = set_gain(self.p, self.p.live, request)
        return replace(self, p=p), change

    def step(
        self,
        t_s: float,
        dt_s: float,
        q: Pair,
        qdot: Pair,
        ref: RefSample,
        state: ControllerState,
    ) -> tuple[ControlOutput, ControllerState]:
        """Transparency, plus λ w (τ_antsmc − τ_tr) per joint.

        Real-time: one ANTSMC step and one transparent torque, plain floats.
        """
        p = self.p
        w1 = p.level * assistance_weight(q[0] - ref.q1_rad, p.deadband_rad, p.ramp_rad)
        w2 = p.level * assistance_weight(q[1] - ref.q2_rad, p.deadband_rad, p.ramp_rad)
        inner, next_state = self.antsmc.step(t_s, dt_s * max(w1, w2), q, qdot, ref, state)
        b1, b2 = self.base.torque(q, qdot)
        a1, a2 = w1 * (inner.torque_nm[0] - b1), w2 * (inner.torque_nm[1] - b2)
        tau = (b1 + a1, b2 + a2)
        return ControlOutput(tau, inner.surface, (b1, b2), (a1, a2), inner.d_hat), next_state
