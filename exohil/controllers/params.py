"""Validated parameters of every controller (the ``controllers:`` section of a config)."""

from dataclasses import dataclass, field
from typing import Literal

from exohil.config_loader import (
    check_all_non_negative,
    check_all_positive,
    check_non_negative,
    check_positive,
)
from exohil.controllers.live import LiveRange, check_live
from exohil.errors import ConfigError

Pair = tuple[float, float]
Triple = tuple[float, float, float]


def _check_surface(a: int, b: int, beta: Pair) -> None:
    check_positive("a", a)
    check_positive("b", b)
    if not 1.0 < a / b < 2.0:
        hint = ""
        if a < b:
            hint = (
                " (the paper's section 5 prints 'b = 7, a = 5', a misprint: eq. 15 needs"
                " b < a < 2b, so use a: 7, b: 5)"
            )
        raise ConfigError("a", f"a/b = {a}/{b} must satisfy 1 < a/b < 2{hint}")
    check_all_positive("beta", beta)


EquivalentControlForm = Literal["sig_power", "literal"]


@dataclass(frozen=True, slots=True)
class AntsmcParams:
    """ANTSMC of eq. 15, 21, 27/30 and 28.

    Attributes:
        a, b: Surface exponent a/b (1 < a/b < 2; paper: 7/5, misprint 1).
        beta: Surface gains β_i (eq. 15).
        alpha1, alpha2: Switching gain factors α1, α2 (eq. 23).
        sigma: Adaptation rates σ0, σ1, σ2 (eq. 28), all > 0.
        d_hat_initial: d̂0(0), d̂1(0), d̂2(0) (paper: 0).
        delta: Boundary-layer width δ on ‖S‖ (eq. 27/30; paper 0.015).
        d_hat_max: Upper bound on every d̂_j (None: unbounded, the paper's law). A
            long-running daemon should set one.
        leakage_per_s: σ-modification λ: ḋ_j = σ_j(...) − λ d̂_j (0: the paper's law).
        switching: ``boundary_layer`` (eq. 27/30, misprint 5 read as ‖S‖ ≥ δ) or
            ``unit_vector`` (eq. 25 as printed: ‖S‖ ≥ 0 always holds, so S/‖S‖).
        equivalent_control: ``sig_power`` (misprint 4: M0·sig(e2)^(2−a/b)) or ``literal``
            (|e2|^(1−a/b) ⊙ (M0 e2) as printed, with |e2| floored at ``literal_e2_floor_rad_s``).
        literal_e2_floor_rad_s: Floor on |e2| for the ``literal`` reading (its factor is
            singular at e2 = 0).
    """

    a: int = 7
    b: int = 5
    beta: Pair = (2.0, 2.0)
    alpha1: float = 1.0
    alpha2: float = 0.5
    sigma: Triple = (0.1, 0.1, 0.1)
    d_hat_initial: Triple = (0.0, 0.0, 0.0)
    delta: float = 0.015
    d_hat_max: float | None = None
    leakage_per_s: float = 0.0
    switching: Literal["boundary_layer", "unit_vector"] = "boundary_layer"
    equivalent_control: EquivalentControlForm = "sig_power"
    literal_e2_floor_rad_s: float = 1e-3

    live: tuple[LiveRange, ...] = ()

    def __post_init__(self) -> None:
        check_live(self, self.live)
        _check_surface(self.a, self.b, self.beta)
        check_positive("alpha1", self.alpha1)
        check_positive("alpha2", self.alpha2)
        check_all_positive("sigma", self.sigma)
        check_all_non_negative("d_hat_initial", self.d_hat_initial)
        check_positive("delta", self.delta)
        check_non_negative("leakage_per_s", self.leakage_per_s)
        check_positive("literal_e2_floor_rad_s", self.literal_e2_floor_rad_s)
        if self.d_hat_max is not None:
            check_positive("d_hat_max", self.d_hat_max)
            if max(self.d_hat_initial) > self.d_hat_max:
                raise ConfigError("d_hat_initial", "exceeds d_hat_max")


@dataclass(frozen=True, slots=True)
class RntsmcParams:
    """RNTSMC of eq. 24: the NTSM surface with fixed uncertainty bounds d0, d1, d2."""

    a: int = 7
    b: int = 5
    beta: Pair = (2.0, 2.0)
    alpha1: float = 1.0
    alpha2: float = 0.5
    d: Triple = (2.0, 5.0, 9.0)
    equivalent_control: EquivalentControlForm = "sig_power"
    literal_e2_floor_rad_s: float = 1e-3

    live: tuple[LiveRange, ...] = ()

    def __post_init__(self) -> None:
        check_live(self, self.live)
        _check_surface(self.a, self.b, self.beta)
        check_positive("alpha1", self.alpha1)
        check_positive("alpha2", self.alpha2)
        check_all_non_negative("d", self.d)
        check_positive("literal_e2_floor_rad_s", self.literal_e2_floor_rad_s)


@dataclass(frozen=True, slots=True)
class MobayenParams:
    """The comparison law of section 5.3 (Mobayen et al. [24] as printed in the paper).

    ``τ = τ0 + τ1``, ``τ0`` = eq. 21's equivalent control, ``τ1 = −M0 (K1 s̃ + K2 sig(s̃)^p)``
    with ``s̃ = e1 + β sig(e2)^(a/b)`` (the same surface as eq. 15; misprint 6: the first e is
    the position error, the e under sig the velocity error). The paper gives no K1, K2, p; the
    shipped values are justified in ``docs/paper.md``.
    """

    a: int = 7
    b: int = 5
    beta: Pair = (2.0, 2.0)
    k1_per_s2: Pair = (1.0, 1.0)
    k2: Pair = (1.0, 1.0)
    p: float = 0.5

    live: tuple[LiveRange, ...] = ()

    def __post_init__(self) -> None:
        check_live(self, self.live)
        _check_surface(self.a, self.b, self.beta)
        check_all_non_negative("k1_per_s2", self.k1_per_s2)
        check_all_non_negative("k2", self.k2)
        if not 0.0 < self.p < 1.0:
            raise ConfigError("p", f"must satisfy 0 < p < 1, got {self.p!r}")


