"""The composition root beside the CLI: builds the daemon and the emulator from the config.

``exohil run`` gets its :class:`Daemon` from :func:`build_daemon` (with the in-process
emulator when configured), ``exohil emulate`` its :class:`~sim_bus.service.EmulatorProcess`
from :func:`build_emulator_process`; ``exohil check`` (and ``run``, before it opens anything)
calls :func:`check_config`, which builds everything ``run`` builds but the bus. This module
and the CLI are the only product modules that import ``sim_bus`` (a test of the import graph
holds that line); the emulator's config section is validated here by sim_bus's own parser
(:func:`sim_bus.config.parse_emulator`).
"""

import logging
import threading
import time
from collections.abc import Callable
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any, Literal

from exohil.arm_model import compile_arm
from exohil.calibration_file import describe_calibration
from exohil.config import ExohilConfig
from exohil.controllers.factory import build_controller
from exohil.controllers.velocity import with_velocity_estimate
from exohil.daemon.core import DaemonCore
from exohil.daemon.loop import ControlLoop, a_core_is_free, sleep_until, spin_waiter
from exohil.daemon.params import DaemonParams
from exohil.errors import ConfigError
from exohil.jsonline import JsonLineServer
from exohil.limits_check import SafetyVerdict, check_safety, drive_watchdog_s
from exohil.protocols import ConfiguredDrives, configure_drives
from exohil.trajectory_file import load_reference
from exohil.transport import Transport, open_bus
from sim_bus.bus_runner import BusRunner
from sim_bus.config import parse_emulator
from sim_bus.service import EmulatorProcess

log = logging.getLogger(__name__)


@dataclass
class Daemon:
    """Everything ``exohil run`` runs, wired together.

    Attributes:
        cfg: The configuration.
        drives: The configured protocol (its row and codec).
        core: The deterministic core.
        loop: The fixed-rate loop.
        emulator_runner: The in-process emulator's bus runner (None against real drives).
    """

    cfg: ExohilConfig
    drives: ConfiguredDrives[Any]
    core: DaemonCore
    loop: ControlLoop
    emulator_runner: BusRunner | None = None
    _closers: list[Callable[[], None]] = field(default_factory=list)

    def start_drives(self) -> list[str]:
        """The protocol's start-up before the loop (CiA 402: SDO configuration); report lines.

        Raises:
            StartupError: a drive could not be configured (names the drive and object).
        """
        runner = self.emulator_runner
        return self.drives.start_up(
            self.loop.transport.bus, runner.run_realtime if runner is not None else None
        )

    def close(self) -> None:
        """Close the loop (disable frames, bus) and the emulator's bus; safe twice."""
        self.loop.close()
        while self._closers:
            self._closers.pop()()


def build_core(
    cfg: ExohilConfig,
    config_dir: Path,
    run_duration_s: float | None,
    drives: ConfiguredDrives[Any] | None = None,
    monitor: Literal["read", "enable"] | None = None,
) -> DaemonCore:
    """The daemon's deterministic core for ``cfg`` (no bus, no clock): ``exohil run`` and
    ``exohil replay`` build it here, so a replay runs the core the run ran.

    Raises:
        ConfigError: the drives section does not build (unknown protocol, presets).
    """
    drives = drives if drives is not None else configure_drives(cfg.drives, config_dir)
    arm = compile_arm(cfg.arm)
    controller = with_velocity_estimate(
        build_controller(cfg.scenario.controller, arm, cfg.controllers),
        cfg.daemon.velocity_estimate,
        arm,
    )
    reference = load_reference(
        cfg.reference, cfg.scenario.initial_position_rad, config_dir, cfg.safety.joints
    )
    emulated_timeout_s = parse_emulator(cfg.emulator).drive.command_timeout_s
    return DaemonCore(
        drives.session(cfg.safety),
        controller,
        reference,
        cfg.daemon,
        cfg.safety,
        run_duration_s,
        arm=compile_arm(cfg.arm),
        drive_watchdog_s=drive_watchdog_s(cfg, drives.drive_watchdog, emulated_timeout_s),
        monitor=monitor,
    )


def _check_in_process_bus(cfg: ExohilConfig) -> None:
    if cfg.daemon.in_process_emulator and cfg.bus.interface != "virtual":
        raise ConfigError(
            "daemon.in_process_emulator",
            f"the in-process emulator needs bus.interface: virtual, not {cfg.bus.interface!r}"
            " (run `exohil emulate` in another process for a real bus)",
        )


@dataclass(frozen=True, slots=True)
class CheckedConfig:
    """What :func:`check_config` found: the config resolved and its safety verdict.

    Attributes:
        resolved: :func:`resolved_config` (what ``exohil check`` prints).
        safety: The relaxations the config uses (:mod:`exohil.limits_check`).
        calibration: The joint calibration file in use, one line per joint
            (:func:`exohil.calibration_file.describe_calibration`), then its warnings; none
            when the config names no file.
    """

    resolved: dict[str, object]
    safety: SafetyVerdict
    calibration: tuple[str, ...] = ()


