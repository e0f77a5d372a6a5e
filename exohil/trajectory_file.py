"""Reference trajectories from files: recorded or planned motions (``reference.kind: file``).

A file holds one row per sample: time and both joint angles, optionally the velocities and
then the accelerations. CSV (a header row, comma-separated numbers) or Parquet (the
``trajectories`` extra, pyarrow), with these columns (the short names in brackets are
accepted too; SI units either way)::

    t_s [t], q1_rad [q1], q2_rad [q2]                       required
    v1_rad_s [v1], v2_rad_s [v2]                            optional
    a1_rad_s2 [a1], a2_rad_s2 [a2]                          optional (needs the velocities)

Time must increase strictly; it is counted from the first row (a file may start at any t).
Between samples the trajectory is a quintic Hermite curve through each sample's position,
velocity and acceleration, so position, velocity and acceleration are continuous (C2). Without
velocities these come from the C2 cubic spline through the positions that starts and ends at
rest (the quintic then reproduces that spline exactly); with velocities but no accelerations,
the accelerations are the velocities' central differences. After the last sample its position
is held. When the daemon arms, the approach from the measured pose leads to the first sample
(``exohil.references.ApproachReference``) as for every reference.

:func:`first_violation` checks the whole curve (every sample and a 1 ms grid between them)
against the joints' soft position limits, velocity limits and an acceleration bound; the
composition root calls it before the daemon can arm and names the first offending sample.

:func:`read_trajectory` reads a file (I/O: only the composition root calls it); the rest is
pure.
"""

import bisect
import csv
import math
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import numpy.typing as npt

from exohil.errors import ConfigError
from exohil.references import Reference, ReferenceParams, RefSample, build_reference
from exohil.safety import JointLimits

FloatArray = npt.NDArray[np.float64]

#: Column names in file order, each with its short alias.
COLUMNS = (
    ("t_s", "t"),
    ("q1_rad", "q1"),
    ("q2_rad", "q2"),
    ("v1_rad_s", "v1"),
    ("v2_rad_s", "v2"),
    ("a1_rad_s2", "a1"),
    ("a2_rad_s2", "a2"),
)
#: The limit check's grid between samples, s.
CHECK_STEP_S = 1e-3


class TrajectoryError(ConfigError):
    """A trajectory file that cannot be read or used (its key: ``reference.file.path``)."""

    def __init__(self, message: str) -> None:
        super().__init__("reference.file.path", message)


@dataclass(frozen=True, slots=True)
class SampledTrajectory:
    """A trajectory through samples: times and, per joint, position, velocity, acceleration.

    Attributes:
        source: Where the samples came from (for messages).
        t_s: Sample times from 0, strictly increasing.
        q_rad, v_rad_s, a_rad_s2: Per joint (two tuples), one value per sample.
    """

    source: str
    t_s: tuple[float, ...]
    q_rad: tuple[tuple[float, ...], tuple[float, ...]]
    v_rad_s: tuple[tuple[float, ...], tuple[float, ...]]
    a_rad_s2: tuple[tuple[float, ...], tuple[float, ...]]

    @property
    def duration_s(self) -> float:
        """Time of the last sample, s."""
        return self.t_s[-1]

    def sample(self, t_s: float) -> RefSample:
        """Desired state at ``t_s`` (quintic Hermite between samples; held after the last).

        Real-time: a bisection over the sample times and two quintic evaluations.
        """
        times = self.t_s
        if t_s >= times[-1]:
            q1, q2 = self.q_rad[0][-1], self.q_rad[1][-1]
            return RefSample(q1, q2, 0.0, 0.0, 0.0, 0.0)
        i = max(0, bisect.bisect_right(times, t_s) - 1)
        h = times[i + 1] - times[i]
        s = (max(t_s, 0.0) - times[i]) / h
        p1, v1, a1 = _hermite(self.q_rad[0], self.v_rad_s[0], self.a_rad_s2[0], i, h, s)
        p2, v2, a2 = _hermite(self.q_rad[1], self.v_rad_s[1], self.a_rad_s2[1], i, h, s)
        return RefSample(p1, p2, v1, v2, a1, a2)


