"""The ``exohil`` command line: with :mod:`exohil.app`, the composition root of every command.

Sub-commands: ``sim`` (offline run), ``paper`` (reproduce section 5), ``check`` (validate a
config), ``run`` (the daemon), ``replay`` (a CAN log back through the daemon's core), ``ctl``,
``emulate``, ``fault``. ``--rerun SINK`` sends a run to Rerun (:mod:`exohil.telemetry.sinks`).
Exit codes: 0 success, 1 a run failed (e.g. diverged), 2 bad input (config/usage).
"""

import argparse
import json
import logging
import sys
from collections.abc import Sequence
from pathlib import Path

from exohil import __version__
from exohil.config import ExohilConfig, load_config
from exohil.controllers.factory import CONTROLLER_NAMES
from exohil.errors import ConfigError, ExohilError
from exohil.metrics import RunMetrics, compute_metrics
from exohil.paper import PAPER_CONTROLLERS
from exohil.report import format_fault, format_metrics, paper_conclusion, paper_report
from exohil.sim import SimTrace, simulate
from exohil.telemetry.analytics import disable_rerun_analytics
from exohil.telemetry.sinks import SinkSpec, add_rerun_argument
from sim_bus.config import parse_emulator

log = logging.getLogger("exohil")

EXIT_OK, EXIT_FAILED, EXIT_BAD_INPUT = 0, 1, 2


def default_config_dir() -> Path:
    """The repository's ``config/`` folder (next to the package), else ``./config``."""
    beside = Path(__file__).resolve().parent.parent / "config"
    return beside if beside.is_dir() else Path("config")


def _out(text: str = "") -> None:
    # Flushed: long-running commands (run, emulate) print status lines that a pipe or a log
    # must see at once, not when a buffer fills.
    sys.stdout.write(text + "\n")
    sys.stdout.flush()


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
    _out(f"{path}: OK")
    _out(json.dumps(checked.resolved, indent=2))
    return EXIT_OK


def _cmd_sim(args: argparse.Namespace) -> int:
    cfg = _load(args.config)
    trace = simulate(cfg, args.controller, args.duration)
    metrics = compute_metrics(trace, cfg.metrics)
    _out(format_metrics(metrics, cfg.metrics.converge_threshold_rad))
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
        settings=settings_from(cfg.telemetry),
    )
    # the verdict of `exohil check`, before anything is opened
    for applied in check_config(cfg, args.config.parent).safety.applied:
        log.warning("%s", applied)
    return run_daemon(cfg, args.config, args.duration, args.out, _out, options)


