"""Baselines labs expect beside the paper's laws: computed-torque PD and gravity compensation."""

from dataclasses import dataclass, replace

from exohil.arm_model import ArmCoefficients, coriolis_vector, gravity_vector, mass_matrix
from exohil.controllers.base import ControllerState, ControlOutput, Pair
from exohil.controllers.live import SetGain, set_gain
from exohil.controllers.params import CtcParams, GravityParams
from exohil.references import RefSample

_NO_SURFACE = (0.0, 0.0)


@dataclass(frozen=True, slots=True)
class ComputedTorquePd:
    """``τ = M0 (q̈d − Kd e2 − Kp e1) + C0 q̇ + G0``; equivalent part = M0 q̈d + C0 q̇ + G0.

    There is no sliding surface: ``surface`` is reported as (0, 0).
    """

    arm: ArmCoefficients
    p: CtcParams
    name: str = "ctc"

    @property
    def adaptive(self) -> bool:
        """False: nothing adapts."""
        return False

    @property
    def tracks_reference(self) -> bool:
        """True: the PD terms drive e = q − q_d to zero."""
        return True

    def initial_state(self) -> ControllerState:
        """Stateless: ()."""
        return ()

    def retune(self, request: SetGain) -> tuple["ComputedTorquePd", str]:
        """Computed-torque PD with one gain changed."""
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
        """One evaluation of the computed-torque law."""
        kp, kd = self.p.kp_per_s2, self.p.kd_per_s
        m11, m12, m22 = mass_matrix(self.arm, q[1])
        h1, h2 = coriolis_vector(self.arm, q[1], qdot[0], qdot[1])
        g1, g2 = gravity_vector(self.arm, q[0], q[1])
        u1 = -kd[0] * (qdot[0] - ref.v1_rad_s) - kp[0] * (q[0] - ref.q1_rad)
        u2 = -kd[1] * (qdot[1] - ref.v2_rad_s) - kp[1] * (q[1] - ref.q2_rad)
        a1, a2 = ref.a1_rad_s2, ref.a2_rad_s2
        eq = (m11 * a1 + m12 * a2 + h1 + g1, m12 * a1 + m22 * a2 + h2 + g2)
        fb = (m11 * u1 + m12 * u2, m12 * u1 + m22 * u2)
        tau = (eq[0] + fb[0], eq[1] + fb[1])
        return ControlOutput(tau, _NO_SURFACE, eq, fb, None), state


@dataclass(frozen=True, slots=True)
class GravityCompensation:
    """``τ = scale · G0(q)``: the "transparent" mode used to check a rig by hand."""

    arm: ArmCoefficients
    p: GravityParams
    name: str = "gravity"

    @property
    def adaptive(self) -> bool:
        """False: nothing adapts."""
        return False

    @property
    def tracks_reference(self) -> bool:
        """False: it only holds the arm up against gravity and follows no reference."""
        return False

    def initial_state(self) -> ControllerState:
        """Stateless: ()."""
        return ()

    def retune(self, request: SetGain) -> tuple["GravityCompensation", str]:
        """Gravity compensation with its scale changed."""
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
        """Gravity torque at the measured pose; the reference is ignored."""
        g1, g2 = gravity_vector(self.arm, q[0], q[1])
        tau = (self.p.scale * g1, self.p.scale * g2)
        return ControlOutput(tau, _NO_SURFACE, tau, (0.0, 0.0), None), state
