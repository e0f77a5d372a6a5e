"""Trajectory files (``reference.kind: file``): reading, interpolation, the limit check."""

from pathlib import Path

import numpy as np
import pytest
import yaml

from exohil.config import load_config
from exohil.errors import ConfigError
from exohil.references import FileReferenceParams, ReferenceParams
from exohil.safety import JointLimits
from exohil.trajectory_file import (
    JointBounds,
    TrajectoryError,
    first_violation,
    from_columns,
    load_reference,
    read_trajectory,
)

WIDE = JointBounds((-3.0, 3.0), 10.0, 100.0)


def _cols(**cols: list[float]) -> dict[str, np.ndarray]:
    return {k: np.asarray(v, dtype=np.float64) for k, v in cols.items()}


def test_positions_only_follow_the_c2_spline_that_starts_and_ends_at_rest() -> None:
    """Samples of p(t) = 3t² − 2t³ (at rest at t = 0 and 1): the clamped cubic spline through
    them is p itself, so position, velocity and acceleration come back exactly."""
    t = np.array([0.0, 0.3, 0.5, 1.0])
    p = 3 * t**2 - 2 * t**3
    traj = from_columns("test", _cols(t_s=list(t), q1_rad=list(p), q2_rad=list(0.5 * p)))
    for x in np.linspace(0.0, 1.0, 37)[:-1]:  # at t = 1 the end is held
        ref = traj.sample(float(x))
        assert ref.q1_rad == pytest.approx(3 * x**2 - 2 * x**3, abs=1e-12)
        assert ref.v1_rad_s == pytest.approx(6 * x - 6 * x**2, abs=1e-12)
        assert ref.a1_rad_s2 == pytest.approx(6 - 12 * x, abs=1e-11)
        assert ref.q2_rad == pytest.approx(0.5 * (3 * x**2 - 2 * x**3), abs=1e-12)


