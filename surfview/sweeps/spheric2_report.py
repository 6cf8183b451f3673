"""A sweep's SPHERIC Test 2 report: each run's probes against Kleefsman et al. (2005).

``spheric2.md``: one row per run (the resolution, how far it ran, its wall time, P1's arrival,
5-ms peak and 0.5-2.0 s mean, H1-H4's mean |H - H_exp|), each figure worked out afresh from the
run's ``timeseries.csv`` (:mod:`surfview.validation.spheric2`); ``spheric2-pressure.png`` and
``spheric2-heights.png``, every run's probes against the experiment.
"""

from __future__ import annotations

import math
from pathlib import Path

from ..files import write_text_atomic
from ..record.outputs import read_timeseries
from ..validation import spheric2


def is_spheric2(summary: dict | None) -> bool:
    params = (summary or {}).get("parameters") or {}
    return (params.get("observe") or {}).get("experiment") == "spheric2"


def run_figures(run: dict) -> dict | None:
    """The run's figures, from its time series; None for a run with none."""
    path = Path(run["dir"]) / "timeseries.csv"
    if not path.is_file():
        return None
    t, series = read_timeseries(path)
    keep = t >= 0.0
    if not keep.any():
        return None
    t, series = t[keep], {k: v[keep] for k, v in series.items()}
    return dict(times=t, series=series, figures=spheric2.spheric2_figures(t, series))


def _physics(run: dict) -> dict:
    return ((run["summary"] or {}).get("parameters") or {}).get("physics", {})


def _h(run: dict) -> float:
    return float(_physics(run).get("h", math.nan))


def _ratio(run: dict) -> float:
    """h/dx (1 for a run from before physics.smoothing_ratio existed)."""
    return float(_physics(run).get("smoothing_ratio", 1.0))


def _particles_over_the_column(run: dict) -> float:
    return spheric2.COLUMN_HEIGHT * _ratio(run) / _h(run)  # H / dx


def write_spheric2(out: Path, runs: list[dict]) -> list[Path]:
    """spheric2.md and the probe plots, for the runs of the SPHERIC scene; [] if there are none."""
    chosen = [r for r in runs if is_spheric2(r["summary"])]
    measured = [(r, run_figures(r)) for r in sorted(
        chosen, key=lambda r: (_particles_over_the_column(r), _ratio(r)))]
    measured = [(r, m) for r, m in measured if m is not None]
    if not measured:
        return []
    exp = spheric2.experiment()
    ref = spheric2.pressure_figures(exp["t"], exp["P1"])

    def num(value, fmt):
        return fmt.format(value) if isinstance(value, float) and math.isfinite(value) else "–"

    lines = [
        "# SPHERIC Test 2 against Kleefsman et al. (2005)", "",
        "P1: the time its pressure first passes 2 kPa, the peak of its 5-ms running mean and its "
        "mean over 0.5-2.0 s; H1-H4: the mean |H - H_exp| over 0-6 s (over the part a run "
        "reached); the surge front X = d/H at T' = t sqrt(g/H) = 0.85. Relative errors in "
        "brackets.", "",
        "| particles over the column | h/dx | h [m] | status | simulated [s] | wall time [min] "
        "| P1 arrival [s] | P1 5-ms peak [kPa] | P1 mean 0.5-2 s [kPa] "
        "| H1 [m] | H2 [m] | H3 [m] | H4 [m] | front X at T' = 0.85 |",
        "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|",
        f"| experiment | | | | | | {ref['arrival_s']:.3f} | {ref['peak_5ms_pa'] / 1e3:.2f} "
        f"| {ref['mean_pa'] / 1e3:.2f} | | | | "
        f"| {(spheric2.DOOR_X - spheric2.H3_X) / spheric2.COLUMN_HEIGHT:.2f} |",
    ]
    for run, m in measured:
        s, f = run["summary"], m["figures"]
        h = _h(run)
        lines.append(
            f"| {_particles_over_the_column(run):.0f} | {_ratio(run):g} | {h:.4g} "
            f"| {s.get('status', '')} "
            f"| {m['times'][-1]:.2f} | {s.get('wall_time_s', math.nan) / 60:.1f} "
            f"| {num(f.get('P1_arrival_s'), '{:.3f}')} "
            f"({num(f.get('P1_arrival_error_s'), '{:+.3f}')}) "
            f"| {num(f.get('P1_peak_5ms_pa', math.nan) / 1e3, '{:.2f}')} "
            f"({num(f.get('P1_peak_5ms_relative_error'), '{:+.0%}')}) "
            f"| {num(f.get('P1_mean_pa', math.nan) / 1e3, '{:.2f}')} "
            f"({num(f.get('P1_mean_relative_error'), '{:+.0%}')}) "
            + " ".join(f"| {num(f.get(f'{n}_mean_abs_error_m'), '{:.4f}')}"
                       for n in spheric2.HEIGHTS)
            + f" | {num(f.get('front_X_at_T085'), '{:.2f}')} |")
    written = [out / "spheric2.md"]
    write_text_atomic(written[0], "\n".join(lines) + "\n")
    curves = [(f"{_particles_over_the_column(r):.0f} particles"
               + (f", h/dx = {_ratio(r):g}" if _ratio(r) != 1.0 else ""), m["times"], m["series"])
              for r, m in measured]
    written += [Path(p) for p in spheric2.plot_probes(curves, out / "spheric2-")]
    return written
