"""The stability report of a scene before it runs (``surfview check``): time-step limits, the
Courant number of the chosen step, known-fragile settings, and the memory the run will need.

Warnings name the key, the value and a safer value; they do not stop a run. What stops it
(a fixed step past the binding limit, a scene without fluid, more memory than the machine has)
is listed in the report's ``problems``; the memory refusals raise :class:`NotRunnable` before
any large array exists.
"""

from __future__ import annotations

import os
from dataclasses import dataclass, field

import numpy as np

from ..control.ode_controller import integral_gain_limit
from ..errors import ConfigError
from ..physics.particles import FLUID
from ..scene import validate
from ..scene.schema import SceneConfig, Stepping
from . import timestep

# Below c = 10 u_max the density varies by more than (u/c)^2 = 1 %: the weak compressibility
# that WCSPH assumes (Monaghan 1994).
SOUND_SPEED_FACTOR = 10.0
# The measured edge of the semi-implicit Euler on the dam break: C = 1.49 ran, 1.60 diverged
# (docs/stability.md).
MEASURED_COURANT_EDGE = 1.5
# A body this much lighter than the water it displaces is accelerated by buoyancy at up to
# rho0/rho_b g: an explicit partitioned coupling (fluid force of the last step on the body)
# becomes unstable when the added mass exceeds the body's own by a large factor.
LIGHT_BODY_RATIO = 0.05
# A board thinner than this many smoothing lengths lets the kernel (2h) reach through it.
THIN_BOARD_H = 2.0
# A weight shift that saturates T within this pitch error [rad] acts as on/off on the SPH
# pitch's step-to-step jitter.
BANG_BANG_PITCH_ERROR = 0.01
# The paper's plant gain and the range of |mu| around it whose loop is not far off the design.
PAPER_MU = 5.0
MU_RANGE = (0.1, 1000.0)
# The plant gain k of dV/dt = -k (theta - theta_trim) that surf shows [1/s^2]: the least-squares
# slope of dV/dt against the observed pitch in each run of Table 1's sigma = 10 row, over means
# of 0.1 s (python studies/plant_gain.py); it bounds the outer integral's stable gains.
PLANT_GAIN_RANGE = (6.0, 12.6)
# A fixed step below this fraction of the binding limit costs steps for nothing.
SMALL_STEP_FRACTION = 0.1
# A run may take at most this share of the memory the machine has available.
MEMORY_SHARE = 0.8

# Bytes per particle of the arrays a run holds (surfview/physics/stepper.py, neighbours.py):
#   state  pos 24, vel 24, rho 8, mass 8, kind 1, ids 8, local 24                      = 97
#   step   acc 24, body_pressure 24, drho 8, p/rho^2 8, volume 8, three sums 24          = 96
#   grid   cell_of 8, order 8, sorted_pos 24, sorted_kind 1, count 4, solid_from 4      = 49
#   kept   the candidates' grid 49; the built particles' ids 8, indices now 8,
#          positions 24, kinds 1; the id -> index scratch 8 (VerletPairs)             = 98
#   pairs  4 per pair slot, two lists (the step's and the candidates') at the candidates'
#          capacity, 1.25 x the most candidates of a slot within 2h + 0.3h
#   reorder and resize briefly hold a second copy of state and step arrays            = 193
BYTES_PER_PARTICLE = 97 + 96 + 49 + 98 + 193
# with Antuono's diffusion or shifting: the kernel sums (13), the density gradient and the
# shift (3 each), 8 bytes each
MOMENT_BYTES_PER_PARTICLE = 19 * 8
BYTES_PER_PAIR_SLOT = 4
PAIR_LISTS = 2
PAIR_CAPACITY = 48  # what the candidates' capacity grows to in a block of water
# the grid's cell starts and fluid counts, and the candidates' grid's (cells of 1.15 h: 0.66
# as many)
BYTES_PER_CELL = 16 + 0.66 * 16
# The interpreter, numpy and numba's compiled kernels: a run of the 11,000-particle dam break
# peaks at 173 MB resident (/usr/bin/time -v surfview run dambreak --duration 0.05). The
# per-particle part is checked against the traced peak of the arrays in
# tests/simulation/test_stiff.py.
BASE_BYTES = 170e6


