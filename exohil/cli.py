"""The ``exohil`` command line: with :mod:`exohil.app`, the composition root of every command.

Sub-commands: ``sim`` (offline run), ``paper`` (reproduce section 5), ``check`` (validate a
config), ``run`` (the daemon), ``replay`` (a CAN log back through the daemon's core),
``export`` (a run folder's tick table as CSV or Parquet), ``ctl``, ``emulate``, ``fault``;
bring-up: ``init`` (copy the shipped configs out), ``monitor`` (read the joints, guided sign
check), ``zero`` (one joint's zero). ``--config`` takes a file or a shipped config's name
(:mod:`exohil.config_lookup`). ``--rerun SINK`` sends a run to Rerun
(:mod:`exohil.telemetry.sinks`). Exit codes: 0 success, 1 a run failed (e.g. diverged), 2 bad
input (config/usage).
"""

import argparse
import contextlib
import dataclasses
import json
import logging
import os
import sys
from collections.abc import Iterator, Sequence
from pathlib import Path

from exohil import __version__
from exohil.config import ExohilConfig, load_config
from exohil.config_lookup import find_config, init_config_dir, shipped_config_dir
from exohil.controllers.factory import CONTROLLER_NAMES
from exohil.controllers.velocity import VelocityEstimateParams
from exohil.errors import ConfigError, ExohilError
from exohil.metrics import RunMetrics, compute_metrics
from exohil.paper import (
    PAPER_CONTROLLERS,
    BusChatter,
    bus_chatter,
    layer_use,
    own_parameters,
    shared_parameters,
)
from exohil.report import (
    format_bus_chatter,
    format_fault,
    format_metrics,
    paper_conclusion,
    paper_report,
)
from exohil.sim import SimTrace, simulate
from exohil.telemetry.analytics import disable_rerun_analytics
from exohil.telemetry.sinks import SinkSpec, add_rerun_argument
from exohil.trajectory_file import load_reference
from sim_bus.config import parse_emulator

log = logging.getLogger("exohil")

EXIT_OK, EXIT_FAILED, EXIT_BAD_INPUT = 0, 1, 2


def _config_arg(text: str) -> Path:
    """``--config``: a file, or a shipped config by name (:mod:`exohil.config_lookup`)."""
    try:
        return find_config(text).path
    except ConfigError as exc:
        raise argparse.ArgumentTypeError(exc.message) from exc


def _out(text: str = "") -> None:
    # Flushed: long-running commands (run, emulate) print status lines that a pipe or a log
    # must see at once, not when a buffer fills.
    try:
        sys.stdout.write(text + "\n")
        sys.stdout.flush()
    except BrokenPipeError:
        _stdout_closed()


def _stdout_closed() -> None:
    """The reader of stdout went away (``exohil check F | head``): say so once and drop the
    rest of the output; the command itself carries on (a daemon keeps running and stops as it
    would have)."""
    devnull = os.open(os.devnull, os.O_WRONLY)
    os.dup2(devnull, sys.stdout.fileno())  # also silences the interpreter's flush at exit
    os.close(devnull)
    log.info("stdout was closed by its reader (broken pipe): the rest of the output is dropped")


def _load(path: Path) -> ExohilConfig:
    """Read a config, the ``emulator:`` section checked too (by sim_bus's parser)."""
    cfg = load_config(path)
    parse_emulator(cfg.emulator)
    return cfg


def _cmd_check(args: argparse.Namespace) -> int:
    """Everything ``run`` builds but the bus; one line on stderr per error, or OK + the JSON.

    Errors start with their dotted key (``safety.jump_margin: ...``) or, for YAML syntax,
    ``file:line:col:``; the safety overrides the config uses go to stderr, one line each.
    """
    from exohil.app import check_config  # noqa: PLC0415 - keeps `exohil sim` light

    path: Path = args.config
    try:
        checked = check_config(load_config(path), path.parent)
    except ConfigError as exc:
        sys.stderr.write(f"{exc}\n")
        return EXIT_BAD_INPUT
    for applied in checked.safety.applied:
        sys.stderr.write(f"{path}: {applied}\n")
    for name in checked.safety.unused:
        sys.stderr.write(f"{path}: safety override {name} is listed but nothing needs it\n")
    for line in checked.calibration:
        sys.stderr.write(f"{path}: {line}\n")
    _out(f"{path}: OK")
    _out(json.dumps(checked.resolved, indent=2))
    return EXIT_OK


