"""The report of a sweep, rebuilt from its finished runs (``surfview report DIR``).

``runs.csv``: one row per run (the varied keys, status, mean |Z - Z~|, wall time, steps,
particles, particle-steps/s). With ``controller.sigma`` and ``controller.z_target`` among the
varied keys: ``table1.md``, our table in the paper's shape (targets as rows, sigma as columns,
the mean row) beside the paper's, and ``fig5.png``, Z(t) for each sigma, one panel per target.
With ``controller.z_target`` varied: ``comparison.md``, each controller setting (the run's point
without the target) over the targets, mean |Z - Z~|, overshoot, settling time and runs lost,
beside the paper's best sigma and, given a baseline sweep (``baseline:`` in the sweep file or
``surfview report DIR --baseline DIR2``), the best setting of that sweep. Always:
``error_vs_runtime.png`` and ``error_vs_runtime.csv``, every run's error against its wall time.
With ``physics.sound_speed`` and ``time.dt`` varied: ``stability_map.png`` and ``.csv``, each run
stable or diverged (and when) against the predicted Courant limit. Runs of the SPHERIC Test 2
scene: ``spheric2.md`` and the probe plots (:mod:`surfview.sweeps.spheric2_report`). And
``index.html``, all of it on one page that a browser opens offline
(:mod:`surfview.sweeps.report_html`, styled by ``static/report.css``).
"""

from __future__ import annotations

import csv
import json
import math
from pathlib import Path

import numpy as np

from ..files import write_text_atomic, written_whole
from ..record.outputs import KILLED, effective_status, read_summary
from ..scene.loader import as_override, as_overrides
from ..simulation.watchdog import COMPLETED
from ..validation.figures import SETTLING_BAND, step_response
from .report_html import write_index
from .resolution import write_resolution
from .spheric2_report import is_spheric2, write_spheric2
from .sweep import run_id

PAPER_TABLE1 = Path(__file__).resolve().parents[1] / "data" / "paper_table1.csv"
SIGMA, TARGET = "controller.sigma", "controller.z_target"
SOUND_SPEED, TIME_STEP = "physics.sound_speed", "time.dt"
OFF_THE_WAVE = "off the wave"  # completed, but the board ended past the water's region


def load_runs(out: Path) -> tuple[dict, list[dict]]:
    out = Path(out)
    spec_path = out / "sweep.json"
    if not spec_path.is_file():
        raise FileNotFoundError(f"{out}: no sweep.json here (is it a sweep's output folder?)")
    spec = json.loads(spec_path.read_text())
    runs = []
    for point in spec["points"]:
        path = out / "runs" / run_id(point) / "summary.json"
        summary = read_summary(path)
        if summary is not None and effective_status(summary) == KILLED:
            # killed outright mid-run: its summary says how far it got, not how it ended
            summary = {**summary, "status": KILLED,
                       "reason": f"killed at t = {summary.get('sim_time', float('nan')):.4g} s "
                                 f"(the last progress written)"}
        runs.append({"point": point, "summary": summary, "dir": path.parent})
    return spec, runs


def _error(summary: dict | None) -> float:
    """The run's error: mean |Z - Z~| for the surf scenes."""
    return _figure(summary, "mean_abs_error")


def error_over_duration(summary: dict | None) -> float:
    """A run's mean |Z - Z~| over the whole run length, as the paper averages its lost runs
    over their 10 s: a run that stopped early (the board lost) keeps its last distance from the
    target for the rest of the run. Equal to the run's own figure when it ran to the end."""
    error = _error(summary)
    if not summary or not math.isfinite(error):
        return float("nan")
    figures = summary.get("scene_figures") or {}
    duration = ((summary.get("parameters") or {}).get("run") or {}).get("duration")
    stopped, z_end, target = summary.get("sim_time"), figures.get("z_end"), figures.get("z_target")
    if not all(isinstance(x, (int, float)) for x in (duration, stopped, z_end, target)):
        return float("nan")
    if stopped >= duration or duration <= 0:
        return error
    stopped = max(float(stopped), 0.0)
    return (error * stopped + abs(z_end - target) * (duration - stopped)) / duration


def _front_error(summary: dict | None) -> float:
    """The dam break's: the surge front's largest relative error against Martin & Moyce."""
    return _figure(summary, "front_max_relative_error_T_le_3")