class NotRunnable(ConfigError):
    """The scene cannot run as configured; the message says which key and what to do."""


PROBLEM, WARNING, NOTE = "problem", "warning", "note"


@dataclass
class Finding:
    """What one check found: a problem stops the run, a warning does not, a note informs."""

    level: str
    key: str
    message: str


@dataclass
class StabilityReport:
    counts: dict[str, int]
    limits: timestep.StepLimits
    stepping: str
    dt: float
    cfl: float
    courant_number: float        # dt (c + u_max) / h of the chosen (or first adaptive) step
    memory_bytes: float
    memory_available: float | None
    warnings: list[Finding] = field(default_factory=list)
    notes: list[str] = field(default_factory=list)
    problems: list[str] = field(default_factory=list)  # why it cannot run, empty if it can

    @property
    def runnable(self) -> bool:
        return not self.problems


def available_memory() -> float | None:
    """Bytes the machine can still give (MemAvailable of /proc/meminfo), None if unknown."""
    try:
        with open("/proc/meminfo") as fh:
            for line in fh:
                if line.startswith("MemAvailable:"):
                    return float(line.split()[1]) * 1024.0
    except OSError:
        pass
    try:
        return float(os.sysconf("SC_AVPHYS_PAGES") * os.sysconf("SC_PAGE_SIZE"))
    except (ValueError, OSError, AttributeError):
        return None


def memory_estimate(config: SceneConfig, n_particles: int) -> float:
    """Bytes a run of ``n_particles`` will hold at its largest (see the table above)."""
    h = config.physics.h
    extent = np.asarray(config.domain.max) - np.asarray(config.domain.min) + 4.0 * h
    cells = float(np.prod(np.maximum(np.ceil(extent / h), 1)))
    # the pair lists' capacity follows the neighbours in the support: (h/dx)^3
    capacity = PAIR_CAPACITY * config.physics.smoothing_ratio**3
    moments = (MOMENT_BYTES_PER_PARTICLE if config.physics.density_diffusion == "antuono"
               or config.physics.shifting > 0.0 else 0)
    return (BASE_BYTES + n_particles * (BYTES_PER_PARTICLE + moments
                                        + PAIR_LISTS * BYTES_PER_PAIR_SLOT * capacity)
            + cells * BYTES_PER_CELL)


def fluid_count_estimate(config: SceneConfig) -> int:
    """Fluid particles the scene's blocks will hold, from their extents alone (before building)."""
    dx = config.physics.dx
    n = 0
    for block in config.fluid:
        extent = np.asarray(block.max) - np.asarray(block.min)
        n += int(np.prod(np.maximum(np.floor(extent / dx + 1e-9), 0)))
    return n


def refuse_if_too_large(config: SceneConfig) -> None:
    """Before any particle is built: refuse a scene whose fluid alone would not fit in memory."""
    refuse_if_short_of_memory(config, fluid_count_estimate(config))


def refuse_if_short_of_memory(config: SceneConfig, n_particles: int) -> None:
    """Refuse a run of ``n_particles`` that needs more than MEMORY_SHARE of the available
    memory."""
    available = available_memory()
    if available is None:
        return
    need = memory_estimate(config, n_particles)
    if need > MEMORY_SHARE * available:
        raise NotRunnable(_memory_message(config, need, available))


def _memory_message(config: SceneConfig, need: float, available: float) -> str:
    scale = (need / (0.5 * available)) ** (1.0 / 3.0)
    return (f"physics.h = {config.physics.h:g} m: the run needs about {need / 1e9:.1f} GB and "
            f"the machine has {available / 1e9:.1f} GB available; use physics.h="
            f"{config.physics.h * scale:.2g} or more (particles scale as 1/h^3 at a given "
            f"physics.smoothing_ratio, {config.physics.smoothing_ratio:g} here)")


@dataclass
class StepContext:
    """What every check reads: the scene, its estimated limits, its counts and the step it
    will take."""

    config: SceneConfig
    limits: timestep.StepLimits
    counts: dict[str, int]
    dt: float
    courant_number: float

    @property
    def binding(self) -> tuple[str, float]:
        return self.limits.binding

    @property
    def fixed(self) -> bool:
        return self.config.time.stepping == Stepping.FIXED


# -- checks that stop a run (problems) --------------------------------------------------------

