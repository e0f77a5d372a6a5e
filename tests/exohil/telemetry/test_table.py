"""The per-tick table: one row per tick in every run folder, readable after a kill, loaded by
pandas and DuckDB as the docs say, exported by ``exohil export``."""

import math
import os
import signal
import subprocess
import sys
import time
from collections.abc import Callable
from pathlib import Path

import numpy as np
import pyarrow.parquet as pq
import pytest
from telemetry_support import Run, make_config

from exohil.cli import main
from exohil.modes import Mode
from exohil.telemetry.columns import TABLE_COLUMNS, Batch
from exohil.telemetry.live import TelemetryOptions
from exohil.telemetry.table import FINAL_NAME, TABLE_DIR, TickTableSink, read_ticks


@pytest.mark.slow
def test_every_tick_is_a_row_with_the_values_the_core_used(
    run_factory: Callable[..., Run],
) -> None:
    """A lockstep run's table: every tick the loop ran, in order, the documented columns
    with units in their names; positions and commanded torque are the core's own; the
    controller's series are NaN where the daemon was not controlling."""
    run = run_factory(TelemetryOptions(rrd=False, write_can_log=False))
    run.run(max_ticks=1500)
    assert run.live is not None
    run.live.close()
    files = sorted((run.folder / TABLE_DIR).iterdir())
    assert [f.name for f in files] == [FINAL_NAME]
    table = pq.read_table(files[0])
    assert table.column_names == ["run", *TABLE_COLUMNS]
    assert (
        pq.read_schema(files[0])
        .field("j1_q_rad")
        .metadata[b"description"]
        .startswith(b"joint 1: measured position, rad")
    )
    df = table.to_pandas()
    assert list(df["tick"]) == [k for k, _ in run.ticks]
    assert set(df["run"]) == {run.folder.name}
    for k, record in run.records.items():
        row = df.loc[df["tick"] == k].iloc[0]
        assert row["mode"] == record.mode.value
        assert row["j2_q_rad"] == record.feedback[1].position_rad
        assert row["j1_tau_commanded_nm"] == record.decision.torque_nm[0]
        if record.reference is None:
            assert math.isnan(row["j1_q_d_rad"]) and math.isnan(row["d_hat0"])
        else:
            assert row["j1_e_rad"] == pytest.approx(
                record.feedback[0].position_rad - record.reference.q1_rad, abs=0.0
            )
    armed = df[df["mode"] == Mode.ARMED.value]
    # the arming tick sends the enable frames; the controller runs from the next one
    assert len(armed) > 900 and armed["j1_q_d_rad"].iloc[1:].notna().all()
    assert (df["t_s"].diff().dropna() > 0).all()
    assert str(df["wall_time"].dtype).startswith("datetime64[ns, UTC]")


def _batch(first: int, n: int) -> Batch:
    ticks = np.arange(first, first + n, dtype=np.int64)
    table = {name: np.zeros(n) for name in TABLE_COLUMNS}
    table |= {
        "tick": ticks,
        "t_s": ticks * 1e-3,
        "wall_time": ticks * 1e-3 + 1.7e9,
        "mode": np.asarray(["armed"] * n, dtype=object),
        "trips": np.asarray([""] * n, dtype=object),
    }
    return Batch("daemon_time", table=table)


def test_the_folder_is_readable_after_every_batch_and_merges_as_it_goes(tmp_path: Path) -> None:
    """Each batch is a complete file as soon as it is sent (what a kill leaves is readable);
    every ``compact_parts`` files become one; closing leaves ticks.parquet alone."""
    sink = TickTableSink(tmp_path, "r1", compact_parts=3)
    for i in range(7):
        sink.send(_batch(i * 10, 10))
        assert len(read_ticks(tmp_path)) == (i + 1) * 10  # readable now, no footer missing
    names = sorted(p.name for p in (tmp_path / TABLE_DIR).iterdir())
    assert names == [
        "merged-000004.parquet",
        "merged-000008.parquet",
        "part-000009.parquet",
    ]
    sink.close()
    assert [p.name for p in (tmp_path / TABLE_DIR).iterdir()] == [FINAL_NAME]
    table = read_ticks(tmp_path)
    assert table.column("tick").to_pylist() == list(range(70))


