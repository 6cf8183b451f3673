"""The dam break and SPHERIC Test 2 against the smoothing ratio h/dx: a table and a figure.

    surfview sweep sweeps/smoothing-dambreak.yaml --out sweeps-out/smoothing-dambreak --workers 1 \
        --no-record
    surfview sweep sweeps/smoothing-spheric2.yaml --out sweeps-out/smoothing-spheric2 --workers 1 \
        --no-record
    python studies/smoothing_ratio.py sweeps-out/smoothing-dambreak sweeps-out/smoothing-spheric2 \
        --out docs/smoothing-ratio.png

Any sweep folder of either scene may be named (the ringing trials of docs/smoothing-ratio.md
too). Each run is one row: its resolution (particles over the dam break's column width a, or over
SPHERIC Test 2's column height H: a / dx or H / dx), h/dx, h, the particles at the start, the
wall time and the particle-steps per second, then the scene's figures of merit: for the dam
break the front's largest error against Martin & Moyce up to T = 3 as it is, the release delay
that aligns it best and the error left after that delay; for SPHERIC Test 2 P1's arrival, 5-ms
peak and 0.5-2 s mean, H1-H4 where the run reached them, and the front X = d/H at T' = 0.85;
for `surf` (sweeps/smoothing-surf.yaml) each target's mean abs(Z - Z~), whether the board was
lost, and per ratio the row's mean and wall time. The figure: the dam break's front Z(T)
against Martin & Moyce, and P1(t) around the first impact against the experiment.
"""

from __future__ import annotations

import argparse
import math
from pathlib import Path

import matplotlib
import numpy as np

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

from surfview.record.outputs import read_timeseries  # noqa: E402
from surfview.sweeps.report import load_runs, lost_board  # noqa: E402
from surfview.validation import spheric2  # noqa: E402
from surfview.validation.figures import martin_moyce  # noqa: E402


def number(value, fmt: str) -> str:
    return fmt.format(value) if isinstance(value, (int, float)) and math.isfinite(value) else "-"


def figure(figures: dict, key: str) -> float:
    """A figure of summary.json, NaN where it is missing or null (a NaN written as JSON)."""
    value = figures.get(key)
    return float(value) if isinstance(value, (int, float)) else math.nan


def describe(run: dict) -> dict | None:
    """The row of one finished run, or None for a run without a summary."""
    s = run["summary"]
    if not s or not (run["dir"] / "timeseries.csv").is_file():
        return None
    physics = s["parameters"]["physics"]
    h, ratio = float(physics["h"]), float(physics.get("smoothing_ratio", 1.0))
    scene = s["scene"]
    if scene == "dambreak":
        block = s["parameters"]["fluid"][0]
        length = block["max"][0] - block["min"][0]  # a
    elif scene == "surf":
        length = 1.0  # (resolution: particles a metre)
    else:
        length = spheric2.COLUMN_HEIGHT
    t, series = read_timeseries(run["dir"] / "timeseries.csv")
    extra = {k: v for k, v in run["point"].items()
             if k not in ("physics.h", "physics.smoothing_ratio")}
    return dict(scene=scene, resolution=length * ratio / h, ratio=ratio, h=h,
                particles=s["particles"]["total"], fluid=s["particles"]["fluid"],
                wall_min=s["wall_time_s"] / 60.0, rate=s.get("particle_steps_per_s", math.nan),
                status=s["status"], sim_time=s["sim_time"], figures=s.get("scene_figures") or {},
                t=t, series=series, length=length, extra=extra, summary=s)


def label(row: dict) -> str:
    name = f"{row['resolution']:.0f} particles, h/dx = {row['ratio']:g}"
    if row["extra"]:
        name += ", " + ", ".join(f"{k.split('.')[-1]}={v}" for k, v in row["extra"].items())
    return name


def print_dambreak(rows: list[dict]) -> None:
    print("\ndam break (front_x / a against Martin & Moyce up to T = 3)")
    print("| particles over a | h/dx | option | h [m] | particles | wall time [min] "
          "| M particle-steps/s | largest error as it is | release delay T "
          "| largest error after it |")
    print("|---|---|---|---|---|---|---|---|---|---|")
    for r in rows:
        f = r["figures"]
        option = ", ".join(f"{k.split('.')[-1]}={v}" for k, v in r["extra"].items()) or "-"
        print(f"| {r['resolution']:.0f} | {r['ratio']:g} | {option} | {r['h']:.4g} "
              f"| {r['particles']:,} "
              f"| {r['wall_min']:.2f} | {number(r['rate'] / 1e6, '{:.2f}')} "
              f"| {number(figure(f, 'front_max_relative_error_T_le_3'), '{:.1%}')} "
              f"| {number(figure(f, 'front_release_delay_T'), '{:.2f}')} "
              f"| {number(figure(f, 'front_max_relative_error_after_delay'), '{:.1%}')} |")


