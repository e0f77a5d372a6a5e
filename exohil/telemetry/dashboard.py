"""The dashboard's layout (Rerun blueprints) and the look of each series, defined in code.

A recording sends its blueprint once, when it opens, so the viewer shows it ready to read:

* the daemon (live ``exohil run``, ``exohil replay``): a column per joint — position q with
  its reference q_d and the hard and soft position limits, tracking error, velocity and its
  reference with ±the velocity limit, sliding surface S, torques (commanded, the controller's
  request, the drive's report) with ±the torque limit; the controlled-only series break across
  unarmed gaps (:attr:`~exohil.telemetry.columns.Batch.clears`) — a status column with the
  safety mode's lanes in fixed colours (:data:`MODE_COLORS`: armed green, fault red, …),
  d̂0..d̂2, the loop's period and compute time, its lateness per tick (unclipped) and per
  second at most, missed ticks per second, bus frames per second, bus errors per second of
  each kind, drive temperatures and the supervisor's clamps per second; and across the bottom
  the event log (every operator request, mode change and fault with its reason), the whole
  width so the reasons read in full;
* ``exohil sim``: the two joint columns and d̂;
* ``exohil paper``: a tab per parameter set, each with the paper's figures (position, error,
  velocity, surface, torque per joint, d̂) overlaying the three controllers.
"""

from collections.abc import Sequence
from typing import Literal

import rerun as rr
import rerun.blueprint as rrb

from exohil.modes import Mode
from exohil.telemetry.columns import (
    BUS_ERROR_SERIES,
    BUS_RATE,
    BUS_TRAFFIC_SERIES,
    CLAMPS,
    D_HAT,
    DAEMON_TIME,
    DROPPED,
    EVENTS,
    LOOP,
    LOOP_PER_SECOND,
    MODE,
    POSITION_LIMIT_SERIES,
    SIM_TIME,
    bus_error_path,
    joint_paths,
)

Rgb = tuple[int, int, int]

BLUE: Rgb = (66, 146, 245)
GREY: Rgb = (200, 200, 200)
RED: Rgb = (235, 87, 87)
PURPLE: Rgb = (178, 132, 235)
GREEN: Rgb = (80, 200, 120)
YELLOW: Rgb = (240, 200, 60)
ORANGE: Rgb = (255, 150, 50)
CYAN: Rgb = (60, 210, 220)
PINK: Rgb = (240, 110, 190)

DARK_GREY: Rgb = (120, 120, 120)
LIMIT_HARD: Rgb = (235, 87, 87)
LIMIT_SOFT: Rgb = (240, 170, 90)

#: The safety lane's colour per mode: fixed, so ARMED is always green and FAULT always red.
MODE_COLORS: dict[Mode, Rgb] = {
    Mode.CONFIGURED: DARK_GREY,
    Mode.DISCOVERING: CYAN,
    Mode.READY: BLUE,
    Mode.ARMED: GREEN,
    Mode.STOPPING: YELLOW,
    Mode.FAULT: RED,
    Mode.STOPPED: DARK_GREY,
}

#: Controller colours of the paper's figures.
CONTROLLER_COLORS: dict[str, Rgb] = {"rntsmc": ORANGE, "antsmc": BLUE, "mobayen": GREEN}

#: Short joint-series name → (legend name, colour, line width).
_JOINT_STYLE: dict[str, tuple[str, Rgb, float]] = {
    "q": ("q (rad)", BLUE, 2.0),
    "q_d": ("q_d (rad)", GREY, 1.5),
    "e": ("e = q − q_d (rad)", RED, 2.0),
    "qdot": ("q̇ (rad/s)", BLUE, 2.0),
    "qdot_d": ("q̇_d (rad/s)", GREY, 1.5),
    "S": ("S (rad)", PURPLE, 2.0),
    "commanded": ("commanded (N·m)", GREEN, 3.0),
    "requested": ("controller (N·m)", YELLOW, 1.0),
    "drive": ("drive (N·m)", ORANGE, 1.5),
}

#: (view key, title, joint series in it).
_JOINT_VIEWS: tuple[tuple[str, str, tuple[str, ...]], ...] = (
    ("position", "position q, q_d, limits (rad)", ("q", "q_d", "position_limits")),
    ("error", "tracking error q − q_d (rad)", ("e",)),
    ("velocity", "velocity q̇, q̇_d, ±limit (rad/s)", ("qdot", "qdot_d", "velocity_limits")),
    ("surface", "sliding surface S (rad)", ("S",)),
    ("torque", "torque, ±limit (N·m)", ("commanded", "requested", "drive", "torque_limits")),
)
_SIM_SERIES = ("q", "q_d", "e", "qdot", "qdot_d", "S", "commanded")


def _line(name: str, color: Rgb, width: float = 1.5) -> rr.SeriesLines:
    return rr.SeriesLines(names=[name], colors=[color], widths=[width])


