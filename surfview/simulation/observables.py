"""What a run measures: time-series observables sampled from the state, and the scene's figures.

Only what the scene asks for (``observe`` section) is measured:

* always: ``kinetic_energy`` [J], ``max_speed`` [m/s], ``min_density``/``max_density`` [kg/m^3];
* ``observe.surge_front``: ``front_x`` [m], the distance of the surge front from the wall behind
  the first fluid block (the outermost fluid particle's centre plus half a spacing, so that the
  column at rest reads exactly its width a), and ``column_height`` [m] at that wall; figures
  compare ``front_x``/a with Martin & Moyce (1952) in T = t sqrt(2g/a);
* ``observe.pressure_probes``: one column per probe [Pa], named as the probe names it (P1 ...,
  else ``p_probe<k>``): the Shepard-normalised SPH interpolation sum_j p_j W_j V_j /
  sum_j W_j V_j over the fluid (:mod:`surfview.physics.interpolation`). A probe on a solid's
  surface (``normal`` given) is sampled ``standoff`` smoothing lengths out along the normal, where
  the fluid covers most of the kernel's reach (on the surface itself half of it lies in the
  solid, which holds no fluid pressure, and the few wet neighbours make the estimate noisy), and
  carried back to the surface by the hydrostatic term rho0 g.(x_surface - x_sample), the same
  term Adami et al. (2012) use to extrapolate the pressure into a wall. With
  ``observe.hydrostatic_check`` the figures compare the mean over the last quarter of the run
  with rho0 g (H - y). A probe whose sampling point has a fluid fraction below 1/2 (the free
  surface's) is dry: NaN, an empty cell in timeseries.csv;
* ``observe.height_probes``: one column per vertical line [m], the water's height above the
  line's bottom where the fluid fraction sum_j W_j V_j first drops below 1/2 going up (sampled
  every h/4);
* ``observe.experiment: spheric2``: the figures compare P1 and H1-H4 with Kleefsman et al.
  (2005) (:mod:`surfview.validation.spheric2`), and ``surge_run`` [m] is how far the surge
  front has run from the door (the first fluid block's -x face): the 21st-smallest x of the
  fluid, so that single spray particles ahead of the tongue do not count.
"""

from __future__ import annotations

import math
import re

import numpy as np

from ..errors import ConfigError
from ..physics import interpolation
from ..physics.particles import FLUID
from ..physics.stepper import Stepper
from ..scene.schema import SceneConfig

HEIGHT_SAMPLES_PER_H = 4  # a height probe samples the fluid fraction every h/4
SURGE_SPRAY_PARTICLES = 20  # fluid particles ahead of the surge's front that may be spray


