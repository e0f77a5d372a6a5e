"""Grid search behind config/paper_calibrated.yaml: a fair reading of Table 2.

The paper says its comparison uses "the same set of system parameters" for every controller
(section 5.3), and the printed surface gain β = 2 cannot produce Table 2 (it bounds IAE from
below at 0.66 / 0.59, docs/paper.md). So the calibration reads β as a misprint and searches it
as a **shared** parameter: every candidate β is applied to RNTSMC, ANTSMC and Mobayen alike
(a/b, α1, α2, δ, the plant, disturbance, trajectory and metrics stay as printed). At each β,
each controller's own unprinted or adaptive gains are fitted to its own row of Table 2, so
neither controller is tuned against the other:

* ANTSMC: σ (eq. 28) and d̂(0), fitted to the paper's ANTSMC row;
* Mobayen et al. (section 5.3 prints no K1, K2, p): fitted to the paper's Mobayen row;
* RNTSMC: nothing to fit (d0, d1, d2 printed).

β is then chosen by the mean of the two rows' distances. Distance = mean |ours / paper − 1|
over the four entries (IAE and ISE of both joints). The grids reach past the previous search's
corner (β = 0.5, σ = 100): β down to 0.1, σ up to 10⁴.

Usage: python tools/calibrate_paper.py [--config config/paper.yaml] [--quick] [--betas 0.1,0.5]
[--k1 ...] [--k2 ...] [--p ...] [--sigma ...]
"""

import argparse
import dataclasses
import itertools
import sys
from dataclasses import dataclass
from pathlib import Path

from exohil.config import ExohilConfig, load_config
from exohil.metrics import RunMetrics, compute_metrics
from exohil.paper import relative_distance, table2_rows
from exohil.sim import simulate

BETAS = (0.1, 0.2, 0.3, 0.4, 0.5, 0.75, 1.0, 1.5, 2.0)
SIGMAS = (1.0, 10.0, 100.0, 1000.0, 10000.0)
D_HAT_STARTS = ("zero", "printed d", "2x printed d")
K1S = (0.5, 1.0, 2.0, 4.0, 8.0)
K2S = (0.5, 1.0, 2.0, 4.0, 8.0, 16.0)
PS = (0.3, 0.5, 0.7)


@dataclass(frozen=True, slots=True)
class Fit:
    """The best own gains of one controller at one shared β."""

    distance: float
    label: str
    metrics: RunMetrics


def with_shared_beta(cfg: ExohilConfig, beta: float) -> ExohilConfig:
    """``cfg`` with β = (beta, beta) for every controller of the paper."""
    c = cfg.controllers
    pair = (beta, beta)
    return dataclasses.replace(
        cfg,
        controllers=dataclasses.replace(
            c,
            antsmc=dataclasses.replace(c.antsmc, beta=pair),
            rntsmc=dataclasses.replace(c.rntsmc, beta=pair),
            mobayen=dataclasses.replace(c.mobayen, beta=pair),
        ),
    )


def _with(cfg: ExohilConfig, name: str, **changes: object) -> ExohilConfig:
    params = dataclasses.replace(getattr(cfg.controllers, name), **changes)
    return dataclasses.replace(
        cfg, controllers=dataclasses.replace(cfg.controllers, **{name: params})
    )


def _score(cfg: ExohilConfig, name: str) -> tuple[float, RunMetrics]:
    metrics = compute_metrics(simulate(cfg, name), cfg.metrics)
    (row,) = table2_rows({name: metrics})
    distance = relative_distance(row)
    return (distance if distance is not None else float("inf")), metrics


def fit_antsmc(cfg: ExohilConfig, sigmas: tuple[float, ...]) -> Fit:
    """ANTSMC's σ and d̂(0) fitted to its row at ``cfg``'s β."""
    best: Fit | None = None
    printed = cfg.controllers.rntsmc.d
    starts = {"zero": (0.0, 0.0, 0.0), "printed d": printed}
    starts["2x printed d"] = (2 * printed[0], 2 * printed[1], 2 * printed[2])
    for sigma, start in itertools.product(sigmas, D_HAT_STARTS):
        candidate = _with(cfg, "antsmc", sigma=(sigma,) * 3, d_hat_initial=starts[start])
        d, m = _score(candidate, "antsmc")
        if best is None or d < best.distance:
            best = Fit(d, f"sigma={sigma:g} d_hat(0)={start}", m)
    assert best is not None
    return best