def _cmd_init(args: argparse.Namespace) -> int:
    """Copy the shipped configs out to edit (refuses to overwrite without --force)."""
    target: Path = args.dir
    written = init_config_dir(target, args.force)
    for path in written:
        _out(f"wrote {path}")
    _out(
        f"exohil init: {len(written)} files in {target}; start with "
        f"`exohil check {target / 'emulated.yaml'}`, for real drives edit "
        f"{target / 'templates'}/ and read docs/daemon.md (bring-up)"
    )
    return EXIT_OK


def _refuse_shipped(path: Path, command: str) -> None:
    """The bring-up commands write beside the config: never into the installed package."""
    from exohil.config_lookup import shipped_config_dir  # noqa: PLC0415

    if path.resolve().is_relative_to(shipped_config_dir().resolve()):
        raise ConfigError(
            "--config",
            f"{path} is a shipped config: `exohil init DIR` copies the configs out, then "
            f"`exohil {command} --config DIR/{path.name} ...` writes beside the copy",
        )


def _cmd_zero(args: argparse.Namespace) -> int:
    path: Path = args.config
    _refuse_shipped(path, "zero")
    cfg = _load(path)
    with _bus_lock(cfg, path):
        return _zero_locked(args, cfg, path)


def _zero_locked(args: argparse.Namespace, cfg: ExohilConfig, path: Path) -> int:
    from exohil.daemon.zeroing import zero_joint  # noqa: PLC0415

    drive_zero = args.drive_zero
    if drive_zero is None:
        drive_zero = not cfg.daemon.in_process_emulator
    joint = args.joint - 1
    where = "on the drive and in the calibration" if drive_zero else "in the calibration only"
    _out(f"exohil zero: joint {args.joint} at the zero pose, {where} (nothing is driven)")
    if not drive_zero and cfg.daemon.in_process_emulator and args.drive_zero is None:
        _out(
            "exohil zero: the in-process emulator's drives forget a drive-side zero when this "
            "command ends (a real drive stores it): --drive-zero to zero it anyway"
        )
    command = f"exohil zero --joint {args.joint}"
    result = zero_joint(cfg, path.parent, joint, args.at, drive_zero, command)
    pose = result.entry_offset_rad
    _out(
        f"joint {args.joint}: {result.identity.describe()} read {result.before_rad:+.4f} rad"
        + (f", {result.after_rad:+.4f} rad after its zero" if result.drive_zeroed else "")
        + f"; offset_rad {pose:+.4f}"
    )
    _out(f"calibration written: {result.path}")
    return EXIT_OK


def _cmd_monitor(args: argparse.Namespace) -> int:
    from exohil.daemon.monitor import MonitorOptions, run_monitor  # noqa: PLC0415
    from exohil.telemetry.live import TelemetryOptions  # noqa: PLC0415

    path: Path = args.config
    if args.write:
        _refuse_shipped(path, "monitor")
    if args.write and not args.sign_check:
        sys.stderr.write("exohil: --write goes with --sign-check\n")
        return EXIT_BAD_INPUT
    options = MonitorOptions(
        enable=args.enable,
        duration_s=args.duration,
        print_period_s=args.print_period,
        sign_check=args.sign_check,
        write=args.write,
        emulate_hand=args.emulate_hand,
        telemetry=TelemetryOptions(
            enabled=bool(args.rerun), sinks=tuple(args.rerun), rrd=False, write_can_log=False
        ),
    )
    cfg = _load(path)
    with _bus_lock(cfg, path):
        return run_monitor(cfg, path, options, _out)


@contextlib.contextmanager
def _bus_lock(cfg: ExohilConfig, path: Path) -> Iterator[None]:
    """Hold the bus as ``exohil run`` does (:mod:`exohil.daemon.instance_lock`): ``zero`` and
    ``monitor`` open it too, and must not share it with a running daemon."""
    from exohil.daemon.instance_lock import acquire_daemon_locks  # noqa: PLC0415

    lock_dir = cfg.daemon.lock_dir
    locks = acquire_daemon_locks(
        config_path=path,
        control_socket=None,
        interface=cfg.bus.interface,
        channel=cfg.bus.channel,
        lock_dir=None if lock_dir is None else Path(lock_dir),
    )
    try:
        yield
    finally:
        locks.release()


