"""Reproduction of the paper's section 5: Table 2 side by side, and the claims checked.

Pure: takes the run metrics and returns rows and verdicts; :mod:`exohil.report` renders them.
"""

from collections.abc import Mapping
from dataclasses import dataclass
from typing import Final

from exohil.metrics import RunMetrics

#: The controllers of the paper's section 5, in the order its report and figures show them.
PAPER_CONTROLLERS: Final = ("rntsmc", "antsmc", "mobayen")
#: Table 2 of the paper: (IAE joint 1, IAE joint 2, ISE joint 1, ISE joint 2).
PAPER_TABLE2: Final[dict[str, tuple[float, float, float, float]]] = {
    "antsmc": (0.5324, 0.5186, 0.2159, 0.2846),
    "mobayen": (0.6017, 0.5725, 0.2932, 0.3057),
}
#: The paper's claimed convergence time (section 5.1), s.
PAPER_CONVERGENCE_S: Final = 1.3
#: A claimed convergence time counts as reproduced within this factor of 1.3 s.
CONVERGENCE_TOLERANCE: Final = 1.5
#: "Chatter removed" counts as reproduced when ANTSMC's chatter index is below this fraction
#: of RNTSMC's.
CHATTER_RATIO_MAX: Final = 0.1


@dataclass(frozen=True, slots=True)
class TableRow:
    """One controller's Table 2 entries: ours, the paper's (if printed) and ours / paper's."""

    controller: str
    ours: tuple[float, float, float, float]
    paper: tuple[float, float, float, float] | None

    @property
    def ratio(self) -> tuple[float, float, float, float] | None:
        """Ours divided by the paper's, element-wise."""
        if self.paper is None:
            return None
        o, p = self.ours, self.paper
        return (o[0] / p[0], o[1] / p[1], o[2] / p[2], o[3] / p[3])


@dataclass(frozen=True, slots=True)
class Verdict:
    """One of the paper's claims, whether this run reproduces it, and the evidence."""

    claim: str
    reproduced: bool
    evidence: str


def table2_rows(runs: Mapping[str, RunMetrics]) -> list[TableRow]:
    """Table 2 rows for every run (the paper printed only ANTSMC and Mobayen)."""
    rows = []
    for name, m in runs.items():
        j1, j2 = m.joints
        rows.append(TableRow(name, (j1.iae, j2.iae, j1.ise, j2.ise), PAPER_TABLE2.get(name)))
    return rows


def _fmt_time(t: float | None) -> str:
    return "never" if t is None else f"{t:.2f} s"


def verdicts(runs: Mapping[str, RunMetrics], threshold_rad: float) -> list[Verdict]:
    """Check the paper's three claims against ``runs`` (needs antsmc, rntsmc and mobayen)."""
    antsmc, rntsmc, mobayen = runs["antsmc"], runs["rntsmc"], runs["mobayen"]
    out = []
    limit = PAPER_CONVERGENCE_S * CONVERGENCE_TOLERANCE
    for name, m in (("RNTSMC", rntsmc), ("ANTSMC", antsmc)):
        times = [j.t_converge_s for j in m.joints]
        ok = all(t is not None and t <= limit for t in times)
        out.append(
            Verdict(
                f"{name} converges in finite time, in about {PAPER_CONVERGENCE_S} s",
                ok,
                f"|e| < {threshold_rad} rad from {_fmt_time(times[0])} (joint 1) and "
                f"{_fmt_time(times[1])} (joint 2); counted as reproduced up to {limit:.2f} s",
            )
        )
    ratios = [
        a.chatter_nm_per_s / max(r.chatter_nm_per_s, 1e-12)
        for a, r in zip(antsmc.joints, rntsmc.joints, strict=True)
    ]
    out.append(
        Verdict(
            "the boundary layer removes RNTSMC's chattering",
            all(x < CHATTER_RATIO_MAX for x in ratios),
            "torque total variation ANTSMC / RNTSMC = "
            + ", ".join(f"{x:.3g}" for x in ratios)
            + f" (joint 1, joint 2); reproduced when below {CHATTER_RATIO_MAX}",
        )
    )
    better = [
        (a.iae < b.iae, a.ise < b.ise) for a, b in zip(antsmc.joints, mobayen.joints, strict=True)
    ]
    out.append(
        Verdict(
            "ANTSMC has lower IAE and ISE than Mobayen et al. on both joints",
            all(x and y for x, y in better),
            "; ".join(
                f"joint {i + 1}: IAE {a.iae:.4f} vs {b.iae:.4f}, ISE {a.ise:.4f} vs {b.ise:.4f}"
                for i, (a, b) in enumerate(zip(antsmc.joints, mobayen.joints, strict=True))
            ),
        )
    )
    return out


def relative_distance(row: TableRow) -> float | None:
    """Mean |ours / paper − 1| over the four Table 2 entries (None if the paper has none)."""
    ratio = row.ratio
    if ratio is None:
        return None
    return sum(abs(r - 1.0) for r in ratio) / len(ratio)
