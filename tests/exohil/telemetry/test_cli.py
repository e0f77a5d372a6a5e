"""``exohil run`` writes a complete run folder; ``exohil replay`` reads it back; the sink flags."""

import argparse
import json
import logging
import os
from pathlib import Path

import pytest
from exohil_support import skip_if_the_machine_stalled_the_loop
from telemetry_support import make_config, read_rrd

from exohil.cli import main
from exohil.telemetry.analytics import CI_VALUE, analytics_environment, disable_rerun_analytics
from exohil.telemetry.sinks import SinkKind, SinkSpec, parse_sink, web_viewer_url


def _run_folder(out: Path) -> Path:
    (folder,) = [p for p in out.iterdir() if p.is_dir()]
    return folder


@pytest.mark.slow
def test_a_real_time_run_folder_replays_to_its_own_metrics(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], caplog: pytest.LogCaptureFixture
) -> None:
    """config, calibration, daemon log, events, recording, CAN log with its tick index, tick
    table and summary are in the run folder; the printed paths are those; replaying the log
    reproduces every command and the metrics."""
    caplog.set_level(logging.INFO)  # what the command line's logging shows on stderr
    _, config = make_config(tmp_path)
    out = tmp_path / "runs"
    code = main(["run", "--config", str(config), "--duration", "0.4", "--out", str(out)])
    printed = capsys.readouterr().out
    folder = _run_folder(out)
    summary = json.loads((folder / "summary.json").read_text(encoding="utf-8"))
    skip_if_the_machine_stalled_the_loop(summary["faults"], "a 0.4 s run")
    assert code == 0, printed
    names = {p.name for p in folder.iterdir()}
    assert names == {
        "config.json",
        "calibration.json",
        "daemon.log",
        "events.jsonl",
        "summary.json",
        "recording.rrd",
        "can.log",
        "can.ticks.csv",
        "ticks",
    }
    assert summary["outcome"] == "completed" and summary["exit_code"] == 0
    assert [p.name for p in (folder / "ticks").iterdir()] == ["ticks.parquet"]
    assert "outcome: completed (exit 0)" in printed
    log_text = (folder / "daemon.log").read_text(encoding="utf-8")
    assert "discovering -> ready" in log_text and "run duration 0.4 s reached" in log_text
    assert f"recording: {folder / 'recording.rrd'}" in printed
    assert f"CAN log: {folder / 'can.log'}" in printed
    telemetry = summary["telemetry"]
    assert telemetry["samples_offered"] == summary["loop"]["ticks"]
    assert telemetry["samples_dropped"] == 0 and not telemetry["stalled"]
    assert telemetry["frames_logged"] >= summary["bus"]["tx"] + summary["bus"]["rx"]
    rrd = read_rrd(folder / "recording.rrd")
    assert len(rrd.entities["loop/timing"]) == summary["loop"]["ticks"]

    metrics = tmp_path / "replayed.json"
    assert main(["replay", str(folder / "can.log"), "--json", str(metrics)]) == 0
    replayed = capsys.readouterr().out
    assert "byte for byte" in replayed and "replay stopped" not in replayed
    assert (folder / "can.replay.rrd").is_file()
    again = json.loads(metrics.read_text(encoding="utf-8"))
    for live, back in zip(summary["metrics"]["joints"], again["joints"], strict=True):
        assert back["iae"] == pytest.approx(live["iae"], rel=1e-9)
        assert back["peak_torque_nm"] == pytest.approx(live["peak_torque_nm"], rel=1e-9)