class Observables:
    """Samples the observables a scene names; ``columns`` lists them in output order."""

    def __init__(self, config: SceneConfig, board=None):
        self.config = config
        self.board = board
        obs = config.observe
        self.columns = ["kinetic_energy", "max_speed", "min_density", "max_density", "particles",
                        "fluid_particles"]
        if board is not None:
            self.columns += board.columns()
            if self.floating:
                self.columns += ["surface_y", "draft"]
        if obs.surge_front:
            if not config.fluid:
                raise ValueError("observe.surge_front needs at least one fluid block")
            self.columns += ["front_x", "column_height"]
        if obs.experiment == "spheric2":
            if not config.fluid:
                raise ValueError("observe.experiment: spheric2 needs the column as a fluid block")
            self.columns += ["surge_run"]
        self.pressure_names = [p.name or f"p_probe{k}" for k, p in enumerate(obs.pressure_probes)]
        self.height_names = [p.name or f"h_probe{k}" for k, p in enumerate(obs.height_probes)]
        self._check_probe_names()
        self._pressure_samples, self._pressure_shift = self._pressure_sampling()
        self._height_lines = self._height_sampling()
        self.columns += self.pressure_names + self.height_names

    def _check_probe_names(self) -> None:
        taken = {"t", *self.columns}  # t: the time column every row starts with
        for section, names in (("pressure_probes", self.pressure_names),
                               ("height_probes", self.height_names)):
            for k, name in enumerate(names):
                key = f"observe.{section}.{k}.name"
                if not re.fullmatch(r"[A-Za-z][A-Za-z0-9_]*", name):
                    raise ConfigError(f"{key} = {name!r}: a column name must start with a letter "
                                      f"and hold only letters, digits and _ (P1, H2, ...)")
                if name in taken:
                    raise ConfigError(f"{key} = {name!r}: another column of timeseries.csv has "
                                      f"this name already; give each probe its own")
                taken.add(name)

    def _pressure_sampling(self) -> tuple[np.ndarray, np.ndarray]:
        """Where each pressure probe is sampled, and the hydrostatic term rho0 g.(x - x_sample)
        that carries the sampled pressure back to the probe's point."""
        ph = self.config.physics
        points, shifts = [], []
        for k, probe in enumerate(self.config.observe.pressure_probes):
            point = np.asarray(probe.point, dtype=np.float64)
            normal = np.asarray(probe.normal, dtype=np.float64)
            length = float(np.linalg.norm(normal))
            if length == 0.0:
                points.append(point)
                shifts.append(0.0)
                continue
            if length < 0.5:
                raise ConfigError(f"observe.pressure_probes.{k}.normal = {list(probe.normal)}: "
                                  f"give the surface's outward normal as a unit vector, e.g. "
                                  f"[1, 0, 0], or [0, 0, 0] for a point inside the water")
            sample = point + probe.standoff * ph.h * normal / length
            points.append(sample)
            shifts.append(ph.rho0 * float(np.dot(ph.gravity, point - sample)))
        return np.array(points, dtype=np.float64).reshape(-1, 3), np.array(shifts)

    def _height_sampling(self) -> dict | None:
        probes = self.config.observe.height_probes
        if not probes:
            return None
        for k, probe in enumerate(probes):
            if probe.top <= probe.bottom:
                raise ConfigError(f"observe.height_probes.{k}.top = {probe.top:g}: must lie above "
                                  f"its bottom = {probe.bottom:g} m")
        dy = self.config.physics.h / HEIGHT_SAMPLES_PER_H
        length = max(p.top - p.bottom for p in probes)
        return dict(xz=np.array([[p.x, p.z] for p in probes], dtype=np.float64),
                    bottom=np.array([p.bottom for p in probes], dtype=np.float64),
                    top=np.array([p.top - p.bottom for p in probes]),
                    dy=dy, samples=int(math.ceil(length / dy)))

    def sample(self, stepper: Stepper) -> dict[str, float]:
        energy, speed2, low, high, count = stepper.fluid_summary()
        out = {
            "kinetic_energy": float(energy),
            "max_speed": float(math.sqrt(speed2)),
            "min_density": float(low),
            "max_density": float(high),
            "particles": float(stepper.n),
            "fluid_particles": float(count),  # what inflow and outflow must balance
        }
        if self.board is not None:
            out.update(self.board.sample())
        spheric2 = self.config.observe.experiment == "spheric2"
        if not (self.floating or self.config.observe.surge_front or self.pressure_names
                or self.height_names or spheric2):
            return out  # (on the cuda backend: no whole host copy of the particles)
        s = stepper.state
        fluid = s.kind == FLUID
        if self.floating:
            out.update(self._draft(s.pos[fluid]))
        if self.config.observe.surge_front:
            out.update(self._surge_front(s.pos[fluid]))
        if spheric2:
            out["surge_run"] = self._surge_run(s.pos[fluid])
        if self.pressure_names or self.height_names:
            out.update(self._probes(stepper, fluid))
        return out

    def _probes(self, stepper: Stepper, fluid: np.ndarray) -> dict[str, float]:
        s = stepper.state
        h = self.config.physics.h
        pos = np.ascontiguousarray(s.pos[fluid])
        volume = s.mass[fluid] / s.rho[fluid]
        out: dict[str, float] = {}
        if self.pressure_names:
            p = interpolation.shepard_interpolate(self._pressure_samples, pos,
                                                  stepper.pressure()[fluid], volume, h,
                                                  wet_fraction=interpolation.SURFACE_FRACTION)
            out.update(zip(self.pressure_names, (p + self._pressure_shift).tolist(), strict=True))
        lines = self._height_lines
        if lines is not None:
            phi = interpolation.fraction_on_lines(lines["xz"], lines["bottom"], lines["dy"],
                                                  lines["samples"], pos, volume, h)
            heights = np.minimum(interpolation.surface_heights(phi, lines["dy"]), lines["top"])
            out.update(zip(self.height_names, heights.tolist(), strict=True))
        return out

    @property
    def floating(self) -> bool:
        """A board in still water: its draft is measured."""
        return self.board is not None and self.config.inflow is None

    def kinetic_energy(self, stepper: Stepper) -> float:
        return float(stepper.fluid_summary()[0])

    def _draft(self, pos: np.ndarray) -> dict[str, float]:
        """Depth of the board's bottom below the free surface, the surface taken as the mean
        top of the fluid columns more than 3h beyond the board's footprint."""
        dx = self.config.physics.dx
        body = self.board.body
        size = np.asarray(self.config.board.size)
        reach = 0.5 * max(size[0], size[2]) + 3 * self.config.physics.h  # past the board's kernel
        far = np.hypot(pos[:, 0] - body.position[0], pos[:, 2] - body.position[2]) > reach
        if not far.any():
            return {"surface_y": float("nan"), "draft": float("nan")}
        cols = np.floor(pos[far][:, [0, 2]] / dx).astype(np.int64)
        _, inverse = np.unique(cols, axis=0, return_inverse=True)
        tops = np.full(inverse.max() + 1, -np.inf)
        np.maximum.at(tops, inverse.ravel(), pos[far][:, 1])
        surface = float(tops.mean() + 0.5 * dx)
        bottom = float(body.world(self.board.bottom_local())[:, 1].min())
        return {"surface_y": surface, "draft": surface - bottom}

    def _surge_run(self, pos: np.ndarray) -> float:
        """How far the surge has run from the door at the first block's -x face (SPHERIC
        Test 2's column), the front taken as the 21st-smallest x of the fluid."""
        if len(pos) == 0:
            return float("nan")
        k = min(SURGE_SPRAY_PARTICLES, len(pos) - 1)
        return float(self.config.fluid[0].min[0] - np.partition(pos[:, 0], k)[k])

    def _surge_front(self, pos: np.ndarray) -> dict[str, float]:
        dx = self.config.physics.dx
        wall_x = self.config.fluid[0].min[0]
        if not len(pos):
            return {"front_x": float("nan"), "column_height": float("nan")}
        front = float(pos[:, 0].max() + 0.5 * dx - wall_x)
        near_wall = pos[:, 0] < wall_x + dx
        floor_y = self.config.fluid[0].min[1]
        height = float(pos[near_wall, 1].max() + 0.5 * dx - floor_y) if near_wall.any() else 0.0
        return {"front_x": front, "column_height": height}