def _heights_error(summary: dict | None) -> float:
    """SPHERIC Test 2's: the mean over H1-H4 of each probe's mean |H - H_exp|."""
    errors = [_figure(summary, f"{n}_mean_abs_error_m") for n in ("H1", "H2", "H3", "H4")]
    return float(np.mean(errors))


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
    with written_whole(out / "runs.csv") as tmp, open(tmp, "w", newline="") as fh:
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
        row = dict(zip(sigmas, map(float, cells[1:]), strict=True))
        table["mean" if label == "mean" else float(label)] = row
    return sigmas, table


def write_table1(out: Path, runs: list[dict]) -> None:
    cells = {}
    for r in runs:
        p = r["point"]
        if SIGMA in p and TARGET in p:
            status = table_status(r["summary"])
            cells[(float(p[TARGET]), float(p[SIGMA]))] = (_error(r["summary"]), status,
                                                           error_over_duration(r["summary"]))
    if not cells:
        return
    targets = sorted({t for t, _ in cells})
    sigmas = sorted({s for _, s in cells})
    _, paper = paper_table()

    def fmt(value, status=None, held=None):
        if value is None or not math.isfinite(value):
            return "—" if status is None else f"({status})"
        mark = "" if status in (None, COMPLETED) else f" ({status})"
        if held is not None and math.isfinite(held) and held != value:
            mark += f" {{{held:.3g}}}"
        return f"{value:.3g}{mark}"

    lines = ["# Mean |Z - Z~| [m] after release: ours, the paper's 10-s runs in brackets", "",
             "| Z~ \\ sigma | " + " | ".join(f"{s:g}" for s in sigmas) + " |",
             "|---" * (len(sigmas) + 1) + "|"]
    for t in targets:
        row = []
        for s in sigmas:
            value, status, held = cells.get((t, s), (float("nan"), None, None))
            theirs = paper.get(t, {}).get(s)
            row.append(fmt(value, status, held)
                       + (f" [{theirs:.3g}]" if theirs is not None else ""))
        lines.append(f"| {t:g} | " + " | ".join(row) + " |")
    means = []
    for s in sigmas:
        column = [cells.get((t, s), (float("nan"), None))[0] for t in targets]
        means.append(float(np.mean(column)) if all(map(math.isfinite, column)) else float("nan"))
    every_completed = {s: all(cells.get((t, s), (None, None))[1] == COMPLETED for t in targets)
                       for s in sigmas}
    lines.append("| mean | " + " | ".join(
        fmt(m) + ("*" if math.isfinite(m) and not every_completed[s] else "")
        + (f" [{paper['mean'][s]:.3g}]" if s in paper.get("mean", {}) else "")
        for m, s in zip(means, sigmas, strict=True)) + " |")
    held_means = []
    for s in sigmas:
        column = [(cells.get((t, s)) or (None, None, float("nan")))[2] for t in targets]
        held_means.append(float(np.mean(column)) if all(map(math.isfinite, column))
                          else float("nan"))
    if any(m != h for m, h in zip(means, held_means, strict=True) if math.isfinite(m)):
        lines.append("| mean {over 10 s} | " + " | ".join(
            (f"{{{h:.3g}}}" if math.isfinite(h) else "—")
            + (f" [{paper['mean'][s]:.3g}]" if s in paper.get("mean", {}) else "")
            for h, s in zip(held_means, sigmas, strict=True)) + " |")
    finite = [(m, s) for m, s in zip(means, sigmas, strict=True) if math.isfinite(m)]
    held = [(m, s) for m, s in finite if every_completed[s]]
    lines.append("")
    lines.append("A cell marked with a status other than completed is the mean up to the step "
                 "where the run stopped (\"off the wave\": it ran 10 s but the board ended past "
                 "the water's region, on the bed beyond the crest); a mean row with such cells is "
                 "marked *. A figure in braces {} is the same run over the whole run length with "
                 "the board's last distance from Z~ held from the stop to the end, the way the "
                 "paper's lost runs are averaged over their 10 s.")
    if held:
        best = min(held)
        lines.append(f"Best sigma among those whose runs all completed: {best[1]:g} (mean "
                     f"{best[0]:.3g} m); the paper's: 10 (mean 0.0417 m).")
    elif finite:
        lines.append("No sigma completed all its runs; the paper's best: 10 (mean 0.0417 m).")
    else:
        lines.append("No sigma has an error for every target yet (runs not finished).")
    write_text_atomic(out / "table1.md", "\n".join(lines) + "\n")


