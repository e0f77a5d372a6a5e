"""The exohil configuration file: YAML read with ``yaml.safe_load`` into frozen dataclasses.

Every section validates its own values; an unknown or mistyped key, a wrong type, NaN or a
negative gain raises :class:`~exohil.errors.ConfigError` naming the dotted key. The
``emulator:`` section is the exception: it is kept as written and validated by the emulator's
own package (``sim_bus.config``), which this module does not import; the composition root
(the CLI, ``exohil.app``) has it validated with the same dotted keys. The config is loaded
once by the CLI and passed down.
"""

from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Literal

from exohil.arm_model import ArmParams
from exohil.bus_params import BusParams
from exohil.config_loader import build, check_positive, show, show_path
from exohil.controllers.params import ControllersParams
from exohil.daemon.params import DaemonParams
from exohil.drive_setup import DrivesParams
from exohil.errors import ConfigError
from exohil.plant import PlantParams, true_arm
from exohil.references import ReferenceParams
from exohil.safety import SafetyParams
from exohil.telemetry.params import TelemetryParams
from exohil.yaml_source import read_yaml

Pair = tuple[float, float]
ControllerName = Literal["antsmc", "rntsmc", "mobayen", "ctc", "gravity", "transparent", "assist"]


@dataclass(frozen=True, slots=True)
class ScenarioParams:
    """What to run: timing, initial state and the default controller.

    Attributes:
        duration_s: Length of an offline run.
        control_rate_hz: Controller rate; torque is held between ticks (zero-order hold).
        rk4_substeps: RK4 steps per control period in the simulated plant.
        initial_position_rad: q(0).
        initial_velocity_rad_s: q̇(0).
        controller: Controller used when none is named on the command line.
    """

    duration_s: float = 10.0
    control_rate_hz: float = 1000.0
    rk4_substeps: int = 2
    initial_position_rad: Pair = (0.8, 0.9)
    initial_velocity_rad_s: Pair = (0.0, 0.0)
    controller: ControllerName = "antsmc"

    def __post_init__(self) -> None:
        check_positive("duration_s", self.duration_s)
        if not 100.0 <= self.control_rate_hz <= 20000.0:
            raise ConfigError(
                "control_rate_hz", f"must be in [100, 20000], got {self.control_rate_hz}"
            )
        if not 1 <= self.rk4_substeps <= 1000:
            raise ConfigError("rk4_substeps", f"must be in [1, 1000], got {self.rk4_substeps}")


@dataclass(frozen=True, slots=True)
class MetricsParams:
    """How tracking metrics are computed (see ``exohil.metrics``).

    Attributes:
        converge_threshold_rad: |e| bound for the convergence time.
        horizon_s: Integrate IAE/ISE over [0, horizon_s]; None: the whole run (the paper
            never states its horizon, misprint 6).
    """

    converge_threshold_rad: float = 0.01
    horizon_s: float | None = None

    def __post_init__(self) -> None:
        check_positive("converge_threshold_rad", self.converge_threshold_rad)
        if self.horizon_s is not None:
            check_positive("horizon_s", self.horizon_s)


@dataclass(frozen=True, slots=True)
class ExohilConfig:
    """A whole configuration file.

    Attributes:
        description: Free text shown by ``exohil check``.
        scenario: Timing, initial state, default controller.
        arm: The controller's *nominal* arm model (M0, C0, G0).
        plant: How the simulated/emulated plant differs from the nominal arm.
        reference: The desired trajectory.
        controllers: Parameters of every controller.
        metrics: Metric settings.
        bus: The CAN bus the daemon (or the emulator) opens.
        drives: The drives' protocol and ids.
        emulator: The plant emulator's section (``exohil emulate`` and the in-process
            emulator) as written: the emulator's package validates it
            (``sim_bus.config.parse_emulator``), called by the composition root.
        daemon: How ``exohil run`` runs.
        safety: Limits and thresholds of the safety supervisor.
        telemetry: How ``exohil run`` records (segments, buffer, batch rate).
    """

    description: str = ""
    scenario: ScenarioParams = field(default_factory=ScenarioParams)
    arm: ArmParams = field(default_factory=ArmParams)
    plant: PlantParams = field(default_factory=PlantParams)
    reference: ReferenceParams = field(default_factory=ReferenceParams)
    controllers: ControllersParams = field(default_factory=ControllersParams)
    metrics: MetricsParams = field(default_factory=MetricsParams)
    bus: BusParams = field(default_factory=BusParams)
    drives: DrivesParams = field(default_factory=DrivesParams)
    emulator: Mapping[str, object] = field(default_factory=dict)
    daemon: DaemonParams = field(default_factory=DaemonParams)
    safety: SafetyParams = field(default_factory=SafetyParams)
    telemetry: TelemetryParams = field(default_factory=TelemetryParams)

    def __post_init__(self) -> None:
        try:
            true_arm(self.arm, self.plant)
        except ArithmeticError as exc:
            raise ConfigError("plant", f"values too large to compute with ({exc})") from exc
        except ConfigError as exc:
            if exc.key.startswith("payload."):
                raise ConfigError("payload_distance_from_elbow_m", exc.message).under(
                    "plant"
                ) from None
            raise exc.under("plant") from None


def parse_config(data: object, source: str = "<config>") -> ExohilConfig:
    """Build an :class:`ExohilConfig` from already-parsed YAML data."""
    if data is None:
        raise ConfigError("", f"{show_path(source)}:1:1: the file is empty")
    if not isinstance(data, Mapping):
        raise ConfigError(
            "",
            f"{show_path(source)}:1:1: expected a mapping of sections, got {type(data).__name__}",
        )
    return build(ExohilConfig, data)


def _merge(base: object, override: object) -> object:
    """Deep-merge mappings (``override`` wins); anything else is replaced whole."""
    if isinstance(base, dict) and isinstance(override, dict):
        merged = dict(base)
        for key, value in override.items():
            merged[key] = _merge(base.get(key), value) if key in base else value
        return merged
    return override


def _resolve(path: Path, seen: tuple[Path, ...], key: str = "") -> object:
    """``path`` with its ``extends`` chain merged in; ``key``: who named it (errors)."""
    data = read_yaml(path, key)
    if data is None:
        raise ConfigError(key, f"{show_path(path)}:1:1: the file is empty")
    if not isinstance(data, dict) or "extends" not in data:
        return data
    base_name = data.pop("extends")
    if not isinstance(base_name, str):
        raise ConfigError(
            "extends", f"{show_path(path)}: must be a file name, got {show(base_name)}"
        )
    try:
        base_path = (path.parent / base_name).resolve()
    except (OSError, ValueError) as exc:  # ValueError: a NUL in the name
        raise ConfigError(
            "extends", f"{show_path(path)}: cannot resolve {show(base_name)}"
        ) from exc
    if base_path in seen:
        raise ConfigError(
            "extends", f"{show_path(path)}: circular extends through {show_path(base_path)}"
        )
    return _merge(_resolve(base_path, (*seen, base_path), "extends"), data)


def load_config(path: Path) -> ExohilConfig:
    """Read and validate a YAML config file.

    A file may start from another with ``extends: other.yaml`` (relative to its folder): the
    two are deep-merged, this file's values winning, lists replaced whole.

    Raises:
        ConfigError: unreadable file, YAML syntax error (``file:line:col: ...``), circular
            ``extends``, or any invalid key (dotted path) outside the ``emulator:`` section;
            the message is one line. The checks across sections and against the drives are
            :func:`exohil.app.check_config`'s.
    """
    return parse_config(_resolve(path.resolve(), (path.resolve(),)), str(path))
