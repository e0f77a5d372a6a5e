"""Reference trajectories q_d(t), q̇_d(t), q̈_d(t), each given analytically.

* ``paper``: section 5, ``q_di = A_i − (7/5) e^{−t} + (7/20) e^{−4t}`` with A = (1.25, 1.4).
* ``min_jerk``: minimum-jerk point-to-point moves through joint poses (Flash & Hogan), each
  move ``q = q0 + (q1 − q0)(10s³ − 15s⁴ + 6s⁵)``, s = (t − t0)/T, with an optional hold.
* ``periodic``: smooth flexion/extension within ``[lower, upper]``,
  ``q = lower + (upper − lower)(1 − cos(2π t / period))/2``, starting at rest at ``lower``.
* ``file``: a recorded or planned motion read from a CSV or Parquet file
  (:mod:`exohil.trajectory_file`, which the composition root reads and checks against the
  limits before the daemon can arm).

Angles rad, velocities rad/s, accelerations rad/s².
"""

import math
from dataclasses import dataclass, field
from typing import Literal, NamedTuple, Protocol

from exohil.config_loader import check_non_negative, check_positive
from exohil.errors import ConfigError

Pair = tuple[float, float]


class RefSample(NamedTuple):
    """Desired position, velocity and acceleration of both joints at one instant."""

    q1_rad: float
    q2_rad: float
    v1_rad_s: float
    v2_rad_s: float
    a1_rad_s2: float
    a2_rad_s2: float


class Reference(Protocol):
    """A reference trajectory: a pure function of time."""

    def sample(self, t_s: float) -> RefSample:
        """Desired state at time ``t_s`` (s since the reference started)."""
        ...


@dataclass(frozen=True, slots=True)
class PaperReferenceParams:
    """``q_di(t) = offset_i − c1 e^{−rate1 t} + c2 e^{−rate2 t}`` (section 5)."""

    offset_rad: Pair = (1.25, 1.4)
    c1_rad: float = 1.4
    c2_rad: float = 0.35
    rate1_per_s: float = 1.0
    rate2_per_s: float = 4.0


@dataclass(frozen=True, slots=True)
class Waypoint:
    """Move to ``pose_rad`` in ``move_s`` seconds, then hold it for ``hold_s`` seconds."""

    pose_rad: Pair
    move_s: float
    hold_s: float = 0.0

    def __post_init__(self) -> None:
        check_positive("move_s", self.move_s)
        check_non_negative("hold_s", self.hold_s)


@dataclass(frozen=True, slots=True)
class MinJerkParams:
    """Minimum-jerk moves from the start pose through ``waypoints``; the last pose is held."""

    waypoints: tuple[Waypoint, ...] = (
        Waypoint((0.6, 1.2), 2.0, 1.0),
        Waypoint((0.2, 0.5), 2.0, 1.0),
    )
    repeat: bool = False

    def __post_init__(self) -> None:
        if not self.waypoints:
            raise ConfigError("waypoints", "needs at least one waypoint")


@dataclass(frozen=True, slots=True)
class PeriodicParams:
    """Smooth flexion/extension between ``lower_rad`` and ``upper_rad`` per joint."""

    lower_rad: Pair = (0.2, 0.4)
    upper_rad: Pair = (0.8, 1.4)
    period_s: float = 4.0

    def __post_init__(self) -> None:
        check_positive("period_s", self.period_s)
        for i in range(2):
            if not self.lower_rad[i] <= self.upper_rad[i]:
                raise ConfigError(f"upper_rad[{i}]", "must be >= lower_rad")


@dataclass(frozen=True, slots=True)
class FileReferenceParams:
    """A trajectory file (``reference.kind: file``; format in :mod:`exohil.trajectory_file`).

    Attributes:
        path: CSV or Parquet file, relative to the config file's folder.
        acceleration_max_rad_s2: The trajectory's |q̈_d| must stay below this per joint
            (checked with the soft position limits and the velocity limits of
            ``safety.joints`` before the daemon can arm).
    """

    path: str = ""
    acceleration_max_rad_s2: Pair = (20.0, 20.0)

    def __post_init__(self) -> None:
        for i in range(2):
            check_positive(f"acceleration_max_rad_s2[{i}]", self.acceleration_max_rad_s2[i])