def write_figures(out: Path, runs: list[dict]) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    # error against run time: mean |Z - Z~| for the surf scenes, the surge front's error
    # against Martin & Moyce for the dam break
    surf = any(math.isfinite(_error(r["summary"])) for r in runs)
    measure, label = ((_error, "mean |Z - Z~| [m]") if surf else
                      (_heights_error, "mean |H - H_exp| over H1-H4 [m]")
                      if any(is_spheric2(r["summary"]) for r in runs) else
                      (_front_error, "front's max relative error vs Martin & Moyce"))
    points = [(r["summary"].get("wall_time_s", float("nan")), measure(r["summary"]),
               r["summary"].get("status"), r["point"]) for r in runs if r["summary"]]
    with written_whole(out / "error_vs_runtime.csv") as tmp, open(tmp, "w", newline="") as fh:
        writer = csv.writer(fh)
        writer.writerow(["run", "wall_time_s", "error", "error_measure", "status"])
        for wall, err, status, point in points:
            writer.writerow([json.dumps(point), f"{wall:.4g}", f"{err:.6g}", label, status])
    fig, ax = plt.subplots(figsize=(5, 3.5), dpi=100)
    kept = {id(r["point"]): not lost_board(r["summary"]) for r in runs if r["summary"]}
    for wall, err, _status, point in points:
        ax.plot(wall / 60, err, "o" if kept[id(point)] else "x",
                color="C0" if kept[id(point)] else "C3")
    ax.set_xlabel("wall time [min]")
    for wall, err, _, point in points:
        if len(point) == 1:  # a one-key study (resolution): name each point
            ax.annotate(" ".join(f"{k.split('.')[-1]}={v}" for k, v in point.items()),
                        (wall / 60, err), fontsize=7, textcoords="offset points", xytext=(4, 4))
    ax.set_ylabel(label)
    ax.set_title("error against run time (x: stopped early or board lost)", fontsize=10)
    fig.tight_layout()
    with written_whole(out / "error_vs_runtime.png") as tmp:
        fig.savefig(tmp)
    plt.close(fig)

    # Z(t) per target, one line per sigma (the paper's Fig. 5)
    table = [r for r in runs if r["summary"] and SIGMA in r["point"] and TARGET in r["point"]]
    if not table:
        return
    targets = sorted({float(r["point"][TARGET]) for r in table})
    fig, axes = plt.subplots(1, len(targets), figsize=(3.2 * len(targets), 3), dpi=90,
                             sharey=True, squeeze=False)
    for ax, target in zip(axes[0], targets, strict=True):
        for r in sorted(table, key=lambda r: float(r["point"][SIGMA])):
            if float(r["point"][TARGET]) != target:
                continue
            path = r["dir"] / "timeseries.csv"
            if not path.is_file():
                continue
            with open(path) as fh:
                rows = list(csv.DictReader(fh))
            rows = [x for x in rows if x.get("z") not in (None, "")]
            if not rows:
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
    with written_whole(out / "fig5.png") as tmp:
        fig.savefig(tmp)
    plt.close(fig)


def _response(run: dict) -> dict[str, float]:
    """Overshoot and settling time of one run, from its time series (older runs' summaries do
    not carry them)."""
    summary = run["summary"] or {}
    path = run["dir"] / "timeseries.csv"
    target = run["point"].get(TARGET, (summary.get("scene_figures") or {}).get("z_target"))
    if target is None or not path.is_file():
        return dict(overshoot=float("nan"), settling_time=float("nan"))
    with open(path) as fh:
        rows = [r for r in csv.DictReader(fh) if r.get("z") not in (None, "")]
    if not rows:
        return dict(overshoot=float("nan"), settling_time=float("nan"))
    t = np.array([float(r["t"]) for r in rows])
    z = np.array([float(r["z"]) for r in rows])
    return step_response(t, z, float(target))


