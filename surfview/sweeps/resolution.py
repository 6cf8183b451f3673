"""Error against run time over resolutions: the report of a sweep that varies ``physics.h``.

For each h, over the runs of the sweep's other settings (on ``surf``: the five targets):

- the controller's error, mean |Z - Z~| over the run (summary.json's ``mean_abs_error``) and
  over its settled part, SETTLED_FROM s to the end (from timeseries.csv);
- the discretisation error, mean over t of |Z_h(t) - Z_ref(t)|, with Z_ref the run at the
  finest h of the same other settings, Z_h interpolated linearly onto the reference's samples
  up to where the shorter of the two stopped; and the observed order of convergence between
  neighbouring h, p = log(e_1 / e_2) / log(h_1 / h_2) (Roache, "Verification and Validation in
  Computational Science and Engineering", 1998, eq. 5.4.1, with the finest run standing for
  the exact solution);
- wall time per simulated second (the median of the runs: one run slowed by another process
  on the machine does not move it), particles at the start and the time step.

``resolution.csv`` holds the table and ``resolution.png`` draws both errors against wall time
per simulated second, log-log, each point labelled with its h.
"""

from __future__ import annotations

import csv
import math
from pathlib import Path

import numpy as np

from ..files import written_whole

RESOLUTION = "physics.h"
SETTLED_FROM = 3.0  # s after the release: the settled part of a 10-s surf run
# a run that ended on its own: completed, or lost with its reason (not cut short from outside)
ENDED = ("completed", "diverged", "left_domain", "body_left_domain")
COLUMNS = ("h", "runs", "lost", "error", "error_settled", "discretisation_error", "order",
           "wall_per_sim_s", "particles", "dt")


def _series(run: dict) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """t, Z and |Z - Z~| of a run's samples after the release (empty where it has none)."""
    path = run["dir"] / "timeseries.csv"
    if not path.is_file():
        return np.zeros(0), np.zeros(0), np.zeros(0)
    t, z, err = [], [], []
    with open(path, newline="") as fh:
        for row in csv.DictReader(fh):
            if row.get("z") in (None, "") or float(row["t"]) < 0.0:
                continue
            t.append(float(row["t"]))
            z.append(float(row["z"]))
            err.append(float(row["abs_error"]) if row.get("abs_error") not in (None, "")
                       else math.nan)
    return np.asarray(t), np.asarray(z), np.asarray(err)


def _others(point: dict) -> tuple:
    return tuple(sorted((k, v) for k, v in point.items() if k != RESOLUTION))


def discretisation_error(run: dict, reference: dict) -> float:
    """Mean |Z_h(t) - Z_ref(t)| over the reference's samples where both ran (NaN if none)."""
    t, z, _ = _series(run)
    t_ref, z_ref, _ = _series(reference)
    if len(t) < 2 or len(t_ref) < 1:
        return math.nan
    inside = t_ref <= t[-1]
    if not inside.any():
        return math.nan
    return float(np.mean(np.abs(np.interp(t_ref[inside], t, z) - z_ref[inside])))


def _mean(values) -> float:
    finite = [v for v in values if v is not None and math.isfinite(v)]
    return float(np.mean(finite)) if finite else math.nan


