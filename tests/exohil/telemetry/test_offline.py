"""``exohil sim --rerun`` and ``exohil paper --rerun``: the same dashboard from offline runs."""

from pathlib import Path

import numpy as np
import pytest
import yaml
from telemetry_support import CONFIG_DIR, read_rrd

from exohil.cli import main
from exohil.config import load_config
from exohil.sim import simulate
from exohil.telemetry.columns import D_HAT, SIM_TIME, joint_paths


def _short(tmp_path: Path, name: str, source: str, duration_s: float) -> Path:
    path = tmp_path / name
    data = {"extends": str(CONFIG_DIR / source), "scenario": {"duration_s": duration_s}}
    path.write_text(yaml.safe_dump(data), encoding="utf-8")
    return path


def test_sim_records_every_tick_of_the_run(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """Each joint series and d̂ has one row per control tick, on the simulated time."""
    config = _short(tmp_path, "short.yaml", "paper.yaml", 0.4)
    rrd_path = tmp_path / "sim.rrd"
    assert main(["sim", "--config", str(config), "--rerun", str(rrd_path)]) == 0
    assert f"saving to {rrd_path}" in capsys.readouterr().out
    trace = simulate(load_config(config))
    rrd = read_rrd(rrd_path)
    assert rrd.blueprints == 1
    n = len(trace.t_s)
    expected = {*joint_paths(1).values(), *joint_paths(2).values(), D_HAT}
    daemon_only = ("requested", "drive", "position_limits", "velocity_limits", "torque_limits")
    expected -= {joint_paths(j)[k] for j in (1, 2) for k in (*daemon_only, "temperature")}
    assert set(rrd.entities) == expected
    q2 = rrd.entities["joint2/position/q"]
    assert len(q2) == n
    assert np.array_equal(q2.times(SIM_TIME), np.round(trace.t_s * 1e9).astype(np.int64))
    assert q2.scalars == list(trace.q_rad[:, 1])
    assert trace.d_hat is not None
    assert rrd.entities[D_HAT].rows == trace.d_hat.tolist()


@pytest.mark.slow
def test_paper_records_both_sets_and_all_three_controllers(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """The figures' runs, one entity tree per parameter set and controller."""
    printed = _short(tmp_path, "printed.yaml", "paper.yaml", 0.2)
    calibrated = _short(tmp_path, "calibrated.yaml", "paper_calibrated.yaml", 0.2)
    rrd_path = tmp_path / "paper.rrd"
    argv = ["paper", "--out", str(tmp_path / "out"), "--no-figures"]
    argv += ["--config", str(printed), "--calibrated", str(calibrated), "--rerun", str(rrd_path)]
    assert main(argv) == 0
    capsys.readouterr()
    rrd = read_rrd(rrd_path)
    assert rrd.blueprints == 1
    for label in ("printed", "calibrated"):
        for controller in ("rntsmc", "antsmc", "mobayen"):
            error = rrd.entities[f"{label}/{controller}/joint1/error/e"]
            assert len(error) == 200
    assert f"calibrated/antsmc/{D_HAT}" in rrd.entities