def _hermite(
    q: Sequence[float], v: Sequence[float], a: Sequence[float], i: int, h: float, s: float
) -> tuple[float, float, float]:
    """Position, velocity and acceleration of the quintic Hermite segment i at s ∈ [0, 1]."""
    s2 = s * s
    s3 = s2 * s
    s4 = s3 * s
    s5 = s4 * s
    p0, p1 = q[i], q[i + 1]
    w0, w1 = h * v[i], h * v[i + 1]
    c0, c1 = h * h * a[i], h * h * a[i + 1]
    pos = (
        (1.0 - 10.0 * s3 + 15.0 * s4 - 6.0 * s5) * p0
        + (s - 6.0 * s3 + 8.0 * s4 - 3.0 * s5) * w0
        + 0.5 * (s2 - 3.0 * s3 + 3.0 * s4 - s5) * c0
        + 0.5 * (s3 - 2.0 * s4 + s5) * c1
        + (-4.0 * s3 + 7.0 * s4 - 3.0 * s5) * w1
        + (10.0 * s3 - 15.0 * s4 + 6.0 * s5) * p1
    )
    vel = (
        (-30.0 * s2 + 60.0 * s3 - 30.0 * s4) * (p0 - p1)
        + (1.0 - 18.0 * s2 + 32.0 * s3 - 15.0 * s4) * w0
        + 0.5 * (2.0 * s - 9.0 * s2 + 12.0 * s3 - 5.0 * s4) * c0
        + 0.5 * (3.0 * s2 - 8.0 * s3 + 5.0 * s4) * c1
        + (-12.0 * s2 + 28.0 * s3 - 15.0 * s4) * w1
    ) / h
    acc = (
        (-60.0 * s + 180.0 * s2 - 120.0 * s3) * (p0 - p1)
        + (-36.0 * s + 96.0 * s2 - 60.0 * s3) * w0
        + 0.5 * (2.0 - 18.0 * s + 36.0 * s2 - 20.0 * s3) * c0
        + 0.5 * (6.0 * s - 24.0 * s2 + 20.0 * s3) * c1
        + (-24.0 * s + 84.0 * s2 - 60.0 * s3) * w1
    ) / (h * h)
    return pos, vel, acc


def _clamped_spline(t: FloatArray, y: FloatArray) -> tuple[FloatArray, FloatArray]:
    """Knot velocities and accelerations of the C2 cubic spline through (t, y) with zero end
    velocities (the tridiagonal system for the second derivatives, solved by the Thomas
    algorithm)."""
    n = len(t)
    h = np.diff(t)
    d = np.diff(y) / h
    lower = np.zeros(n)
    diag = np.zeros(n)
    upper = np.zeros(n)
    rhs = np.zeros(n)
    diag[0], upper[0], rhs[0] = 2.0 * h[0], h[0], 6.0 * d[0]
    diag[-1], lower[-1], rhs[-1] = 2.0 * h[-1], h[-1], -6.0 * d[-1]
    lower[1:-1] = h[:-1]
    diag[1:-1] = 2.0 * (h[:-1] + h[1:])
    upper[1:-1] = h[1:]
    rhs[1:-1] = 6.0 * (d[1:] - d[:-1])
    c = np.zeros(n)
    g = np.zeros(n)
    c[0], g[0] = upper[0] / diag[0], rhs[0] / diag[0]
    for i in range(1, n):
        denom = diag[i] - lower[i] * c[i - 1]
        c[i] = upper[i] / denom
        g[i] = (rhs[i] - lower[i] * g[i - 1]) / denom
    m = np.zeros(n)
    m[-1] = g[-1]
    for i in range(n - 2, -1, -1):
        m[i] = g[i] - c[i] * m[i + 1]
    v = np.zeros(n)
    v[:-1] = d - h * (2.0 * m[:-1] + m[1:]) / 6.0
    return v, m


