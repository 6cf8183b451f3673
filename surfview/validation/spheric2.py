"""SPHERIC Benchmark Test 2 (Issa & Violeau 2006): a run's probes against the experiment of
Kleefsman et al. (2005), J. Comput. Phys. 206, 363-393.

The experiment's record holds the pressure sensor P1 on the box's front face and the water heights
H1-H4; t = 0 is the door's release. The figures of merit:

* P1: the time its pressure first passes 2 kPa (the first impact's arrival), the peak of its
  5-ms running mean (the impact, with the single-sample spikes of both the sensor and the weakly
  compressible fluid averaged out), and its mean over 0.5-2.0 s (the water piled against the box
  after the impact);
* H1-H4: the mean |H - H_exp| over 0-6 s, the simulation taken at the experiment's times;
* the surge front in the column's units: X = d / H, d how far it has run from the door, at
  T' = t sqrt(g / H) = 0.85 (t = 0.20 s), when the experiment's front reaches H3 (x = 1.488 m,
  d = 0.504 m: X = 0.92, the time H3 first gets water in the record).

A sample where the probe's kernel reach holds no water (NaN in timeseries.csv) counts as 0 Pa:
the gauge pressure of the air.
"""

from __future__ import annotations

import csv
from importlib import resources
from pathlib import Path

import numpy as np

from ..files import written_whole
from ..scene.schema import STANDARD_GRAVITY

ARRIVAL_PA = 2000.0          # P1's first passage of this pressure is the impact's arrival
RUNNING_MEAN_S = 0.005       # window of the running mean whose peak is compared
PLATEAU_S = (0.5, 2.0)       # P1's mean is compared over this interval
HEIGHTS_S = (0.0, 6.0)       # H1-H4 are compared over this interval
FRONT_T_SCALED = 0.85        # T' = t sqrt(g/H) at which the surge front is compared
COLUMN_HEIGHT = 0.55         # m: H, the water column at the release
DOOR_X, H3_X = 1.992, 1.488  # m: the column's face at the release, and the probe H3
PRESSURES = tuple(f"P{k}" for k in range(1, 9))
HEIGHTS = ("H1", "H2", "H3", "H4")


def experiment() -> dict[str, np.ndarray]:
    """The experiment's record as columns t, P1 [Pa], H1 ... H4 [m]."""
    text = resources.files("surfview.data").joinpath("spheric_test2_kleefsman2005.csv").read_text()
    rows = list(csv.reader(line for line in text.splitlines() if not line.startswith("#")))
    data = np.array([[float(v) for v in row] for row in rows[1:]])
    # The record's height columns come in the order H3, H2, H1, H4 of the benchmark's probes
    # (AQUAgpusph's own plot of this file reads them so): the column first labelled H1 gets
    # water at 0.20 s, before H2 at 0.36 s, which only the probe nearest the door (H3, at
    # x = 1.488 m) can, and the one labelled H3 stays dry until the flow has passed the box
    # (H1, at x = 0.496 m, behind it).
    names = ["t", "P1", "H3", "H2", "H1", "H4"]
    return {name: data[:, k] for k, name in enumerate(names)}


def first_passage(times: np.ndarray, values: np.ndarray, level: float) -> float:
    """The first time ``values`` reaches ``level``, interpolated between the two samples around
    it; NaN if it never does."""
    above = np.flatnonzero(values >= level)
    if not len(above):
        return float("nan")
    i = above[0]
    if i == 0:
        return float(times[0])
    a, b = values[i - 1], values[i]
    return float(times[i - 1] + (level - a) / (b - a) * (times[i] - times[i - 1]))


def running_mean(times: np.ndarray, values: np.ndarray, window: float) -> np.ndarray:
    """Centred running mean over ``window`` seconds of evenly sampled values."""
    step = float(np.median(np.diff(times))) if len(times) > 1 else window
    n = max(int(round(window / step)), 1)
    if n == 1 or len(values) < n:
        return values.copy()
    kernel = np.ones(n) / n
    return np.convolve(values, kernel, mode="same")


def pressure_figures(times: np.ndarray, p1: np.ndarray) -> dict[str, float]:
    """P1's arrival, 5-ms peak and 0.5-2.0 s mean (one record: simulated or experimental)."""
    p1 = np.nan_to_num(np.asarray(p1, dtype=np.float64), nan=0.0)
    smooth = running_mean(times, p1, RUNNING_MEAN_S)
    plateau = (times >= PLATEAU_S[0]) & (times <= PLATEAU_S[1])
    covered = len(times) and times[-1] >= PLATEAU_S[1] - RUNNING_MEAN_S
    return dict(
        arrival_s=first_passage(times, p1, ARRIVAL_PA),
        peak_5ms_pa=float(smooth.max()) if len(smooth) else float("nan"),
        mean_pa=float(p1[plateau].mean()) if covered and plateau.any() else float("nan"),
    )