@dataclass(frozen=True, slots=True)
class ReferenceParams:
    """Which reference to follow, and the parameters of each kind."""

    kind: Literal["paper", "min_jerk", "periodic", "file"] = "paper"
    paper: PaperReferenceParams = field(default_factory=PaperReferenceParams)
    min_jerk: MinJerkParams = field(default_factory=MinJerkParams)
    periodic: PeriodicParams = field(default_factory=PeriodicParams)
    file: FileReferenceParams = field(default_factory=FileReferenceParams)

    def __post_init__(self) -> None:
        if self.kind == "file" and not self.file.path:
            raise ConfigError("file.path", "kind: file needs the trajectory file's path")


@dataclass(frozen=True, slots=True)
class PaperReference:
    """The section 5 trajectory."""

    p: PaperReferenceParams

    def sample(self, t_s: float) -> RefSample:
        """Desired state at ``t_s`` (eq. of section 5 and its derivatives)."""
        p = self.p
        e1 = p.c1_rad * math.exp(-p.rate1_per_s * t_s)
        e2 = p.c2_rad * math.exp(-p.rate2_per_s * t_s)
        pos = -e1 + e2
        vel = p.rate1_per_s * e1 - p.rate2_per_s * e2
        acc = -(p.rate1_per_s**2) * e1 + p.rate2_per_s**2 * e2
        return RefSample(p.offset_rad[0] + pos, p.offset_rad[1] + pos, vel, vel, acc, acc)


def _min_jerk(q0: float, q1: float, tau: float, duration_s: float) -> tuple[float, float, float]:
    s = min(max(tau / duration_s, 0.0), 1.0)
    d = q1 - q0
    s3 = s * s * s
    shape = s3 * (10.0 - 15.0 * s + 6.0 * s * s)
    dshape = 30.0 * s * s * (1.0 - s) ** 2
    ddshape = 60.0 * s * (1.0 - 3.0 * s + 2.0 * s * s)
    return q0 + d * shape, d * dshape / duration_s, d * ddshape / duration_s**2


@dataclass(frozen=True, slots=True)
class MinJerkReference:
    """Minimum-jerk point-to-point moves from ``start_rad`` through the waypoints."""

    p: MinJerkParams
    start_rad: Pair

    @property
    def cycle_s(self) -> float:
        """Duration of one pass through all waypoints (moves plus holds), s."""
        return sum(w.move_s + w.hold_s for w in self.p.waypoints)

    def sample(self, t_s: float) -> RefSample:
        """Desired state at ``t_s``; after the last waypoint it is held (or repeated)."""
        prev = self.start_rad
        t = t_s
        if self.p.repeat and t_s > self.cycle_s:
            # Repeating returns from the last pose to the first, so every pass after the first
            # starts at the last waypoint.
            prev = self.p.waypoints[-1].pose_rad
            t = math.fmod(t_s - self.cycle_s, self.cycle_s)
        for w in self.p.waypoints:
            if t < w.move_s:
                a = _min_jerk(prev[0], w.pose_rad[0], t, w.move_s)
                b = _min_jerk(prev[1], w.pose_rad[1], t, w.move_s)
                return RefSample(a[0], b[0], a[1], b[1], a[2], b[2])
            t -= w.move_s
            prev = w.pose_rad
            if t < w.hold_s:
                break
            t -= w.hold_s
        return RefSample(prev[0], prev[1], 0.0, 0.0, 0.0, 0.0)