def _cmd_sim(args: argparse.Namespace) -> int:
    cfg = _load(args.config)
    limits = cfg.safety if args.limits else None
    reference = load_reference(cfg.reference, cfg.scenario.initial_position_rad, args.config.parent)
    trace = simulate(cfg, args.controller, args.duration, limits=limits, reference=reference)
    metrics = compute_metrics(trace, cfg.metrics)
    _out(format_metrics(metrics, cfg.metrics.converge_threshold_rad))
    if limits is not None:
        caps = ", ".join(
            f"joint {j + 1} ±{lim.torque_max_nm:g} N·m, {lim.torque_slew_nm_per_s:g} N·m/s"
            for j, lim in enumerate(limits.joints)
        )
        _out(f"limits (safety.joints, shaped as the daemon's supervisor does): {caps}")
        _out(f"the limits changed the torque on {trace.limited_ticks} of {len(trace.t_s)} ticks")
    if args.out is not None:
        _write_sim_folder(args.out, cfg, trace, metrics)
    if args.json is not None:
        args.json.parent.mkdir(parents=True, exist_ok=True)
        args.json.write_text(json.dumps(metrics.to_json(), indent=2) + "\n", encoding="utf-8")
        _out(f"metrics written to {args.json}")
    if args.plot is not None:
        from exohil.figures import write_figures  # noqa: PLC0415 - needs the 'paper' extra

        for path in write_figures([trace], args.plot):
            _out(f"figure written to {path}")
    if args.rerun:
        _record_sim(args.rerun, trace, f"exohil sim {trace.controller} ({args.config.name})")
    return EXIT_OK


def _write_sim_folder(
    folder: Path, cfg: ExohilConfig, trace: SimTrace, metrics: RunMetrics
) -> None:
    """An offline run's folder: ``config.json``, ``summary.json`` and the tick table, like a
    daemon run's (``exohil export`` reads both)."""
    from exohil.app import resolved_config  # noqa: PLC0415 - keeps `exohil sim` light
    from exohil.telemetry.columns import SIM_TIME, Batch, table_from_trace  # noqa: PLC0415
    from exohil.telemetry.table import TickTableSink  # noqa: PLC0415

    folder.mkdir(parents=True, exist_ok=True)
    config = json.dumps(resolved_config(cfg), indent=2, default=str)
    (folder / "config.json").write_text(config + "\n", encoding="utf-8")
    summary = {"outcome": "completed", "offline": True, "metrics": metrics.to_json()}
    (folder / "summary.json").write_text(json.dumps(summary, indent=2) + "\n", encoding="utf-8")
    table = TickTableSink(folder)
    table.send(Batch(SIM_TIME, table=table_from_trace(trace)))
    table.close()
    _out(f"run folder: {folder} (tick table {table.path}/, {table.rows} ticks)")


def _cmd_export(args: argparse.Namespace) -> int:
    from exohil.telemetry.table import export_table, read_ticks  # noqa: PLC0415

    run: Path = args.run
    table = read_ticks(run)
    suffix = ".csv" if args.csv else ".parquet"
    path: Path = args.out if args.out is not None else run / f"ticks{suffix}"
    if path.suffix != suffix:
        sys.stderr.write(f"exohil: --out {path}: expected a {suffix} path\n")
        return EXIT_BAD_INPUT
    export_table(table, path)
    _out(f"{path}: {table.num_rows} ticks, {table.num_columns} columns")
    return EXIT_OK


def _record_sim(sinks: Sequence[SinkSpec], trace: SimTrace, name: str) -> None:
    from exohil.telemetry import dashboard  # noqa: PLC0415 - needs the 'dashboard' extra
    from exohil.telemetry.columns import batch_from_trace  # noqa: PLC0415
    from exohil.telemetry.recording import record  # noqa: PLC0415

    recording = record(
        sinks, dashboard.sim_blueprint(), name, dashboard.sim_styles(), [batch_from_trace(trace)]
    )
    for line in recording.describe():
        _out(f"rerun: {line}")
    recording.linger(_out)