def from_columns(source: str, columns: dict[str, FloatArray]) -> SampledTrajectory:
    """A trajectory from named columns (long names, see :data:`COLUMNS`).

    Raises:
        TrajectoryError: a required column missing, accelerations without velocities, fewer
            than two samples, a non-finite value or time not strictly increasing (naming the
            sample).
    """
    for name in ("t_s", "q1_rad", "q2_rad"):
        if name not in columns:
            raise TrajectoryError(f"{source}: no {name} column (columns: t_s, q1_rad, q2_rad)")
    has_v = "v1_rad_s" in columns and "v2_rad_s" in columns
    has_a = "a1_rad_s2" in columns and "a2_rad_s2" in columns
    if has_a and not has_v:
        raise TrajectoryError(f"{source}: accelerations given without velocities")
    t = columns["t_s"]
    if len(t) < 2:
        raise TrajectoryError(f"{source}: needs at least two samples, has {len(t)}")
    for name, values in columns.items():
        bad = np.flatnonzero(~np.isfinite(values))
        if bad.size:
            raise TrajectoryError(f"{source}: sample {bad[0] + 1}: {name} is not finite")
    steps = np.flatnonzero(np.diff(t) <= 0.0)
    if steps.size:
        k = int(steps[0]) + 1
        raise TrajectoryError(
            f"{source}: sample {k + 1}: time {t[k]:g} s does not increase (sample {k}: "
            f"{t[k - 1]:g} s)"
        )
    t = t - t[0]
    q = (columns["q1_rad"], columns["q2_rad"])
    if has_v:
        v = (columns["v1_rad_s"], columns["v2_rad_s"])
        if has_a:
            a = (columns["a1_rad_s2"], columns["a2_rad_s2"])
        else:
            a = (np.gradient(v[0], t), np.gradient(v[1], t))
    else:
        s1, s2 = _clamped_spline(t, q[0]), _clamped_spline(t, q[1])
        v, a = (s1[0], s2[0]), (s1[1], s2[1])

    def floats(x: FloatArray) -> tuple[float, ...]:
        return tuple(float(value) for value in x)

    return SampledTrajectory(
        source,
        floats(t),
        (floats(q[0]), floats(q[1])),
        (floats(v[0]), floats(v[1])),
        (floats(a[0]), floats(a[1])),
    )


def _canonical(name: str) -> str | None:
    key = name.strip()
    for long, short in COLUMNS:
        if key in (long, short):
            return long
    return None


def _named(source: str, names: Sequence[str]) -> list[str]:
    out = []
    for name in names:
        long = _canonical(name)
        if long is None:
            known = ", ".join(f"{lg} ({sh})" for lg, sh in COLUMNS)
            raise TrajectoryError(f"{source}: unknown column {name!r} (known: {known})")
        if long in out:
            raise TrajectoryError(f"{source}: column {long} appears twice")
        out.append(long)
    return out


def _read_csv(path: Path) -> dict[str, FloatArray]:
    with path.open(newline="", encoding="utf-8") as handle:
        rows = list(csv.reader(handle))
    rows = [r for r in rows if r and not r[0].lstrip().startswith("#")]
    if not rows:
        raise TrajectoryError(f"{path}: the file is empty")
    names = _named(str(path), rows[0])
    values: list[list[float]] = [[] for _ in names]
    for n, row in enumerate(rows[1:], start=1):
        if len(row) != len(names):
            raise TrajectoryError(
                f"{path}: sample {n} has {len(row)} values, the header {len(names)}"
            )
        for column, text in zip(values, row, strict=True):
            try:
                column.append(float(text))
            except ValueError:
                message = f"{path}: sample {n}: {text.strip()!r} is not a number"
                raise TrajectoryError(message) from None
    pairs = zip(names, values, strict=True)
    return {name: np.asarray(col, dtype=np.float64) for name, col in pairs}


def _read_parquet(path: Path) -> dict[str, FloatArray]:
    import pyarrow.parquet as pq  # noqa: PLC0415 - only Parquet trajectory files need it

    try:
        table = pq.read_table(path)
    except (OSError, ValueError) as exc:
        raise TrajectoryError(f"{path}: not a readable Parquet file ({exc})") from exc
    names = _named(str(path), table.column_names)
    out = {}
    for long, name in zip(names, table.column_names, strict=True):
        try:
            out[long] = np.asarray(table.column(name).to_numpy(), dtype=np.float64)
        except (TypeError, ValueError) as exc:
            raise TrajectoryError(f"{path}: column {name} is not numeric ({exc})") from exc
    return out