@dataclass(frozen=True, slots=True)
class PeriodicReference:
    """Raised-cosine flexion/extension, at rest at ``lower_rad`` when t = 0."""

    p: PeriodicParams

    def sample(self, t_s: float) -> RefSample:
        """Desired state at ``t_s``."""
        w = 2.0 * math.pi / self.p.period_s
        c, s = math.cos(w * t_s), math.sin(w * t_s)
        lo, hi = self.p.lower_rad, self.p.upper_rad
        h1, h2 = 0.5 * (hi[0] - lo[0]), 0.5 * (hi[1] - lo[1])
        return RefSample(
            lo[0] + h1 * (1.0 - c),
            lo[1] + h2 * (1.0 - c),
            h1 * w * s,
            h2 * w * s,
            h1 * w * w * c,
            h2 * w * w * c,
        )


def build_reference(
    params: ReferenceParams, start_rad: Pair, trajectory: Reference | None = None
) -> Reference:
    """Build the configured reference; ``start_rad`` is where a point-to-point move starts.

    Args:
        params: The ``reference:`` section.
        start_rad: Start of a point-to-point move, rad.
        trajectory: For ``kind: file``, the file's trajectory as the composition root read
            it (:func:`exohil.trajectory_file.load_reference` reads, checks and builds).

    Raises:
        ConfigError: ``kind: file`` without the trajectory read.
    """
    if params.kind == "file":
        if trajectory is None:
            raise ConfigError(
                "reference.file.path",
                "kind: file: read the file first (exohil.trajectory_file.load_reference)",
            )
        return trajectory
    if params.kind == "paper":
        return PaperReference(params.paper)
    if params.kind == "min_jerk":
        return MinJerkReference(params.min_jerk, start_rad)
    return PeriodicReference(params.periodic)


#: Peak of the minimum-jerk velocity shape d/ds (10s³ − 15s⁴ + 6s⁵), at s = 1/2.
MIN_JERK_PEAK_VELOCITY = 1.875
#: Peak of its second derivative, at s = 1/2 − √3/6: 10√3/3.
MIN_JERK_PEAK_ACCELERATION = 10.0 * math.sqrt(3.0) / 3.0


def min_jerk_duration_s(
    distance_rad: float, velocity_max_rad_s: float, acceleration_max_rad_s2: float
) -> float:
    """The shortest minimum-jerk move over ``distance_rad`` whose peak velocity and
    acceleration stay within the given bounds: ``max(1.875 d / v, √(5.7735 d / a))``, s."""
    d = abs(distance_rad)
    return max(
        MIN_JERK_PEAK_VELOCITY * d / velocity_max_rad_s,
        math.sqrt(MIN_JERK_PEAK_ACCELERATION * d / acceleration_max_rad_s2),
    )


@dataclass(frozen=True, slots=True)
class ApproachReference:
    """Start from the measured pose: a minimum-jerk move to ``target``'s start, then ``target``.

    Used whenever the daemon arms, so the reference never jumps away from where the arm is.
    The target is shifted in time by ``approach_s`` (0: the target at once, for an arm that
    already stands at its start).
    """

    target: Reference
    start_rad: Pair
    approach_s: float

    @classmethod
    def bounded(
        cls,
        target: Reference,
        start_rad: Pair,
        min_s: float,
        velocity_max_rad_s: float,
        acceleration_max_rad_s2: float,
    ) -> "ApproachReference":
        """The approach from ``start_rad``, at least ``min_s`` long and long enough that no
        joint's approach exceeds ``velocity_max_rad_s`` or ``acceleration_max_rad_s2``."""
        goal = target.sample(0.0)
        distance = max(abs(goal.q1_rad - start_rad[0]), abs(goal.q2_rad - start_rad[1]))
        needed = min_jerk_duration_s(distance, velocity_max_rad_s, acceleration_max_rad_s2)
        return cls(target, start_rad, max(min_s, needed))

    def sample(self, t_s: float) -> RefSample:
        """Desired state at ``t_s`` since arming."""
        if t_s >= self.approach_s:
            return self.target.sample(t_s - self.approach_s)
        goal = self.target.sample(0.0)
        a = _min_jerk(self.start_rad[0], goal.q1_rad, t_s, self.approach_s)
        b = _min_jerk(self.start_rad[1], goal.q2_rad, t_s, self.approach_s)
        return RefSample(a[0], b[0], a[1], b[1], a[2], b[2])
