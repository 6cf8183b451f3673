"""The report of a sweep, rebuilt from its finished runs (``surfview report DIR``).

``runs.csv``: one row per run (the varied keys, status, mean |Z - Z~|, wall time, steps,
particles, particle-steps/s). With ``controller.sigma`` and ``controller.z_target`` among the
varied keys: ``table1.md``, our table in the paper's shape (targets as rows, sigma as columns,
the mean row) beside the paper's, and ``fig5.png``, Z(t) for each sigma, one panel per target.
Always: ``error_vs_runtime.png`` and ``error_vs_runtime.csv``, every run's error against its
wall time.
"""

from __future__ import annotations

import csv
import json
import math
from pathlib import Path

import numpy as np

from .sweep import run_id

PAPER_TABLE1 = Path(__file__).resolve().parents[1] / "data" / "paper_table1.csv"
SIGMA, TARGET = "controller.sigma", "controller.z_target"


def load_runs(out: Path) -> tuple[dict, list[dict]]:
    out = Path(out)
    spec_path = out / "sweep.json"
    if not spec_path.is_file():
        raise FileNotFoundError(f"{out}: no sweep.json here (is it a sweep's output folder?)")
    spec = json.loads(spec_path.read_text())
    runs = []
    for point in spec["points"]:
        path = out / "runs" / run_id(point) / "summary.json"
        summary = json.loads(path.read_text()) if path.is_file() else None
        runs.append({"point": point, "summary": summary, "dir": path.parent})
    return spec, runs


def _error(summary: dict | None) -> float:
    """The run's error: mean |Z - Z~| for the surf scenes."""
    return _figure(summary, "mean_abs_error")


def _front_error(summary: dict | None) -> float:
    """The dam break's: the surge front's largest relative error against Martin & Moyce."""
    return _figure(summary, "front_max_relative_error_T_le_3")


def _figure(summary: dict | None, key: str) -> float:
    if not summary:
        return float("nan")
    value = (summary.get("scene_figures") or {}).get(key)
    return float(value) if isinstance(value, (int, float)) else float("nan")


def write_runs_csv(out: Path, spec: dict, runs: list[dict]) -> None:
    keys = []
    for r in runs:
        keys += [k for k in r["point"] if k not in keys]
    columns = [*keys, "status", "mean_abs_error", "front_error_vs_martin_moyce", "wall_time_s",
               "steps", "particles", "particle_steps_per_s"]
    with open(out / "runs.csv", "w", newline="") as fh:
        writer = csv.writer(fh)
        writer.writerow(columns)
        for r in runs:
            s = r["summary"] or {}
            particles = (s.get("particles_at_end") or {}).get("total", "")
            writer.writerow([*(r["point"].get(k, "") for k in keys),
                             s.get("status", "not run"), f"{_error(s):.6g}",
                             f"{_front_error(s):.6g}",
                             f"{s.get('wall_time_s', float('nan')):.4g}", s.get("steps", ""),
                             particles, f"{s.get('particle_steps_per_s', float('nan')):.4g}"])


def paper_table() -> tuple[list[float], dict[float, dict[float, float]]]:
    rows = [line for line in PAPER_TABLE1.read_text().splitlines() if not line.startswith("#")]
    header = rows[0].split(",")
    sigmas = [float(x) for x in header[1:]]
    table = {}
    for line in rows[1:]:
        cells = line.split(",")
        label = cells[0]
        key = float("nan") if label == "mean" else float(label)
        table[key if label != "mean" else "mean"] = dict(zip(sigmas, map(float, cells[1:])))
    return sigmas, table


