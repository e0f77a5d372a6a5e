"""Offline simulator: a controller and the simulated plant, no bus, no clock.

Each control tick k at t_k = k/rate: sample the reference, evaluate the controller on the
plant state at t_k, then integrate the plant over [t_k, t_k+1) with the torque held (ZOH).
The trace records the state at t_k next to the torque applied from t_k on.

With ``limits`` (``exohil sim --limits``) the controller's torque goes through the safety
supervisor's shaping as the daemon's does (:func:`exohil.safety.shape_torque`): the soft-limit
spring, the slew limit from the previous tick's torque (from zero at the start, as every arm
starts) and the torque limit of ``safety.joints``; the trace then holds the shaped torque.
"""

from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np
import numpy.typing as npt

from exohil.arm_model import compile_arm
from exohil.controllers.base import Controller
from exohil.controllers.factory import build_controller
from exohil.errors import SimulationError
from exohil.plant import PlantState, compile_plant, is_finite, rk4_advance
from exohil.references import Reference, build_reference
from exohil.safety import SafetyParams, shape_torque

FloatArray = npt.NDArray[np.float64]

if TYPE_CHECKING:
    from exohil.config import ExohilConfig


@dataclass(frozen=True)
class SimTrace:
    """Everything a run produced, one row per control tick.

    Attributes:
        controller: Controller name.
        dt_s: Control period.
        t_s: Tick times, shape (n,).
        q_rad, q_ref_rad: Measured and desired positions, (n, 2).
        qdot_rad_s, qdot_ref_rad_s: Measured and desired velocities, (n, 2).
        torque_nm: Commanded torque, (n, 2).
        surface: Sliding surface S, (n, 2).
        equivalent_nm, switching_nm: The two parts of the torque, (n, 2).
        d_hat: d̂ (or fixed d) per tick, (n, 3), or None.
        limited_ticks: Ticks whose torque the limits changed on some joint (0 without
            limits).
    """

    controller: str
    dt_s: float
    t_s: FloatArray
    q_rad: FloatArray
    q_ref_rad: FloatArray
    qdot_rad_s: FloatArray
    qdot_ref_rad_s: FloatArray
    torque_nm: FloatArray
    surface: FloatArray
    equivalent_nm: FloatArray
    switching_nm: FloatArray
    d_hat: FloatArray | None
    limited_ticks: int = 0

    @property
    def duration_s(self) -> float:
        """Length of the run, s."""
        return len(self.t_s) * self.dt_s


def simulate(
    cfg: "ExohilConfig",
    controller_name: str | None = None,
    duration_s: float | None = None,
    controller: Controller | None = None,
    limits: SafetyParams | None = None,
    reference: Reference | None = None,
) -> SimTrace:
    """Run the configured scenario offline.

    Args:
        cfg: The configuration.
        controller_name: Controller to build from ``cfg.controllers`` (default: the scenario's).
        duration_s: Run length (default: the scenario's).
        controller: A ready-made controller instead of one built by name.
        limits: Shape the torque with these limits as the daemon's supervisor does (None:
            the controller's torque as it is).
        reference: A ready-made reference (a trajectory file's, read by the caller) instead
            of the one built from ``cfg.reference``.

    Raises:
        SimulationError: the plant state became non-finite (the run diverged).
    """
    sc = cfg.scenario
    if controller is None:
        controller = build_controller(
            controller_name or sc.controller, compile_arm(cfg.arm), cfg.controllers
        )
    plant = compile_plant(cfg.arm, cfg.plant)
    if reference is None:
        reference = build_reference(cfg.reference, sc.initial_position_rad)
    dt = 1.0 / sc.control_rate_hz
    n = round((duration_s if duration_s is not None else sc.duration_s) / dt)
    substeps = sc.rk4_substeps

    x = PlantState(*sc.initial_position_rad, *sc.initial_velocity_rad_s)
    state = controller.initial_state()
    rows: list[tuple[float, ...]] = []
    d_hats: list[tuple[float, float, float]] = []
    step = controller.step
    last_nm = (0.0, 0.0)
    limited = 0
    for k in range(n):
        t = k * dt
        ref = reference.sample(t)
        q = (x[0], x[1])
        w = (x[2], x[3])
        out, state = step(t, dt, q, w, ref, state)
        tau = out.torque_nm
        if limits is not None:
            last_nm = shape_torque(limits, last_nm, q, tau, dt)
            limited += last_nm != tau
            tau = last_nm
        rows.append(
            (
                t,
                *q,
                ref.q1_rad,
                ref.q2_rad,
                *w,
                ref.v1_rad_s,
                ref.v2_rad_s,
                *tau,
                *out.surface,
                *out.equivalent_nm,
                *out.switching_nm,
            )
        )
        if out.d_hat is not None:
            d_hats.append(out.d_hat)
        x = rk4_advance(plant, t, x, tau, dt, substeps)
        if not is_finite(x):
            raise SimulationError(
                f"{controller.name}: plant state became non-finite at t = {t + dt:.4f} s"
            )
    return trace_from_rows(controller.name, dt, rows, d_hats, limited)


def trace_from_rows(
    controller: str,
    dt_s: float,
    rows: list[tuple[float, ...]],
    d_hats: list[tuple[float, float, float]],
    limited_ticks: int = 0,
) -> SimTrace:
    """Build a :class:`SimTrace` from per-tick rows ``(t, q×2, q_ref×2, q̇×2, q̇_ref×2, τ×2,
    S×2, τ_eq×2, τ_sw×2)`` and d̂ per tick (used if there is one per row)."""
    data = np.asarray(rows, dtype=np.float64).reshape(len(rows), 17)
    return SimTrace(
        controller=controller,
        dt_s=dt_s,
        t_s=data[:, 0].copy(),
        q_rad=data[:, 1:3].copy(),
        q_ref_rad=data[:, 3:5].copy(),
        qdot_rad_s=data[:, 5:7].copy(),
        qdot_ref_rad_s=data[:, 7:9].copy(),
        torque_nm=data[:, 9:11].copy(),
        surface=data[:, 11:13].copy(),
        equivalent_nm=data[:, 13:15].copy(),
        switching_nm=data[:, 15:17].copy(),
        d_hat=np.asarray(d_hats, dtype=np.float64) if len(d_hats) == len(rows) else None,
        limited_ticks=limited_ticks,
    )