def _lines(names: Sequence[str], colors: Sequence[Rgb], width: float = 1.5) -> rr.SeriesLines:
    return rr.SeriesLines(names=list(names), colors=list(colors), widths=[width] * len(names))


def daemon_styles() -> dict[str, rr.AsComponents]:
    """Legend names and colours of every series of the daemon's dashboard, and the safety
    lane's mode colours."""
    styles: dict[str, rr.AsComponents] = {MODE: mode_configuration()}
    for j in (1, 2):
        paths = joint_paths(j)
        for key, (name, color, width) in _JOINT_STYLE.items():
            styles[paths[key]] = _line(name, color, width)
        styles[paths["position_limits"]] = _lines(
            POSITION_LIMIT_SERIES, (LIMIT_HARD, LIMIT_SOFT, LIMIT_SOFT, LIMIT_HARD), 1.0
        )
        styles[paths["velocity_limits"]] = _lines(("−limit", "+limit"), (LIMIT_HARD,) * 2, 1.0)
        styles[paths["torque_limits"]] = _lines(("−limit", "+limit"), (LIMIT_HARD,) * 2, 1.0)
        styles[paths["temperature"]] = _line(f"joint {j} (°C)", (ORANGE, PINK)[j - 1], 2.0)
    styles.update(_d_hat_styles(""))
    styles[LOOP] = _lines(("period (µs)", "lateness (µs)", "compute (µs)"), (CYAN, ORANGE, PINK))
    styles[LOOP_PER_SECOND] = _lines(
        ("max lateness in the second (ms)", "missed ticks in the second"), (ORANGE, RED), 2.0
    )
    styles[BUS_RATE] = _lines([f"{n} (frames/s)" for n in BUS_TRAFFIC_SERIES], (BLUE, GREEN))
    for kind, color in zip(BUS_ERROR_SERIES, (ORANGE, RED, PINK, PURPLE, YELLOW), strict=True):
        styles[bus_error_path(kind)] = _line(f"{kind.replace('_', ' ')} (/s)", color, 2.0)
    styles[DROPPED] = _line("telemetry samples dropped (total)", CYAN, 2.0)
    styles[CLAMPS] = _lines(
        ("joint 1 clamped", "joint 2 clamped", "joint 1 soft limit", "joint 2 soft limit"),
        (ORANGE, PINK, YELLOW, PURPLE),
        2.0,
    )
    return styles


def mode_configuration() -> rr.StateConfiguration:
    """The safety lane's fixed colours (logged static on the mode entity)."""
    return rr.StateConfiguration(
        values=[m.value for m in MODE_COLORS],
        labels=[m.value.upper() for m in MODE_COLORS],
        colors=list(MODE_COLORS.values()),
    )


def sim_styles(
    prefix: str = "", color: Rgb | None = None, label: str = ""
) -> dict[str, rr.SeriesLines]:
    """Series styles of an offline run (under ``prefix``; one colour and a label per controller
    in the paper's figures)."""
    styles: dict[str, rr.SeriesLines] = {}
    for j in (1, 2):
        paths = joint_paths(j, prefix)
        for key in _SIM_SERIES:
            name, default, width = _JOINT_STYLE[key]
            if color is not None and key in ("q_d", "qdot_d"):
                styles[paths[key]] = _line(name, GREY, 1.0)
            else:
                styles[paths[key]] = _line(f"{label}{name}", color or default, width)
    styles.update(_d_hat_styles(prefix, label))
    return styles


def _d_hat_styles(prefix: str, label: str = "") -> dict[str, rr.SeriesLines]:
    names = [f"{label}d̂{i}" for i in range(3)]
    return {f"{prefix}{D_HAT}": _lines(names, (BLUE, ORANGE, GREEN), 2.0)}


def _joint_column(joint: int, prefix: str = "") -> rrb.Vertical:
    paths = joint_paths(joint, prefix)
    views = [
        rrb.TimeSeriesView(
            name=f"Joint {joint} {title}",
            origin=f"/{prefix}joint{joint}/{key}",
            contents=[f"+ /{paths[s]}" for s in series],
            plot_legend=rrb.PlotLegend(corner="RightTop"),
        )
        for key, title, series in _JOINT_VIEWS
    ]
    return rrb.Vertical(*views, name=f"Joint {joint}")


def _plot(name: str, contents: list[str], right: bool = False) -> rrb.TimeSeriesView:
    corner: Literal["LeftTop", "RightTop"] = "RightTop" if right else "LeftTop"
    return rrb.TimeSeriesView(
        name=name, origin="/", contents=contents, plot_legend=rrb.PlotLegend(corner=corner)
    )


