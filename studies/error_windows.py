"""When a surf sweep's error is made: each time window's share of the mean abs(Z - Z~).

    python studies/error_windows.py DIR [DIR ...] [--edges 0,1,3,5,10]

DIR is a sweep's output folder (``surfview sweep ... --out DIR``). The runs of each folder are
grouped by their point without ``controller.z_target`` (one group per controller setting). For
each group, window [t0, t1) after the release contributes (1/D) * integral of abs(Z - Z~) over
it, averaged over the group's targets, with D the run's duration; the shares add up to the
group's mean abs(Z - Z~), the sweep report's figure for runs that completed, to the 0.01-s
sampling's rounding (0.0001 m on the sigma = 10 row).

It separates the approach from the release, which the outer integral cannot shorten (it holds
J at 0 until the board is within ``controller.integral_band`` of the target), from the offset
the board settles at, which the integral removes. docs/integral.md quotes it for the sigma = 10
row with and without the integral.
"""

from __future__ import annotations

import argparse
import csv
from collections import defaultdict
from pathlib import Path

import numpy as np

from surfview.sweeps.report import load_runs


def window_shares(series: Path, edges: np.ndarray) -> np.ndarray:
    """Each window's (1/D) * sum of abs(Z - Z~) dt for one run's ``timeseries.csv``."""
    with open(series, newline="", encoding="utf-8") as fh:
        rows = [(float(r["t"]), float(r["abs_error"])) for r in csv.DictReader(fh)
                if r["abs_error"] and float(r["t"]) >= 0.0]
    t, error = np.array(rows).T
    dt = np.diff(t, append=t[-1] + (t[-1] - t[-2]))  # each sample stands for its interval
    duration = t[-1] + dt[-1]
    which = np.searchsorted(edges, t, side="right") - 1
    inside = (which >= 0) & (which < len(edges) - 1)
    return np.bincount(which[inside], weights=(error * dt)[inside],
                       minlength=len(edges) - 1) / duration


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("dirs", nargs="+", type=Path)
    parser.add_argument("--edges", default="0,1,3,5,10",
                        help="window edges, seconds after the release (the last one open)")
    args = parser.parse_args()
    edges = np.array([float(e) for e in args.edges.split(",")])
    edges[-1] = np.inf
    labels = [f"{a:g}-{b:g} s" for a, b in zip(edges[:-2], edges[1:-1], strict=True)]
    labels.append(f"{edges[-2]:g} s-end")
    print("each window's share of the mean abs(Z - Z~) [m], averaged over the targets")
    print(f"{'controller':40s} {'runs':>4s} " + " ".join(f"{lb:>9s}" for lb in labels)
          + f" {'total':>8s}")
    for folder in args.dirs:
        groups: dict[str, list[np.ndarray]] = defaultdict(list)
        for run in load_runs(folder)[1]:
            series = run["dir"] / "timeseries.csv"
            if not series.is_file() or not run["summary"]:
                continue
            name = ",".join(f"{k.split('.')[-1]}={v}" for k, v in run["point"].items()
                            if k != "controller.z_target") or "(fixed settings)"
            groups[name].append(window_shares(series, edges))
        for name, shares in groups.items():
            mean = np.mean(shares, axis=0)
            print(f"{folder.name + ': ' + name:40.40s} {len(shares):4d} "
                  + " ".join(f"{s:9.4f}" for s in mean) + f" {mean.sum():8.4f}")


if __name__ == "__main__":
    main()
