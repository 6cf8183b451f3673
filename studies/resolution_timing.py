"""A resolution sweep's table and figure with each h's run time measured again on a quiet
machine, and the live preset beside them: docs/resolution.md's figure.

    python studies/resolution_timing.py SWEEP_DIR [--preset-sweep DIR] [--seconds 3]
                                        [--threads 2] [--out docs/resolution]

A sweep's own wall times are what its runs met: on a machine shared with other work (a test
run, a second sweep) numba's threads lose most of their speed, and the report's median
(``surfview report``, :mod:`surfview.sweeps.resolution`) is only as good as the runs behind it.
This steps the sweep's scene at each of its h, alone in this process, ``--seconds`` after the
relaxation, and takes the stepping wall time per simulated second (relaxation included, as the
report counts it) of a run as `surfview run --no-record` makes it; the errors stay the sweep's.
With ``--preset-sweep`` (the live preset's
runs at the same targets, ``sweeps/live-preset.yaml``) the preset is drawn as a star at its own
time, with its mean |Z - Z~| and its mean |Z(t) - Z_paper(t)| against the runs at the scene's
own h. Writes OUT.csv and OUT.png.
"""

from __future__ import annotations

import argparse
import csv
import json
import math
import tempfile
import time
from pathlib import Path

import numpy as np

from surfview.api import run_headless
from surfview.scene.loader import as_overrides, load_scene
from surfview.scene.presets import with_preset
from surfview.simulation.threads import use_numba_threads
from surfview.sweeps.report import load_runs
from surfview.sweeps.resolution import (
    COLUMNS,
    ENDED,
    RESOLUTION,
    _series,
    discretisation_error,
    draw_resolution,
    resolution_table,
)


def seconds_per_simulated_second(scene: str, overrides: dict, seconds: float) -> float:
    """Stepping wall time per simulated second of a run as `surfview run --no-record` makes it
    (its time series and summary written: the observers' samples cut the compiled calls)."""
    config = load_scene(scene, {**overrides, "run.duration": seconds, "run.record": False})
    with tempfile.TemporaryDirectory() as folder:
        result, summary, _ = run_headless(config, Path(folder) / "run")
    relaxed = config.relaxation.duration if config.relaxation else 0.0
    return result.stepping_wall_time_s / (result.sim_time + relaxed)


def preset_point(preset_dir: Path, paper: list[dict], scene_h: float, scene: str,
                 seconds: float) -> dict:
    """The live preset's figures: mean |Z - Z~| over its runs, the same from t = 3 s, the mean
    |Z(t) - Z_paper(t)| against the sweep's runs at the scene's h, boards lost, its time."""
    from surfview.sweeps.resolution import SETTLED_FROM

    _, runs = load_runs(preset_dir)
    runs = [r for r in runs if r["summary"] is not None and r["summary"]["status"] in ENDED]
    by_target = {r["point"]["controller.z_target"]: r for r in paper
                 if float(r["point"][RESOLUTION]) == scene_h}
    errors, settled, apart = [], [], []
    for r in runs:
        errors.append(r["summary"]["scene_figures"]["mean_abs_error"])
        t, _, err = _series(r)
        if (t >= SETTLED_FROM).any():
            settled.append(float(np.nanmean(err[t >= SETTLED_FROM])))
        ref = by_target.get(r["point"]["controller.z_target"])
        if ref is not None:
            apart.append(discretisation_error(r, ref))
    held = [r for r in runs if r["summary"]["status"] == "completed"]
    return {"runs": len(runs), "lost": len(runs) - len(held),
            "error": float(np.mean(errors)),
            "error_held": float(np.mean([r["summary"]["scene_figures"]["mean_abs_error"]
                                         for r in held])),
            "error_settled": float(np.mean(settled)) if settled else math.nan,
            "z_apart_from_scene_h": float(np.nanmean(apart)) if apart else math.nan,
            "wall_per_sim_s": seconds_per_simulated_second(
                scene, with_preset("live", []), seconds)}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("sweep", type=Path)
    parser.add_argument("--preset-sweep", type=Path)
    parser.add_argument("--seconds", type=float, default=3.0)
    parser.add_argument("--threads", type=int, default=2)
    parser.add_argument("--out", type=Path, default=Path("docs/resolution"))
    args = parser.parse_args()
    use_numba_threads(args.threads)
    spec, runs = load_runs(args.sweep)
    rows = resolution_table(runs)
    scene = spec["scene"]
    fixed = as_overrides(spec.get("fixed") or {})  # the sweep's overrides of every run
    seconds_per_simulated_second(scene, {**fixed, "physics.h": 0.04}, 0.05)  # compile first
    for row in rows:
        start = time.perf_counter()
        row["wall_per_sim_s"] = seconds_per_simulated_second(
            scene, {**fixed, RESOLUTION: row["h"]}, args.seconds)
        print(f"h = {row['h']:g}: {row['wall_per_sim_s']:.3g} s per simulated second "
              f"({1 / row['wall_per_sim_s']:.3g}x real time; {time.perf_counter() - start:.0f} s)")
    extra = []
    if args.preset_sweep is not None:
        scene_h = load_scene(scene).physics.h
        live = preset_point(args.preset_sweep, runs, scene_h, scene, args.seconds)
        print("live preset:", json.dumps(live))
        extra = [("--preset live: mean |Z - Z~|", live["wall_per_sim_s"], live["error"]),
                 ("--preset live: mean |Z - Z_paper h|", live["wall_per_sim_s"],
                  live["z_apart_from_scene_h"])]
        with open(args.out.with_suffix(".preset.json"), "w") as fh:
            json.dump(live, fh, indent=2)
    with open(args.out.with_suffix(".csv"), "w", newline="") as fh:
        writer = csv.DictWriter(fh, fieldnames=COLUMNS)
        writer.writeheader()
        for row in rows:
            writer.writerow({k: (f"{v:.6g}" if isinstance(v, float) else v)
                             for k, v in row.items()})
    draw_resolution(rows, args.out.with_suffix(".png"), extra)
    for row in rows:
        print({k: (round(v, 5) if isinstance(v, float) else v) for k, v in row.items()})


if __name__ == "__main__":
    main()