def off_the_wave(summary: dict | None) -> bool:
    """A completed run whose board ended outside the water's region along the flow (past the
    crest and the outlet, resting on the bed beyond): the board was lost to the wave though it
    stayed in the domain."""
    if not summary:
        return False
    z_end = (summary.get("scene_figures") or {}).get("z_end")
    region = (summary.get("parameters") or {}).get("free_boundary")
    if not isinstance(z_end, (int, float)) or not region:
        return False
    return not region["min"][2] <= z_end <= region["max"][2]


def table_status(summary: dict | None) -> str | None:
    """A run's status as the tables show it: "off the wave" for a completed run whose board
    ended past the water's region, else the summary's status (None: not run)."""
    status = (summary or {}).get("status")
    if status == COMPLETED and off_the_wave(summary):
        return OFF_THE_WAVE
    return status


def lost_board(summary: dict | None) -> bool:
    """The board was lost: the run stopped early, or it ended off the wave."""
    return bool(summary) and (summary.get("status") != COMPLETED or off_the_wave(summary))


def _label(setting: dict) -> str:
    if not setting:
        return "(fixed settings)"
    return ", ".join(f"{k.split('.')[-1]}={v:g}" if isinstance(v, (int, float))
                     else f"{k.split('.')[-1]}={v}" for k, v in setting.items())


def controller_settings(runs: list[dict]) -> list[dict]:
    """Group the runs by their point without the target: one entry per controller setting with
    its per-target errors, mean error, worst overshoot, mean settling time and runs lost."""
    groups: dict[str, dict] = {}
    for r in runs:
        if TARGET not in r["point"]:
            continue
        setting = {k: v for k, v in r["point"].items() if k != TARGET}
        key = json.dumps(setting, sort_keys=True)
        g = groups.setdefault(key, dict(setting=setting, label=_label(setting), runs={}))
        g["runs"][float(r["point"][TARGET])] = r
    out = []
    for g in groups.values():
        targets = sorted(g["runs"])
        errors, overshoots, settling, lost, missing = {}, [], [], 0, 0
        for t in targets:
            r = g["runs"][t]
            if not r["summary"]:
                missing += 1
                continue
            errors[t] = _error(r["summary"])
            if lost_board(r["summary"]):
                lost += 1  # a lost board's excursion is not an overshoot: counted here only
            else:
                response = _response(r)
                overshoots.append(response["overshoot"])
                duration = ((r["summary"].get("parameters") or {}).get("run") or {}).get(
                    "duration", r["summary"].get("sim_time", float("nan")))
                settling.append((response["settling_time"], float(duration)))
        complete = errors and not missing and all(map(math.isfinite, errors.values()))
        out.append(dict(
            g, targets=targets, errors=errors, lost=lost, missing=missing,
            # a mean over every target or none: a run without an error (the board never
            # released) must not drop out and flatter its setting
            mean=float(np.mean(list(errors.values()))) if complete else float("nan"),
            overshoot=(float(np.nanmax(overshoots)) if any(map(math.isfinite, overshoots))
                       else float("nan")),
            # never settled counts as the whole run, so a setting that never settles is not
            # flattered by averaging over the targets where it did
            settling=(float(np.mean([s if math.isfinite(s) else d for s, d in settling]))
                      if settling else float("nan")),
            unsettled=sum(1 for s, _ in settling if not math.isfinite(s))))
    return out


def best_setting(settings: list[dict]) -> dict | None:
    """The lowest mean error among the settings that lost no run; else the fewest lost."""
    ranked = [s for s in settings if math.isfinite(s["mean"])]
    if not ranked:
        return None
    return min(ranked, key=lambda s: (s["lost"], s["mean"]))