def _cmd_run(args: argparse.Namespace) -> int:
    from exohil.daemon.runner import run_daemon  # noqa: PLC0415 - keeps `exohil sim` light
    from exohil.telemetry.live import TelemetryOptions  # noqa: PLC0415
    from exohil.telemetry.pipeline import settings_from  # noqa: PLC0415

    if args.no_telemetry and (args.rerun or args.can_log is not None):
        sys.stderr.write("exohil: --no-telemetry cannot be combined with --rerun or --can-log\n")
        return EXIT_BAD_INPUT
    from exohil.app import check_config  # noqa: PLC0415

    cfg = load_config(args.config)
    options = TelemetryOptions(
        enabled=not args.no_telemetry,
        sinks=tuple(args.rerun),
        rrd=not args.no_rrd,
        can_log=args.can_log,
        write_can_log=not args.no_can_log,
        table=not args.no_table,
        settings=settings_from(cfg.telemetry),
    )
    # the verdict of `exohil check`, before anything is opened
    for applied in check_config(cfg, args.config.parent).safety.applied:
        log.warning("%s", applied)
    return run_daemon(cfg, args.config, args.duration, args.out, _out, options)


def _cmd_replay(args: argparse.Namespace) -> int:
    from exohil.app import build_core  # noqa: PLC0415 - keeps `exohil sim` light
    from exohil.telemetry.replay import (  # noqa: PLC0415
        replay_can_log,
        requests_by_tick,
        run_folder,
    )

    log_path: Path = args.log
    if not log_path.is_file():
        sys.stderr.write(f"exohil: no CAN log at {log_path}\n")
        return EXIT_BAD_INPUT
    folder = run_folder(log_path)
    config = args.config or folder.config
    if config is None:
        sys.stderr.write(
            f"exohil: {log_path} is not in a run folder (no config.json beside it): pass --config\n"
        )
        return EXIT_BAD_INPUT
    cfg = _load(config)
    duration = args.duration if args.duration is not None else folder.duration_s
    config_dir = folder.config_dir if args.config is None and folder.config_dir else config.parent
    requests = requests_by_tick(folder.events) if folder.events is not None else None
    core = build_core(cfg, config_dir, duration)
    result = replay_can_log(log_path, core, folder.tick0_s, requests)
    later = [p.name for p in result.segments[1:]]
    _out(
        f"replay of {log_path}"
        + (f" and its later segments {', '.join(later)}" if later else "")
        + f": {result.frames} frames, {result.ticks} ticks "
        f"({result.skipped_frames} start-up frames skipped), "
        + (
            f"{result.requests} operator requests re-delivered from {folder.events.name}"
            if folder.events is not None
            else "no operator record"
        )
        + f"; commands reproduced {result.matched}/{result.compared} ticks byte for byte"
        + ("; shutdown frames match" if result.shutdown_matched else "")
    )
    if result.divergence is not None:
        _out(f"replay stopped: {result.divergence}")
    t0 = core.changes[0].t_s if core.changes else 0.0
    for f in core.faults:
        _out(format_fault(f, t0))
    trace = result.trace()
    if trace is not None:
        metrics = compute_metrics(trace, cfg.metrics)
        if result.divergence is not None:
            _out(f"metrics of the ticks before tick {result.first_mismatch} only:")
        _out(format_metrics(metrics, cfg.metrics.converge_threshold_rad))
        if args.json is not None:
            args.json.parent.mkdir(parents=True, exist_ok=True)
            args.json.write_text(json.dumps(metrics.to_json(), indent=2) + "\n", encoding="utf-8")
            _out(f"metrics written to {args.json}")
    else:
        _out("the replayed daemon never armed: no tracking metrics")
    sinks = list(args.rerun)
    if not args.no_rrd:
        from exohil.telemetry.sinks import SinkKind  # noqa: PLC0415

        sinks.insert(0, SinkSpec(SinkKind.SAVE, path=log_path.with_suffix(".replay.rrd")))
    if sinks:
        from exohil.telemetry import dashboard  # noqa: PLC0415 - needs the 'dashboard' extra
        from exohil.telemetry.recording import record  # noqa: PLC0415

        recording = record(
            sinks,
            dashboard.daemon_blueprint(),
            f"exohil replay {log_path.name}",
            dashboard.daemon_styles(),
            result.batches(),
        )
        for line in recording.describe():
            _out(f"rerun: {line}")
        recording.linger(_out)
    return EXIT_OK if result.first_mismatch is None else EXIT_FAILED


