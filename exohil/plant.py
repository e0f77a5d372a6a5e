"""The simulated plant: arm dynamics with the general model of section 3.2, integrated by RK4.

Equation of motion (eq. 1-4 and 42), with the plant's *true* parameters:

    M(q) q̈ + C(q, q̇) q̇ + G(q) = (τ − τ_off) − τ_f(q, q̇) − τ_ext(t) + τ_d(t)

* τ_f = F_c sign(q̇) + F_v q̇, Coulomb + viscous friction (eq. 3; the paper prints sign(q),
  misprint 3: ``coulomb_sign_of: position`` reproduces the print).
* τ_off: amplifier offset (eq. 4), τ_ext: external/interaction torque (eq. 1), τ_d: the lumped
  time-varying disturbance of section 5.

Torque is held constant over a control period (zero-order hold) and the period is split into
``substeps`` classic RK4 steps. Everything here is pure: time is an argument.
"""

import math
from dataclasses import dataclass, field
from typing import Literal, NamedTuple

from exohil.arm_model import (
    ArmCoefficients,
    ArmParams,
    LinkParams,
    PayloadParams,
    compile_arm,
    coriolis_vector,
    forward_dynamics,
    gravity_vector,
    mass_matrix,
)
from exohil.config_loader import check_all_non_negative, check_non_negative, check_positive
from exohil.signals import CompiledSignal, JointSignals, compile_signal, evaluate

Pair = tuple[float, float]


class PlantState(NamedTuple):
    """Joint positions (rad) and velocities (rad/s)."""

    q1_rad: float
    q2_rad: float
    w1_rad_s: float
    w2_rad_s: float


@dataclass(frozen=True, slots=True)
class FrictionParams:
    """Joint friction of eq. 3.

    Attributes:
        coulomb_nm: Coulomb friction torque F_c per joint.
        viscous_nm_s_per_rad: Viscous coefficient F_v per joint.
        coulomb_sign_of: ``velocity`` (physical, default) or ``position`` (eq. 3 as printed).
    """

    coulomb_nm: Pair = (0.0, 0.0)
    viscous_nm_s_per_rad: Pair = (0.0, 0.0)
    coulomb_sign_of: Literal["velocity", "position"] = "velocity"

    def __post_init__(self) -> None:
        check_all_non_negative("coulomb_nm", self.coulomb_nm)
        check_all_non_negative("viscous_nm_s_per_rad", self.viscous_nm_s_per_rad)


@dataclass(frozen=True, slots=True)
class MismatchParams:
    """How the plant's true parameters differ from the controller's nominal ones.

    Attributes:
        mass_scale: True link masses = nominal × this (the paper: 10 % variation, 1.1).
        inertia_scale: True joint inertias = nominal × this.
        length_scale: True link lengths = nominal × this.
    """

    mass_scale: float = 1.0
    inertia_scale: float = 1.0
    length_scale: float = 1.0

    def __post_init__(self) -> None:
        check_positive("mass_scale", self.mass_scale)
        check_positive("inertia_scale", self.inertia_scale)
        check_positive("length_scale", self.length_scale)


@dataclass(frozen=True, slots=True)
class PlantParams:
    """The plant beyond the nominal arm: mismatch, payload, friction, offsets, disturbances.

    Attributes:
        dynamics_form: Rigid-body form of the true plant (``paper`` or ``textbook``).
        mismatch: True-versus-nominal parameter scaling.
        payload_kg: Point mass on the forearm (true plant only).
        payload_distance_from_elbow_m: Its distance from the elbow.
        friction: Joint friction (eq. 3).
        amplifier_offset_nm: τ_off of eq. 4 per joint.
        disturbance: τ_d(t) of section 5, per joint.
        external_torque: τ_ext(t) of eq. 1, per joint (e.g. the wearer pushing).
    """

    dynamics_form: Literal["paper", "textbook"] = "paper"
    mismatch: MismatchParams = field(default_factory=MismatchParams)
    payload_kg: float = 0.0
    payload_distance_from_elbow_m: float = 0.0
    friction: FrictionParams = field(default_factory=FrictionParams)
    amplifier_offset_nm: Pair = (0.0, 0.0)
    disturbance: JointSignals = field(default_factory=JointSignals)
    external_torque: JointSignals = field(default_factory=JointSignals)

    def __post_init__(self) -> None:
        check_non_negative("payload_kg", self.payload_kg)
        check_non_negative("payload_distance_from_elbow_m", self.payload_distance_from_elbow_m)