def print_spheric2(rows: list[dict]) -> None:
    exp = spheric2.experiment()
    ref = spheric2.pressure_figures(exp["t"], exp["P1"])
    print("\nSPHERIC Test 2 (P1 and H1-H4 against Kleefsman et al. 2005; front X = d/H at "
          "T' = 0.85)")
    print("| run | simulated [s] | particles | wall time [min] | M particle-steps/s "
          "| P1 arrival [s] | P1 5-ms peak [kPa] | P1 mean 0.5-2 s [kPa] | H1 | H2 | H3 | H4 "
          "| front X |")
    print("|---|---|---|---|---|---|---|---|---|---|---|---|---|")
    print(f"| experiment | | | | | {ref['arrival_s']:.3f} | {ref['peak_5ms_pa'] / 1e3:.2f} "
          f"| {ref['mean_pa'] / 1e3:.2f} | | | | | "
          f"{(spheric2.DOOR_X - spheric2.H3_X) / spheric2.COLUMN_HEIGHT:.2f} |")
    for r in rows:
        f = r["figures"]
        # (over 0-6 s, or over the run when it is shorter: the run's "simulated" column)
        heights = " | ".join(number(figure(f, f"{n}_mean_abs_error_m"), "{:.3f}")
                             for n in spheric2.HEIGHTS)
        print(f"| {label(r)} | {r['sim_time']:.2f} | {r['particles']:,} | {r['wall_min']:.1f} "
              f"| {number(r['rate'] / 1e6, '{:.2f}')} "
              f"| {number(figure(f, 'P1_arrival_s'), '{:.3f}')} "
              f"({number(figure(f, 'P1_arrival_error_s') * 1e3, '{:+.0f}')} ms) "
              f"| {number(figure(f, 'P1_peak_5ms_pa') / 1e3, '{:.1f}')} "
              f"({number(figure(f, 'P1_peak_5ms_relative_error'), '{:+.0%}')}) "
              f"| {number(figure(f, 'P1_mean_pa') / 1e3, '{:.2f}')} "
              f"({number(figure(f, 'P1_mean_relative_error'), '{:+.0%}')}) "
              f"| {heights} | {number(figure(f, 'front_X_at_T085'), '{:.2f}')} |")


def print_surf(rows: list[dict]) -> None:
    print("\nsurf, sigma = 10 (mean abs(Z - Z~) after the release [m])")
    print("| h/dx | h [m] | dx [m] | target [m] | particles | wall time [min] "
          "| M particle-steps/s | mean abs(Z - Z~) | lost |")
    print("|---|---|---|---|---|---|---|---|---|")
    by_ratio: dict[float, list[dict]] = {}
    for r in rows:
        f = r["figures"]
        lost = lost_board(r["summary"])
        by_ratio.setdefault(r["ratio"], []).append(r)
        print(f"| {r['ratio']:g} | {r['h']:.4g} | {r['h'] / r['ratio']:.4g} "
              f"| {r['extra'].get('controller.z_target', '')} | {r['particles']:,} "
              f"| {r['wall_min']:.1f} | {number(r['rate'] / 1e6, '{:.2f}')} "
              f"| {number(figure(f, 'mean_abs_error'), '{:.4f}')} | {'yes' if lost else 'no'} |")
    for ratio, group in sorted(by_ratio.items()):
        errors = [figure(r["figures"], "mean_abs_error") for r in group]
        print(f"h/dx = {ratio:g}: mean over {len(group)} targets {np.mean(errors):.4f} m, "
              f"{sum(lost_board(r['summary']) for r in group)} lost, "
              f"{sum(r['wall_min'] for r in group):.1f} min of wall time in all")


def plot(dambreak: list[dict], spheric: list[dict], path: Path) -> None:
    fig, (left, right) = plt.subplots(1, 2, figsize=(13, 4.8))
    mm = martin_moyce()
    left.plot(mm[:, 0], mm[:, 1], "ko", label="Martin & Moyce (1952)")
    for r in dambreak:
        g = 9.81
        T = r["t"] * np.sqrt(2.0 * g / r["length"])
        left.plot(T, r["series"]["front_x"] / r["length"], label=label(r))
    left.set(xlabel="T = t sqrt(2g/a)", ylabel="Z = front / a", xlim=(0, 3.2), ylim=(1, 4.5),
             title="dam break: the surge front")
    left.legend(fontsize=7)
    exp = spheric2.experiment()
    window = (exp["t"] >= 0.3) & (exp["t"] <= 0.7)
    right.plot(exp["t"][window], exp["P1"][window] / 1e3, "k", lw=1.2, label="experiment")
    for r in spheric:
        t, p1 = r["t"], np.nan_to_num(r["series"]["P1"], nan=0.0)
        shown = (t >= 0.3) & (t <= 0.7)
        smooth = spheric2.running_mean(t, p1, spheric2.RUNNING_MEAN_S)
        right.plot(t[shown], smooth[shown] / 1e3, lw=0.9, label=label(r) + " (5-ms mean)")
    right.set(xlabel="t [s]", ylabel="P1 [kPa]", title="SPHERIC Test 2: P1 at the first impact")
    right.legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    print(f"\nwrote {path}")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("dirs", nargs="+", type=Path)
    parser.add_argument("--out", type=Path, default=None, help="the figure (PNG)")
    args = parser.parse_args()
    rows = [row for folder in args.dirs for run in load_runs(folder)[1]
            if (row := describe(run)) is not None]
    order = lambda r: (r["resolution"], bool(r["extra"]), r["ratio"], str(r["extra"]))  # noqa: E731
    dambreak = sorted((r for r in rows if r["scene"] == "dambreak"), key=order)
    spheric = sorted((r for r in rows if r["scene"] == "spheric2"), key=order)
    surf = sorted((r for r in rows if r["scene"] == "surf"),
                  key=lambda r: (r["ratio"], r["extra"].get("controller.z_target", 0.0)))
    if dambreak:
        print_dambreak(dambreak)
    if surf:
        print_surf(surf)
    if spheric:
        print_spheric2(spheric)
    if args.out is not None:
        plot(dambreak, spheric, args.out)


if __name__ == "__main__":
    main()
