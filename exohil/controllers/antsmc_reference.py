"""ANTSMC written with numpy matrices, straight from the equations.

Not used on the control path (it costs ~10x the plain-float :class:`~exohil.controllers.
antsmc.Antsmc`): it is the independent cross-check the tests and ``tools/bench_control.py``
compare the hot path against (agreement to 1e-12).
"""

import numpy as np
import numpy.typing as npt

from exohil.arm_model import ArmCoefficients
from exohil.controllers.params import AntsmcParams
from exohil.references import RefSample

Vector = npt.NDArray[np.float64]


def _sig(x: Vector, r: float) -> Vector:
    result: Vector = np.abs(x) ** r * np.sign(x)
    return result


def antsmc_step_numpy(
    arm: ArmCoefficients,
    p: AntsmcParams,
    q: Vector,
    qdot: Vector,
    ref: RefSample,
    d_hat: Vector,
    dt_s: float,
) -> tuple[Vector, Vector, Vector]:
    """Torque (eq. 30), surface S (eq. 15) and d̂ after one Euler step of eq. 28.

    Only the default readings (``boundary_layer``, ``sig_power``) are implemented.
    """
    r = p.a / p.b
    beta = np.asarray(p.beta)
    c2, s2 = np.cos(q[1]), np.sin(q[1])
    k12 = 1.0 if arm.textbook else 2.0
    m0 = np.array(
        [
            [arm.p1 + arm.p2 + 2 * arm.p3 * c2, arm.p2 + k12 * arm.p3 * c2],
            [arm.p2 + k12 * arm.p3 * c2, arm.p2 + arm.j2],
        ]
    )
    h = arm.p3 * s2
    w1, w2 = qdot
    if arm.textbook:
        cqd = np.array([-h * (2 * w1 * w2 + w2 * w2), h * w1 * w1])
    else:
        cqd = np.array([-h * (w1 * w1 + 2 * w1 * w2), h * w2 * w2])
    g = np.array(
        [arm.g1 * np.cos(q[0]) + arm.g2 * np.cos(q[0] + q[1]), arm.g2 * np.cos(q[0] + q[1])]
    )
    e1 = q - np.array([ref.q1_rad, ref.q2_rad])
    e2 = qdot - np.array([ref.v1_rad_s, ref.v2_rad_s])
    qdd_d = np.array([ref.a1_rad_s2, ref.a2_rad_s2])
    s = e1 + beta * _sig(e2, r)
    tau_eq = m0 @ (qdd_d - (p.b / p.a) / beta * _sig(e2, 2 - r)) + cqd + g
    norm_s = float(np.linalg.norm(s))
    bound = d_hat[0] + d_hat[1] * np.linalg.norm(q) + d_hat[2] * np.linalg.norm(qdot) ** 2
    tau = tau_eq - s / (p.alpha1 * max(norm_s, p.delta)) * p.alpha2 * bound
    minv = float(np.linalg.norm(np.linalg.inv(m0), 2))
    phi = np.array([1.0, np.linalg.norm(q), np.linalg.norm(qdot) ** 2])
    decay = np.exp(-p.leakage_per_s * dt_s)
    d_next = d_hat * decay + dt_s * np.asarray(p.sigma) * norm_s * minv * phi
    if p.d_hat_max is not None:
        d_next = np.minimum(d_next, p.d_hat_max)
    return tau, s, d_next