def check_config(cfg: ExohilConfig, config_dir: Path) -> CheckedConfig:
    """Build everything ``exohil run`` builds for ``cfg`` except the bus, then hold the safety
    settings to the drives (:func:`exohil.limits_check.check_safety`): ``check`` and ``run``
    both call this, so a config one refuses the other refuses with the same key.

    Builds the emulator section (sim_bus's parser), the drives through the protocol table, the
    daemon core (controller, reference, session) and, with ``in_process_emulator``, the
    emulator; nothing is opened and no thread started.

    Raises:
        ConfigError: the first problem, with its dotted key.
    """
    emulator = parse_emulator(cfg.emulator)
    _check_in_process_bus(cfg)
    drives = configure_drives(cfg.drives, config_dir)
    build_core(cfg, config_dir, None, drives)
    if cfg.daemon.in_process_emulator:
        drives.emulator(cfg)
    verdict = check_safety(
        cfg,
        drives.drive_ranges,
        drives.drive_watchdog,
        emulator.drive.command_timeout_s,
        drives.thermal,
    )
    cal = drives.calibration
    lines: tuple[str, ...] = ()
    if cal.path is not None:
        lines = (*describe_calibration(cal), *(f"calibration: {w}" for w in cal.warnings))
    return CheckedConfig(resolved_config(cfg), verdict, lines)


def loop_wait(
    params: DaemonParams,
) -> Callable[[float, Callable[[], float], threading.Event], None]:
    """How the loop waits for its deadlines (``daemon.spin``; ``auto`` decided now, logged)."""
    spin = params.spin == "always" or (params.spin == "auto" and a_core_is_free())
    log.info(
        "loop wait: %s (daemon.spin %s)",
        f"sleep, then spin the last {params.spin_s * 1e6:g} µs" if spin else "sleep",
        params.spin,
    )
    return spin_waiter(params.spin_s) if spin else sleep_until


def build_daemon(
    cfg: ExohilConfig,
    config_dir: Path,
    run_duration_s: float | None,
    clock: Callable[[], float] = time.monotonic,
    wait: Callable[[float, Callable[[], float], threading.Event], None] | None = None,
    monitor: Literal["read", "enable"] | None = None,
) -> Daemon:
    """Wire the daemon for ``cfg`` (opens the bus; with ``in_process_emulator`` also the emulator).

    ``wait`` sleeps the loop until a deadline (tests pass a simulated one); None: as
    ``daemon.spin`` says (:func:`exohil.daemon.loop.sleep_until`, or sleep then spin).
    ``monitor``: the core of ``exohil monitor`` (never arms; :class:`DaemonCore`).

    Raises:
        ConfigError: an inconsistent config (e.g. the in-process emulator on a real bus).
        TransportError: the bus cannot be opened.
    """
    _check_in_process_bus(cfg)
    if abs(cfg.daemon.rate_hz - cfg.scenario.control_rate_hz) > 1e-9:
        log.info(
            "daemon.rate_hz %g Hz overrides scenario.control_rate_hz %g Hz",
            cfg.daemon.rate_hz,
            cfg.scenario.control_rate_hz,
        )
    drives = configure_drives(cfg.drives, config_dir)
    core = build_core(cfg, config_dir, run_duration_s, drives, monitor)
    closers: list[Callable[[], None]] = []
    runner = None
    if cfg.daemon.in_process_emulator:
        emulator_bus = open_bus(cfg.bus, drives.emulator_ids)
        closers.append(emulator_bus.shutdown)
        runner = BusRunner(drives.emulator(cfg), emulator_bus)
    bus = open_bus(cfg.bus, drives.daemon_ids)
    transport = Transport(bus, drives.codec.feedback_ids, clock)
    if wait is None:
        wait = loop_wait(cfg.daemon)
    loop = ControlLoop(core, transport, runner, clock, wait)
    return Daemon(cfg, drives, core, loop, runner, closers)


def resolved_config(cfg: ExohilConfig) -> dict[str, object]:
    """``cfg`` as JSON-able data, every default filled in, the emulator section included.

    What ``exohil check`` prints and a run folder's ``config.json`` holds.

    Raises:
        ConfigError: an invalid key of the ``emulator:`` section (dotted path).
    """
    return asdict(cfg) | {"emulator": asdict(parse_emulator(cfg.emulator))}


def serve_emulator_control(path: Path, runner: BusRunner) -> JsonLineServer:
    """The emulator's fault-injection socket (``exohil fault``; mode 0600) at ``path``.

    Each request is a :mod:`sim_bus.control` command, applied under the runner's lock.
    """
    return JsonLineServer(path, runner.inject_fault, "emulator-control")


def build_emulator_process(
    cfg: ExohilConfig, config_dir: Path, control_socket: Path | None = None
) -> EmulatorProcess:
    """Wire ``exohil emulate``: the emulator on the configured bus (opened here, filtered to
    the drives' command and SDO request ids) and, with ``control_socket``, its fault socket.

    Raises:
        ConfigError: an invalid drives or emulator section.
        TransportError: the bus cannot be opened.
    """
    drives = configure_drives(cfg.drives, config_dir)
    params = parse_emulator(cfg.emulator)
    emulator = drives.emulator(cfg)
    bus = open_bus(cfg.bus, drives.emulator_ids)
    runner = BusRunner(emulator, bus)
    try:
        server = None if control_socket is None else serve_emulator_control(control_socket, runner)
    except BaseException:
        bus.shutdown()
        raise

    def close() -> None:
        if server is not None:
            server.close()
        bus.shutdown()

    bus_name = f"{cfg.bus.interface}:{cfg.bus.channel}"
    return EmulatorProcess(runner, drives.codec, params, bus_name, control_socket, close)
