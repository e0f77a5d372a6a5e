"""The guided sign check of ``exohil monitor --sign-check`` (pure: samples in, verdicts out).

One step per joint, in order: the operator is asked to move that joint by hand in its
positive direction (the human-arm model's: flexion raises q1 and q2), and the step watches
the joint's calibrated reading. Once it has moved by ``threshold_rad`` from where the step
began, the verdict is in: it increased (the sign is right) or it decreased (the sign is
reversed: under torque control that joint would push away from its target, the harder the
further). A step that sees no motion within ``timeout_s`` ends without a verdict.
"""

import enum
from dataclasses import dataclass, replace
from typing import Final


@dataclass(frozen=True, slots=True)
class SignStep:
    """What the operator does for one joint."""

    joint: int
    """0-based."""
    instruction: str


STEPS: Final = (
    SignStep(0, "raise the upper arm forward (shoulder flexion): q1 should increase"),
    SignStep(1, "raise the forearm (bend the elbow): q2 should increase"),
)


class Verdict(enum.Enum):
    """One joint's result."""

    OK = "ok"
    REVERSED = "reversed"
    NO_MOTION = "no motion"


@dataclass(frozen=True, slots=True)
class SignCheck:
    """The check's state: which step, where it began, the verdicts so far.

    Attributes:
        threshold_rad: Motion that decides a step, rad.
        timeout_s: A step without that much motion for this long ends with NO_MOTION, s.
        step: Index into :data:`STEPS` (``len(STEPS)``: done).
        start_rad: The joint's reading when the step began (None: not begun).
        start_s: When it began, s.
        verdicts: Per finished step, the verdict and the motion seen (rad).
    """

    threshold_rad: float = 0.15
    timeout_s: float = 20.0
    step: int = 0
    start_rad: float | None = None
    start_s: float = 0.0
    verdicts: tuple[tuple[Verdict, float], ...] = ()

    @property
    def done(self) -> bool:
        """Every step has a verdict."""
        return self.step >= len(STEPS)

    @property
    def current(self) -> SignStep | None:
        """The step under way (None: done)."""
        return None if self.done else STEPS[self.step]


def advance(check: SignCheck, t_s: float, position_rad: tuple[float, float]) -> SignCheck:
    """The check after one sample of both joints' calibrated positions at ``t_s``.

    Real-time: not needed (the monitor calls it at its print rate).
    """
    step = check.current
    if step is None:
        return check
    q = position_rad[step.joint]
    if check.start_rad is None:
        return replace(check, start_rad=q, start_s=t_s)
    moved = q - check.start_rad
    if abs(moved) >= check.threshold_rad:
        verdict = Verdict.OK if moved > 0 else Verdict.REVERSED
    elif t_s - check.start_s >= check.timeout_s:
        verdict = Verdict.NO_MOTION
    else:
        return check
    return replace(
        check,
        step=check.step + 1,
        start_rad=None,
        verdicts=(*check.verdicts, (verdict, moved)),
    )


def describe(step: SignStep, verdict: Verdict, moved_rad: float) -> str:
    """One line for the terminal."""
    name = f"q{step.joint + 1}"
    if verdict is Verdict.OK:
        return f"{name} increased by {moved_rad:+.3f} rad: sign OK"
    if verdict is Verdict.REVERSED:
        return (
            f"{name} moved {moved_rad:+.3f} rad the wrong way: its sign is REVERSED "
            "(under torque control this joint would push away from its target)"
        )
    return f"{name}: no motion of {abs(moved_rad):.3f} rad or more seen: not checked"
