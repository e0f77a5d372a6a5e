"""Grid search behind config/paper_calibrated.yaml: how close can honest tuning get to Table 2?

Only controller gains are searched; the plant, disturbance, trajectory, metrics and the
surface exponent a/b stay as printed. Two independent fits, each against its own row of
Table 2, so neither controller is tuned against the other:

* Mobayen et al. (section 5.3 prints no K1, K2, p): fitted to the paper's Mobayen row.
* ANTSMC: β (surface gain, shared with the other controllers in the calibrated file is NOT
  assumed: only ANTSMC's own β), σ and d̂(0), fitted to the paper's ANTSMC row.

Distance = mean |ours / paper − 1| over the four entries (IAE and ISE of both joints).

Usage: python tools/calibrate_paper.py [--config config/paper.yaml]
"""

import argparse
import dataclasses
import itertools
import sys
from pathlib import Path

from exohil.config import ExohilConfig, load_config
from exohil.metrics import compute_metrics
from exohil.paper import TableRow, relative_distance, table2_rows
from exohil.sim import simulate


def _distance(cfg: ExohilConfig, name: str) -> tuple[float, TableRow]:
    metrics = compute_metrics(simulate(cfg, name), cfg.metrics)
    (row,) = table2_rows({name: metrics})
    distance = relative_distance(row)
    return (distance if distance is not None else float("inf")), row


def _with(cfg: ExohilConfig, name: str, **changes: object) -> ExohilConfig:
    params = dataclasses.replace(getattr(cfg.controllers, name), **changes)
    return dataclasses.replace(
        cfg, controllers=dataclasses.replace(cfg.controllers, **{name: params})
    )


def _report(title: str, results: list[tuple[float, str, TableRow]]) -> None:
    results.sort(key=lambda r: r[0])
    sys.stdout.write(f"\n{title}: best 5 of {len(results)}\n")
    for distance, label, row in results[:5]:
        ours = " ".join(f"{v:.4f}" for v in row.ours)
        sys.stdout.write(f"  {distance:7.1%}  {label:<44} IAE/ISE {ours}\n")


def main() -> int:
    """Run both grid searches and print the best candidates."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--config", type=Path, default=Path("config/paper.yaml"))
    cfg = load_config(parser.parse_args().config)

    mobayen = []
    for k1, k2, p in itertools.product((0.5, 1.0, 2.0, 4.0), (0.5, 1.0, 2.0, 4.0), (0.5, 0.7)):
        d, row = _distance(_with(cfg, "mobayen", k1_per_s2=(k1, k1), k2=(k2, k2), p=p), "mobayen")
        mobayen.append((d, f"K1={k1} K2={k2} p={p}", row))
    _report("Mobayen fitted to the paper's Mobayen row", mobayen)

    antsmc = []
    grid = itertools.product((0.5, 1.0, 1.5, 2.0), (0.1, 1.0, 10.0, 100.0), ("zero", "printed d"))
    for beta, sigma, start in grid:
        d_hat0 = (0.0, 0.0, 0.0) if start == "zero" else cfg.controllers.rntsmc.d
        candidate = _with(
            cfg, "antsmc", beta=(beta, beta), sigma=(sigma,) * 3, d_hat_initial=d_hat0
        )
        d, row = _distance(candidate, "antsmc")
        antsmc.append((d, f"beta={beta} sigma={sigma} d_hat(0)={start}", row))
    _report("ANTSMC fitted to the paper's ANTSMC row", antsmc)
    return 0


if __name__ == "__main__":
    sys.exit(main())