@pytest.mark.slow
def test_no_telemetry_writes_no_recording_no_can_log_and_no_table(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """What docs/telemetry.md says --no-telemetry leaves: the daemon's own record (config,
    calibration, log, events, summary), nothing telemetry writes."""
    _, config = make_config(tmp_path)
    out = tmp_path / "runs"
    argv = ["run", "--config", str(config), "--duration", "0.1", "--out", str(out)]
    code = main([*argv, "--no-telemetry"])
    summary = json.loads((_run_folder(out) / "summary.json").read_text(encoding="utf-8"))
    skip_if_the_machine_stalled_the_loop(summary["faults"], "a 0.1 s run")
    assert code == 0
    assert "telemetry: telemetry off" in capsys.readouterr().out
    assert {p.name for p in _run_folder(out).iterdir()} == {
        "config.json",
        "calibration.json",
        "daemon.log",
        "events.jsonl",
        "summary.json",
    }


@pytest.mark.slow
def test_a_faulted_run_says_so_with_run_relative_times_and_segments(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """A run whose tracking limit is impossibly tight faults: outcome faulted, exit 1, the
    fault's time counted from the daemon's start (as printed), its event in events.jsonl."""
    _, config = make_config(tmp_path, {"safety": {"tracking_error_rad": 0.001}})
    out = tmp_path / "runs"
    code = main(["run", "--config", str(config), "--duration", "2", "--out", str(out)])
    printed = capsys.readouterr().out
    folder = _run_folder(out)
    summary = json.loads((folder / "summary.json").read_text(encoding="utf-8"))
    assert code == 1 and summary["outcome"] == "faulted" and summary["exit_code"] == 1
    fault = summary["faults"][0]
    assert 0.0 < fault["t_s"] < 5.0  # run-relative, not the monotonic clock
    assert f"FAULT at t = {fault['t_s']:.3f} s (tick {fault['tick']})" in printed
    assert len(summary["segments"]) == 1
    assert summary["segments"][0]["start_s"] < fault["t_s"]
    lines = [json.loads(x) for x in (folder / "events.jsonl").read_text().splitlines()]
    kinds = [(e["kind"], e.get("fault")) for e in lines]
    assert ("fault", fault["kind"]) in kinds


def test_replay_outside_a_run_folder_needs_a_config(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    log = tmp_path / "bus.log"
    log.write_text("", encoding="ascii")
    assert main(["replay", str(log)]) == 2
    assert "pass --config" in capsys.readouterr().err


@pytest.mark.parametrize(
    ("text", "expected"),
    [
        ("spawn", SinkSpec(SinkKind.SPAWN)),
        ("spawn=9000", SinkSpec(SinkKind.SPAWN, grpc_port=9000)),
        ("connect", SinkSpec(SinkKind.CONNECT, url="rerun+http://127.0.0.1:9876/proxy")),
        (
            "connect=rerun+http://10.1.2.3:9877/proxy",
            SinkSpec(SinkKind.CONNECT, url="rerun+http://10.1.2.3:9877/proxy"),
        ),
        ("serve", SinkSpec(SinkKind.SERVE)),
        ("serve=9100", SinkSpec(SinkKind.SERVE, grpc_port=9100)),
        ("serve=9100:9101", SinkSpec(SinkKind.SERVE, grpc_port=9100, web_port=9101)),
        ("out/run.rrd", SinkSpec(SinkKind.SAVE, path=Path("out/run.rrd"))),
        ("save=x.rrd", SinkSpec(SinkKind.SAVE, path=Path("x.rrd"))),
    ],
)
def test_rerun_sinks_parse(text: str, expected: SinkSpec) -> None:
    assert parse_sink(text) == expected


@pytest.mark.parametrize(
    "text", ["spawn=x", "serve=0", "serve=9000:9000", "connect=http://h/proxy", "run.txt"]
)
def test_bad_rerun_sinks_are_usage_errors(text: str) -> None:
    with pytest.raises(argparse.ArgumentTypeError):
        parse_sink(text)


def test_the_web_viewer_url_is_loopback() -> None:
    url = web_viewer_url(9876, 9090)
    assert (
        url == "http://127.0.0.1:9090/?url=rerun%2Bhttp%3A%2F%2F127.0.0.1%3A9876%2Fproxy&persist=0"
    )


def test_the_web_viewer_page_may_connect_to_this_machine_only() -> None:
    """The policy the page is served with: no analytics, release checks or web fonts."""
    from exohil.telemetry.viewer import content_security_policy

    policy = content_security_policy(9876)
    directives = dict(d.strip().split(" ", 1) for d in policy.split(";"))
    assert directives["default-src"] == "'self'"
    assert directives["connect-src"].split() == [
        "'self'",
        "http://127.0.0.1:9876",
        "http://localhost:9876",
        "data:",
        "blob:",
    ]
    assert "http" not in directives["font-src"] + directives["style-src"]


def test_analytics_are_disabled_for_rerun_and_its_children() -> None:
    """CI set (any value turns Rerun's analytics off), FORCE_RERUN_ANALYTICS removed."""
    env = {"FORCE_RERUN_ANALYTICS": "1", "PATH": "/bin"}
    disable_rerun_analytics(env)
    assert env == {"CI": CI_VALUE, "PATH": "/bin"}
    kept = {"CI": "true"}
    disable_rerun_analytics(kept)
    assert kept == {"CI": "true"}
    child = analytics_environment({"FORCE_RERUN_ANALYTICS": "yes"})
    assert child == {"CI": CI_VALUE}
    assert "CI" in os.environ