def write_comparison(out: Path, runs: list[dict], baseline: Path | None = None) -> None:
    settings = controller_settings(runs)
    if not settings:
        return
    _, paper = paper_table()
    paper_best = min(paper["mean"], key=paper["mean"].get)

    def num(x, fmt="{:.3g}"):
        return fmt.format(x) if isinstance(x, (int, float)) and math.isfinite(x) else "—"

    def row(name, s):
        n = len(s["targets"])
        settle = (num(s["settling"], "{:.2f}")
                  + (f" ({s['unsettled']} never)" if s["unsettled"] else ""))
        lost = (f"{s['lost']}/{n - s['missing']}"
                + (f" ({s['missing']} not run)" if s["missing"] else ""))
        return (f"| {name} | {num(s['mean'])}{'' if not s['lost'] else '*'} | "
                f"{num(s['overshoot'])} | {settle} | {lost} |")

    spec = json.loads((out / "sweep.json").read_text()) if (out / "sweep.json").is_file() else {}
    fixed = [as_override(k, v) for k, v in as_overrides(spec.get("fixed") or {}).items()
             if k.startswith("controller.")]
    lines = [f"# Controllers compared over the targets (settling band {SETTLING_BAND:g} m)", ""]
    if fixed:
        lines += ["Every run of this sweep has " + ", ".join(f"`{f}`" for f in fixed) + ".", ""]
    lines += [
             "| controller | mean abs(Z - Z~) [m] | worst overshoot [m] | mean settling time [s] "
             "| runs lost |", "|---|---|---|---|---|",
             f"| paper, best sigma = {paper_best:g} | {paper['mean'][paper_best]:.3g} | — | — | "
             f"0/{len([k for k in paper if k != 'mean'])} |"]
    chosen = []
    if baseline is not None and not (Path(baseline) / "sweep.json").is_file():
        lines.append(f"| baseline {baseline}: not found (no sweep.json) | — | — | — | — |")
    elif baseline is not None:
        _, base_runs = load_runs(Path(baseline))
        base = best_setting(controller_settings(base_runs))
        if base is None:
            lines.append(f"| baseline {baseline}: no setting with an error at every target | "
                         f"— | — | — | — |")
        else:
            lines.append(row(f"best of {Path(baseline).name}: {base['label']}", base))
            chosen.append(("baseline " + base["label"], base))
    best = best_setting(settings)
    for s in sorted(settings,
                    key=lambda s: (s["lost"], s["mean"] if math.isfinite(s["mean"]) else math.inf)):
        lines.append(row(("**best** " if s is best else "") + s["label"], s))
    if best is not None:
        chosen.append((best["label"], best))
    lines += ["", "A mean marked * includes runs that lost the board (stopped early: their error "
              "up to the step where they stopped; or ended off the wave, past the water's "
              "region). Settling time: from release until abs(Z - Z~) stays within the band; a "
              "run that never settles counts its whole duration. Overshoot and settling time "
              "are over the runs that completed.", ""]
    targets = sorted({t for _, s in chosen for t in s["targets"]}
                     | {t for t in paper if t != "mean"})
    if chosen:
        lines += ["## Per target: mean abs(Z - Z~) [m]", "",
                  "| Z~ | paper, sigma = " + f"{paper_best:g} | "
                  + " | ".join(n for n, _ in chosen) + " |",
                  "|---" * (len(chosen) + 2) + "|"]
        for t in targets:
            cells = []
            for _, s in chosen:
                r = s["runs"].get(t)
                status = table_status(r["summary"]) if r else None
                cells.append(num(s["errors"].get(t, float("nan")))
                             + ("" if status in (None, COMPLETED) else f" ({status})"))
            lines.append(f"| {t:g} | {paper.get(t, {}).get(paper_best, float('nan')):.3g} | "
                         + " | ".join(cells) + " |")
    write_text_atomic(out / "comparison.md", "\n".join(lines) + "\n")


