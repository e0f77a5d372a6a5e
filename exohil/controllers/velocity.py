"""Velocity estimation for drive-reported velocity, as part of the controller.

MIT drives report velocity in 12 bits (AK10-9: ±50 rad/s, 24.4 mrad/s per step): a joint
moving slowly reads a velocity that flips between neighbouring steps, and the terminal
sliding laws amplify exactly that: the ``sig(e2)^(2−a/b) = |e2|^0.6`` term of eq. 21 has an
infinite slope at e2 = 0, and S = e1 + β sig(e2)^(a/b) (eq. 15) feeds the boundary layer of
eq. 30. :class:`EstimatingController` wraps any controller and hands it an estimate instead
of the drive's reading (``daemon.velocity_estimate``; the safety supervisor keeps checking the
drive's own reading):

* ``drive``: the drive's velocity as reported (no wrapper is built).
* ``low_pass``: a first-order low-pass of the drive's velocity, ``v̂ += (1 − e^(−2π f_c Δt))
  (v − v̂)``. Lag: a ramp comes through ``1/(2π f_c)`` late (3.2 ms at 50 Hz), a sine of
  frequency f is delayed by ``atan(f/f_c)/(2πf)``.
* ``kalman``: per joint a Kalman filter on (q, q̇) that predicts with the nominal model's
  acceleration (eq. 42: q̈ = M0⁻¹(τ − C0 q̇ − G0)) under the torque the drive applied over the
  last period (the controller's torque of two ticks before: one tick of bus latency) and
  corrects with both the drive's position (16 bits: 0.38 mrad) and its velocity. Process noise
  ``acceleration_noise_rad_s2`` is the model's error; the measurement noises are the
  quantisation steps / √12. What the model predicts comes through without lag; the lag of
  what it does not (the disturbance, the mismatch) is the filter's steady-state lag,
  ``velocity_lag_s`` computes it (about 5 ms with the shipped settings).

Pure: plain floats, the filter state inside the controller state (a re-arm with
``rearm_adaptation: reset`` restarts it from the first sample).
"""

import math
from dataclasses import dataclass
from typing import Literal

from exohil.arm_model import ArmCoefficients, forward_dynamics
from exohil.config_loader import check_positive
from exohil.controllers.base import Controller, ControllerState, ControlOutput, Pair
from exohil.controllers.live import SetGain
from exohil.references import RefSample


@dataclass(frozen=True, slots=True)
class VelocityEstimateParams:
    """The ``daemon.velocity_estimate`` section.

    Attributes:
        kind: ``drive`` (as reported), ``low_pass`` or ``kalman``.
        cutoff_hz: ``low_pass``: the cutoff f_c, Hz.
        position_noise_rad: ``kalman``: σ of the drive's position reading, rad (MIT 16 bits
            over ±12.5 rad: 0.38 mrad / √12).
        velocity_noise_rad_s: ``kalman``: σ of its velocity reading, rad/s (MIT 12 bits over
            ±50 rad/s: 24.4 mrad/s / √12).
        acceleration_noise_rad_s2: ``kalman``: σ of the nominal model's acceleration error
            (process noise), rad/s².
        bias_rate_rad_s3: ``kalman``: how fast the model's acceleration error b may drift (a
            random walk, rad/s³): the filter estimates b, so a steady model error (the mass
            mismatch, a slow disturbance) leaves no lag.
        filter_position: ``kalman``: the controller also gets the filter's position (below
            the reading's quantisation step) instead of the drive's reading.
    """

    kind: Literal["drive", "low_pass", "kalman"] = "drive"
    cutoff_hz: float = 50.0
    position_noise_rad: float = 1.1e-4
    velocity_noise_rad_s: float = 7.0e-3
    acceleration_noise_rad_s2: float = 2.0
    bias_rate_rad_s3: float = 50.0
    filter_position: bool = False

    def __post_init__(self) -> None:
        check_positive("cutoff_hz", self.cutoff_hz)
        check_positive("position_noise_rad", self.position_noise_rad)
        check_positive("velocity_noise_rad_s", self.velocity_noise_rad_s)
        check_positive("acceleration_noise_rad_s2", self.acceleration_noise_rad_s2)
        check_positive("bias_rate_rad_s3", self.bias_rate_rad_s3)


