"""When SPHERIC Test 2's surge reaches each height probe at each depth, against the experiment.

    python studies/spheric2_arrival.py RUN_DIR [RUN_DIR ...] [--depths 0.005,0.01,0.02,0.04]

For the height probes the surge passes before the box (H3 at x = 1.488 m, H2 at 0.992 m, d =
0.504 and 1.0 m from the door): when the front reaches each (the experiment's first 2 mm of
water there; a run's ``surge_run``, its 21st-leading particle) and, for each depth, the first
time the probe holds that much water, in the experiment's record and in each run's
``timeseries.csv`` (a run folder of ``surfview run spheric2`` or of a sweep); and P1's first
2 kPa. A run whose thin leading film
is late but whose body of water is not would show its delay at the smallest depths only; a run
whose whole surge is late, at every depth alike. docs/validation.md's "Where the arrival's
delay comes from" quotes it.
"""

from __future__ import annotations

import argparse
import json
import math
from pathlib import Path

import numpy as np

from surfview.record.outputs import read_timeseries
from surfview.validation import spheric2

PROBES = ("H3", "H2")
PROBE_X = {"H3": 1.488, "H2": 0.992}  # m
FILM = 0.002  # m: the experiment's first water at a probe (its front)


def first_holding(times: np.ndarray, heights: np.ndarray, depth: float) -> float:
    """The first time ``heights`` reaches ``depth``; NaN if it never does."""
    return spheric2.first_passage(times, np.nan_to_num(heights, nan=0.0), depth)


def run_label(folder: Path) -> str:
    summary = json.loads((folder / "summary.json").read_text())
    physics = summary["parameters"]["physics"]
    ratio = float(physics.get("smoothing_ratio", 1.0))
    n = spheric2.COLUMN_HEIGHT * ratio / float(physics["h"])
    return f"{n:.0f} particles, h/dx = {ratio:g}, {physics.get('scheme', 'monaghan')}"


def cell(value: float, reference: float) -> str:
    if not math.isfinite(value):
        return "-"
    delay = (value - reference) * 1e3 if math.isfinite(reference) else math.nan
    return f"{value:.3f} ({delay:+.0f} ms)" if math.isfinite(delay) else f"{value:.3f}"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("runs", nargs="+", type=Path, help="run folders (timeseries.csv)")
    parser.add_argument("--depths", default="0.005,0.01,0.02,0.04",
                        help="comma-separated water depths [m]")
    args = parser.parse_args()
    depths = [float(d) for d in args.depths.split(",")]
    exp = spheric2.experiment()
    ref_p1 = spheric2.first_passage(exp["t"], exp["P1"], spheric2.ARRIVAL_PA)
    columns = ([f"front at {p}" for p in PROBES]
               + [f"{p} >= {d * 100:g} cm" for p in PROBES for d in depths] + ["P1 2 kPa"])
    print("| run | " + " | ".join(columns) + " |")
    print("|---|" + "---|" * len(columns))
    reference = ([first_holding(exp["t"], exp[p], FILM) for p in PROBES]
                 + [first_holding(exp["t"], exp[p], d) for p in PROBES for d in depths]
                 + [ref_p1])
    print("| experiment | " + " | ".join(cell(v, math.nan) for v in reference) + " |")
    for folder in args.runs:
        t, series = read_timeseries(folder / "timeseries.csv")
        values = [spheric2.first_passage(t, series["surge_run"], spheric2.DOOR_X - PROBE_X[p])
                  for p in PROBES]
        values += [first_holding(t, series[p], d) for p in PROBES for d in depths]
        values.append(spheric2.first_passage(t, np.nan_to_num(series["P1"], nan=0.0),
                                              spheric2.ARRIVAL_PA))
        print(f"| {run_label(folder)} | "
              + " | ".join(cell(v, r) for v, r in zip(values, reference, strict=True)) + " |")


if __name__ == "__main__":
    main()
