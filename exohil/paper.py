"""Reproduction of the paper's section 5: Table 2 side by side, and the claims checked.

Pure: takes the run metrics and returns rows and verdicts; :mod:`exohil.report` renders them.
"""

from collections.abc import Mapping
from dataclasses import dataclass
from typing import Final

import numpy as np

from exohil.controllers.params import ControllersParams
from exohil.errors import ConfigError
from exohil.metrics import RunMetrics
from exohil.sim import FloatArray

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
    """One of the paper's claims, whether this run reproduces it, and the evidence.

    ``tested`` is False when the run cannot test the claim (``reproduced`` is then False).
    """

    claim: str
    reproduced: bool
    evidence: str
    tested: bool = True


@dataclass(frozen=True, slots=True)
class LayerUse:
    """How ANTSMC's run used its boundary layer (eq. 30: ‖S‖ < δ).

    Attributes:
        min_surface_norm: The smallest ‖S‖ of the run, rad.
        fraction_inside: Fraction of the ticks with ‖S‖ < δ.
        delta: δ, rad.
    """

    min_surface_norm: float
    fraction_inside: float
    delta: float


def table2_rows(runs: Mapping[str, RunMetrics]) -> list[TableRow]:
    """Table 2 rows for every run (the paper printed only ANTSMC and Mobayen)."""
    rows = []
    for name, m in runs.items():
        j1, j2 = m.joints
        rows.append(TableRow(name, (j1.iae, j2.iae, j1.ise, j2.ise), PAPER_TABLE2.get(name)))
    return rows


def _fmt_time(t: float | None) -> str:
    return "never" if t is None else f"{t:.2f} s"


def verdicts(
    runs: Mapping[str, RunMetrics], threshold_rad: float, layer: LayerUse | None = None
) -> list[Verdict]:
    """Check the paper's three claims against ``runs`` (needs antsmc, rntsmc and mobayen).

    With ``layer`` (ANTSMC's ‖S‖ over the run), the chatter claim counts as tested only if
    the run entered the boundary layer: outside it eq. 30 switches like eq. 24, and a smooth
    torque then says nothing about the layer."""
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
    evidence = (
        "torque total variation ANTSMC / RNTSMC = "
        + ", ".join(f"{x:.3g}" for x in ratios)
        + f" (joint 1, joint 2); reproduced when below {CHATTER_RATIO_MAX}"
    )
    claim = "the boundary layer removes RNTSMC's chattering"
    if layer is not None and layer.fraction_inside == 0.0:
        out.append(
            Verdict(
                claim,
                False,
                f"{evidence}; but ‖S‖ ≥ {layer.min_surface_norm:.3g} rad throughout, above "
                f"δ = {layer.delta:g}: the layer is never entered, the torque is smooth "
                "because the switching gain d̂ stays small",
                tested=False,
            )
        )
    else:
        inside = "" if layer is None else f"; ‖S‖ < δ on {layer.fraction_inside:.0%} of ticks"
        out.append(Verdict(claim, all(x < CHATTER_RATIO_MAX for x in ratios), evidence + inside))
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


def _pair(values: tuple[float, ...]) -> str:
    if all(v == values[0] for v in values):
        return f"{values[0]:g}"
    return "(" + ", ".join(f"{v:g}" for v in values) + ")"


def shared_parameters(c: ControllersParams) -> str:
    """The parameters the paper's controllers share (section 5.3: "the same set of system
    parameters"), as one line: a/b and β of all three, α1 and α2 of RNTSMC and ANTSMC.

    Raises:
        ConfigError: a shared parameter differs between controllers (naming both keys), so a
            comparison would measure the parameters rather than the controllers.
    """
    shared: list[tuple[str, tuple[str, ...]]] = [
        ("a", ("antsmc", "rntsmc", "mobayen")),
        ("b", ("antsmc", "rntsmc", "mobayen")),
        ("beta", ("antsmc", "rntsmc", "mobayen")),
        ("alpha1", ("antsmc", "rntsmc")),
        ("alpha2", ("antsmc", "rntsmc")),
    ]
    for key, names in shared:
        first = getattr(getattr(c, names[0]), key)
        for other in names[1:]:
            value = getattr(getattr(c, other), key)
            if value != first:
                raise ConfigError(
                    f"controllers.{other}.{key}",
                    f"{value!r} differs from controllers.{names[0]}.{key} = {first!r}: the "
                    "paper compares its controllers at the same shared parameters",
                )
    a = c.antsmc
    return (
        f"a/b = {a.a}/{a.b}, β = {_pair(a.beta)}, α1 = {a.alpha1:g}, α2 = {a.alpha2:g} "
        "(all three controllers)"
    )


def own_parameters(name: str, c: ControllersParams) -> str:
    """What only ``name`` has, the parameters that differ between the controllers (for the
    figures' legends and the report)."""
    if name == "antsmc":
        d0 = ", ".join(f"{v:g}" for v in c.antsmc.d_hat_initial)
        return f"σ = {_pair(c.antsmc.sigma)}, d̂(0) = ({d0}), δ = {c.antsmc.delta:g}"
    if name == "rntsmc":
        return "d = (" + ", ".join(f"{v:g}" for v in c.rntsmc.d) + ")"
    if name == "mobayen":
        m = c.mobayen
        return f"K1 = {_pair(m.k1_per_s2)}, K2 = {_pair(m.k2)}, p = {m.p:g}"
    return ""


@dataclass(frozen=True, slots=True)
class BusChatter:
    """The torque's total variation of one run, N·m/s per joint, and its IAE (rad·s).

    Attributes:
        label: What ran (offline, or which emulated bus and velocity).
        chatter_nm_per_s: Per joint.
        iae: Per joint.
    """

    label: str
    chatter_nm_per_s: tuple[float, float]
    iae: tuple[float, float]


def bus_chatter(label: str, m: RunMetrics) -> BusChatter:
    """One :class:`BusChatter` row from a run's metrics."""
    j1, j2 = m.joints
    return BusChatter(label, (j1.chatter_nm_per_s, j2.chatter_nm_per_s), (j1.iae, j2.iae))


def layer_use(surface: FloatArray, delta: float) -> LayerUse:
    """:class:`LayerUse` of a run from its sliding surface S per tick ((n, 2), rad)."""
    norms = np.hypot(surface[:, 0], surface[:, 1])
    return LayerUse(float(norms.min()), float(np.mean(norms < delta)), delta)