def _cmd_ctl(args: argparse.Namespace) -> int:
    from exohil.jsonline import request  # noqa: PLC0415

    message: dict[str, object] = {"cmd": args.cmd}
    if (args.cmd == "set") != bool(args.gain):
        sys.stderr.write("exohil: ctl set takes KEY VALUE, the other commands no arguments\n")
        return EXIT_BAD_INPUT
    if args.cmd == "set":
        if len(args.gain) != 2:
            sys.stderr.write("exohil: ctl set KEY VALUE (e.g. ctl set beta[0] 0.8)\n")
            return EXIT_BAD_INPUT
        key, text = args.gain
        try:
            message |= {"key": key, "value": float(text)}
        except ValueError:
            sys.stderr.write(f"exohil: ctl set {key}: {text!r} is not a number\n")
            return EXIT_BAD_INPUT
    if args.acknowledge:
        if args.cmd != "reset":
            sys.stderr.write("exohil: --acknowledge goes with reset only\n")
            return EXIT_BAD_INPUT
        message["acknowledge"] = True
    try:
        reply = request(args.socket, message)
    except OSError as exc:
        sys.stderr.write(f"exohil: cannot reach the daemon's control socket {args.socket}: {exc}\n")
        return EXIT_FAILED
    _out(json.dumps(reply, indent=2))
    return EXIT_OK if reply.get("ok") else EXIT_FAILED


def _cmd_emulate(args: argparse.Namespace) -> int:
    from exohil.app import build_emulator_process  # noqa: PLC0415 - keeps `exohil sim` light
    from sim_bus.service import run_emulator  # noqa: PLC0415

    cfg = load_config(args.config)
    process = build_emulator_process(cfg, args.config.parent, args.control_socket)
    run_emulator(process, _out, args.duration)
    return EXIT_OK


def _cmd_fault(args: argparse.Namespace) -> int:
    from exohil.jsonline import request  # noqa: PLC0415

    command: dict[str, object] = {"fault": args.fault}
    if args.joint is not None:
        command["joint"] = args.joint
    if args.kind is not None:
        command["kind"] = args.kind
    if args.off:
        command["on"] = False
    for item in args.set or []:
        key, _, value = item.partition("=")
        try:
            command[key] = float(value)
        except ValueError:
            sys.stderr.write(f"exohil: --set {item!r}: expected KEY=NUMBER\n")
            return EXIT_BAD_INPUT
    try:
        reply = request(args.socket, command, args.timeout)
    except OSError as exc:
        sys.stderr.write(
            f"exohil: cannot reach the emulator's control socket {args.socket}: {exc}\n"
        )
        return EXIT_FAILED
    _out(json.dumps(reply, indent=2))
    return EXIT_OK if reply.get("ok") else EXIT_BAD_INPUT


def _run_paper_set(
    label: str, path: Path, out_dir: Path, figures: bool, traces: list[SimTrace]
) -> tuple[dict[str, RunMetrics], list[str]]:
    cfg = _load(path)
    shared = shared_parameters(cfg.controllers)
    own = {name: own_parameters(name, cfg.controllers) for name in PAPER_CONTROLLERS}
    runs: dict[str, RunMetrics] = {}
    layer = None
    for name in PAPER_CONTROLLERS:
        trace = simulate(cfg, name)
        traces.append(trace)
        runs[name] = compute_metrics(trace, cfg.metrics)
        if name == "antsmc":
            layer = layer_use(trace.surface, cfg.controllers.antsmc.delta)
    parameters = [f"shared: {shared}", *(f"{name}: {own[name]}" for name in PAPER_CONTROLLERS)]
    threshold = cfg.metrics.converge_threshold_rad
    report = paper_report(label, path, cfg.description, runs, threshold, parameters, layer)
    if figures:
        from exohil.figures import write_figures  # noqa: PLC0415 - needs the 'paper' extra

        sub = out_dir / label
        legends = {name: f"{name}: {text}" for name, text in own.items()}
        paths = write_figures(traces, sub, f" — {label}\nshared: {shared}", legends)
        report.append("")
        report.append(f"figures: {', '.join(str(p) for p in paths)}")
    return runs, report