def write_table1(out: Path, runs: list[dict]) -> None:
    cells = {}
    for r in runs:
        p = r["point"]
        if SIGMA in p and TARGET in p:
            cells[(float(p[TARGET]), float(p[SIGMA]))] = (_error(r["summary"]),
                                                          (r["summary"] or {}).get("status"))
    if not cells:
        return
    targets = sorted({t for t, _ in cells})
    sigmas = sorted({s for _, s in cells})
    _, paper = paper_table()

    def fmt(value, status=None):
        if value is None or not math.isfinite(value):
            return "—" if status is None else f"({status})"
        mark = "" if status in (None, "completed") else f" ({status})"
        return f"{value:.3g}{mark}"

    lines = ["# Mean |Z - Z~| [m] after release: ours, the paper's 10-s runs in brackets", "",
             "| Z~ \\ sigma | " + " | ".join(f"{s:g}" for s in sigmas) + " |",
             "|---" * (len(sigmas) + 1) + "|"]
    for t in targets:
        row = []
        for s in sigmas:
            value, status = cells.get((t, s), (float("nan"), None))
            theirs = paper.get(t, {}).get(s)
            row.append(fmt(value, status) + (f" [{theirs:.3g}]" if theirs is not None else ""))
        lines.append(f"| {t:g} | " + " | ".join(row) + " |")
    means = []
    for s in sigmas:
        column = [cells.get((t, s), (float("nan"), None))[0] for t in targets]
        means.append(float(np.mean(column)) if all(map(math.isfinite, column)) else float("nan"))
    every_completed = {s: all(cells.get((t, s), (None, None))[1] == "completed" for t in targets)
                       for s in sigmas}
    lines.append("| mean | " + " | ".join(
        fmt(m) + ("*" if math.isfinite(m) and not every_completed[s] else "")
        + (f" [{paper['mean'][s]:.3g}]" if s in paper.get("mean", {}) else "")
        for m, s in zip(means, sigmas)) + " |")
    completed = {s: all(cells.get((t, s), (None, None))[1] == "completed" for t in targets)
                 for s in sigmas}
    finite = [(m, s) for m, s in zip(means, sigmas) if math.isfinite(m)]
    held = [(m, s) for m, s in finite if completed[s]]
    lines.append("")
    lines.append("A cell marked with a status other than completed is the mean up to the step where "
                 "the run stopped; a mean row with such cells is marked *.")
    if held:
        best = min(held)
        lines.append(f"Best sigma among those whose runs all completed: {best[1]:g} (mean "
                     f"{best[0]:.3g} m); the paper's: 10 (mean 0.0417 m).")
    elif finite:
        lines.append("No sigma completed all its runs; the paper's best: 10 (mean 0.0417 m).")
    else:
        lines.append("No sigma has an error for every target yet (runs not finished).")
    (out / "table1.md").write_text("\n".join(lines) + "\n")


def write_figures(out: Path, runs: list[dict]) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    # error against run time: mean |Z - Z~| for the surf scenes, the surge front's error
    # against Martin & Moyce for the dam break
    surf = any(math.isfinite(_error(r["summary"])) for r in runs)
    measure, label = ((_error, "mean |Z - Z~| [m]") if surf else
                      (_front_error, "front's max relative error vs Martin & Moyce"))
    points = [(r["summary"].get("wall_time_s", float("nan")), measure(r["summary"]),
               r["summary"].get("status"), r["point"]) for r in runs if r["summary"]]
    with open(out / "error_vs_runtime.csv", "w", newline="") as fh:
        writer = csv.writer(fh)
        writer.writerow(["run", "wall_time_s", "error", "error_measure", "status"])
        for wall, err, status, point in points:
            writer.writerow([json.dumps(point), f"{wall:.4g}", f"{err:.6g}", label, status])
    fig, ax = plt.subplots(figsize=(5, 3.5), dpi=100)
    for wall, err, status, _ in points:
        ax.plot(wall / 60, err, "o" if status == "completed" else "x",
                color="C0" if status == "completed" else "C3")
    ax.set_xlabel("wall time [min]")
    for wall, err, _, point in points:
        if len(point) == 1:  # a one-key study (resolution): name each point
            ax.annotate(" ".join(f"{k.split('.')[-1]}={v}" for k, v in point.items()),
                        (wall / 60, err), fontsize=7, textcoords="offset points", xytext=(4, 4))
    ax.set_ylabel(label)
    ax.set_title("error against run time (x: not completed)")
    fig.tight_layout()
    fig.savefig(out / "error_vs_runtime.png")
    plt.close(fig)

    # Z(t) per target, one line per sigma (the paper's Fig. 5)
    table = [r for r in runs if r["summary"] and SIGMA in r["point"] and TARGET in r["point"]]
    if not table:
        return
    targets = sorted({float(r["point"][TARGET]) for r in table})
    fig, axes = plt.subplots(1, len(targets), figsize=(3.2 * len(targets), 3), dpi=90,
                             sharey=True, squeeze=False)
    for ax, target in zip(axes[0], targets):
        for r in sorted(table, key=lambda r: float(r["point"][SIGMA])):
            if float(r["point"][TARGET]) != target:
                continue
            path = r["dir"] / "timeseries.csv"
            if not path.is_file():
                continue
            with open(path) as fh:
                rows = list(csv.DictReader(fh))
            if not rows or "z" not in rows[0]:
                continue
            t = [float(x["t"]) for x in rows]
            z = [float(x["z"]) for x in rows]
            ax.plot(t, z, lw=1, label=f"σ = {float(r['point'][SIGMA]):g}")
        ax.axhline(target, color="k", ls="--", lw=0.8)
        ax.set_title(f"Z~ = {target:g} m")
        ax.set_xlabel("t [s]")
    axes[0][0].set_ylabel("Z [m]")
    axes[0][-1].legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(out / "fig5.png")
    plt.close(fig)


def build_report(out: Path) -> list[Path]:
    """Write every report file into ``out`` from the runs found there; returns their paths."""
    out = Path(out)
    spec, runs = load_runs(out)
    write_runs_csv(out, spec, runs)
    write_table1(out, runs)
    write_figures(out, runs)
    return [p for p in (out / n for n in ("runs.csv", "table1.md", "fig5.png",
                                          "error_vs_runtime.png", "error_vs_runtime.csv"))
            if p.exists()]