def daemon_blueprint() -> rrb.Blueprint:
    """The live dashboard of ``exohil run`` (and of ``exohil replay``)."""
    status = rrb.Vertical(
        rrb.StateTimelineView(name="Safety mode", origin=f"/{MODE}"),
        _plot("Adaptive estimates d̂0, d̂1, d̂2", [f"+ /{D_HAT}"], right=True),
        _plot("Loop period, lateness, compute per tick (µs)", [f"+ /{LOOP}"], right=True),
        _plot("Per second: max lateness (ms), missed ticks", [f"+ /{LOOP_PER_SECOND}"]),
        _plot("Bus frames per second", [f"+ /{BUS_RATE}"]),
        _plot(
            "Bus errors per second by kind; telemetry samples dropped",
            [*(f"+ /{bus_error_path(k)}" for k in BUS_ERROR_SERIES), f"+ /{DROPPED}"],
        ),
        _plot("Drive temperature (°C)", [f"+ /joint{j}/temperature/**" for j in (1, 2)]),
        _plot("Supervisor clamps per second (ticks)", [f"+ /{CLAMPS}"]),
        row_shares=[0.9, 1.0, 1.0, 1.0, 0.8, 1.0, 0.8, 0.8],
        name="Status",
    )
    events = rrb.TextLogView(
        name="Events: operator requests, mode changes, faults",
        origin=f"/{EVENTS}",
        columns=rrb.archetypes.TextLogColumns(
            timeline_columns=[rrb.encodings.TimelineColumn(DAEMON_TIME)],
            text_log_columns=[
                rrb.encodings.TextLogColumn("LogLevel"),
                rrb.encodings.TextLogColumn("EntityPath", visible=False),
                rrb.encodings.TextLogColumn("Body"),
            ],
        ),
    )
    return rrb.Blueprint(
        rrb.Vertical(
            rrb.Horizontal(_joint_column(1), _joint_column(2), status, column_shares=[3, 3, 2.4]),
            events,
            row_shares=[4.0, 1.2],
        ),
        rrb.TimePanel(timeline=DAEMON_TIME, state="collapsed", play_state="following"),
        collapse_panels=True,
    )


def sim_blueprint() -> rrb.Blueprint:
    """The dashboard of ``exohil sim``: the two joints and d̂."""
    adaptive = rrb.TimeSeriesView(name="Adaptive estimates d̂0, d̂1, d̂2", origin="/adaptive")
    return rrb.Blueprint(
        rrb.Horizontal(_joint_column(1), _joint_column(2), adaptive, column_shares=[3, 3, 2]),
        rrb.TimePanel(timeline=SIM_TIME, state="collapsed", play_state="following"),
        collapse_panels=True,
    )


def paper_blueprint(sets: Sequence[str], controllers: Sequence[str]) -> rrb.Blueprint:
    """The paper's figures, one tab per parameter set, the controllers overlaid.

    Entities live under ``/{set}/{controller}/…`` (:func:`paper_prefix`).
    """
    tabs = []
    for label in sets:
        columns = []
        for joint in (1, 2):
            views = []
            for _key, title, series in _JOINT_VIEWS:
                wanted = [s for s in series if s in _SIM_SERIES]
                contents = [
                    f"+ /{joint_paths(joint, paper_prefix(label, c))[s]}"
                    for c in controllers
                    for s in wanted
                    if not s.endswith("_d")
                ]
                contents += [
                    f"+ /{joint_paths(joint, paper_prefix(label, controllers[0]))[s]}"
                    for s in wanted
                    if s.endswith("_d")
                ]
                views.append(
                    rrb.TimeSeriesView(
                        name=f"Joint {joint} {title}", origin=f"/{label}", contents=contents
                    )
                )
            columns.append(rrb.Vertical(*views, name=f"Joint {joint}"))
        d_hat = rrb.TimeSeriesView(
            name="Adaptive estimates d̂ (ANTSMC; fixed d of RNTSMC)",
            origin=f"/{label}",
            contents=[f"+ /{paper_prefix(label, c)}adaptive/**" for c in controllers],
        )
        tabs.append(rrb.Horizontal(*columns, d_hat, column_shares=[3, 3, 2], name=label))
    return rrb.Blueprint(
        rrb.Tabs(*tabs),
        rrb.TimePanel(timeline=SIM_TIME, state="collapsed", play_state="following"),
        collapse_panels=True,
    )


def paper_prefix(label: str, controller: str) -> str:
    """Entity prefix of one controller's run in one parameter set."""
    return f"{label}/{controller}/"


def paper_styles(sets: Sequence[str], controllers: Sequence[str]) -> dict[str, rr.SeriesLines]:
    """Series styles of the paper's recording: a colour per controller."""
    styles: dict[str, rr.SeriesLines] = {}
    for label in sets:
        for c in controllers:
            color = CONTROLLER_COLORS.get(c, PINK)
            styles.update(sim_styles(paper_prefix(label, c), color, f"{c} "))
    return styles