def _cmd_paper(args: argparse.Namespace) -> int:
    out_dir: Path = args.out
    out_dir.mkdir(parents=True, exist_ok=True)
    sets = [("printed", args.config), ("calibrated", args.calibrated)]
    runs: dict[str, dict[str, RunMetrics]] = {}
    lines: list[str] = []
    traces: dict[str, list[SimTrace]] = {}
    for label, path in sets:
        traces[label] = []
        runs[label], report = _run_paper_set(
            label, path, out_dir, not args.no_figures, traces[label]
        )
        lines += [*report, ""]
    summary: dict[str, object] = {
        label: {name: m.to_json() for name, m in ms.items()} for label, ms in runs.items()
    }
    if not args.no_bus:
        rows = _bus_chatter(runs["calibrated"]["antsmc"].duration_s)
        lines += [
            "== ANTSMC's torque on the emulated bus (lockstep, the daemon as `exohil run` runs "
            "it; docs/daemon.md, Velocity estimation) ==",
            format_bus_chatter(rows),
            "",
        ]
        summary["bus"] = [dataclasses.asdict(r) for r in rows]
    lines.append(paper_conclusion(runs["printed"]))
    text = "\n".join(lines)
    _out(text)
    (out_dir / "report.txt").write_text(text + "\n", encoding="utf-8")
    (out_dir / "summary.json").write_text(json.dumps(summary, indent=2) + "\n", encoding="utf-8")
    _out(f"\nreport written to {out_dir / 'report.txt'}, metrics to {out_dir / 'summary.json'}")
    if args.rerun:
        _record_paper(args.rerun, traces)
    return EXIT_OK


def _bus_chatter(duration_s: float) -> list[BusChatter]:
    """ANTSMC's chatter offline next to the daemon's on the emulated MIT bus (the drive's
    velocity and the shipped estimate) and on CiA 402, each with config/emulated.yaml's
    gains, ``duration_s`` armed, in lockstep."""
    from exohil.lockstep import run_lockstep  # noqa: PLC0415 - builds the daemon

    configs = shipped_config_dir()
    mit = _load(configs / "emulated.yaml")
    offline = compute_metrics(simulate(mit, "antsmc", duration_s), mit.metrics)
    rows = [bus_chatter("offline (no bus, emulated.yaml's gains)", offline)]
    drive = dataclasses.replace(
        mit,
        daemon=dataclasses.replace(mit.daemon, velocity_estimate=VelocityEstimateParams()),
    )
    estimate = mit.daemon.velocity_estimate.kind
    runs = (
        ("emulated MIT bus, drive velocity", drive),
        (f"emulated MIT bus, {estimate} estimate (shipped)", mit),
        ("emulated CiA 402 bus, drive velocity", _load(configs / "emulated_cia402.yaml")),
    )
    for label, cfg in runs:
        run = run_lockstep(cfg, configs, duration_s)
        if run.faults:
            raise ExohilError(f"{label}: the lockstep run faulted: {run.faults[0].detail}")
        rows.append(bus_chatter(label, compute_metrics(run.trace, cfg.metrics)))
    return rows


def _record_paper(sinks: Sequence[SinkSpec], traces: dict[str, list[SimTrace]]) -> None:
    from exohil.telemetry import dashboard  # noqa: PLC0415 - needs the 'dashboard' extra
    from exohil.telemetry.columns import batch_from_trace  # noqa: PLC0415
    from exohil.telemetry.recording import record  # noqa: PLC0415

    sets = list(traces)
    batches = [
        batch_from_trace(trace, dashboard.paper_prefix(label, trace.controller))
        for label in sets
        for trace in traces[label]
    ]
    recording = record(
        sinks,
        dashboard.paper_blueprint(sets, PAPER_CONTROLLERS),
        "exohil paper: section 5",
        dashboard.paper_styles(sets, PAPER_CONTROLLERS),
        batches,
    )
    for line in recording.describe():
        _out(f"rerun: {line}")
    recording.linger(_out)