def spheric2_figures(times: np.ndarray, series: dict[str, np.ndarray]) -> dict:
    """The run's figures against the experiment, for the probes it has (named P1, H1 ...)."""
    exp = experiment()
    figures: dict = {}
    if "P1" in series:
        sim = pressure_figures(times, series["P1"])
        ref = pressure_figures(exp["t"], exp["P1"])
        figures.update(
            P1_arrival_s=sim["arrival_s"], P1_arrival_experiment_s=ref["arrival_s"],
            P1_arrival_error_s=sim["arrival_s"] - ref["arrival_s"],
            P1_peak_5ms_pa=sim["peak_5ms_pa"], P1_peak_5ms_experiment_pa=ref["peak_5ms_pa"],
            P1_peak_5ms_relative_error=(sim["peak_5ms_pa"] - ref["peak_5ms_pa"])
            / ref["peak_5ms_pa"],
            P1_mean_pa=sim["mean_pa"], P1_mean_experiment_pa=ref["mean_pa"],
            P1_mean_relative_error=(sim["mean_pa"] - ref["mean_pa"]) / ref["mean_pa"],
        )
    if "surge_run" in series and len(times):
        t_front = FRONT_T_SCALED * np.sqrt(COLUMN_HEIGHT / STANDARD_GRAVITY)  # the lab's g
        if times[-1] >= t_front:
            figures["front_X_at_T085"] = float(np.interp(t_front, times, series["surge_run"])
                                               / COLUMN_HEIGHT)
            figures["front_X_at_T085_experiment"] = (DOOR_X - H3_X) / COLUMN_HEIGHT
    end = min(HEIGHTS_S[1], float(times[-1])) if len(times) else HEIGHTS_S[0]
    for name in HEIGHTS:
        if name not in series:
            continue
        t = exp["t"]
        use = (t >= HEIGHTS_S[0]) & (t <= end)
        if not use.any():
            continue
        sim = np.interp(t[use], times, series[name])
        figures[f"{name}_mean_abs_error_m"] = float(np.nanmean(np.abs(sim - exp[name][use])))
        figures[f"{name}_compared_until_s"] = end
    return figures


def plot_probes(runs: list[tuple[str, np.ndarray, dict[str, np.ndarray]]], out_prefix) -> list:
    """``<prefix>pressure.png`` (P1 against the experiment, P2-P8 as simulated) and
    ``<prefix>heights.png`` (H1-H4 against the experiment), each run a line labelled as given.
    Returns the paths written."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    exp = experiment()
    written = []
    fig, axes = plt.subplots(4, 2, figsize=(10, 9), dpi=90, sharex=True)
    for ax, name in zip(axes.T.ravel(), PRESSURES, strict=True):
        if name == "P1":
            ax.plot(exp["t"], running_mean(exp["t"], exp["P1"], RUNNING_MEAN_S) / 1e3, color="k",
                    lw=1.0, label="experiment (5-ms mean)")
        for k, (label, t, series) in enumerate(runs):
            if name in series:
                p = np.nan_to_num(series[name], nan=0.0)
                ax.plot(t, running_mean(t, p, RUNNING_MEAN_S) / 1e3, lw=0.9, color=f"C{k}",
                        label=label)
        ax.set_title(name + ("" if name == "P1" else " (no experimental record)"), fontsize=9)
        ax.set_ylabel("p [kPa]")
        ax.set_xlim(0, 6)
    written.append(_finish(fig, axes, "SPHERIC Test 2: pressure on the box (5-ms running means)",
                           Path(f"{out_prefix}pressure.png")))

    fig, axes = plt.subplots(2, 2, figsize=(10, 6), dpi=90, sharex=True)
    for ax, name in zip(axes.ravel(), HEIGHTS, strict=True):
        ax.plot(exp["t"], exp[name], color="k", lw=1.0, label="experiment")
        for k, (label, t, series) in enumerate(runs):
            if name in series:
                ax.plot(t, series[name], lw=0.9, color=f"C{k}", label=label)
        ax.set_title(name, fontsize=9)
        ax.set_ylabel("H [m]")
        ax.set_xlim(0, 6)
    written.append(_finish(fig, axes, "SPHERIC Test 2: water heights",
                           Path(f"{out_prefix}heights.png")))
    return written


def _finish(fig, axes, title: str, path: Path) -> Path:
    """Legend, time axis and title on a grid of probe plots; written whole to ``path``."""
    import matplotlib.pyplot as plt

    axes[0][0].legend(fontsize=7)
    for ax in axes[-1]:
        ax.set_xlabel("t [s]")
    fig.suptitle(title, fontsize=10)
    fig.tight_layout()
    with written_whole(path) as tmp:
        fig.savefig(tmp)
    plt.close(fig)
    return path
