"""The dashboard's layout (Rerun blueprints) and the look of each series, defined in code.

A recording sends its blueprint once, when it opens, so the viewer shows it ready to read:

* the daemon (live ``exohil run``, ``exohil replay``): a column per joint — position q with
  its reference q_d, tracking error, velocity and its reference, sliding surface S, torques
  (commanded, the controller's request, the drive's report) — and a column with the safety
  mode's lanes, the event log (every mode change and fault with its reason), d̂0..d̂2, the
  loop's period, lateness and compute time, and the bus and telemetry counters;
* ``exohil sim``: the two joint columns and d̂;
* ``exohil paper``: a tab per parameter set, each with the paper's figures (position, error,
  velocity, surface, torque per joint, d̂) overlaying the three controllers.
"""

from collections.abc import Sequence

import rerun as rr
import rerun.blueprint as rrb

from exohil.telemetry.columns import (
    BUS_ERROR_SERIES,
    BUS_ERRORS,
    BUS_TRAFFIC,
    BUS_TRAFFIC_SERIES,
    D_HAT,
    DAEMON_TIME,
    DROPPED,
    EVENTS,
    LOOP,
    MODE,
    SIM_TIME,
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
    ("position", "position q, q_d (rad)", ("q", "q_d")),
    ("error", "tracking error q − q_d (rad)", ("e",)),
    ("velocity", "velocity q̇, q̇_d (rad/s)", ("qdot", "qdot_d")),
    ("surface", "sliding surface S (rad)", ("S",)),
    ("torque", "torque (N·m)", ("commanded", "requested", "drive")),
)
_SIM_SERIES = ("q", "q_d", "e", "qdot", "qdot_d", "S", "commanded")
#: Upper end of the loop-timing plot, µs: two periods at 1 kHz (longer stalls are clipped,
#: their count is in the run summary).
LOOP_AXIS_US = 2500.0


def _line(name: str, color: Rgb, width: float = 1.5) -> rr.SeriesLines:
    return rr.SeriesLines(names=[name], colors=[color], widths=[width])


def _lines(names: Sequence[str], colors: Sequence[Rgb], width: float = 1.5) -> rr.SeriesLines:
    return rr.SeriesLines(names=list(names), colors=list(colors), widths=[width] * len(names))


def daemon_styles() -> dict[str, rr.SeriesLines]:
    """Legend names and colours of every series of the daemon's dashboard."""
    styles: dict[str, rr.SeriesLines] = {}
    for j in (1, 2):
        for key, path in joint_paths(j).items():
            name, color, width = _JOINT_STYLE[key]
            styles[path] = _line(name, color, width)
    styles.update(_d_hat_styles(""))
    styles[LOOP] = _lines(("period (µs)", "lateness (µs)", "compute (µs)"), (CYAN, ORANGE, PINK))
    styles[BUS_TRAFFIC] = _lines([n.replace("_", " ") for n in BUS_TRAFFIC_SERIES], (BLUE, GREEN))
    styles[BUS_ERRORS] = _lines(
        [n.replace("_", " ") for n in BUS_ERROR_SERIES], (ORANGE, RED, PINK, PURPLE, YELLOW)
    )
    styles[DROPPED] = _line("telemetry samples dropped", CYAN, 2.0)
    return styles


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


def daemon_blueprint() -> rrb.Blueprint:
    """The live dashboard of ``exohil run`` (and of ``exohil replay``)."""
    status = rrb.Vertical(
        rrb.StateTimelineView(name="Safety mode", origin=f"/{MODE}"),
        rrb.TextLogView(name="Events: mode changes and faults", origin=f"/{EVENTS}"),
        rrb.TimeSeriesView(
            name="Adaptive estimates d̂0, d̂1, d̂2",
            origin="/adaptive",
            plot_legend=rrb.PlotLegend(corner="RightBottom"),
        ),
        rrb.TimeSeriesView(
            name="Loop period, lateness, compute (µs)",
            origin="/loop",
            plot_legend=rrb.PlotLegend(corner="RightTop"),
            axis_y=rrb.ScalarAxis(range=(0.0, LOOP_AXIS_US)),
        ),
        rrb.TimeSeriesView(
            name="Bus frames sent / received",
            origin="/bus",
            contents=[f"+ /{BUS_TRAFFIC}"],
            plot_legend=rrb.PlotLegend(corner="LeftTop"),
        ),
        rrb.TimeSeriesView(
            name="Bus errors and dropped telemetry",
            origin="/",
            contents=[f"+ /{BUS_ERRORS}", f"+ /{DROPPED}"],
            plot_legend=rrb.PlotLegend(corner="LeftTop"),
        ),
        row_shares=[0.6, 2.0, 1.3, 1.3, 1.0, 1.0],
        name="Status",
    )
    return rrb.Blueprint(
        rrb.Horizontal(_joint_column(1), _joint_column(2), status, column_shares=[3, 3, 2.4]),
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
