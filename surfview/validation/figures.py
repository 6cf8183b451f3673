"""A run's figures of merit from its sampled time series: the dam break's front against Martin &
Moyce (1952), still water against rho0 g (H - y), the board's tracking error and step response
(paper Table 1), and SPHERIC Test 2 against Kleefsman et al. (2005) (:mod:`.spheric2`). What
is sampled, and how, is :mod:`surfview.simulation.observables`'."""

from __future__ import annotations

import csv
from importlib import resources

import numpy as np

from ..scene.schema import SceneConfig
from .spheric2 import spheric2_figures


def martin_moyce() -> np.ndarray:
    """The experiment's surge front as rows (T, Z), from the bundled CSV."""
    text = (resources.files("surfview.data").joinpath("martin_moyce_1952_surge_front.csv")
            .read_text())
    rows = [r for r in csv.reader(line for line in text.splitlines() if not line.startswith("#"))]
    return np.array([[float(a), float(b)] for a, b in rows[1:]])


def scene_figures(config: SceneConfig, times: np.ndarray, series: dict[str, np.ndarray],
                  board=None) -> dict:
    """Figures of merit of the scene from its sampled time series (and, for the paper's error
    measure, the board's per-step record)."""
    figures: dict = {}
    if board is not None and len(times):
        figures.update(_board_figures(config, times, series, board))
    if config.observe.surge_front and len(times):
        figures.update(_dambreak_figures(config, times, series))
    if config.observe.hydrostatic_check and len(config.observe.pressure_probes) and len(times):
        figures.update(_hydrostatic_figures(config, times, series))
    if config.observe.experiment == "spheric2" and len(times):
        figures.update(spheric2_figures(times, series))
    return figures


def _dambreak_figures(config: SceneConfig, times, series) -> dict:
    block = config.fluid[0]
    a = block.max[0] - block.min[0]
    g = float(np.linalg.norm(config.physics.gravity))
    T = times * np.sqrt(2.0 * g / a)
    Z = series["front_x"] / a
    exp = martin_moyce()
    usable = exp[(exp[:, 0] <= min(3.0, T[-1])) & (exp[:, 0] >= T[0])]
    comparison = []
    for T_exp, Z_exp in usable:
        Z_sim = float(np.interp(T_exp, T, Z))
        comparison.append(dict(T=float(T_exp), Z_experiment=float(Z_exp), Z_simulated=Z_sim,
                               relative_error=abs(Z_sim - Z_exp) / Z_exp))
    figures = dict(column_width=a, column_height_initial=block.max[1] - block.min[1],
                   front_vs_martin_moyce=comparison)
    if comparison:
        figures["front_max_relative_error_T_le_3"] = max(c["relative_error"] for c in comparison)
        # The experiment's gate took time to open, so its front starts late; the time shift
        # that best aligns the two curves separates that delay from the front's speed.
        shifts = np.linspace(0.0, 0.5, 101)
        errors = [max(abs(np.interp(c["T"] - d, T, Z) - c["Z_experiment"]) / c["Z_experiment"]
                      for c in comparison) for d in shifts]
        best = int(np.argmin(errors))
        figures["front_release_delay_T"] = float(shifts[best])
        figures["front_max_relative_error_after_delay"] = float(errors[best])
    return figures


def _hydrostatic_figures(config: SceneConfig, times, series) -> dict:
    rho0 = config.physics.rho0
    g = float(np.linalg.norm(config.physics.gravity))
    surface = config.fluid[0].max[1]
    late = times >= times[0] + 0.75 * (times[-1] - times[0])
    probes = []
    for k, probe in enumerate(config.observe.pressure_probes):
        expected = rho0 * g * (surface - probe.point[1])
        measured = float(np.nanmean(series[probe.name or f"p_probe{k}"][late]))
        probes.append(dict(name=probe.name or f"p_probe{k}", point=list(probe.point),
                           expected_pa=expected, measured_pa=measured,
                           relative_error=abs(measured - expected) / expected))
    return dict(free_surface_y=surface, pressure_probes=probes,
                hydrostatic_max_relative_error=max(p["relative_error"] for p in probes))


SETTLING_BAND = 0.05  # m: the paper's best mean error is 0.0417 m


def step_response(times: np.ndarray, z: np.ndarray, z_target: float,
                  band: float = SETTLING_BAND) -> dict[str, float]:
    """Overshoot and settling time of the board's position Z(t) toward Z~, t >= 0.

    ``overshoot`` [m]: the farthest Z went past Z~, away from where it started (for a board that
    starts within ``band`` of Z~, the largest |Z - Z~|). ``settling_time`` [s]: the first time
    after which |Z - Z~| stays within ``band`` until the last sample; NaN if it is outside at the
    end.
    """
    after = times >= 0.0
    t, z = times[after], z[after]
    if len(t) == 0:
        return dict(overshoot=float("nan"), settling_time=float("nan"), settling_band=band)
    error = z - z_target
    approach = -np.sign(error[0]) if abs(error[0]) > band else 0.0
    overshoot = (float(max(0.0, (approach * error).max())) if approach
                 else float(np.abs(error).max()))
    outside = np.flatnonzero(np.abs(error) > band)
    if len(outside) == 0:
        settling = float(t[0])
    elif outside[-1] == len(t) - 1:
        settling = float("nan")
    else:
        settling = float(t[outside[-1] + 1])
    return dict(overshoot=overshoot, settling_time=settling, settling_band=band)


def _board_figures(config: SceneConfig, times, series, board) -> dict:
    figures = dict(z_start=board.z_start, z_end=float(series["z"][-1]),
                   displacement=float(series["z"][-1] - board.z_start),
                   max_distance_from_start=float(np.abs(series["z"] - board.z_start).max()))
    if board.controller is not None:
        figures.update(z_target=board.controller.z_target, mean_abs_error=board.mean_abs_error,
                       error_steps=board.error_steps,
                       **step_response(times, series["z"], board.controller.z_target))
    if "draft" in series:
        late = times >= times[0] + 0.75 * (times[-1] - times[0])
        surfer = board.gains.weight if config.surfer else 0.0  # W in force at the end
        g = float(np.linalg.norm(config.physics.gravity))
        width, _, length = board.extent
        # Archimedes for the box of particles: rho0 g A d = M g + W
        figures["draft"] = float(np.nanmean(series["draft"][late]))
        figures["draft_archimedes"] = ((board.board_mass + surfer / g)
                                       / (config.physics.rho0 * width * length))
    return figures
