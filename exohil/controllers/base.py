"""What every controller takes and returns.

A controller is a pure object: ``step(t_s, dt_s, q, qdot, ref, state)`` returns the torque and
the internals a user wants to see live, plus the controller's next state (a tuple of floats,
empty for stateless controllers). The object itself holds only immutable, compiled
parameters, so one instance can serve several runs.
"""

import math
from typing import NamedTuple, Protocol

from exohil.controllers.live import SetGain
from exohil.references import RefSample

Pair = tuple[float, float]
Triple = tuple[float, float, float]
ControllerState = tuple[float, ...]


class ControlOutput(NamedTuple):
    """One controller evaluation.

    Attributes:
        torque_nm: Commanded joint torques τ = τ_eq + τ_sw (N·m).
        surface: Sliding surface S of eq. 15 (rad); (0, 0) for controllers without one.
        equivalent_nm: Model-based part (τ_eq of eq. 21, or the feed-forward of a baseline).
        switching_nm: Robust/feedback part (τ_n of eq. 23/27, τ1 of section 5.3, PD terms).
        d_hat: Adaptive estimates (d̂0, d̂1, d̂2) used in this step, or the fixed (d0, d1, d2)
            of RNTSMC, or None.
    """

    torque_nm: Pair
    surface: Pair
    equivalent_nm: Pair
    switching_nm: Pair
    d_hat: Triple | None


class Controller(Protocol):
    """The interface the simulator, the daemon and the benchmarks drive."""

    @property
    def name(self) -> str:
        """The controller's name as used on the command line (``antsmc``, ...)."""
        ...

    @property
    def adaptive(self) -> bool:
        """Whether ``ControlOutput.d_hat`` is an adaptive estimate (ANTSMC's d̂, eq. 28) that
        the safety supervisor must check for divergence, rather than fixed gains or None."""
        ...

    @property
    def tracks_reference(self) -> bool:
        """Whether the controller drives q towards the reference q_d (the safety supervisor
        then checks the tracking error |q_d − q|); False for a controller that follows no
        reference (gravity compensation), whose |q_d − q| means nothing."""
        ...

    def initial_state(self) -> ControllerState:
        """State at the start of a run (e.g. d̂(0))."""
        ...

    def retune(self, request: SetGain) -> tuple["Controller", str]:
        """This controller with one gain changed (``exohil ctl set``; the state carries over),
        and what changed (``key: old → new``).

        Raises:
            GainRefusedError: the key is not declared live in the config, or the value is outside
                its range (:func:`exohil.controllers.live.set_gain`).
        """
        ...

    def step(
        self,
        t_s: float,
        dt_s: float,
        q: Pair,
        qdot: Pair,
        ref: RefSample,
        state: ControllerState,
    ) -> tuple[ControlOutput, ControllerState]:
        """Evaluate the control law at time ``t_s`` for the control period ``dt_s``.

        Args:
            t_s: Time, s.
            dt_s: Control period over which the output is held (integrates adaptive laws), s.
            q: Measured joint positions, rad.
            qdot: Measured joint velocities, rad/s.
            ref: Reference sample at ``t_s``.
            state: The state returned by the previous step (or ``initial_state()``).
        """
        ...


def sig_pow(x: float, r: float) -> float:
    """``sig(x)^r = |x|^r sign(x)`` of eq. 16, for ``r > 0``; exactly 0 at ``x = 0``."""
    return math.copysign(abs(x) ** r, x) if x != 0.0 else 0.0