def write_stability_map(out: Path, runs: list[dict]) -> None:
    """With ``physics.sound_speed`` and ``time.dt`` varied: each run stable (completed) or not,
    and when it failed, against the Courant limit dt = C h/(c + u_max) that the check predicts
    (C = time.cfl, and the measured edge C = 1.5); the paper's c = 20 m/s, dt = 0.0005 s marked."""
    table = [r for r in runs
             if r["summary"] and SOUND_SPEED in r["point"] and TIME_STEP in r["point"]]
    if not table:
        return
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from ..simulation.stability import MEASURED_COURANT_EDGE

    rows = []
    for r in table:
        s = r["summary"]
        params = s.get("parameters") or {}
        h = params.get("physics", {}).get("h", float("nan"))
        cfl = params.get("time", {}).get("cfl", float("nan"))
        u_max = (s.get("time_step") or {}).get("u_max_estimate", float("nan"))
        c, dt = float(r["point"][SOUND_SPEED]), float(r["point"][TIME_STEP])
        failed = s.get("failed_at") or {}
        rows.append(dict(c=c, dt=dt, status=s.get("status"), failed_t=failed.get("time"),
                         steps=s.get("steps"), h=h, cfl=cfl, u_max=u_max,
                         courant_number=dt * (c + u_max) / h,
                         predicted_limit_s=cfl * h / (c + u_max)))
    with written_whole(out / "stability_map.csv") as tmp, open(tmp, "w", newline="") as fh:
        writer = csv.DictWriter(fh, fieldnames=list(rows[0]))
        writer.writeheader()
        writer.writerows(rows)
    fig, ax = plt.subplots(figsize=(6, 4.5), dpi=100)
    for row in rows:
        ok = row["status"] == COMPLETED
        ax.plot(row["dt"] * 1e3, row["c"], "o" if ok else "x", color="C2" if ok else "C3", ms=7)
        if not ok and row["failed_t"] is not None:
            ax.annotate(f"{row['failed_t']:.2g}", (row["dt"] * 1e3, row["c"]), fontsize=6,
                        textcoords="offset points", xytext=(3, 4))
    h, u_max, cfl = rows[0]["h"], rows[0]["u_max"], rows[0]["cfl"]
    cs = np.linspace(min(r["c"] for r in rows) * 0.8, max(r["c"] for r in rows) * 1.2, 200)
    ax.plot(cfl * h / (cs + u_max) * 1e3, cs, "k-", lw=1,
            label=f"check's limit, C = {cfl:g}")
    ax.plot(MEASURED_COURANT_EDGE * h / (cs + u_max) * 1e3, cs, "k--", lw=1,
            label=f"C = {MEASURED_COURANT_EDGE:g} (dam break's measured edge)")
    ax.plot([0.5], [20], "*", color="C0", ms=12, label="paper: dt = 0.5 ms, c = 20 m/s")
    ax.plot([], [], "o", color="C2", label="completed")
    ax.plot([], [], "x", color="C3", label="diverged (at t [s])")
    from matplotlib.ticker import FixedLocator, NullLocator, ScalarFormatter

    ax.set_xscale("log")
    ax.set_yscale("log")
    for axis, values in ((ax.xaxis, sorted({r["dt"] * 1e3 for r in rows})),
                         (ax.yaxis, sorted({r["c"] for r in rows}))):
        axis.set_major_locator(FixedLocator(values))
        axis.set_minor_locator(NullLocator())
        axis.set_major_formatter(ScalarFormatter())
    ax.tick_params(axis="x", labelsize=7)
    ax.set_xlabel("dt [ms]")
    ax.set_ylabel("c [m/s]")
    scene = table[0]["summary"].get("scene", "")
    ax.set_title(f"{scene}: stability of the fixed step (h = {h:g} m)", fontsize=10)
    fig.legend(fontsize=7, loc="lower center", ncol=3, frameon=False)
    fig.tight_layout(rect=(0, 0.12, 1, 1))
    with written_whole(out / "stability_map.png") as tmp:
        fig.savefig(tmp)
    plt.close(fig)


def build_report(out: Path, baseline: Path | None = None) -> list[Path]:
    """Write every report file into ``out`` from the runs found there; returns their paths.
    ``baseline``: another sweep's folder to compare against (default: the sweep file's
    ``baseline``)."""
    out = Path(out)
    spec, runs = load_runs(out)
    if baseline is None and spec.get("baseline"):
        baseline = Path(spec["baseline"])
    write_runs_csv(out, spec, runs)
    write_table1(out, runs)
    write_comparison(out, runs, baseline)
    write_stability_map(out, runs)
    write_figures(out, runs)
    resolution = write_resolution(out, runs)
    spheric = write_spheric2(out, runs)
    files = [p for p in (out / n for n in ("runs.csv", "table1.md", "comparison.md", "fig5.png",
                                           "error_vs_runtime.png", "error_vs_runtime.csv",
                                           "stability_map.png", "stability_map.csv"))
             if p.exists()] + resolution + spheric
    name = spec.get("name") or out.name
    return files + [write_index(out, f"Sweep {name}: {len(runs)} runs of {spec.get('scene', '?')}")]