def fixed_step_past_the_limit(ctx: StepContext) -> Finding | None:
    tm = ctx.config.time
    if ctx.fixed and ctx.dt > ctx.binding[1] and not tm.allow_unstable:
        try:
            timestep.check_fixed_step(ctx.config, ctx.limits)
        except timestep.UnstableTimeStep as err:
            return Finding(PROBLEM, "time.dt", str(err))
    return None


def short_of_memory(ctx: StepContext) -> Finding | None:
    need, available = memory_estimate(ctx.config, ctx.counts["total"]), available_memory()
    if available is not None and need > MEMORY_SHARE * available:
        return Finding(PROBLEM, "physics.h", _memory_message(ctx.config, need, available))
    return None


# -- checks that warn ------------------------------------------------------------------------

def sound_speed_too_low(ctx: StepContext) -> Finding | None:
    ph, u_max = ctx.config.physics, ctx.limits.u_max
    if u_max > 0 and ph.sound_speed < SOUND_SPEED_FACTOR * u_max:
        ratio = ph.sound_speed / u_max
        return Finding(WARNING, "physics.sound_speed",
                       f"physics.sound_speed = {ph.sound_speed:g} m/s is {ratio:.1f} x the "
                       f"largest expected speed {u_max:.2f} m/s: density varies by about "
                       f"(u/c)^2 = {100 / ratio**2:.1f} % instead of under 1 %; "
                       f"physics.sound_speed={SOUND_SPEED_FACTOR * u_max:.3g} or more keeps it "
                       f"weakly compressible (the time step then shrinks in proportion)")
    return None


def unstable_step_allowed(ctx: StepContext) -> Finding | None:
    name, binding = ctx.binding
    if ctx.fixed and ctx.config.time.allow_unstable and ctx.dt > binding:
        return Finding(WARNING, "time.dt",
                       f"time.dt = {ctx.dt:g} s is {ctx.dt / binding:.2f} x the {name} limit and "
                       f"runs only because time.allow_unstable is set; the dam break diverges "
                       f"from a Courant number of about {MEASURED_COURANT_EDGE:g} (this step: "
                       f"{ctx.courant_number:.2f})")
    return None


def cfl_past_the_edge(ctx: StepContext) -> Finding | None:
    cfl = ctx.config.time.cfl
    if cfl > MEASURED_COURANT_EDGE:
        return Finding(WARNING, "time.cfl",
                       f"time.cfl = {cfl:g} is past the measured edge of about "
                       f"{MEASURED_COURANT_EDGE:g} (dam break); 0.6 keeps a factor two of margin")
    return None


def board_too_light(ctx: StepContext) -> Finding | None:
    config, ph = ctx.config, ctx.config.physics
    volume = ctx.counts.get("board", 0) * ph.dx**3
    if config.board is None or volume == 0:
        return None
    carried = (config.surfer.weight / config.physics.weight_gravity
               if config.surfer is not None and config.surfer.carried else 0.0)
    density = config.board.density + carried / volume
    if density < LIGHT_BODY_RATIO * ph.rho0:
        return Finding(WARNING, "board.density",
                       f"board.density = {config.board.density:g} kg/m^3 (with the surfer "
                       f"{density:.3g}) is {ph.rho0 / density:.0f} x lighter than the water it "
                       f"displaces: buoyancy accelerates it at up to {ph.rho0 / density:.0f} g "
                       f"and the explicit fluid-body coupling may oscillate; "
                       f"board.density={LIGHT_BODY_RATIO * ph.rho0:g} or more is safe")
    return None


def board_too_thin(ctx: StepContext) -> Finding | None:
    board, h = ctx.config.board, ctx.config.physics.h
    if board is None or ctx.counts.get("board", 0) == 0:
        return None
    thinnest = min(board.size)
    if thinnest < THIN_BOARD_H * h:
        return Finding(WARNING, "board.size",
                       f"board.size = {list(board.size)}: {thinnest:g} m is thinner than "
                       f"{THIN_BOARD_H:g} x physics.h = {THIN_BOARD_H * h:g} m; "
                       f"the fluid's kernel reaches through it")
    return None