def resolution_table(runs: list[dict]) -> list[dict]:
    """One row per h (coarsest first), as :data:`COLUMNS` names them; [] unless the runs vary
    ``physics.h`` over at least two values."""
    ran = [r for r in runs if r["summary"] is not None and RESOLUTION in r["point"]
           and r["summary"].get("status") in ENDED]
    hs = sorted({float(r["point"][RESOLUTION]) for r in ran}, reverse=True)
    if len(hs) < 2:
        return []
    finest = hs[-1]
    reference = {_others(r["point"]): r for r in ran
                 if float(r["point"][RESOLUTION]) == finest}
    rows = []
    for h in hs:
        at_h = [r for r in ran if float(r["point"][RESOLUTION]) == h]
        settled, disc, wall = [], [], []
        for r in at_h:
            s = r["summary"]
            t, _, err = _series(r)
            after = t >= SETTLED_FROM
            settled.append(float(np.nanmean(err[after])) if after.any() else math.nan)
            ref = reference.get(_others(r["point"]))
            if ref is not None and h != finest:
                disc.append(discretisation_error(r, ref))
            if s.get("sim_time") and s.get("wall_time_s"):
                start = -float(s.get("relaxation", {}).get("duration", 0.0) or 0.0)
                wall.append(float(s["wall_time_s"]) / (float(s["sim_time"]) - start))
        rows.append({
            "h": h, "runs": len(at_h),
            "lost": sum(r["summary"].get("status") != "completed" for r in at_h),
            "error": _mean(r["summary"].get("scene_figures", {}).get("mean_abs_error")
                           for r in at_h),
            "error_settled": _mean(settled),
            "discretisation_error": _mean(disc) if h != finest else math.nan,
            "order": math.nan,
            "wall_per_sim_s": float(np.median(wall)) if wall else math.nan,
            "particles": _mean((r["summary"].get("particles") or {}).get("total")
                               for r in at_h),
            "dt": _mean((r["summary"].get("time_step") or {}).get("dt") for r in at_h),
        })
    for coarse, fine in zip(rows, rows[1:], strict=False):
        e1, e2 = coarse["discretisation_error"], fine["discretisation_error"]
        if e1 > 0 and e2 > 0:
            coarse["order"] = math.log(e1 / e2) / math.log(coarse["h"] / fine["h"])
    return rows


def _positive(value) -> bool:
    return value is not None and math.isfinite(value) and value > 0


def write_resolution(out: Path, runs: list[dict]) -> list[Path]:
    """``resolution.csv`` and ``resolution.png`` for a sweep over ``physics.h``; [] otherwise."""
    rows = resolution_table(runs)
    if not rows:
        return []
    with written_whole(out / "resolution.csv") as tmp, open(tmp, "w", newline="") as fh:
        writer = csv.DictWriter(fh, fieldnames=COLUMNS)
        writer.writeheader()
        for row in rows:
            writer.writerow({k: (f"{v:.6g}" if isinstance(v, float) else v)
                             for k, v in row.items()})
    return [out / "resolution.csv", *draw_resolution(rows, out / "resolution.png")]


def draw_resolution(rows: list[dict], path: Path, extra=()) -> list[Path]:
    """Both errors of :func:`resolution_table`'s rows against their wall time per simulated
    second, log-log, into ``path``; [path], or [] when no row has a point a log axis holds.
    ``extra``: (label, wall time per simulated second, error) points drawn as stars."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(6.4, 4.4))
    drawn = 0
    for key, label, style in (("error", "controller: mean |Z - Z~|", "o-"),
                              ("error_settled", f"controller, t >= {SETTLED_FROM:g} s", "s--"),
                              ("discretisation_error",
                               "discretisation: mean |Z_h - Z_finest|", "^-")):
        # a log axis takes positive values only (the finest run has no discretisation error)
        points = [(r["wall_per_sim_s"], r[key], r) for r in rows
                  if _positive(r["wall_per_sim_s"]) and _positive(r[key])]
        if not points:
            continue
        drawn += 1
        ax.plot([x for x, _, _ in points], [y for _, y, _ in points], style, label=label)
        for x, y, r in points:
            ax.annotate(f"h={r['h']:g}" + (f" ({r['lost']} lost)" if r["lost"] else ""),
                        (x, y), textcoords="offset points", xytext=(4, 4), fontsize=7)
    for label, x, y in extra:
        if _positive(x) and _positive(y):
            drawn += 1
            ax.plot([x], [y], "*", markersize=12, label=label)
    if not drawn:
        plt.close(fig)
        return []
    ax.set_xscale("log")
    ax.set_yscale("log")
    ax.set_xlabel("wall time per simulated second [s]")
    ax.set_ylabel("error [m]")
    ax.set_title(f"Error against run time (reference: h = {rows[-1]['h']:g})")
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize=8)
    fig.tight_layout()
    with written_whole(path) as tmp:
        fig.savefig(tmp, format="png", dpi=110)
    plt.close(fig)
    return [path]
