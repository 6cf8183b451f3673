"""Where each run of a surf sweep settles, over its last seconds: the offset Z - Z~, the weight
shift's own error theta^ - theta, the controller's theta and how often T sits at 0 or 1.

    python studies/steady_offsets.py DIR [DIR ...] [--last 5]

DIR is a sweep's output folder (``surfview sweep ... --out DIR``). The paper's outer controller
(Eq. 22) settles where dtheta/dt = 0, a (Z - Z~) + c (theta - theta~) = 0, so at mu = 5 the
offset is theta - theta~; a weight shift that tracks theta exactly (theta^ = theta) leaves
theta at the sheet's trim and the offset at theta_trim - theta~. docs/surfing.md's PID section
quotes this table for sweeps-out/table1 (the sigma = 10 row) and sweeps-out/pid-quick.
"""

from __future__ import annotations

import argparse
import csv
from pathlib import Path

import numpy as np

from surfview.sweeps.report import load_runs


def _series(path: Path) -> dict[str, np.ndarray]:
    with open(path, newline="") as fh:
        rows = list(csv.DictReader(fh))
    return {k: np.array([float(r[k]) if r[k] else np.nan for r in rows]) for k in rows[0]}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("dirs", nargs="+", type=Path)
    parser.add_argument("--last", type=float, default=5.0, help="seconds at the end [s]")
    args = parser.parse_args()
    print(f"over the last {args.last:g} s of each run")
    print(f"{'run':44s} {'status':17s} {'Z - Z~':>8s} {'th^ - th':>9s} {'theta':>8s} "
          f"{'T at 0/1':>8s}")
    for folder in args.dirs:
        for run in load_runs(folder)[1]:
            summary, series_file = run["summary"] or {}, run["dir"] / "timeseries.csv"
            if not series_file.is_file():
                continue
            s = _series(series_file)
            late = s["t"] > s["t"][-1] - args.last
            target = run["point"].get("controller.z_target", np.nan)
            saturated = (s["T"][late] <= 1e-9) | (s["T"][late] >= 1 - 1e-9)
            print(f"{folder.name + '/' + run['dir'].name:44.44s} "
                  f"{summary.get('status', '?'):17s} "
                  f"{np.nanmean(s['z'][late]) - target:+8.4f} "
                  f"{np.nanmean(s['theta_observed'][late] - s['theta_target'][late]):+9.4f} "
                  f"{np.nanmean(s['theta_target'][late]):+8.4f} {saturated.mean():8.2f}")


if __name__ == "__main__":
    main()
