"""The plant the controller steers, read off released runs: dV/dt = -k (theta^ - theta_trim).

    surfview sweep FILE --out DIR --no-record     (e.g. Table 1's sigma = 10 row)
    python studies/plant_gain.py DIR [--window 0.1]

For each run under ``DIR/runs`` (its ``timeseries.csv``, sampled every 0.01 s), after the
release: the board's velocity along the flow V and its observed pitch theta^, each averaged
over ``--window`` seconds, then dV/dt by central differences and the least-squares line
dV/dt = -k theta^ + k theta_trim. It prints k [1/s^2], theta_trim [rad] and the correlation of
the two. The stability bound of the controller's outer integral, k_I < 41 k / (12 mu)
(:mod:`surfview.control.ode_controller`), is printed for each k at mu = 5.

With 0.1-s means the sigma = 10 row gave k = 6.0-12.6 1/s^2 (correlation -0.55 to -0.84),
``PLANT_GAIN_RANGE`` in :mod:`surfview.simulation.stability`; longer means smooth the pitch's
swings and give smaller k (2.4-8.2 with 0.3 s).
"""

from __future__ import annotations

import argparse
import csv
from pathlib import Path

import numpy as np

from surfview.control.ode_controller import integral_gain_limit


def plant_fit(path: Path, window: float) -> tuple[float, float, float]:
    """(k, theta_trim, correlation) of one run's released samples."""
    with open(path, encoding="utf-8") as fh:
        rows = [r for r in csv.DictReader(fh) if float(r["t"]) >= 0.0]
    t = np.array([float(r["t"]) for r in rows])
    v = np.array([float(r["v"]) for r in rows])
    pitch = np.array([float(r["theta_observed"]) for r in rows])
    width = max(int(round(window / np.median(np.diff(t)))), 1)
    mean = np.ones(width) / width
    t, v, pitch = (np.convolve(x, mean, mode="valid") for x in (t, v, pitch))
    rate = np.gradient(v, t)
    slope, intercept = np.polyfit(pitch, rate, 1)
    k = -slope
    return k, intercept / k, float(np.corrcoef(pitch, rate)[0, 1])


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("folder", type=Path, help="a sweep's output folder")
    parser.add_argument("--window", type=float, default=0.1, help="averaging window [s]")
    parser.add_argument("--mu", type=float, default=5.0)
    args = parser.parse_args()
    print(f"{'run':40s} {'k [1/s^2]':>10s} {'theta_trim':>11s} {'corr':>6s} {'k_I limit':>10s}")
    for path in sorted(args.folder.glob("runs/*/timeseries.csv")):
        k, trim, corr = plant_fit(path, args.window)
        print(f"{path.parent.name:40s} {k:10.1f} {trim:+11.3f} {corr:+6.2f} "
              f"{integral_gain_limit(args.mu, k):10.2f}")


if __name__ == "__main__":
    main()