# Filter state after the inner controller's state, per joint: q̂, v̂, b̂ and the covariance's
# six entries P11, P12, P13, P22, P23, P33; then the torques of the last two ticks, the time of
# the last step and whether the filter has started (1.0) or not (0.0).
_JOINT = 9
_EXTRA = 2 * _JOINT + 4 + 2
_IDLE = (0.0,) * (_JOINT - 2)

Joint = tuple[float, float, float, float, float, float, float, float, float]


def _kalman_joint(
    x: Joint, z_q: float, z_v: float, a: float, dt: float, p: VelocityEstimateParams
) -> Joint:
    """One predict (the model's acceleration ``a`` plus the bias b̂, constant over ``dt``)
    and one update with the readings (z_q, z_v)."""
    q, v, b, p11, p12, p13, p22, p23, p33 = x
    h = 0.5 * dt * dt
    q = q + v * dt + (a + b) * h
    v = v + (a + b) * dt
    # P ← F P Fᵀ + Q, F = [[1, dt, h], [0, 1, dt], [0, 0, 1]]
    r1 = (p11 + dt * p12 + h * p13, p12 + dt * p22 + h * p23, p13 + dt * p23 + h * p33)
    r2 = (p12 + dt * p13, p22 + dt * p23, p23 + dt * p33)
    r3 = (p13, p23, p33)
    qa = p.acceleration_noise_rad_s2**2
    qb = p.bias_rate_rad_s3**2 * dt
    p11 = r1[0] + dt * r1[1] + h * r1[2] + qa * h * h
    p12 = r1[1] + dt * r1[2] + qa * h * dt
    p13 = r1[2]
    p22 = r2[1] + dt * r2[2] + qa * dt * dt
    p23 = r2[2]
    p33 = r3[2] + qb
    # K = P Hᵀ S⁻¹, H = [[1, 0, 0], [0, 1, 0]], S = P[:2, :2] + R
    s11 = p11 + p.position_noise_rad**2
    s22 = p22 + p.velocity_noise_rad_s**2
    det = s11 * s22 - p12 * p12
    i11, i12, i22 = s22 / det, -p12 / det, s11 / det
    k11, k12 = p11 * i11 + p12 * i12, p11 * i12 + p12 * i22
    k21, k22 = p12 * i11 + p22 * i12, p12 * i12 + p22 * i22
    k31, k32 = p13 * i11 + p23 * i12, p13 * i12 + p23 * i22
    e_q, e_v = z_q - q, z_v - v
    q, v, b = q + k11 * e_q + k12 * e_v, v + k21 * e_q + k22 * e_v, b + k31 * e_q + k32 * e_v
    # P ← P − K H P
    return (
        q,
        v,
        b,
        p11 - k11 * p11 - k12 * p12,
        p12 - k11 * p12 - k12 * p22,
        p13 - k11 * p13 - k12 * p23,
        p22 - k21 * p12 - k22 * p22,
        p23 - k21 * p13 - k22 * p23,
        p33 - k31 * p13 - k32 * p23,
    )


def _start(q: float, v: float, p: VelocityEstimateParams) -> Joint:
    """The filter at its first sample: the readings, their noise, no bias yet (σ_b 10 rad/s²)."""
    return (q, v, 0.0, p.position_noise_rad**2, 0.0, 0.0, p.velocity_noise_rad_s**2, 0.0, 100.0)


def velocity_lag_s(
    p: VelocityEstimateParams, dt_s: float, frequency_hz: float, periods: int = 8
) -> float:
    """How late the estimate follows a motion the model does not predict: the delay of its
    velocity behind a sine of ``frequency_hz`` (exact readings, model acceleration zero), s,
    from the phase fitted over the last half of ``periods`` periods. A low-pass of cutoff f_c
    gives ``atan(f/f_c)/(2πf)`` (about 1/(2π f_c) well below the cutoff)."""
    if p.kind == "drive":
        return 0.0
    w = 2.0 * math.pi * frequency_hz
    n = round(periods / (frequency_hz * dt_s))
    k = 1.0 - math.exp(-2.0 * math.pi * p.cutoff_hz * dt_s)
    x = _start(0.0, 1.0, p)
    v_lp = 1.0
    sin_sum = cos_sum = 0.0
    for i in range(1, n + 1):
        t = i * dt_s
        q, v = math.sin(w * t) / w, math.cos(w * t)
        if p.kind == "low_pass":
            v_lp += k * (v - v_lp)
            v_hat = v_lp
        else:
            x = _kalman_joint(x, q, v, 0.0, dt_s, p)
            v_hat = x[1]
        if i > n // 2:
            sin_sum += v_hat * math.sin(w * t)
            cos_sum += v_hat * math.cos(w * t)
    return math.atan2(sin_sum, cos_sum) / w