def plant_gain_far_from_the_paper(ctx: StepContext) -> Finding | None:
    c = ctx.config.controller
    if c is not None and not MU_RANGE[0] <= abs(c.mu) <= MU_RANGE[1]:
        return Finding(WARNING, "controller.mu",
                       f"controller.mu = {c.mu:g}: a = 60/mu = {60 / c.mu:.3g} rad/(m s); the "
                       f"controller's eigenvalues stay -6, -3 +/- i only on the paper's plant, "
                       f"and a gain this far from the plant's ({PAPER_MU:g} in the paper) makes "
                       f"the real loop much faster or slower than designed")
    return None


def integral_gain_past_the_limit(ctx: StepContext) -> Finding | None:
    c = ctx.config.controller
    if c is None or c.integral <= 0.0:
        return None
    k_low, k_high = PLANT_GAIN_RANGE
    limit = integral_gain_limit(c.mu, k_low)
    if c.integral < limit:
        return None
    return Finding(WARNING, "controller.integral",
                   f"controller.integral = {c.integral:g} 1/s: with mu = {c.mu:g} the loop with "
                   f"the integral is unstable on dV/dt = -k theta for k_I >= 41 k / (12 mu) = "
                   f"{limit:.3g} 1/s at k = {k_low:g} 1/s^2 "
                   f"({integral_gain_limit(c.mu, k_high):.3g} at k = {k_high:g}, the plant gains "
                   f"surf shows); keep it below {limit:.3g}")


def target_outside_the_water(ctx: StepContext) -> Finding | None:
    config = ctx.config
    c = config.controller
    if c is None:
        return None
    region = config.free_boundary or config.domain
    z_lo, z_hi = region.min[2], region.max[2]
    if not z_lo <= c.z_target <= z_hi:
        return Finding(WARNING, "controller.z_target",
                       f"controller.z_target = {c.z_target:g} m lies outside the water, z in "
                       f"[{z_lo:g}, {z_hi:g}] m: the controller will drive the board toward it "
                       f"until the board leaves the domain")
    return None


def cap_below_the_trim(ctx: StepContext) -> Finding | None:
    c = ctx.config.controller
    if c is not None and c.theta_max < c.theta_target:
        return Finding(WARNING, "controller.theta_max",
                       f"controller.theta_max = {c.theta_max:g} rad is below theta~ = "
                       f"{c.theta_target:g}: the target inclination is capped before it can "
                       f"reach the trim")
    return None


# -- notes -----------------------------------------------------------------------------------

def step_far_below_the_limit(ctx: StepContext) -> Finding | None:
    name, binding = ctx.binding
    if ctx.fixed and ctx.dt < SMALL_STEP_FRACTION * binding:
        return Finding(NOTE, "time.dt", f"time.dt = {ctx.dt:g} s is {ctx.dt / binding:.2f} x the "
                       f"{name} limit: stable, but {binding / ctx.dt:.0f} x more steps than "
                       f"needed")
    return None


def weight_shift_bang_bang(ctx: StepContext) -> Finding | None:
    c = ctx.config.controller
    if c is not None and c.sigma * BANG_BANG_PITCH_ERROR >= 0.5:
        return Finding(NOTE, "controller.sigma",
                       f"controller.sigma = {c.sigma:g}: T saturates for a pitch error of "
                       f"{0.5 / c.sigma:.3g} rad; the weight shift is bang-bang")
    return None


def lattice_neighbours(smoothing_ratio: float) -> int:
    """Neighbours of a particle inside a full lattice of spacing dx that its kernel reaches:
    lattice points (other than its own) closer than 2h = 2 smoothing_ratio dx. (The cubic
    spline is zero at 2h, so points exactly there count for nothing.)"""
    reach = 2.0 * smoothing_ratio
    k = np.arange(-int(np.floor(reach)), int(np.floor(reach)) + 1)
    i, j, m = np.meshgrid(k, k, k, indexing="ij")
    return int((i * i + j * j + m * m < reach * reach - 1e-9).sum()) - 1


def kernel_at_the_spacing(ctx: StepContext) -> Finding | None:
    ph = ctx.config.physics
    ratio = ph.smoothing_ratio
    which = "the paper's choice" if ratio == 1.0 else "the paper's is 1"
    return Finding(NOTE, "physics.smoothing_ratio",
                   f"h/dx = {ratio:g} ({which}): h = {ph.h:g} m, particles {ph.dx:.4g} m apart; "
                   f"the kernel reaches 2h, {lattice_neighbours(ratio)} neighbours inside the "
                   f"water")