@dataclass(frozen=True, slots=True)
class CtcParams:
    """Computed-torque PD: τ = M0 (q̈d − Kd e2 − Kp e1) + C0 q̇ + G0."""

    kp_per_s2: Pair = (100.0, 100.0)
    kd_per_s: Pair = (20.0, 20.0)

    live: tuple[LiveRange, ...] = ()

    def __post_init__(self) -> None:
        check_live(self, self.live)
        check_all_positive("kp_per_s2", self.kp_per_s2)
        check_all_non_negative("kd_per_s", self.kd_per_s)


@dataclass(frozen=True, slots=True)
class GravityParams:
    """Gravity compensation only ("transparent" mode): τ = scale · G0(q)."""

    scale: float = 1.0

    live: tuple[LiveRange, ...] = ()

    def __post_init__(self) -> None:
        check_live(self, self.live)
        check_non_negative("scale", self.scale)
        if self.scale > 1.5:
            raise ConfigError("scale", f"over-compensating gravity by {self.scale}x is unsafe")


@dataclass(frozen=True, slots=True)
class TransparentParams:
    """Transparency: gravity and friction compensation, ``τ = g_s G0(q) + f_s F̂(q̇)``.

    F̂ is the plant's friction model (eq. 3 read with sign(q̇), misprint 3), with the sign
    smoothed so the torque stays continuous through q̇ = 0:
    ``F̂ = F_c tanh(q̇ / v_s) + F_v q̇``.

    Attributes:
        coulomb_nm: F_c per joint (the plant's ``plant.friction.coulomb_nm`` in an emulated
            rig; measured on a real one).
        viscous_nm_s_per_rad: F_v per joint.
        coulomb_smoothing_rad_s: v_s: the Coulomb term reaches 76 % of F_c at |q̇| = v_s.
        gravity_scale: g_s (1: full gravity compensation).
        friction_scale: f_s (below 1 leaves some friction: over-compensated friction pushes
            the arm on by itself).
    """

    coulomb_nm: Pair = (0.0, 0.0)
    viscous_nm_s_per_rad: Pair = (0.0, 0.0)
    coulomb_smoothing_rad_s: float = 0.05
    gravity_scale: float = 1.0
    friction_scale: float = 1.0
    live: tuple[LiveRange, ...] = ()

    def __post_init__(self) -> None:
        check_live(self, self.live)
        check_all_non_negative("coulomb_nm", self.coulomb_nm)
        check_all_non_negative("viscous_nm_s_per_rad", self.viscous_nm_s_per_rad)
        check_positive("coulomb_smoothing_rad_s", self.coulomb_smoothing_rad_s)
        if not 0.0 <= self.gravity_scale <= 1.5:
            raise ConfigError("gravity_scale", f"must be in [0, 1.5], got {self.gravity_scale}")
        if not 0.0 <= self.friction_scale <= 1.0:
            raise ConfigError("friction_scale", f"must be in [0, 1], got {self.friction_scale}")


@dataclass(frozen=True, slots=True)
class AssistParams:
    """Assist-as-needed: ANTSMC's assistance on top of transparency, only where needed.

    ``τ_j = τ_tr,j + level · w_j · (τ_antsmc,j − τ_tr,j)``, with τ_tr the transparent torque
    (``controllers.transparent``), τ_antsmc ANTSMC's (``controllers.antsmc``) and the weight
    ``w_j`` 0 while |e1_j| ≤ ``deadband_rad``, rising smoothly (smoothstep) to 1 at
    ``deadband_rad + ramp_rad``. ANTSMC's adaptation (eq. 28) runs at the rate of the
    assistance given (its Δt scaled by level · max w), so d̂ does not wind up while the wearer
    moves within the deadband.

    Attributes:
        level: Assistance level λ ∈ [0, 1] (0: transparent; 1: full ANTSMC outside the band).
        deadband_rad: |e1| within which no assistance is given, rad.
        ramp_rad: Width over which the assistance fades in beyond the deadband, rad.
    """

    level: float = 1.0
    deadband_rad: float = 0.05
    ramp_rad: float = 0.05
    live: tuple[LiveRange, ...] = ()

    def __post_init__(self) -> None:
        check_live(self, self.live)
        if not 0.0 <= self.level <= 1.0:
            raise ConfigError("level", f"must be in [0, 1], got {self.level}")
        check_non_negative("deadband_rad", self.deadband_rad)
        check_positive("ramp_rad", self.ramp_rad)


@dataclass(frozen=True, slots=True)
class ControllersParams:
    """The ``controllers:`` section: parameters of each controller."""

    antsmc: AntsmcParams = field(default_factory=AntsmcParams)
    rntsmc: RntsmcParams = field(default_factory=RntsmcParams)
    mobayen: MobayenParams = field(default_factory=MobayenParams)
    ctc: CtcParams = field(default_factory=CtcParams)
    gravity: GravityParams = field(default_factory=GravityParams)
    transparent: TransparentParams = field(default_factory=TransparentParams)
    assist: AssistParams = field(default_factory=AssistParams)