def build_parser() -> argparse.ArgumentParser:
    """The argument parser of the ``exohil`` command."""
    parser = argparse.ArgumentParser(prog="exohil", description=__doc__.splitlines()[0])
    parser.add_argument("--version", action="version", version=f"exohil {__version__}")
    parser.add_argument(
        "-v",
        "--verbose",
        action="count",
        default=0,
        help="debug logging (-v: exohil's own; -vv: also python-can's, a line per frame)",
    )
    sub = parser.add_subparsers(dest="command", required=True)

    check = sub.add_parser("check", help="validate a config file and print it resolved")
    check.add_argument("config", type=_config_arg, help="a file or a shipped config's name")
    check.set_defaults(func=_cmd_check)

    init = sub.add_parser(
        "init", help="write the shipped configs (emulated, hardware templates) to DIR to edit"
    )
    init.add_argument("dir", type=Path, metavar="DIR")
    init.add_argument("--force", action="store_true", help="overwrite files already there")
    init.set_defaults(func=_cmd_init)

    zero = sub.add_parser(
        "zero", help="zero one joint at the zero pose (arm held there); writes the calibration"
    )
    zero.add_argument("--config", type=_config_arg, required=True)
    zero.add_argument("--joint", type=int, choices=(1, 2), required=True)
    zero.add_argument(
        "--at",
        type=float,
        default=None,
        metavar="RAD",
        help="the joint's angle now (default: drives.calibration.zero_pose_rad)",
    )
    zero.add_argument(
        "--drive-zero",
        action=argparse.BooleanOptionalAction,
        default=None,
        help="also zero the drive itself (MIT set-zero, CiA 402 homing method 37); "
        "default: yes on a real bus, no with the in-process emulator",
    )
    zero.set_defaults(func=_cmd_zero)

    monitor = sub.add_parser(
        "monitor", help="read the joints without driving them (live values, guided sign check)"
    )
    monitor.add_argument("--config", type=_config_arg, default="emulated")
    monitor.add_argument(
        "--enable", action="store_true", help="enable the drives at zero torque (MIT Kp = Kd = 0)"
    )
    monitor.add_argument("--duration", type=float, default=None, metavar="S")
    monitor.add_argument(
        "--print-period", type=float, default=0.25, metavar="S", help="one line every S"
    )
    monitor.add_argument(
        "--sign-check", action="store_true", help="guide a sign check joint by joint, then end"
    )
    monitor.add_argument(
        "--write", action="store_true", help="write the sign check into the calibration file"
    )
    monitor.add_argument(
        "--emulate-hand",
        action="store_true",
        help="in-process emulator: the emulated person makes each motion the check asks for",
    )
    add_rerun_argument(monitor, "the live dashboard")
    monitor.set_defaults(func=_cmd_monitor)

    sim = sub.add_parser("sim", help="run a controller against the simulated plant, no bus")
    sim.add_argument("--config", type=_config_arg, default="paper")
    sim.add_argument("--controller", choices=CONTROLLER_NAMES, default=None)
    sim.add_argument("--duration", type=float, default=None, metavar="S")
    sim.add_argument("--json", type=Path, default=None, metavar="PATH")
    sim.add_argument("--plot", type=Path, default=None, metavar="DIR", help="write figures")
    sim.add_argument(
        "--out",
        type=Path,
        default=None,
        metavar="DIR",
        help="write a run folder: config.json, summary.json and the tick table ticks/",
    )
    sim.add_argument(
        "--limits",
        action="store_true",
        help="apply safety.joints' torque limit, slew and soft-limit spring as the daemon would",
    )
    add_rerun_argument(sim, "the run")
    sim.set_defaults(func=_cmd_sim)

    export = sub.add_parser(
        "export", help="a run folder's per-tick table as one CSV or Parquet file"
    )
    export.add_argument("run", type=Path, metavar="RUN", help="a run folder (exohil run / sim)")
    how = export.add_mutually_exclusive_group(required=True)
    how.add_argument("--csv", action="store_true", help="write RUN/ticks.csv")
    how.add_argument("--parquet", action="store_true", help="write RUN/ticks.parquet")
    export.add_argument("--out", type=Path, default=None, metavar="PATH", help="another path")
    export.set_defaults(func=_cmd_export)

    run = sub.add_parser(
        "run", help="run the control daemon (default: against the built-in emulator)"
    )
    run.add_argument(
        "--config",
        type=_config_arg,
        default="emulated",
        help="a config file, or a shipped config by name (default: emulated)",
    )
    run.add_argument("--duration", type=float, default=None, metavar="S", help="armed run length")
    run.add_argument("--out", type=Path, default=Path("runs"), metavar="DIR", help="runs folder")
    tel = run.add_argument_group(
        "telemetry (by default recording.rrd, can.log and the tick table ticks/ in the run folder)"
    )
    add_rerun_argument(tel, "the live dashboard")
    tel.add_argument("--no-rrd", action="store_true", help="no recording.rrd in the run folder")
    tel.add_argument(
        "--can-log",
        type=Path,
        default=None,
        metavar="PATH",
        help="CAN log path instead of <run folder>/can.log; .log (candump), .asc, .blf or .csv",
    )
    tel.add_argument("--no-can-log", action="store_true", help="no CAN log")
    tel.add_argument("--no-table", action="store_true", help="no per-tick table (ticks/)")
    tel.add_argument(
        "--no-telemetry",
        action="store_true",
        help="no tap, no hook: no dashboard, recording, CAN log or tick table (the run folder "
        "keeps config, calibration, daemon log, events and summary)",
    )
    run.set_defaults(func=_cmd_run)

    replay = sub.add_parser(
        "replay", help="re-decode a CAN log through the daemon's core: dashboard and metrics"
    )
    replay.add_argument("log", type=Path, metavar="FILE", help="CAN log (.log, .asc, .blf, .csv)")
    replay.add_argument(
        "--config",
        type=_config_arg,
        default=None,
        help="the run's config (default: config.json beside the log, in its run folder)",
    )
    replay.add_argument(
        "--duration",
        type=float,
        default=None,
        metavar="S",
        help="the run's armed length (default: from summary.json beside the log)",
    )
    replay.add_argument("--json", type=Path, default=None, metavar="PATH", help="write metrics")
    replay.add_argument("--no-rrd", action="store_true", help="no FILE.replay.rrd beside the log")
    add_rerun_argument(replay, "the replayed dashboard")
    replay.set_defaults(func=_cmd_replay)

    ctl = sub.add_parser(
        "ctl", help="talk to a running daemon: status, arm, stop, estop, reset, set KEY VALUE"
    )
    ctl.add_argument("cmd", choices=("status", "arm", "stop", "estop", "reset", "set"))
    ctl.add_argument(
        "gain",
        nargs="*",
        metavar="KEY VALUE",
        help="with set: a live gain of the running controller (e.g. beta[0] 0.8), within the "
        "range its config section declares (controllers.NAME.live)",
    )
    ctl.add_argument("--socket", type=Path, default=Path("runs/exohil.sock"), metavar="PATH")
    ctl.add_argument(
        "--acknowledge",
        action="store_true",
        help="with reset: accept it although a joint's feedback has not been shown healthy "
        "after a feedback fault (logged at WARNING)",
    )
    ctl.set_defaults(func=_cmd_ctl)

    emulate = sub.add_parser("emulate", help="run the plant emulator on a CAN bus in real time")
    emulate.add_argument("--config", type=_config_arg, default="vcan")
    emulate.add_argument("--control-socket", type=Path, default=None, metavar="PATH")
    emulate.add_argument("--duration", type=float, default=None, metavar="S")
    emulate.set_defaults(func=_cmd_emulate)

    fault = sub.add_parser("fault", help="inject a fault into a running `exohil emulate`")
    fault.add_argument("--socket", type=Path, required=True, metavar="PATH")
    fault.add_argument(
        "fault",
        choices=(
            "stuck_encoder", "encoder_jump", "drive_fault", "silent", "reboot", "link",
            "babble", "error_frames", "hand", "clear", "status",
        ),
    )  # fmt: skip
    fault.add_argument("--joint", type=int, choices=(1, 2), default=None)
    fault.add_argument("--timeout", type=float, default=5.0, metavar="S", help="reply timeout")
    fault.add_argument("--kind", default=None, help="drive_fault kind (over_current, ...)")
    fault.add_argument("--off", action="store_true", help="release stuck_encoder / silent")
    fault.add_argument("--set", action="append", metavar="KEY=NUMBER", help="numeric argument")
    fault.set_defaults(func=_cmd_fault)

    paper = sub.add_parser("paper", help="reproduce the paper's section 5 (Table 2, figures)")
    paper.add_argument("--out", type=Path, required=True, metavar="DIR")
    paper.add_argument("--config", type=_config_arg, default="paper")
    paper.add_argument("--calibrated", type=_config_arg, default="paper_calibrated")
    paper.add_argument("--no-figures", action="store_true")
    paper.add_argument(
        "--no-bus",
        action="store_true",
        help="skip the lockstep runs of ANTSMC on the emulated MIT and CiA 402 buses",
    )
    add_rerun_argument(paper, "the figures' runs")
    paper.set_defaults(func=_cmd_paper)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the ``exohil`` console script."""
    disable_rerun_analytics()
    parser = build_parser()
    args = parser.parse_args(argv)
    logging.basicConfig(
        level=logging.DEBUG if args.verbose else logging.INFO,
        format="%(asctime)s %(levelname)s %(name)s: %(message)s",
    )
    if args.verbose == 1:
        logging.getLogger("can").setLevel(logging.INFO)
    if getattr(args, "duration", None) is not None and not args.duration > 0:
        parser.error("--duration must be > 0")
    try:
        code: int = args.func(args)
    except ConfigError as exc:
        sys.stderr.write(f"exohil: config error: {exc}\n")
        return EXIT_BAD_INPUT
    except ExohilError as exc:
        sys.stderr.write(f"exohil: {exc}\n")
        return EXIT_FAILED
    return code
