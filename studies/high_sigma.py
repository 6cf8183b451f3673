"""Table 1's high-sigma side, variant by variant: error, overshoot and Z(t) against sigma.

    surfview sweep sweeps/high-sigma.yaml --out sweeps-out/high-sigma --workers 2 --no-record
    surfview sweep sweeps/high-sigma-sheet.yaml --out sweeps-out/high-sigma-sheet --workers 2 \
        --no-record
    python studies/high_sigma.py sweeps-out/high-sigma sweeps-out/high-sigma-sheet \
        --out docs/high-sigma.png

The runs are grouped into variants by their sweep point without ``controller.sigma`` and
``controller.z_target``. For each variant and sigma it prints the mean abs(Z - Z~) over the
targets; the worst overshoot (the sweep report's: how far the board ran past the target, away
from its start; the largest distance for a run released at its target); the pitch's largest
swing after the first second (max - min of theta^: a weight shift gone bang-bang rocks the
board); the runs lost, as the sweep report counts them; and the paper's Table 1 over the same
targets. The figure has one row per variant and one column per target, Z(t) for each sigma.
"""

from __future__ import annotations

import argparse
import csv
import math
from collections import defaultdict
from pathlib import Path

import matplotlib
import numpy as np

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

from surfview.sweeps.report import load_runs, lost_board, paper_table  # noqa: E402

SHOWN = ("controller.sigma", "controller.z_target")


def variant_name(point: dict) -> str:
    """A variant's label: its point's keys other than sigma and the target."""
    rest = {k: v for k, v in point.items() if k not in SHOWN}
    return ", ".join(f"{k}={v}" for k, v in rest.items()) or "the scene's settings"


def series(path: Path) -> dict[str, np.ndarray]:
    with open(path, newline="", encoding="utf-8") as fh:
        rows = [r for r in csv.DictReader(fh) if float(r["t"]) >= 0.0]
    return {k: np.array([float(r[k]) if r[k] else np.nan for r in rows])
            for k in ("t", "z", "abs_error", "theta_observed")}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("dirs", nargs="+", type=Path)
    parser.add_argument("--out", type=Path, default=Path("docs/high-sigma.png"))
    args = parser.parse_args()
    runs: dict[str, dict[float, dict[float, dict]]] = defaultdict(lambda: defaultdict(dict))
    for folder in args.dirs:
        for run in load_runs(folder)[1]:
            summary, path = run["summary"], run["dir"] / "timeseries.csv"
            if not summary or not path.is_file():
                continue
            point = run["point"]
            s = series(path)
            figures = summary.get("scene_figures") or {}
            s["error"] = figures.get("mean_abs_error", math.nan)
            s["overshoot"] = figures.get("overshoot", math.nan)
            s["lost"] = lost_board(summary)
            runs[variant_name(point)][float(point["controller.sigma"])][
                float(point["controller.z_target"])] = s
    table = paper_table()[1]  # table[target][sigma]
    print("mean abs(Z - Z~) [m] over the targets, worst overshoot [m], largest pitch swing "
          "after 1 s [rad], runs lost; the paper's 10-s Table 1 over the same targets")
    print(f"{'variant':58s} {'sigma':>5s} {'error':>7s} {'paper':>7s} {'oversh.':>7s} "
          f"{'swing':>6s} {'lost':>5s}")
    for name, by_sigma in runs.items():
        for sigma, by_target in sorted(by_sigma.items()):
            errors = [s["error"] for s in by_target.values()]
            overshoots = [s["overshoot"] for s in by_target.values()]
            swings = [np.nanmax(th := s["theta_observed"][s["t"] >= 1.0]) - np.nanmin(th)
                      for s in by_target.values()]
            lost = sum(s["lost"] for s in by_target.values())
            paper = np.mean([table.get(tg, {}).get(sigma, math.nan) for tg in by_target])
            print(f"{name:58.58s} {sigma:5g} {np.mean(errors):7.4f} {paper:7.4f} "
                  f"{max(overshoots):7.4f} {max(swings):6.3f} {lost:2d}/{len(by_target)}")
    targets = sorted({tg for v in runs.values() for b in v.values() for tg in b})
    fig, axes = plt.subplots(len(runs), len(targets), figsize=(3.6 * len(targets),
                             2.4 * len(runs)), sharex=True, sharey="col", squeeze=False)
    sigmas = sorted({sg for v in runs.values() for sg in v})
    colours = dict(zip(sigmas, plt.cm.plasma(np.linspace(0.0, 0.85, len(sigmas))),
                       strict=True))
    for row, (name, by_sigma) in zip(axes, runs.items(), strict=True):
        for ax, target in zip(row, targets, strict=True):
            for sigma, by_target in sorted(by_sigma.items()):
                if target in by_target:
                    s = by_target[target]
                    ax.plot(s["t"], s["z"], color=colours[sigma], lw=1.1,
                            label=f"sigma = {sigma:g}")
            ax.axhline(target, color="k", ls="--", lw=0.7)
            ax.grid(alpha=0.3)
            ax.set_title(f"{name}\nZ~ = {target:g} m", fontsize=7)
        row[0].set_ylabel("Z [m]")
    for ax in axes[-1]:
        ax.set_xlabel("time since release [s]")
    axes[0][0].legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(args.out, dpi=100)
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
