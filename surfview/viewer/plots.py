"""The viewer's live plots: the controller's (Z and Z~, |Z - Z~|, theta, T) and the probes'.

Each plot is a viser uPlot fed from the run's sampled series (:meth:`LiveRun.history`), at most
:data:`PLOT_POINTS` points. Z(t) and |Z - Z~| also show the last earlier branch of the run
(:meth:`LiveRun.earlier_branches`) as a faded line beside the present one, on one time axis.
"""

from __future__ import annotations

import numpy as np

PROBE_COLORS = ("#1f77b4", "#ff7f0e", "#2ca02c", "#d62728", "#9467bd", "#8c564b", "#e377c2",
                "#7f7f7f")
PLOT_POINTS = 1500  # the live plots show at most this many samples (evenly thinned)
FADED = "rgba(120, 120, 120, 0.55)"  # an earlier branch's line


class LivePlots:
    """The plots of one run's panel, by name: ``position``, ``error``, ``inclination``,
    ``weight`` (a controller), ``probe_pressure``, ``probe_height`` (probes: (handle, names))."""

    def __init__(self, gui):
        self.gui = gui
        self.handles: dict[str, object] = {}

    def add_controller_plots(self) -> None:
        import viser.uplot as uplot

        empty = np.zeros(1)
        specs = {
            "position": ("Z(t) and Z̃ [m]", ("Z", "#1f77b4", 2), ("Z̃", "#d62728", 2),
                         ("Z, earlier branch", FADED, 1.5)),
            "error": ("|Z − Z̃| [m]", ("|Z − Z̃|", "#ff7f0e", 2),
                      ("|Z − Z̃|, earlier branch", FADED, 1.5)),
            "inclination": ("θ (target) and θ̂ (observed) [rad]", ("θ", "#2ca02c", 2),
                            ("θ̂", "#9467bd", 2)),
            "weight": ("T (weight ratio on the nose)", ("T", "#8c564b", 2)),
        }
        for key, (title, *series) in specs.items():
            self.handles[key] = self.gui.add_uplot(
                data=(empty, *[empty for _ in series]),
                series=(uplot.Series(label="t [s]"),
                        *[uplot.Series(label=name, stroke=color, width=width)
                          for name, color, width in series]),
                title=title, aspect=2.0, legend=uplot.Legend(show=True))

    def add_probe_plots(self, pressures: list[str], heights: list[str]) -> None:
        """One plot of the pressure probes [kPa] and one of the height probes [m], a line each,
        named as the scene names them."""
        import viser.uplot as uplot

        empty = np.zeros(1)
        for key, title, names in (("probe_pressure", "pressure at the probes [kPa]", pressures),
                                  ("probe_height", "water height at the probes [m]", heights)):
            if not names:
                continue
            colors = [PROBE_COLORS[k % len(PROBE_COLORS)] for k in range(len(names))]
            handle = self.gui.add_uplot(
                data=(empty, *[empty for _ in names]),
                series=(uplot.Series(label="t [s]"),
                        *[uplot.Series(label=n, stroke=c, width=1.5)
                          for n, c in zip(names, colors, strict=True)]),
                title=title, aspect=2.0, legend=uplot.Legend(show=True))
            self.handles[key] = (handle, names)

    def update(self, hist: dict[str, np.ndarray], earlier: dict[str, np.ndarray] | None) -> None:
        """Draw ``hist`` (the run's series by column) and, on Z and |Z - Z~|, ``earlier`` (an
        earlier branch's, or None)."""
        t = hist.get("t")
        if t is None or len(t) < 2:
            return
        if "position" in self.handles:
            grid, now, then = _one_axis(hist, earlier)
            self.handles["position"].data = (grid, now("z"), now("z_target"), then("z"))
            self.handles["error"].data = (grid, now("abs_error"), then("abs_error"))
            self.handles["inclination"].data = (grid, now("theta_target"),
                                                now("theta_observed"))
            self.handles["weight"].data = (grid, now("T"))
        pick = np.unique(np.linspace(0, len(t) - 1, min(len(t), PLOT_POINTS)).astype(int))
        for key, scale in (("probe_pressure", 1e-3), ("probe_height", 1.0)):
            if key in self.handles:
                handle, names = self.handles[key]
                handle.data = (t[pick], *[_column(hist, n, len(t))[pick] * scale for n in names])


def _column(hist: dict[str, np.ndarray], key: str, n: int) -> np.ndarray:
    values = hist.get(key)
    if values is not None and len(values) == n:
        return np.asarray(values, dtype=float)
    return np.full(n, np.nan)


def _one_axis(hist: dict[str, np.ndarray], earlier: dict[str, np.ndarray] | None):
    """A time axis of at most :data:`PLOT_POINTS` for the present series and the earlier
    branch's, and a reader of each on it (NaN, a gap in the line, where a series has no
    sample)."""
    t = np.asarray(hist["t"], dtype=float)
    t_then = np.asarray(earlier["t"], dtype=float) if earlier and len(earlier.get("t", ())) \
        else np.zeros(0)
    end = max(t[-1], t_then[-1] if len(t_then) else t[-1])
    if not len(t_then):
        pick = np.unique(np.linspace(0, len(t) - 1, min(len(t), PLOT_POINTS)).astype(int))
        grid = t[pick]
        return grid, lambda key: _column(hist, key, len(t))[pick], \
            lambda key: np.full(len(grid), np.nan)
    grid = np.linspace(min(t[0], t_then[0]), end, PLOT_POINTS)

    def on_grid(series: dict[str, np.ndarray], times: np.ndarray, key: str) -> np.ndarray:
        values = _column(series, key, len(times))
        out = np.interp(grid, times, values)
        out[(grid < times[0]) | (grid > times[-1])] = np.nan
        return out

    return (grid, lambda key: on_grid(hist, t, key),
            lambda key: on_grid(earlier, t_then, key))
