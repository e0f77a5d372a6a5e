"""The paper's section 5 figures as PNG files (matplotlib, headless Agg backend).

This module does I/O (it writes files) and is only used by the CLI. matplotlib is an optional
dependency (the ``paper`` extra), imported when a figure is drawn.
"""

from collections.abc import Mapping, Sequence
from pathlib import Path

from exohil.sim import FloatArray, SimTrace

#: (file stem, y label, title) of each two-joint figure.
FIGURES: tuple[tuple[str, str, str], ...] = (
    ("position", "q (rad)", "Position tracking (cf. Fig. 6, 10)"),
    ("error", "q − q_d (rad)", "Tracking error (cf. Fig. 7, 12, 13)"),
    ("velocity", "q̇ (rad/s)", "Velocity tracking (cf. Fig. 8, 11)"),
    ("surface", "S (rad)", "Sliding surface S, eq. 15 (cf. Fig. 9)"),
    ("torque", "τ (N·m)", "Commanded torque"),
)


def _series(trace: SimTrace, kind: str) -> FloatArray:
    return {
        "position": trace.q_rad,
        "error": trace.q_rad - trace.q_ref_rad,
        "velocity": trace.qdot_rad_s,
        "surface": trace.surface,
        "torque": trace.torque_nm,
    }[kind]


def _reference(trace: SimTrace, kind: str) -> FloatArray | None:
    return {"position": trace.q_ref_rad, "velocity": trace.qdot_ref_rad_s}.get(kind)


#: The three adaptive estimates of eq. 28 and their units: d̂0 bounds a torque, d̂1 multiplies
#: ‖q‖ and d̂2 multiplies ‖q̇‖² in eq. 9/23.
D_HAT_AXES: tuple[tuple[str, str], ...] = (
    ("d̂0", "N·m"),
    ("d̂1", "N·m/rad"),
    ("d̂2", "N·m·s²/rad²"),
)


def write_figures(
    traces: Sequence[SimTrace],
    out_dir: Path,
    title_suffix: str = "",
    legends: Mapping[str, str] | None = None,
) -> list[Path]:
    """Write position, error, velocity, surface, torque and d̂ figures; return their paths.

    Args:
        traces: The runs, one line each.
        out_dir: Folder for the PNG files (created).
        title_suffix: Appended to every title (e.g. the set and its shared parameters).
        legends: Per controller name, its legend entry (what differs between the runs);
            default: the name.
    """
    names = legends or {}
    import matplotlib  # noqa: PLC0415 - optional dependency

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt  # noqa: PLC0415

    out_dir.mkdir(parents=True, exist_ok=True)
    paths = []
    for kind, ylabel, title in FIGURES:
        fig, axes = plt.subplots(2, 1, sharex=True, figsize=(8, 6), layout="constrained")
        for j, ax in enumerate(axes):
            ref = _reference(traces[0], kind)
            if ref is not None:
                ax.plot(traces[0].t_s, ref[:, j], "k--", lw=1.0, label="reference")
            for tr in traces:
                label = names.get(tr.controller, tr.controller)
                ax.plot(tr.t_s, _series(tr, kind)[:, j], lw=1.0, label=label)
            ax.set_ylabel(f"joint {j + 1}: {ylabel}")
            ax.grid(True, alpha=0.3)
            ax.legend(loc="best", fontsize="small")
        axes[-1].set_xlabel("time (s)")
        fig.suptitle(title + title_suffix, fontsize="medium")
        paths.append(out_dir / f"{kind}.png")
        fig.savefig(paths[-1], dpi=110)
        plt.close(fig)

    for tr in traces:
        if tr.controller != "antsmc" or tr.d_hat is None:
            continue
        fig, d_axes = plt.subplots(3, 1, sharex=True, figsize=(8, 6), layout="constrained")
        for i, (ax, (symbol, unit)) in enumerate(zip(d_axes, D_HAT_AXES, strict=True)):
            ax.plot(tr.t_s, tr.d_hat[:, i], lw=1.0, label=names.get(tr.controller, tr.controller))
            ax.set_ylabel(f"{symbol} ({unit})")
            ax.grid(True, alpha=0.3)
        d_axes[0].legend(loc="best", fontsize="small")
        d_axes[-1].set_xlabel("time (s)")
        fig.suptitle("ANTSMC adaptive bounds d̂, eq. 28" + title_suffix, fontsize="medium")
        paths.append(out_dir / "d_hat.png")
        fig.savefig(paths[-1], dpi=110)
        plt.close(fig)
    return paths