def fit_mobayen(
    cfg: ExohilConfig, k1s: tuple[float, ...], k2s: tuple[float, ...], ps: tuple[float, ...]
) -> Fit:
    """Mobayen's K1, K2, p fitted to its row at ``cfg``'s β."""
    best: Fit | None = None
    for k1, k2, p in itertools.product(k1s, k2s, ps):
        candidate = _with(cfg, "mobayen", k1_per_s2=(k1, k1), k2=(k2, k2), p=p)
        d, m = _score(candidate, "mobayen")
        if best is None or d < best.distance:
            best = Fit(d, f"K1={k1:g} K2={k2:g} p={p:g}", m)
    assert best is not None
    return best


def _entries(m: RunMetrics) -> str:
    j1, j2 = m.joints
    return f"{j1.iae:.4f} {j2.iae:.4f} {j1.ise:.4f} {j2.ise:.4f}"


def main() -> int:
    """Search the shared β; print per β the two fits, their mean and who wins Table 2."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--config", type=Path, default=Path("config/paper.yaml"))
    parser.add_argument("--quick", action="store_true", help="coarser own-gain grids")
    parser.add_argument(
        "--betas", default=",".join(f"{b:g}" for b in BETAS), help="shared β values to try"
    )
    for name, default in (("k1", K1S), ("k2", K2S), ("p", PS), ("sigma", SIGMAS)):
        parser.add_argument(
            f"--{name}", default=None, help=f"values to try (default {','.join(map(str, default))})"
        )
    args = parser.parse_args()
    betas = tuple(float(b) for b in args.betas.split(","))
    cfg = load_config(args.config)
    quick = args.quick
    sigmas: tuple[float, ...] = (10.0, 100.0, 1000.0) if quick else SIGMAS
    k1s: tuple[float, ...] = (1.0, 4.0) if quick else K1S
    k2s: tuple[float, ...] = (2.0, 4.0, 8.0) if quick else K2S
    ps: tuple[float, ...] = PS

    def values(text: str | None, default: tuple[float, ...]) -> tuple[float, ...]:
        return default if text is None else tuple(float(v) for v in text.split(","))

    sigmas, k1s, k2s = values(args.sigma, sigmas), values(args.k1, k1s), values(args.k2, k2s)
    ps = values(args.p, ps)
    out = sys.stdout.write
    out(
        f"{'beta':>5} {'ANTSMC fit':<30}{'dist':>7}  {'Mobayen fit':<24}{'dist':>7}"
        f"{'mean':>7}  ANTSMC better (IAE j1 j2, ISE j1 j2)\n"
    )
    best: tuple[float, float] | None = None
    for beta in betas:
        shared = with_shared_beta(cfg, beta)
        a = fit_antsmc(shared, sigmas)
        m = fit_mobayen(shared, k1s, k2s, ps)
        mean = 0.5 * (a.distance + m.distance)
        wins = [x.iae < y.iae for x, y in zip(a.metrics.joints, m.metrics.joints, strict=True)] + [
            x.ise < y.ise for x, y in zip(a.metrics.joints, m.metrics.joints, strict=True)
        ]
        out(
            f"{beta:>5g} {a.label:<30}{a.distance:>7.1%}  {m.label:<24}{m.distance:>7.1%}"
            f"{mean:>7.1%}  {' '.join('yes' if w else 'no' for w in wins)}\n"
        )
        out(f"      ANTSMC {_entries(a.metrics)}   Mobayen {_entries(m.metrics)}\n")
        if best is None or mean < best[0]:
            best = (mean, beta)
    assert best is not None
    out(f"\nbest shared beta: {best[1]:g} (mean distance {best[0]:.1%})\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