def test_given_velocities_and_accelerations_reproduce_a_quintic() -> None:
    """With v and a in the file the segments are quintic Hermite: exact for a quintic."""
    t = np.array([2.0, 2.4, 3.1])  # the file starts at t = 2 s: counted from its first row

    def f(x: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        return x**5 - x**3 + 0.5, 5 * x**4 - 3 * x**2, 20 * x**3 - 6 * x

    q, v, a = f(t - 2.0)
    cols = _cols(
        t_s=list(t),
        q1_rad=list(q),
        q2_rad=list(-q),
        v1_rad_s=list(v),
        v2_rad_s=list(-v),
        a1_rad_s2=list(a),
        a2_rad_s2=list(-a),
    )
    traj = from_columns("test", cols)
    for x in np.linspace(0.0, 1.1, 23)[:-1]:
        eq, ev, ea = f(np.asarray(x))
        ref = traj.sample(float(x))
        assert (ref.q1_rad, ref.v1_rad_s, ref.a1_rad_s2) == pytest.approx(
            (float(eq), float(ev), float(ea)), abs=1e-9
        )
        assert ref.q2_rad == pytest.approx(-float(eq), abs=1e-12)


def test_after_the_last_sample_its_position_is_held() -> None:
    traj = from_columns("test", _cols(t_s=[0, 1], q1_rad=[0.1, 0.4], q2_rad=[0.2, 0.3]))
    assert tuple(traj.sample(5.0)) == (0.4, 0.3, 0.0, 0.0, 0.0, 0.0)
    assert traj.sample(1.0 - 1e-9).v1_rad_s == pytest.approx(0.0, abs=1e-6)


def test_the_curve_is_continuous_in_acceleration_at_every_sample() -> None:
    rng = np.random.default_rng(3)
    t = np.cumsum(rng.uniform(0.05, 0.4, 12))
    q = rng.uniform(-1, 1, 12)
    traj = from_columns("test", _cols(t_s=list(t), q1_rad=list(q), q2_rad=list(q)))
    for ti in traj.t_s[1:-1]:
        before, after = traj.sample(ti - 1e-9), traj.sample(ti + 1e-9)
        assert after.q1_rad == pytest.approx(before.q1_rad, abs=1e-6)
        assert after.v1_rad_s == pytest.approx(before.v1_rad_s, abs=1e-5)
        assert after.a1_rad_s2 == pytest.approx(before.a1_rad_s2, rel=1e-4, abs=1e-4)


@pytest.mark.parametrize(
    ("text", "message"),
    [
        ("t_s,q1_rad,q2_rad\n0,0,0\n0.5,1,1\n0.5,1,1\n", r"sample 3: time 0.5 s does not increase"),
        ("t,q1,q2,speed\n0,0,0,0\n", r"unknown column 'speed'"),
        ("t,q1\n0,0\n1,1\n", r"no q2_rad column"),
        ("t,q1,q2\n0,0,0\n1,x,1\n", r"sample 2: 'x' is not a number"),
        ("t,q1,q2\n0,0,0\n1,1\n", r"sample 2 has 2 values, the header 3"),
        ("t,q1,q2\n0,0,0\n", r"at least two samples"),
        ("t,q1,q2\n0,0,0\n1,nan,0\n", r"sample 2: q1_rad is not finite"),
        ("t,q1,q2,a1,a2\n0,0,0,0,0\n1,0,0,0,0\n", r"accelerations given without velocities"),
        ("# only a comment\n", r"the file is empty"),
    ],
)
def test_bad_files_name_what_is_wrong(tmp_path: Path, text: str, message: str) -> None:
    path = tmp_path / "bad.csv"
    path.write_text(text, encoding="utf-8")
    with pytest.raises(TrajectoryError, match=message) as err:
        read_trajectory(path)
    assert err.value.key == "reference.file.path"


def test_an_unknown_suffix_and_a_missing_file_are_refused(tmp_path: Path) -> None:
    with pytest.raises(TrajectoryError, match=r"expected a .csv or .parquet file"):
        read_trajectory(tmp_path / "motion.txt")
    with pytest.raises(TrajectoryError, match=r"cannot read .*missing.csv"):
        read_trajectory(tmp_path / "missing.csv")


def test_parquet_and_csv_give_the_same_trajectory(tmp_path: Path) -> None:
    pa = pytest.importorskip("pyarrow")
    pq = pytest.importorskip("pyarrow.parquet")
    t = [0.0, 0.5, 1.2, 2.0]
    q1, q2 = [0.1, 0.3, 0.2, 0.25], [0.5, 0.7, 0.9, 0.6]
    pq.write_table(pa.table({"t_s": t, "q1_rad": q1, "q2_rad": q2}), tmp_path / "m.parquet")
    csv = "t_s,q1_rad,q2_rad\n" + "".join(
        f"{a!r},{b!r},{c!r}\n" for a, b, c in zip(t, q1, q2, strict=True)
    )
    (tmp_path / "m.csv").write_text(csv, encoding="utf-8")
    a, b = read_trajectory(tmp_path / "m.parquet"), read_trajectory(tmp_path / "m.csv")
    assert a.t_s == b.t_s and a.q_rad == b.q_rad and a.v_rad_s == b.v_rad_s


def test_the_limit_check_names_the_first_offending_sample() -> None:
    t = [0.0, 1.0, 2.0, 3.0]
    traj = from_columns("m", _cols(t_s=t, q1_rad=[0.0, 0.5, 1.0, 1.0], q2_rad=[0, 0, 2.5, 2.5]))
    assert first_violation(traj, [WIDE, WIDE]) is None
    tight = JointBounds((-3.0, 2.2), 10.0, 100.0)
    problem = first_violation(traj, [WIDE, tight])
    assert problem is not None
    # the spline rises past 2.2 rad between samples 2 and 3, before sample 3 (2.5 rad)
    assert problem.startswith("t = ") and "between samples 2 and 3" in problem
    assert "joint 2 position" in problem and "safety.joints[1].position_soft_rad" in problem
    slow = JointBounds((-3.0, 3.0), 0.2, 100.0)
    problem = first_violation(traj, [slow, WIDE])
    assert problem is not None and "joint 1 velocity" in problem
    assert "safety.joints[0].velocity_max_rad_s" in problem
    at_sample = from_columns("m", _cols(t_s=[0, 1, 2], q1_rad=[0, 3.5, 0], q2_rad=[0, 0, 0]))
    assert first_violation(at_sample, [JointBounds((-3, 3.6), 100, 1000), WIDE]) is None
    problem = first_violation(at_sample, [JointBounds((-3, 3.6), 100, 1.0), WIDE])
    assert problem is not None and problem.startswith("sample 1 (t = 0.000 s): joint 1 accel")


def test_load_reference_reads_relative_to_the_config_and_checks_the_limits(
    tmp_path: Path,
) -> None:
    (tmp_path / "m.csv").write_text("t,q1,q2\n0,0,0\n1,1.5,0\n", encoding="utf-8")
    params = ReferenceParams(kind="file", file=FileReferenceParams(path="m.csv"))
    ref = load_reference(params, (0.0, 0.0), tmp_path)
    assert ref.sample(1.0).q1_rad == 1.5
    joints = (JointLimits(position_soft_rad=(-1.0, 1.0), position_hard_rad=(-2.0, 2.0)),) * 2
    with pytest.raises(TrajectoryError, match=r"m.csv: t = .* joint 1 position"):
        load_reference(params, (0.0, 0.0), tmp_path, joints)


def test_kind_file_needs_a_path(tmp_path: Path) -> None:
    config = tmp_path / "c.yaml"
    config.write_text(yaml.safe_dump({"reference": {"kind": "file"}}), encoding="utf-8")
    with pytest.raises(ConfigError, match=r"reference.file.path: kind: file needs"):
        load_config(config)


def test_the_shipped_trajectory_config_checks() -> None:
    root = Path(__file__).resolve().parents[2] / "config"
    cfg = load_config(root / "emulated_human_arm_file.yaml")
    ref = load_reference(cfg.reference, (0.0, 0.0), root, cfg.safety.joints)
    assert ref.sample(0.0).q1_rad == pytest.approx(-1.40)
