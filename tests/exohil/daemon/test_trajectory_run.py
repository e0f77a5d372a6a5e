"""A trajectory file on the daemon in lockstep: approach from the measured pose, then the file."""

from collections.abc import Callable
from pathlib import Path

import numpy as np
import pytest
from daemon_support import Rig

from exohil.modes import Mode
from exohil.trajectory_file import TrajectoryError


def _write_motion(path: Path, peak_rad: float) -> None:
    """Out from (0.8, 0.9) rad by ``peak_rad`` and back in 3 s, 10 Hz samples, positions only."""
    t = np.linspace(0.0, 3.0, 31)
    bump = peak_rad * np.sin(np.pi * t / 3.0) ** 2
    rows = "".join(f"{a:.3f},{0.8 + b:.6f},{0.9 + b:.6f}\n" for a, b in zip(t, bump, strict=True))
    path.write_text("t,q1,q2\n" + rows, encoding="utf-8")


def test_the_daemon_follows_a_csv_trajectory(
    rig_factory: Callable[..., Rig], tmp_path: Path
) -> None:
    motion = tmp_path / "motion.csv"
    _write_motion(motion, 0.3)
    rig = rig_factory(
        {"reference": {"kind": "file", "file": {"path": str(motion)}}}, duration_s=5.0
    )
    rig.run(max_ticks=8000)
    core = rig.daemon.core
    assert core.faults == []
    assert [c.new for c in core.changes][-3:] == [Mode.STOPPING, Mode.READY, Mode.STOPPED]
    trace = rig.recorder.trace(core.dt_s)
    assert trace is not None
    # the approach starts at the measured pose (the emulated arm starts at (0.8, 0.9))
    assert np.abs(trace.q_ref_rad[0] - trace.q_rad[0]).max() < 1e-3
    assert trace.q_ref_rad[:, 0].max() == pytest.approx(0.8 + 0.3, abs=1e-3)  # the file's peak
    error = np.abs(trace.q_rad - trace.q_ref_rad)
    assert error.max() < 0.02  # ...tracked all the way


def test_a_trajectory_over_the_limits_is_refused_before_arming(
    rig_factory: Callable[..., Rig], tmp_path: Path
) -> None:
    motion = tmp_path / "motion.csv"
    _write_motion(motion, 2.5)  # up to 3.4 rad: past the soft limit 3.0 rad
    with pytest.raises(
        TrajectoryError, match=r"motion.csv: .*joint 2 position .* outside the soft"
    ):
        rig_factory({"reference": {"kind": "file", "file": {"path": str(motion)}}})