def true_arm(nominal: ArmParams, plant: PlantParams) -> ArmParams:
    """The plant's true arm: the nominal one scaled by the mismatch, plus the payload."""
    mm = plant.mismatch
    links = [
        LinkParams(
            mass_kg=link.mass_kg * mm.mass_scale,
            length_m=link.length_m * mm.length_scale,
            inertia_kg_m2=link.inertia_kg_m2 * mm.inertia_scale,
        )
        for link in (nominal.link1, nominal.link2)
    ]
    return ArmParams(
        link1=links[0],
        link2=links[1],
        gravity_m_s2=nominal.gravity_m_s2,
        dynamics_form=plant.dynamics_form,
        payload=PayloadParams(plant.payload_kg, plant.payload_distance_from_elbow_m),
    )


@dataclass(frozen=True, slots=True)
class CompiledPlant:
    """Plant compiled for integration: true arm coefficients and float-only terms."""

    arm: ArmCoefficients
    coulomb_nm: Pair
    viscous_nm_s_per_rad: Pair
    coulomb_on_position: bool
    offset_nm: Pair
    disturbance: tuple[CompiledSignal, CompiledSignal]
    external: tuple[CompiledSignal, CompiledSignal]


def compile_plant(nominal: ArmParams, plant: PlantParams) -> CompiledPlant:
    """Compile the plant once, before the run."""
    return CompiledPlant(
        arm=compile_arm(true_arm(nominal, plant)),
        coulomb_nm=plant.friction.coulomb_nm,
        viscous_nm_s_per_rad=plant.friction.viscous_nm_s_per_rad,
        coulomb_on_position=plant.friction.coulomb_sign_of == "position",
        offset_nm=plant.amplifier_offset_nm,
        disturbance=(
            compile_signal(plant.disturbance.joint1),
            compile_signal(plant.disturbance.joint2),
        ),
        external=(
            compile_signal(plant.external_torque.joint1),
            compile_signal(plant.external_torque.joint2),
        ),
    )


def _sign(x: float) -> float:
    return 1.0 if x > 0.0 else (-1.0 if x < 0.0 else 0.0)


def net_torque(p: CompiledPlant, t_s: float, state: PlantState, tau: Pair) -> Pair:
    """Right-hand side torque (τ − τ_off) − τ_f − τ_ext + τ_d at time ``t_s``, N·m."""
    q1, q2, w1, w2 = state
    s1, s2 = (q1, q2) if p.coulomb_on_position else (w1, w2)
    f1 = (
        tau[0]
        - p.offset_nm[0]
        - p.coulomb_nm[0] * _sign(s1)
        - p.viscous_nm_s_per_rad[0] * w1
        - evaluate(p.external[0], t_s)
        + evaluate(p.disturbance[0], t_s)
    )
    f2 = (
        tau[1]
        - p.offset_nm[1]
        - p.coulomb_nm[1] * _sign(s2)
        - p.viscous_nm_s_per_rad[1] * w2
        - evaluate(p.external[1], t_s)
        + evaluate(p.disturbance[1], t_s)
    )
    return f1, f2


_FREE = (False, False)