def _cmd_replay(args: argparse.Namespace) -> int:
    from exohil.app import build_core  # noqa: PLC0415 - keeps `exohil sim` light
    from exohil.telemetry.replay import replay_can_log, run_folder  # noqa: PLC0415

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
    result = replay_can_log(log_path, build_core(cfg, config_dir, duration), folder.tick0_s)
    _out(
        f"replay of {log_path}: {result.frames} frames, {result.ticks} ticks "
        f"({result.skipped_frames} start-up frames skipped); commands reproduced "
        f"{result.matched}/{result.compared} ticks byte for byte"
        + (
            ""
            if result.first_mismatch is None
            else f", first difference at tick {result.first_mismatch}"
        )
        + ("; shutdown frames match" if result.shutdown_matched else "")
    )
    core = result.core
    t0 = core.changes[0].t_s if core.changes else 0.0
    for f in core.faults:
        _out(format_fault(f, t0))
    trace = result.trace()
    if trace is not None:
        metrics = compute_metrics(trace, cfg.metrics)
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
    runs: dict[str, RunMetrics] = {}
    for name in PAPER_CONTROLLERS:
        trace = simulate(cfg, name)
        traces.append(trace)
        runs[name] = compute_metrics(trace, cfg.metrics)
    report = paper_report(label, path, cfg.description, runs, cfg.metrics.converge_threshold_rad)
    if figures:
        from exohil.figures import write_figures  # noqa: PLC0415 - needs the 'paper' extra

        sub = out_dir / label
        paths = write_figures(traces, sub, f" — {label}")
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
    lines.append(paper_conclusion(runs["printed"]))
    summary = {label: {name: m.to_json() for name, m in ms.items()} for label, ms in runs.items()}
    text = "\n".join(lines)
    _out(text)
    (out_dir / "report.txt").write_text(text + "\n", encoding="utf-8")
    (out_dir / "summary.json").write_text(json.dumps(summary, indent=2) + "\n", encoding="utf-8")
    _out(f"\nreport written to {out_dir / 'report.txt'}, metrics to {out_dir / 'summary.json'}")
    if args.rerun:
        _record_paper(args.rerun, traces)
    return EXIT_OK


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
    configs = default_config_dir()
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
    check.add_argument("config", type=Path)
    check.set_defaults(func=_cmd_check)

    sim = sub.add_parser("sim", help="run a controller against the simulated plant, no bus")
    sim.add_argument("--config", type=Path, default=configs / "paper.yaml")
    sim.add_argument("--controller", choices=CONTROLLER_NAMES, default=None)
    sim.add_argument("--duration", type=float, default=None, metavar="S")
    sim.add_argument("--json", type=Path, default=None, metavar="PATH")
    sim.add_argument("--plot", type=Path, default=None, metavar="DIR", help="write figures")
    add_rerun_argument(sim, "the run")
    sim.set_defaults(func=_cmd_sim)

    run = sub.add_parser(
        "run", help="run the control daemon (default: against the built-in emulator)"
    )
    run.add_argument("--config", type=Path, default=configs / "emulated.yaml")
    run.add_argument("--duration", type=float, default=None, metavar="S", help="armed run length")
    run.add_argument("--out", type=Path, default=Path("runs"), metavar="DIR", help="runs folder")
    tel = run.add_argument_group(
        "telemetry (by default recording.rrd and can.log in the run folder)"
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
    tel.add_argument(
        "--no-telemetry", action="store_true", help="no dashboard, recording or CAN log at all"
    )
    run.set_defaults(func=_cmd_run)

    replay = sub.add_parser(
        "replay", help="re-decode a CAN log through the daemon's core: dashboard and metrics"
    )
    replay.add_argument("log", type=Path, metavar="FILE", help="CAN log (.log, .asc, .blf, .csv)")
    replay.add_argument(
        "--config",
        type=Path,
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

    ctl = sub.add_parser("ctl", help="talk to a running daemon: status, arm, stop, estop, reset")
    ctl.add_argument("cmd", choices=("status", "arm", "stop", "estop", "reset"))
    ctl.add_argument("--socket", type=Path, default=Path("runs/exohil.sock"), metavar="PATH")
    ctl.add_argument(
        "--acknowledge",
        action="store_true",
        help="with reset: accept it although a joint's feedback has not been shown healthy "
        "after a feedback fault (logged at WARNING)",
    )
    ctl.set_defaults(func=_cmd_ctl)

    emulate = sub.add_parser("emulate", help="run the plant emulator on a CAN bus in real time")
    emulate.add_argument("--config", type=Path, default=configs / "vcan.yaml")
    emulate.add_argument("--control-socket", type=Path, default=None, metavar="PATH")
    emulate.add_argument("--duration", type=float, default=None, metavar="S")
    emulate.set_defaults(func=_cmd_emulate)

    fault = sub.add_parser("fault", help="inject a fault into a running `exohil emulate`")
    fault.add_argument("--socket", type=Path, required=True, metavar="PATH")
    fault.add_argument(
        "fault",
        choices=(
            "stuck_encoder", "encoder_jump", "drive_fault", "silent", "reboot", "link",
            "babble", "error_frames", "clear", "status",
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
    paper.add_argument("--config", type=Path, default=configs / "paper.yaml")
    paper.add_argument("--calibrated", type=Path, default=configs / "paper_calibrated.yaml")
    paper.add_argument("--no-figures", action="store_true")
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
