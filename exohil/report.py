"""Text reports: metrics tables, Table 2, loop statistics, faults and the paper's section 5.

Pure: values in, text out (no I/O); the CLI and the daemon runner print what these return.
"""

from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import TYPE_CHECKING

from exohil.metrics import RunMetrics
from exohil.paper import (
    BusChatter,
    LayerUse,
    TableRow,
    relative_distance,
    table2_rows,
    verdicts,
)

if TYPE_CHECKING:  # the type only: `exohil sim` and `paper` need not load the daemon
    from exohil.daemon.core import FaultRecord


def format_metrics(m: RunMetrics, threshold_rad: float) -> str:
    """The tracking-metrics table of one run (``exohil sim``, ``run``, ``replay``, ``paper``).

    Args:
        m: The run's metrics.
        threshold_rad: The |e| bound of the convergence-time column, rad.
    """
    lines = [
        f"controller {m.controller}, {m.duration_s:g} s",
        f"{'joint':<6}{'IAE (rad·s)':>13}{'ISE (rad²·s)':>14}"
        f"{f't(|e|<{threshold_rad:g}) (s)':>20}{'peak |τ| (N·m)':>16}{'chatter (N·m/s)':>17}",
    ]
    for i, j in enumerate(m.joints):
        tc = "never" if j.t_converge_s is None else f"{j.t_converge_s:.3f}"
        lines.append(
            f"{i + 1:<6}{j.iae:>13.4f}{j.ise:>14.4f}{tc:>20}"
            f"{j.peak_torque_nm:>16.2f}{j.chatter_nm_per_s:>17.1f}"
        )
    if m.d_hat_final is not None:
        lines.append("final d̂ (or fixed d): " + ", ".join(f"{d:.4g}" for d in m.d_hat_final))
    return "\n".join(lines)


def format_table2(rows: Sequence[TableRow]) -> str:
    """Table 2 with the paper's values and ours / paper's under each of our rows."""
    head = f"{'':<16}{'IAE j1':>10}{'IAE j2':>10}{'ISE j1':>10}{'ISE j2':>10}"
    lines = [head]
    for row in rows:
        lines.append(f"{row.controller:<16}" + "".join(f"{v:>10.4f}" for v in row.ours))
        ratio = row.ratio
        if row.paper is not None and ratio is not None:
            lines.append(f"{'  paper':<16}" + "".join(f"{v:>10.4f}" for v in row.paper))
            lines.append(f"{'  ours/paper':<16}" + "".join(f"{v:>9.2f}x" for v in ratio))
    return "\n".join(lines)


def format_loop_stats(stats: Mapping[str, float | int]) -> str:
    """One line of loop statistics (``ControlLoop.stats.summary()``: ticks, µs lateness)."""
    s = stats
    return (
        f"{s['ticks']} ticks, {s['overruns']} overruns, {s['missed_ticks']} missed; lateness "
        f"median {s['lateness_us_median']:.0f} µs, p99 {s['lateness_us_p99']:.0f} µs, max "
        f"{s['lateness_us_max']:.0f} µs; compute median {s['compute_us_median']:.0f} µs, p99 "
        f"{s['compute_us_p99']:.0f} µs"
    )


def format_fault(fault: "FaultRecord", t0_s: float) -> str:
    """One latched fault, its time counted from ``t0_s`` (the run's first mode change), s."""
    joint = f"joint {fault.joint}" if fault.joint else "system"
    return (
        f"FAULT at t = {fault.t_s - t0_s:.3f} s (tick {fault.tick}): "
        f"{fault.kind.value} ({joint}): {fault.detail}"
    )


def paper_report(
    label: str,
    path: Path,
    description: str,
    runs: Mapping[str, RunMetrics],
    threshold_rad: float,
    parameters: Sequence[str] = (),
    layer: LayerUse | None = None,
) -> list[str]:
    """Section 5 for one parameter set: Table 2, distances, metrics tables, the claims.

    Args:
        label: The set's name ("printed", "calibrated").
        path: Its config file.
        description: The config's description.
        runs: Metrics of the paper's controllers (antsmc, rntsmc and mobayen at least).
        threshold_rad: The convergence threshold, rad.
        parameters: Lines on the parameters: the shared ones, then each controller's own.
        layer: How ANTSMC's run used its boundary layer (the chatter verdict needs it).
    """
    report = [f"== {label}: {path} ==", description.strip(), *parameters, ""]
    rows = table2_rows(runs)
    report.append(format_table2(rows))
    for row in rows:
        distance = relative_distance(row)
        if distance is not None:
            report.append(f"{row.controller}: mean |ours/paper - 1| over Table 2 = {distance:.1%}")
    report.append("")
    for m in runs.values():
        report.append(format_metrics(m, threshold_rad))
    report.append("")
    report.append("Claims of the paper:")
    for v in verdicts(runs, threshold_rad, layer):
        tag = "NOT TESTED" if not v.tested else "REPRODUCED" if v.reproduced else "NOT REPRODUCED"
        report.append(f"  [{tag}] {v.claim}: {v.evidence}")
    return report


def format_bus_chatter(rows: Sequence[BusChatter]) -> str:
    """The on-bus chatter table: the torque's total variation and IAE per run."""
    lines = [
        f"{'':<44}{'chatter j1':>11}{'chatter j2':>11}{'IAE j1':>9}{'IAE j2':>9}",
        f"{'':<44}{'(N·m/s)':>11}{'(N·m/s)':>11}{'(rad·s)':>9}{'(rad·s)':>9}",
    ]
    for r in rows:
        lines.append(
            f"{r.label:<44}{r.chatter_nm_per_s[0]:>11.1f}{r.chatter_nm_per_s[1]:>11.1f}"
            f"{r.iae[0]:>9.4f}{r.iae[1]:>9.4f}"
        )
    return "\n".join(lines)


def paper_conclusion(printed: Mapping[str, RunMetrics]) -> str:
    """The plain-words conclusion under the report, from the printed parameters' runs."""
    iae = [j.iae for j in printed["antsmc"].joints]
    return (
        "In plain words: with the parameters as printed, ANTSMC's adaptive bounds start at 0 and "
        f"grow slowly (σ = 0.1), so the error is not driven to zero within the run (IAE "
        f"{iae[0]:.2f} / {iae[1]:.2f} against the paper's 0.53 / 0.52): the printed parameters do "
        "not reproduce Table 2. With β = 2 and a/b = 7/5 no controller that approaches S = 0 "
        "from above can get IAE below ≈0.66 / 0.59 (joint 1 / 2), under the paper's values, so "
        "the calibrated configuration (config/paper_calibrated.yaml, docs/paper.md) reads the "
        "printed β as a misprint and applies its reading to every controller alike (the paper "
        "compares them at the same parameters), then fits each controller's own gains to its "
        "own row of Table 2; its distances are printed above."
    )
