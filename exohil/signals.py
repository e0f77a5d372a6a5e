"""Time signals used as disturbances: sums of sinusoids, evaluated in plain floats."""

import math
from dataclasses import dataclass

from exohil.errors import ConfigError


@dataclass(frozen=True, slots=True)
class SineTerm:
    """One term ``amplitude_nm · sin(ω t + phase_rad)``.

    Give exactly one of ``angular_frequency_rad_s`` (ω) or ``frequency_hz`` (ω = 2π f). The
    paper's τd (section 5) uses ω = 3 and 2 rad/s and 26π rad/s (= 13 Hz).
    """

    amplitude_nm: float
    angular_frequency_rad_s: float | None = None
    frequency_hz: float | None = None
    phase_rad: float = 0.0

    def __post_init__(self) -> None:
        if (self.angular_frequency_rad_s is None) == (self.frequency_hz is None):
            raise ConfigError(
                "angular_frequency_rad_s",
                "give exactly one of angular_frequency_rad_s or frequency_hz",
            )

    @property
    def omega_rad_s(self) -> float:
        """Angular frequency ω, rad/s."""
        if self.angular_frequency_rad_s is not None:
            return self.angular_frequency_rad_s
        return 2.0 * math.pi * (self.frequency_hz or 0.0)


@dataclass(frozen=True, slots=True)
class JointSignals:
    """Per-joint sums of sine terms (N·m)."""

    joint1: tuple[SineTerm, ...] = ()
    joint2: tuple[SineTerm, ...] = ()


CompiledSignal = tuple[tuple[float, float, float], ...]


def compile_signal(terms: tuple[SineTerm, ...]) -> CompiledSignal:
    """Compile terms to ``(amplitude, omega, phase)`` float triples for the hot path."""
    return tuple((t.amplitude_nm, t.omega_rad_s, t.phase_rad) for t in terms)


def evaluate(signal: CompiledSignal, t_s: float) -> float:
    """Value of a compiled sine sum at time ``t_s`` (s)."""
    total = 0.0
    for amplitude, omega, phase in signal:
        total += amplitude * math.sin(omega * t_s + phase)
    return total