@dataclass(frozen=True, slots=True)
class EstimatingController:
    """``inner`` fed with the estimated velocity instead of the drive's reading.

    The state is the inner controller's followed by the filter's; ``ControlOutput`` is the
    inner controller's.
    """

    inner: Controller
    p: VelocityEstimateParams
    arm: ArmCoefficients

    @property
    def name(self) -> str:
        """The inner controller's name."""
        return self.inner.name

    @property
    def adaptive(self) -> bool:
        """The inner controller's."""
        return self.inner.adaptive

    @property
    def tracks_reference(self) -> bool:
        """The inner controller's."""
        return self.inner.tracks_reference

    def initial_state(self) -> ControllerState:
        """The inner controller's initial state and a filter that starts at the first sample."""
        return (*self.inner.initial_state(), *([0.0] * _EXTRA))

    def retune(self, request: SetGain) -> tuple["EstimatingController", str]:
        """The inner controller retuned; the estimator as it is."""
        inner, change = self.inner.retune(request)
        return EstimatingController(inner, self.p, self.arm), change

    def estimate(
        self, t_s: float, dt_s: float, q: Pair, qdot: Pair, filt: tuple[float, ...]
    ) -> tuple[Pair, Pair, tuple[float, ...]]:
        """The position and velocity the controller gets, and the next filter state (without
        the torques and time). The filter starts afresh at its first step and whenever the
        steps are not one period apart (a re-arm restarts the reference's clock, so a filter
        kept with ``rearm_adaptation: keep`` does not continue from a stale estimate).

        Real-time: plain floats; the Kalman form evaluates the nominal model once.
        """
        gap = t_s - filt[-2]
        started = filt[-1] > 0.0 and 0.0 < gap <= 1.5 * dt_s
        if self.p.kind == "low_pass":
            v1, v2 = filt[1], filt[_JOINT + 1]
            if started:
                k = 1.0 - math.exp(-2.0 * math.pi * self.p.cutoff_hz * dt_s)
                v1, v2 = v1 + k * (qdot[0] - v1), v2 + k * (qdot[1] - v2)
            else:
                v1, v2 = qdot
            return q, (v1, v2), (q[0], v1, *_IDLE, q[1], v2, *_IDLE)
        if not started:
            return q, qdot, (*_start(q[0], qdot[0], self.p), *_start(q[1], qdot[1], self.p))
        j1: Joint = filt[0:_JOINT]  # type: ignore[assignment]
        j2: Joint = filt[_JOINT : 2 * _JOINT]  # type: ignore[assignment]
        # the torque that acted over the last period: decided two ticks ago
        tau = (filt[_JOINT * 2 + 2], filt[_JOINT * 2 + 3])
        a1, a2 = forward_dynamics(self.arm, j1[0], j2[0], j1[1], j2[1], *tau)
        j1 = _kalman_joint(j1, q[0], qdot[0], a1, dt_s, self.p)
        j2 = _kalman_joint(j2, q[1], qdot[1], a2, dt_s, self.p)
        q_hat = (j1[0], j2[0]) if self.p.filter_position else q
        return q_hat, (j1[1], j2[1]), (*j1, *j2)

    def step(
        self,
        t_s: float,
        dt_s: float,
        q: Pair,
        qdot: Pair,
        ref: RefSample,
        state: ControllerState,
    ) -> tuple[ControlOutput, ControllerState]:
        """Estimate the velocity, then the inner controller's step with it."""
        split = len(state) - _EXTRA
        inner_state, filt = state[:split], state[split:]
        q_hat, v_hat, joints = self.estimate(t_s, dt_s, q, qdot, filt)
        out, inner_next = self.inner.step(t_s, dt_s, q_hat, v_hat, ref, inner_state)
        # torques: the last tick's becomes "two ticks ago", this one's "last tick"
        last = (filt[_JOINT * 2], filt[_JOINT * 2 + 1])
        return out, (*inner_next, *joints, *out.torque_nm, *last, t_s, 1.0)


def with_velocity_estimate(
    controller: Controller, p: VelocityEstimateParams, arm: ArmCoefficients
) -> Controller:
    """``controller`` fed with ``p``'s estimate (unchanged for ``kind: drive``)."""
    if p.kind == "drive":
        return controller
    return EstimatingController(controller, p, arm)