def test_rows_a_merge_interrupted_by_a_kill_left_twice_are_read_once(tmp_path: Path) -> None:
    sink = TickTableSink(tmp_path, "r1")
    sink.send(_batch(0, 5))
    sink.send(_batch(5, 5))
    (tmp_path / TABLE_DIR / "merged-000099.parquet").write_bytes(
        (tmp_path / TABLE_DIR / "part-000001.parquet").read_bytes()
    )
    assert read_ticks(tmp_path).column("tick").to_pylist() == list(range(10))


@pytest.mark.slow
def test_a_killed_daemon_leaves_its_table_readable_up_to_the_last_second(tmp_path: Path) -> None:
    """SIGKILL mid-run (no close, no final merge): pandas reads the folder, and it covers the
    run up to a second or two before the kill; the events and the daemon log are there too."""
    _, config = make_config(tmp_path)
    out = tmp_path / "runs"
    env = os.environ | {"PYTHONUNBUFFERED": "1"}
    command = [sys.executable, "-m", "exohil", "run", "--config", str(config), "--out", str(out)]
    with subprocess.Popen(
        [*command, "--no-rrd"],  # no duration: a loop fault on a loaded machine does not end it
        stdout=subprocess.PIPE,
        stderr=subprocess.DEVNULL,
        env=env,
    ) as child:
        try:
            assert child.stdout is not None
            first = child.stdout.readline().decode()
            assert first.startswith("exohil run:"), first
            started = time.monotonic()
            time.sleep(4.0)
            child.send_signal(signal.SIGKILL)
            killed = time.monotonic()
        finally:
            child.kill()
            child.wait(10)
    (folder,) = out.iterdir()
    import pandas as pd

    df = pd.read_parquet(folder / TABLE_DIR)
    assert len(df) > 0 and df["tick"].is_monotonic_increasing
    # batches are written twice a second; start-up and a loaded machine's scheduling add slack
    assert df["t_s"].max() > (killed - started) - 2.5, (df["t_s"].max(), killed - started)
    assert (folder / "events.jsonl").read_text(encoding="utf-8").count('"kind": "mode"') >= 2
    assert "discovering -> ready" in (folder / "daemon.log").read_text(encoding="utf-8")
    assert not (folder / "summary.json").exists()


@pytest.mark.slow
def test_the_docs_snippets_load_a_folder_of_runs_and_export_writes_csv_and_parquet(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """Two offline runs (``exohil sim --out``) in one folder: the docs' pandas and DuckDB lines
    load both; ``exohil export`` writes the same rows as CSV and Parquet."""
    runs = tmp_path / "runs"
    for name, controller in (("a", "antsmc"), ("b", "rntsmc")):
        argv = ["sim", "--controller", controller, "--duration", "0.5", "--out", str(runs / name)]
        assert main(argv) == 0
    capsys.readouterr()

    import duckdb
    import pandas as pd

    df = pd.concat(pd.read_parquet(p) for p in sorted(runs.glob("*/ticks")))
    assert sorted(set(df["run"])) == ["a", "b"] and len(df) == 2 * 500
    per_run = duckdb.sql(
        f"SELECT run, count(*) AS ticks, max(abs(j1_e_rad)) AS e_max_rad "
        f"FROM read_parquet('{runs}/*/ticks/*.parquet') GROUP BY run ORDER BY run"
    ).df()
    assert list(per_run["ticks"]) == [500, 500]

    assert main(["export", str(runs / "a"), "--csv"]) == 0
    assert main(["export", str(runs / "a"), "--parquet", "--out", str(tmp_path / "a.parquet")]) == 0
    printed = capsys.readouterr().out
    assert "500 ticks" in printed
    csv = pd.read_csv(runs / "a" / "ticks.csv")
    parquet = pd.read_parquet(tmp_path / "a.parquet")
    assert list(csv.columns) == list(parquet.columns) == ["run", *TABLE_COLUMNS]
    assert np.allclose(csv["j1_q_rad"], parquet["j1_q_rad"])
    assert main(["export", str(tmp_path), "--csv"]) == 1  # no table there: named
    assert "no tick table" in capsys.readouterr().err