def derivative(
    p: CompiledPlant,
    t_s: float,
    state: PlantState,
    tau: Pair,
    locked: tuple[bool, bool] = _FREE,
) -> PlantState:
    """State derivative (q̇, q̈) of the plant.

    ``locked`` joints are held still by a brake (their velocity in ``state`` must be 0): a
    locked joint has q̇ = q̈ = 0, the other follows its own row of eq. 42 with that joint's
    acceleration zero (the brake takes whatever the locked row needs).
    """
    f1, f2 = net_torque(p, t_s, state, tau)
    if not (locked[0] or locked[1]):
        a1, a2 = forward_dynamics(p.arm, state[0], state[1], state[2], state[3], f1, f2)
        return PlantState(state[2], state[3], a1, a2)
    if locked[0] and locked[1]:
        return PlantState(0.0, 0.0, 0.0, 0.0)
    q1, q2, w1, w2 = state
    m11, _, m22 = mass_matrix(p.arm, q2)
    h1, h2 = coriolis_vector(p.arm, q2, w1, w2)
    g1, g2 = gravity_vector(p.arm, q1, q2)
    if locked[0]:
        return PlantState(0.0, w2, 0.0, (f2 - h2 - g2) / m22)
    return PlantState(w1, 0.0, (f1 - h1 - g1) / m11, 0.0)


def brake_engage(p: CompiledPlant, state: PlantState, locked: tuple[bool, bool]) -> PlantState:
    """Velocities just after ideal brakes on the ``locked`` joints engaged (an impulse on each
    locked coordinate only): a locked joint stops; a free joint keeps its generalized momentum
    (row of M(q) q̇, eq. 42), so kinetic energy can only fall. No-op for joints already still.
    """
    q1, q2, w1, w2 = state
    if locked[0] and locked[1]:
        return PlantState(q1, q2, 0.0, 0.0)
    m11, m12, m22 = mass_matrix(p.arm, q2)
    if locked[0]:
        return PlantState(q1, q2, 0.0, w2 + m12 / m22 * w1)
    if locked[1]:
        return PlantState(q1, q2, w1 + m12 / m11 * w2, 0.0)
    return state


def rk4_advance(
    p: CompiledPlant,
    t_s: float,
    state: PlantState,
    tau: Pair,
    dt_s: float,
    substeps: int,
    locked: tuple[bool, bool] = _FREE,
) -> PlantState:
    """Advance the plant by one control period ``dt_s`` under zero-order-hold torque ``tau``.

    Args:
        p: Compiled plant.
        t_s: Time at the start of the period, s.
        state: State at ``t_s``.
        tau: Commanded joint torques, held over the period, N·m.
        dt_s: Control period, s.
        substeps: Number of classic RK4 steps the period is split into (≥ 1).
        locked: Joints held by a brake (see :func:`derivative`).

    Returns:
        The state at ``t_s + dt_s``. Non-finite values are returned as they are; the caller
        decides (the offline simulator raises SimulationError).
    """
    h = dt_s / substeps
    x = state
    t = t_s
    for _ in range(substeps):
        k1 = derivative(p, t, x, tau, locked)
        k2 = derivative(p, t + 0.5 * h, _axpy(x, 0.5 * h, k1), tau, locked)
        k3 = derivative(p, t + 0.5 * h, _axpy(x, 0.5 * h, k2), tau, locked)
        k4 = derivative(p, t + h, _axpy(x, h, k3), tau, locked)
        x = PlantState(
            x[0] + h / 6.0 * (k1[0] + 2.0 * k2[0] + 2.0 * k3[0] + k4[0]),
            x[1] + h / 6.0 * (k1[1] + 2.0 * k2[1] + 2.0 * k3[1] + k4[1]),
            x[2] + h / 6.0 * (k1[2] + 2.0 * k2[2] + 2.0 * k3[2] + k4[2]),
            x[3] + h / 6.0 * (k1[3] + 2.0 * k2[3] + 2.0 * k3[3] + k4[3]),
        )
        t += h
    return x


def _axpy(x: PlantState, a: float, k: PlantState) -> PlantState:
    return PlantState(x[0] + a * k[0], x[1] + a * k[1], x[2] + a * k[2], x[3] + a * k[3])


def is_finite(state: PlantState) -> bool:
    """True when every component of ``state`` is finite."""
    return all(math.isfinite(v) for v in state)
