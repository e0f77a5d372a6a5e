"""The paper's section 5 figures as PNG files (matplotlib, headless Agg backend).

This module does I/O (it writes files) and is only used by the CLI. matplotlib is an optional
dependency (the ``paper`` extra), imported when a figure is drawn.
"""

from collections.abc import Sequence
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


def write_figures(traces: Sequence[SimTrace], out_dir: Path, title_suffix: str = "") -> list[Path]:
    """Write position, error, velocity, surface, torque and d̂ figures; return their paths."""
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
                ax.plot(tr.t_s, _series(tr, kind)[:, j], lw=1.0, label=tr.controller)
            ax.set_ylabel(f"joint {j + 1}: {ylabel}")
            ax.grid(True, alpha=0.3)
            ax.legend(loc="best", fontsize="small")
        axes[-1].set_xlabel("time (s)")
        fig.suptitle(title + title_suffix)
        paths.append(out_dir / f"{kind}.png")
        fig.savefig(paths[-1], dpi=110)
        plt.close(fig)

    for tr in traces:
        if tr.controller != "antsmc" or tr.d_hat is None:
            continue
        fig, ax = plt.subplots(figsize=(8, 4), layout="constrained")
        for i in range(3):
            ax.plot(tr.t_s, tr.d_hat[:, i], label=f"d̂{i}")
        ax.set_xlabel("time (s)")
        ax.set_ylabel("adaptive estimate")
        ax.grid(True, alpha=0.3)
        ax.legend()
        ax.set_title("ANTSMC adaptive bounds d̂, eq. 28" + title_suffix)
        paths.append(out_dir / "d_hat.png")
        fig.savefig(paths[-1], dpi=110)
        plt.close(fig)
    return paths
