"""Z(t) of Table 1's five targets with and without the controller's outer integral, one figure.

    surfview sweep sweeps/sigma10.yaml --no-record
    surfview sweep sweeps/integral.yaml --no-record
    python studies/integral_figure.py sweeps-out/sigma10 sweeps-out/integral --gain 1 \
        --out docs/integral-z.png

For each run of the two sweeps (the second's runs with ``controller.integral`` = ``--gain``):
the board's position Z along the flow against time from the release, the target Z~ dashed.
The paper's controller (sigma = 10, no integral) in grey, with the integral in colour.
"""

from __future__ import annotations

import argparse
import csv
import json
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402


def runs_of(folder: Path, gain: float | None) -> dict[float, tuple[list[float], list[float]]]:
    """Z~ -> (t, Z) of each run of a sweep's folder (those with ``controller.integral`` = gain
    when ``gain`` is given)."""
    out = {}
    for summary_path in sorted(folder.glob("runs/*/summary.json")):
        controller = json.loads(summary_path.read_text())["parameters"]["controller"]
        if gain is not None and abs(controller.get("integral", 0.0) - gain) > 1e-12:
            continue
        with open(summary_path.parent / "timeseries.csv", encoding="utf-8") as fh:
            rows = [r for r in csv.DictReader(fh) if float(r["t"]) >= 0.0]
        out[float(controller["z_target"])] = ([float(r["t"]) for r in rows],
                                              [float(r["z"]) for r in rows])
    return out


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("baseline", type=Path, help="the sweep without the integral")
    parser.add_argument("integral", type=Path, help="the sweep with it")
    parser.add_argument("--gain", type=float, required=True, help="k_I of the runs shown")
    parser.add_argument("--out", type=Path, default=Path("docs/integral-z.png"))
    args = parser.parse_args()
    base, with_integral = runs_of(args.baseline, None), runs_of(args.integral, args.gain)
    fig, ax = plt.subplots(figsize=(9, 5.5))
    colours = plt.cm.viridis([0.05, 0.3, 0.5, 0.7, 0.9])
    for colour, target in zip(colours, sorted(with_integral), strict=False):
        if target in base:
            ax.plot(*base[target], color="0.6", lw=1.0)
        ax.plot(*with_integral[target], color=colour, lw=1.4, label=f"Z~ = {target:g} m")
        ax.axhline(target, color=colour, ls="--", lw=0.8)
    ax.plot([], [], color="0.6", lw=1.0, label="paper's Eq. 22 (sigma = 10)")
    ax.set_xlabel("time since release [s]")
    ax.set_ylabel("Z, the board's position along the flow [m]")
    ax.set_title(f"surf, sigma = 10: Eq. 22 with the outer integral k_I = {args.gain:g} 1/s "
                 "(colour) and without (grey)")
    ax.legend(loc="upper right", fontsize=8, ncol=2)
    ax.grid(alpha=0.3)
    fig.tight_layout()
    fig.savefig(args.out, dpi=110)
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