def read_trajectory(path: Path) -> SampledTrajectory:
    """Read a CSV (``.csv``) or Parquet (``.parquet``, ``.pq``) trajectory file.

    Raises:
        TrajectoryError: unreadable file, unknown suffix or column, or bad values (naming
            the sample).
    """
    suffix = path.suffix.lower()
    try:
        if suffix == ".csv":
            columns = _read_csv(path)
        elif suffix in (".parquet", ".pq"):
            columns = _read_parquet(path)
        else:
            raise TrajectoryError(f"{path}: expected a .csv or .parquet file")
    except OSError as exc:
        raise TrajectoryError(f"cannot read {path}: {exc.strerror or exc}") from exc
    except UnicodeDecodeError as exc:
        raise TrajectoryError(f"{path}: not a UTF-8 text file ({exc.reason})") from exc
    return from_columns(str(path), columns)


@dataclass(frozen=True, slots=True)
class JointBounds:
    """What one joint's reference must stay within (rad, rad/s, rad/s²)."""

    position_rad: tuple[float, float]
    velocity_max_rad_s: float
    acceleration_max_rad_s2: float


def _grid(t: Sequence[float]) -> tuple[FloatArray, FloatArray]:
    """Check times: every sample and a :data:`CHECK_STEP_S` grid inside each interval; with
    each time's interval index."""
    times: list[FloatArray] = []
    index: list[FloatArray] = []
    for i in range(len(t) - 1):
        n = max(1, math.ceil((t[i + 1] - t[i]) / CHECK_STEP_S))
        times.append(np.linspace(t[i], t[i + 1], n, endpoint=False))
        index.append(np.full(n, i, dtype=np.float64))
    times.append(np.asarray([t[-1]]))
    index.append(np.asarray([len(t) - 1], dtype=np.float64))
    return np.concatenate(times), np.concatenate(index)


def first_violation(traj: SampledTrajectory, bounds: Sequence[JointBounds]) -> str | None:
    """The first place (in time) where the trajectory leaves ``bounds``, as a message naming
    the sample, the joint, the quantity and the limit; None when it stays within them."""
    times, index = _grid(traj.t_s)
    samples = [traj.sample(float(t)) for t in times]
    for k, ref in enumerate(samples):
        t = float(times[k])
        i = int(index[k])
        at_sample = t == traj.t_s[i]
        where = (
            f"sample {i + 1} (t = {t:.3f} s)"
            if at_sample
            else f"t = {t:.3f} s, between samples {i + 1} and {i + 2}"
        )
        values = (
            (ref.q1_rad, ref.v1_rad_s, ref.a1_rad_s2),
            (ref.q2_rad, ref.v2_rad_s, ref.a2_rad_s2),
        )
        for j, ((q, v, a), b) in enumerate(zip(values, bounds, strict=True)):
            lo, hi = b.position_rad
            if not lo <= q <= hi:
                return (
                    f"{where}: joint {j + 1} position {q:.4f} rad outside the soft limits "
                    f"[{lo:g}, {hi:g}] (safety.joints[{j}].position_soft_rad)"
                )
            if abs(v) > b.velocity_max_rad_s:
                return (
                    f"{where}: joint {j + 1} velocity {v:.4f} rad/s above "
                    f"{b.velocity_max_rad_s:g} (safety.joints[{j}].velocity_max_rad_s)"
                )
            if abs(a) > b.acceleration_max_rad_s2:
                return (
                    f"{where}: joint {j + 1} acceleration {a:.4f} rad/s² above "
                    f"{b.acceleration_max_rad_s2:g} (reference.file.acceleration_max_rad_s2)"
                )
    return None


def load_reference(
    params: ReferenceParams,
    start_rad: tuple[float, float],
    config_dir: Path,
    joints: Sequence[JointLimits] | None = None,
) -> Reference:
    """The configured reference; for ``kind: file`` the file read (relative to
    ``config_dir``) and, with ``joints``, checked against their soft position and velocity
    limits and ``reference.file.acceleration_max_rad_s2``.

    Raises:
        TrajectoryError: the file cannot be read, or the trajectory leaves the limits (the
            message names the first offending sample).
    """
    if params.kind != "file":
        return build_reference(params, start_rad)
    path = config_dir / params.file.path
    traj = read_trajectory(path)
    if joints is not None:
        bounds = [
            JointBounds(lim.position_soft_rad, lim.velocity_max_rad_s, a_max)
            for lim, a_max in zip(joints, params.file.acceleration_max_rad_s2, strict=True)
        ]
        problem = first_violation(traj, bounds)
        if problem is not None:
            raise TrajectoryError(f"{path}: {problem}")
    return build_reference(params, start_rad, traj)