CHECKS = (fixed_step_past_the_limit, short_of_memory, sound_speed_too_low, unstable_step_allowed,
          cfl_past_the_edge, step_far_below_the_limit, board_too_light, board_too_thin,
          weight_shift_bang_bang, plant_gain_far_from_the_paper, integral_gain_past_the_limit,
          target_outside_the_water, cap_below_the_trim, kernel_at_the_spacing)


def stability_report(config: SceneConfig, pos: np.ndarray, vel: np.ndarray, kind: np.ndarray,
                     counts: dict[str, int]) -> StabilityReport:
    """Everything :mod:`surfview.cli`'s ``check`` prints, from the built particles: each of
    :data:`CHECKS` in turn, with the scene's own refusals (:mod:`surfview.scene.validate`)."""
    ph, tm = config.physics, config.time
    lim = timestep.estimate_limits(config, pos, vel, kind == FLUID)
    dt = tm.dt if tm.stepping == Stepping.FIXED else lim.binding[1]
    courant_number = dt * (ph.sound_speed + lim.u_max) / ph.h
    report = StabilityReport(counts=counts, limits=lim, stepping=tm.stepping, dt=dt, cfl=tm.cfl,
                             courant_number=courant_number,
                             memory_bytes=memory_estimate(config, counts["total"]),
                             memory_available=available_memory())
    report.problems += validate.scene_problems(config)
    if counts["fluid"] == 0 and config.fluid:
        report.problems.append(validate.NO_FLUID_LEFT)
    ctx = StepContext(config, lim, counts, dt, courant_number)
    for check in CHECKS:
        finding = check(ctx)
        if finding is None:
            continue
        if finding.level == PROBLEM:
            report.problems.append(finding.message)
        elif finding.level == WARNING:
            report.warnings.append(finding)
        else:
            report.notes.append(finding.message)
    return report


def format_report(config: SceneConfig, report: StabilityReport) -> list[str]:
    """The lines ``surfview check`` prints."""
    c = report.counts
    lim = report.limits
    parts = [f"{c[k]} {k}" for k in ("fluid", "wall", "board", "ghost") if c.get(k)]
    lines = [f"scene {config.scene.name}: {' + '.join(parts) or 'no'} particles = {c['total']}"]
    if report.memory_available is not None:
        lines.append(f"memory: about {report.memory_bytes / 1e6:.0f} MB needed, "
                     f"{report.memory_available / 1e9:.1f} GB available")
    else:
        lines.append(f"memory: about {report.memory_bytes / 1e6:.0f} MB needed")
    ph = config.physics
    lines.append(f"time step limits (h = {ph.h:g} m, c = {ph.sound_speed:g} m/s, "
                 f"u_max ~ {lim.u_max:.2f} m/s, a_max ~ {lim.a_max:.2f} m/s^2):")
    name, value = lim.binding
    explain = {"courant": f"time.cfl h/(c + u_max), time.cfl = {report.cfl:g}",
               "force": "0.25 sqrt(h/a_max)",
               "viscous": f"0.125 h^2/nu, nu = alpha h c/10, alpha = {ph.viscosity_alpha:g}"}
    for key in ("courant", "force", "viscous"):
        mark = "  <- binding" if key == name else ""
        lines.append(f"  {key:8s} {getattr(lim, key):.4g} s  ({explain[key]}){mark}")
    if report.stepping == Stepping.ADAPTIVE:
        lines.append(f"stepping adaptive: first dt = {value:.4g} s, Courant number "
                     f"{report.courant_number:.2f}; later steps follow the measured speeds")
    else:
        lines.append(f"stepping fixed: dt = {report.dt:g} s = {report.dt / value:.2f} x the {name} "
                     f"limit (margin {value / report.dt:.2f} x); Courant number "
                     f"dt (c + u_max)/h = {report.courant_number:.2f}, measured edge ~ "
                     f"{MEASURED_COURANT_EDGE:g}")
    for w in report.warnings:
        lines.append(f"warning [{w.key}]: {w.message}")
    for note in report.notes:
        lines.append(f"note: {note}")
    return lines
