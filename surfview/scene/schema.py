"""The typed scene configuration: every parameter declared once, with unit, range and meaning.

The YAML loader, the command-line ``--set`` overrides and ``surfview config --describe`` all
read these declarations; nothing else defines what a key means or which values it admits.

A section is a dataclass whose fields are made with :func:`param`; a field whose type is another
section nests it, and ``list[Section]`` holds any number of them (fluid blocks, walls). The
dotted key of a parameter mirrors the YAML: ``physics.sound_speed``, ``fluid.0.max``.
"""

from __future__ import annotations

import dataclasses
import math
import typing
from dataclasses import dataclass, field
from enum import StrEnum
from functools import cache
from typing import Any

Vec2 = tuple[float, float]
Vec3 = tuple[float, float, float]
STANDARD_GRAVITY = 9.81  # m/s^2


class Stepping(StrEnum):
    """``time.stepping``: how each step's dt is chosen."""

    FIXED = "fixed"
    ADAPTIVE = "adaptive"


class Backend(StrEnum):
    """``physics.backend``: where the fluid step runs."""

    CPU = "cpu"
    CUDA = "cuda"


class HoldMode(StrEnum):
    """``relaxation.hold``: how the board is held while the water settles (the names of
    :class:`surfview.physics.rigid_body.Hold` a scene may choose)."""

    FLOATING = "floating"
    FIXED = "fixed"


def param(
    default: Any,
    *,
    doc: str,
    unit: str = "",
    gt: float | None = None,
    ge: float | None = None,
    lt: float | None = None,
    le: float | None = None,
    choices: tuple[str, ...] | None = None,
    nonzero: bool = False,
    label: str = "",
    live: tuple[float, float, float] | None = None,
    log_scale: bool = False,
    live_if: tuple[str, str] | None = None,
) -> Any:
    """Declare one parameter: its default, meaning, unit and admissible range.

    ``gt``/``ge``/``lt``/``le`` bound numbers (and each component of a vector); ``choices`` lists
    the names a string may take. ``live = (min, max, step)`` marks a parameter that may change
    while the scene runs (a viewer slider over that range, ``log_scale`` for one spanning decades;
    ``label`` names it there); a live change outside that range is refused. ``live_if = (name,
    value)`` makes it live only while the sibling parameter ``name`` has that value (the PID gains
    only when ``controller.law`` is pid).
    """
    meta = dict(doc=doc, unit=unit, gt=gt, ge=ge, lt=lt, le=le, choices=choices, nonzero=nonzero,
                label=label, live=live, log_scale=log_scale, live_if=live_if)
    if isinstance(default, (list, dict)):
        return field(default_factory=lambda: _copy(default), metadata=meta)
    return field(default=default, metadata=meta)


def section(cls: type, *, doc: str) -> Any:
    """Declare a nested section (a dataclass) with its default instance."""
    return field(default_factory=cls, metadata=dict(doc=doc, section=True))


def optional(cls: type, *, doc: str) -> Any:
    """Declare a section that a scene may leave out (then it is None: nothing is built)."""
    return field(default=None, metadata=dict(doc=doc, section=True, optional_of=cls))


def _copy(value: Any) -> Any:
    if isinstance(value, list):
        return [_copy(v) for v in value]
    if isinstance(value, dict):
        return {k: _copy(v) for k, v in value.items()}
    return value


def describe_range(meta: dict) -> str:
    """A human-readable statement of what a parameter admits, e.g. ``> 0`` or ``one of a, b``."""
    if meta.get("choices"):
        return "one of " + ", ".join(meta["choices"])
    parts = []
    for key, sym in (("gt", ">"), ("ge", ">="), ("lt", "<"), ("le", "<=")):
        if meta.get(key) is not None:
            parts.append(f"{sym} {meta[key]:g}")
    if meta.get("nonzero"):
        parts.append("not 0")
    return " and ".join(parts) if parts else "any finite value"


def in_range(value: float, meta: dict) -> bool:
    """True when ``value`` satisfies the numeric bounds declared in ``meta``."""
    if not math.isfinite(value):
        return False
    checks = (
        ("gt", lambda b: value > b),
        ("ge", lambda b: value >= b),
        ("lt", lambda b: value < b),
        ("le", lambda b: value <= b),
    )
    if meta.get("nonzero") and value == 0:
        return False
    return all(meta.get(k) is None or ok(meta[k]) for k, ok in checks)


# --------------------------------------------------------------------------------------------
# Sections
# --------------------------------------------------------------------------------------------


@dataclass
class SceneInfo:
    name: str = param("unnamed", doc="short name of the scene, used in output file names")
    description: str = param("", doc="one line saying what the scene shows")


@dataclass
class PhysicsConfig:
    h: float = param(
        0.02, unit="m", gt=0.0, le=1.0,
        doc="smoothing length of the cubic spline (support 2h); particles sit on a grid of "
        "spacing dx = h / smoothing_ratio (the paper's dx = h)",
    )
    smoothing_ratio: float = param(
        1.0, ge=1.0, le=2.5,
        doc="h / dx, the smoothing length over the particle spacing: 1 is the paper's (26 "
        "lattice neighbours within 2h); most SPH codes use 1.2-2 (80 at 1.3, 146 at 1.6). At a "
        "given h a larger ratio puts ratio^3 more particles of mass rho0 dx^3 in the same "
        "kernel; spheric2 runs at 1.6 (docs/smoothing-ratio.md)",
    )
    rho0: float = param(1000.0, unit="kg/m^3", gt=0.0, doc="reference density (Tait EOS)")
    sound_speed: float = param(
        20.0, unit="m/s", gt=0.0, le=1.0e4,
        doc="artificial speed of sound c of the Tait EOS; keep it >= 10x the fastest flow",
    )
    gamma: float = param(7.0, gt=1.0, le=20.0, doc="Tait exponent; 7 for water-like fluids")
    gravity: Vec3 = param([0.0, -9.81, 0.0], unit="m/s^2", doc="body force per unit mass (y is up)")
    viscosity_alpha: float = param(
        0.05, ge=0.0, le=1.0,
        doc="Monaghan artificial viscosity alpha (linear term); the paper's fluid is inviscid "
        "apart from this numerical viscosity",
    )
    wall_viscosity: float = param(
        1.0, ge=0.0, le=1.0,
        doc="factor on the artificial viscosity between fluid and walls or board: 1 acts as "
        "wall friction, 0 is free slip (DualSPHysics' ViscoBoundFactor)",
    )
    viscosity_beta: float = param(
        0.0, ge=0.0, le=2.0, doc="Monaghan artificial viscosity beta (quadratic term, for shocks)"
    )
    scheme: str = param(
        "monaghan", choices=("monaghan", "riemann"),
        doc="monaghan: the paper's momentum with artificial viscosity and density diffusion; "
        "riemann: Zhang, Hu & Adams (2017), a low-dissipation Riemann solver per pair and at "
        "the walls, which reads no viscosity_*, wall_viscosity, density_diffusion or delta "
        "(cpu backend only)",
    )
    density_diffusion: str = param(
        "fourtakas", choices=("none", "molteni", "fourtakas", "antuono"),
        doc="delta-SPH density diffusion: none, Molteni & Colagrossi (2009), Fourtakas et al. "
        "(2019), which leaves a hydrostatic column untouched, or Antuono et al. (2010), any "
        "linear density field (renormalised gradients: a pass more a step; cpu backend only)",
    )
    delta: float = param(0.1, ge=0.0, le=1.0, doc="delta-SPH coefficient")
    shifting: float = param(
        0.0, ge=0.0, le=10.0,
        doc="particle shifting coefficient A (Lind et al. 2012; DualSPHysics' ShiftCoef is -A, "
        "2 by default): each step moves a fluid particle by -A h |u| dt grad C toward where the "
        "particles are sparser, not out of a free surface; 0: none (a pass more a step; cpu "
        "backend only)",
    )
    backend: str = param(
        Backend.CPU.value, choices=tuple(m.value for m in Backend),
        doc="where the fluid step runs: cpu (numba, every core) or cuda (an NVIDIA GPU through "
        "numba-cuda: pip install -e '.[cuda]'); the same equations and outputs",
    )

    @property
    def dx(self) -> float:
        """The particle spacing dx = h / smoothing_ratio [m]."""
        return self.h / self.smoothing_ratio

    @property
    def weight_gravity(self) -> float:
        """The g that turns the surfer's weight W into a mass W/g: |gravity|, or the standard
        gravity in a scene without any (the carried mass must stay finite)."""
        return float(math.sqrt(sum(g * g for g in self.gravity))) or STANDARD_GRAVITY


@dataclass
class TimeConfig:
    stepping: str = param(
        Stepping.FIXED.value, choices=tuple(m.value for m in Stepping),
        doc="fixed: use time.dt every step (reproduction); adaptive: the largest step the "
        "Courant, force and viscous limits allow, times time.cfl",
    )
    dt: float = param(0.0005, unit="s", gt=0.0, le=0.1,
                      doc="fixed time step (the paper's tau) at the scene's physics.h; a run "
                      "that overrides physics.h without time.dt steps at dt x h / h_scene, the "
                      "same Courant number")
    cfl: float = param(
        0.6, gt=0.0, le=2.0,
        doc="Courant coefficient C: the acoustic limit is C*h/(c + u_max). Its default comes from "
        "the stability study in docs/stability.md",
    )
    allow_unstable: bool = param(
        False, doc="run a fixed dt even when it exceeds a stability limit (for stiff tests)"
    )


@dataclass
class RunConfig:
    duration: float = param(1.0, unit="s", gt=0.0, le=1.0e4, doc="simulated time of the run")
    record: bool = param(True, doc="write a rerun recording of the run")
    recordings: str = param(
        "recordings", doc="folder of the recordings, <scene>-<UTC time>-<id>.rrd (relative to "
        "where surfview runs)")
    record_fluid_every: int = param(
        40, unit="steps", ge=1, le=1_000_000,
        doc="steps between two recorded fluid frames: the file grows as 1/k (docs/viewer.md, "
        "Recording)")
    checkpoint_every: float = param(
        2.0, unit="s", ge=0.0, le=1.0e4,
        doc="simulated time between two checkpoints of a headless run (checkpoint.npz in its "
        "folder, which surfview run --resume DIR goes on from; one is also written on Ctrl-C, "
        "SIGTERM and at the end); 0: only those. Every 2 s costs under 1 % of the run's time on "
        "the surf preview, the fastest scene, far less at a scene's own resolution "
        "(docs/checkpoints.md)")
    recording_limit_mb: float = param(
        0.0, unit="MB", ge=0.0, le=1.0e7,
        doc="past this size the recording stops taking fluid frames and keeps the metrics, the "
        "board and the parameter log; 0: no limit (surfview serve then uses its "
        "--recording-limit, 500 MB by default)")


@dataclass
class WatchdogConfig:
    density_band: float = param(
        0.2, gt=0.0, lt=1.0,
        doc="the run stops as diverged when a fluid density leaves rho0*(1 +/- band)",
    )
    out_of_band: str = param(
        "stop", choices=("stop", "remove"),
        doc="stop: a density outside the band ends the run as diverged; remove: such fluid "
        "particles are removed (DualSPHysics' RhopOut: single splash particles) and the run "
        "stops only when more than max_removed_fraction of the fluid has gone that way",
    )
    max_removed_fraction: float = param(
        0.01, gt=0.0, le=1.0,
        doc="with out_of_band, out_of_domain or too_fast: remove, how many fluid particles may "
        "be removed within removal_window, as a share of the fluid there is, before the run "
        "stops as diverged",
    )
    removal_window: float = param(
        1.0, unit="s", gt=0.0, le=1.0e6,
        doc="the simulated time over which removals are counted against max_removed_fraction: "
        "a steady flow's splash is a rate, and a run without an end would spend any budget "
        "counted since its start",
    )
    out_of_domain: str = param(
        "stop", choices=("stop", "remove"),
        doc="stop: a particle outside domain.min..max ends the run as left_domain; remove: "
        "fluid particles that leave it are removed (as DualSPHysics excludes them), a splash "
        "over an open roof or a particle through a wall at an impact, and counted against "
        "max_removed_fraction",
    )
    max_speed_fraction: float = param(
        0.5, gt=0.0, le=1.0,
        doc="the run stops as diverged when a particle moves faster than this fraction of c "
        "(weak compressibility no longer holds)",
    )
    too_fast: str = param(
        "stop", choices=("stop", "remove"),
        doc="stop: a particle faster than max_speed_fraction c ends the run as diverged; "
        "remove: a fluid particle that fast alone in the air (fewer fluid neighbours within 2h "
        "than a quarter of a full kernel's) is a splash, removed and counted against "
        "max_removed_fraction, and one that fast in the water still ends the run",
    )
    every: int = param(1, ge=1, le=100000, doc="steps between watchdog checks")


@dataclass
class DomainConfig:
    min: Vec3 = param([-1.0, -1.0, -1.0], unit="m", doc="lower corner of the simulated domain")
    max: Vec3 = param([1.0, 1.0, 1.0], unit="m", doc="upper corner of the simulated domain")


@dataclass
class FluidBlock:
    min: Vec3 = param([0.0, 0.0, 0.0], unit="m", doc="lower corner of the block of fluid")
    max: Vec3 = param([0.1, 0.1, 0.1], unit="m", doc="upper corner of the block of fluid")
    velocity: Vec3 = param([0.0, 0.0, 0.0], unit="m/s", doc="initial velocity of the block")
    hydrostatic: bool = param(
        True, doc="start with the hydrostatic density for the block's own free surface"
    )


@dataclass
class Wall:
    kind: str = param(
        "tank", choices=("tank", "box", "slab", "solid", "ramp"),
        doc="tank: floor and four sides around min..max, open top; box: all six faces; "
        "slab: a solid block filling min..max; solid: an obstacle filling min..max whose "
        "outermost particles lie half a spacing inside each face, so that every face is where "
        "min..max puts it (SPHERIC Test 2's box); ramp: a bed over min.x..max.x, min.z..max.z "
        "whose surface is at height max.y up to z = rise_start and rises toward +z at the "
        "angle slope after it (layers thick; min.y unused)",
    )
    min: Vec3 = param([0.0, 0.0, 0.0], unit="m", doc="lower corner of the inner (wetted) space")
    max: Vec3 = param([1.0, 1.0, 1.0], unit="m", doc="upper corner of the inner (wetted) space")
    layers: int = param(
        2, ge=1, le=6,
        doc="boundary particle layers; two cover the kernel support 2h at h/dx = 1, and a wall "
        "gets at least ceil(2 h/dx) whatever this says (physics.smoothing_ratio)"
    )
    rise_start: float = param(0.0, unit="m", doc="ramp: z where the surface starts to rise")
    rise_end: float = param(
        1000.0, unit="m", doc="ramp: z where the rise ends and the surface is flat again")
    slope: float = param(0.0, unit="rad", ge=-1.2, le=1.2, doc="ramp: rise angle toward +z")


@dataclass
class BoardConfig:
    size: Vec3 = param(
        [0.12, 0.04, 0.30], unit="m", gt=0.0,
        doc="width (x), thickness (y) and length (z; the nose is the upstream, -z end) of the "
        "board, filled with "
        "particles on the grid of spacing dx = h / physics.smoothing_ratio",
    )
    rocker: float = param(
        0.0, unit="m", ge=0.0, le=1.0,
        doc="how far the ends (nose and tail) are raised above the middle, along a parabola; "
        "0: a flat box",
    )
    center: Vec3 = param([0.0, 0.0, 0.0], unit="m", doc="initial centre of the board")
    pitch: float = param(
        0.0, unit="rad", ge=-1.0, le=1.0,
        doc="initial inclination of the long axis, negative with the nose up (the paper's sign)",
    )
    density: float = param(
        100.0, unit="kg/m^3", gt=0.0, le=1.0e4, doc="density of the board material (paper: 100)"
    )
    coupling: str = param(
        "momentum", choices=("momentum", "paper"),
        doc="fluid -> board force: momentum (the board receives exactly what the fluid gives "
        "up: Archimedes' buoyancy) or paper (Eq. 20 taken literally, c_V = h^3/V(E_i) with the "
        "particle volume dx^3 for the paper's h^3, which gives one tenth of the pressure force)",
    )
    motion: str = param(
        "planar", choices=("planar", "free"),
        doc="planar: translation in y-z and pitch only; free: all six degrees of freedom",
    )


@dataclass
class SurferConfig:
    weight: float = param(2.0, unit="N", ge=0.0, le=1.0e4,
                          doc="the surfer's weight W (changed live, the carried mass W/g "
                          "follows it)",
                          label="W (surfer's weight)", live=(0.0, 20.0, 0.5))
    contact_inset: float = param(
        0.02, unit="m", ge=0.0, le=10.0,
        doc="distance of the nose and tail contact points from the board's ends, on its top",
    )
    carried: bool = param(
        True,
        doc="the surfer's mass W/g rides on the board, half at each contact point, adding to its "
        "mass and inertia; false: the weight acts as forces only, on the board's own mass",
    )


@dataclass
class ControllerConfig:
    sigma: float = param(
        10.0, ge=0.0, le=1.0e4, doc="weight-ratio multiplier of Eq. 25 (paper's best: 10)",
        label="σ (weight shift gain)", live=(0.1, 1000.0, 0.01), log_scale=True,
    )
    z_target: float = param(-0.4, unit="m", doc="target position Z~ of the board along the flow",
                            label="Z̃ (target position)", live=(-1.0, 0.2, 0.01))
    mu: float = param(
        5.0, ge=-1.0e4, le=1.0e4, nonzero=True, label="μ (plant gain)",
        live=(-50.0, 50.0, 0.5),
        doc="plant gain of Eq. 22, dV/dt = -mu theta + ...; sets a = 60/mu, b = 46/mu so that "
        "the loop has eigenvalues -6, -3 +/- i (paper: 5). Positive when nose-up (theta < 0) "
        "pushes the board downstream, as on the paper's wave and on surf's",
    )
    theta_target: float = param(
        -0.07, unit="rad", ge=-1.0, le=1.0, doc="trim inclination theta~ (paper: -0.07)",
        label="θ̃ (trim inclination)", live=(-0.5, 0.5, 0.01),
    )
    theta_max: float = param(
        0.2, unit="rad", ge=-1.0, le=1.0, label="θ_m (largest target inclination)",
        live=(-0.5, 0.5, 0.01),
        doc="largest target inclination passed to the weight shift, min(theta, theta_m): "
        "the most nose-down the surfer steers to, so that the nose does not dig in",
    )
    integral: float = param(
        0.0, unit="1/s", ge=0.0, le=100.0, label="k_I (position integral gain)",
        live=(0.0, 5.0, 0.05),
        doc="gain k_I of an integral of Z - Z~ added to Eq. 22's position error, "
        "dtheta/dt = a (Z - Z~ + J) + b V + c (theta - theta~), dJ/dt = k_I (Z - Z~), held while "
        "the weight shift is saturated or theta is capped by theta_m; it removes the steady "
        "offset a (Z - Z~) = 12 (theta_trim - theta~) of the paper's loop. 0 (the default): the "
        "paper's controller. Stable on dV/dt = -k theta for k_I < 41 k / (12 mu) "
        "(surfview/control/ode_controller.py)",
    )
    integral_band: float = param(
        0.05, unit="m", gt=0.0, le=10.0,
        doc="the outer integral J integrates only while abs(Z - Z~) is below this band: the "
        "approach from a distant release is the proportional loop's, and an integral wound up "
        "over it overshoots (sigma = 10, Z~ = -0.6, k_I = 0.5 1/s without a band: overshoot "
        "0.085 m against 0.036 without the integral)",
    )
    law: str = param(
        "proportional", choices=("proportional", "pid"),
        doc="weight-shift law: proportional is the paper's Eq. 25 with gain sigma; pid adds an "
        "integral (with anti-windup) and a filtered derivative of the same error, sigma being "
        "its K_p (surfview/control/weight_shift.py)",
    )
    ki: float = param(
        0.0, unit="1/(rad s)", ge=0.0, le=1.0e5, label="K_i (integral gain)",
        live=(0.0, 500.0, 0.5), live_if=("law", "pid"),
        doc="integral gain of the pid law (controller.law: pid)",
    )
    kd: float = param(
        0.0, unit="s/rad", ge=0.0, le=1.0e3, label="K_d (derivative gain)",
        live=(0.0, 5.0, 0.01), live_if=("law", "pid"),
        doc="derivative gain of the pid law (controller.law: pid)",
    )
    derivative_filter: float = param(
        0.02, unit="s", gt=0.0, le=10.0,
        doc="time constant tau_f of the pid law's first-order derivative filter; it keeps the "
        "step-to-step jitter of the SPH pitch out of the weight shift",
    )


@dataclass
class InflowConfig:
    z: float = param(0.0, unit="m", doc="inlet plane; water enters toward +z")
    x: Vec2 = param([0.0, 0.2], unit="m", doc="extent of the inlet across the flow")
    y: Vec2 = param([0.0, 0.1], unit="m", doc="extent of the inlet from the bed to the surface")
    speed: float = param(2.5, unit="m/s", gt=0.0, le=100.0, doc="inflow speed V_f along +z")


@dataclass
class FreeBoundaryConfig:
    min: Vec3 = param([-1.0, -1.0, -1.0], unit="m", doc="lower corner of the fluid region")
    max: Vec3 = param([1.0, 1.0, 1.0], unit="m", doc="upper corner of the fluid region")


@dataclass
class RelaxationConfig:
    duration: float = param(
        0.5, unit="s", ge=0.0, le=100.0,
        doc="time the scene runs with the board held before it is released at t = 0",
    )
    hold: str = param(
        HoldMode.FLOATING.value, choices=tuple(m.value for m in HoldMode),
        doc="how the board is held: floating keeps its position along the flow and its "
        "attitude but lets it rise or sink to its floating height; fixed holds it entirely",
    )


@dataclass
class PressureProbe:
    name: str = param(
        "", doc="column name in timeseries.csv (a sensor's name, P1 ...); empty: p_probe<k>")
    point: Vec3 = param([0.0, 0.0, 0.0], unit="m", doc="where the pressure is wanted")
    normal: Vec3 = param(
        [0.0, 0.0, 0.0], ge=-1.0, le=1.0,
        doc="a point on a solid's surface: the surface's outward normal (into the water). The "
        "pressure is then interpolated at point + standoff*h*normal, where the fluid fills the "
        "kernel's reach, and carried back to the surface by rho0 g.(point - sample); "
        "[0, 0, 0]: a point inside the water, sampled where it is",
    )
    standoff: float = param(
        1.0, unit="h", ge=0.0, le=4.0,
        doc="distance of the sampling point from the surface along normal, in smoothing lengths",
    )


@dataclass
class HeightProbe:
    name: str = param("", doc="column name in timeseries.csv (a probe's name, H1 ...)")
    x: float = param(0.0, unit="m", doc="position of the vertical line along x")
    z: float = param(0.0, unit="m", doc="position of the vertical line along z")
    bottom: float = param(0.0, unit="m", doc="height y of the bed under the line")
    top: float = param(1.0, unit="m", doc="height y of the line's upper end")


@dataclass
class ObserveConfig:
    sample_interval: float = param(
        0.005, unit="s", gt=0.0, le=100.0, doc="simulated time between rows of timeseries.csv"
    )
    surge_front: bool = param(
        False,
        doc="dam break observables: front_x (front distance from the wall behind the first "
        "fluid block) and column_height (height of the fluid at that wall)",
    )
    pressure_probes: list[PressureProbe] = param(
        [], doc="points where the pressure is sampled, each a column of timeseries.csv [Pa]"
    )
    height_probes: list[HeightProbe] = param(
        [], doc="vertical lines where the water's height is measured, each a column [m]"
    )
    experiment: str = param(
        "none", choices=("none", "spheric2"),
        doc="compare the probes with an experiment: spheric2 is SPHERIC Benchmark Test 2 "
        "(Kleefsman et al. 2005): P1 and H1-H4, t = 0 at the door's release",
    )
    hydrostatic_check: bool = param(
        False,
        doc="compare the probes, averaged over the last quarter of the run, with "
        "rho0*g*(H - y), H the top of the first fluid block",
    )


@dataclass
class SceneConfig:
    scene: SceneInfo = section(SceneInfo, doc="name and description")
    physics: PhysicsConfig = section(PhysicsConfig, doc="fluid model (paper Eqs. 3, 10-12)")
    time: TimeConfig = section(TimeConfig, doc="time stepping and stability limits")
    run: RunConfig = section(RunConfig, doc="length of the run and its outputs")
    watchdog: WatchdogConfig = section(WatchdogConfig, doc="checks that stop a failing run")
    domain: DomainConfig = section(DomainConfig, doc="box that every particle must stay in")
    fluid: list[FluidBlock] = param([], doc="blocks of fluid particles")
    walls: list[Wall] = param([], doc="fixed boundary particles, their pressure extrapolated "
                              "from the fluid (Adami et al. 2012)")
    observe: ObserveConfig = section(ObserveConfig, doc="what the run measures")
    # Optional parts: a scene has them only if it names them.
    board: BoardConfig | None = optional(BoardConfig, doc="a rigid board made of particles")
    surfer: SurferConfig | None = optional(SurferConfig, doc="the surfer's weight on the board")
    controller: ControllerConfig | None = optional(
        ControllerConfig, doc="the ODE controller and weight shift (paper Eqs. 22-25)")
    inflow: InflowConfig | None = optional(InflowConfig, doc="water fed through an inlet plane")
    free_boundary: FreeBoundaryConfig | None = optional(
        FreeBoundaryConfig, doc="the paper's ghost-point free boundary around the fluid region")
    relaxation: RelaxationConfig | None = optional(
        RelaxationConfig, doc="settling with the board held before the run (paper Fig. 4)")


# --------------------------------------------------------------------------------------------
# Reflection: what a declared type is (the loader, the live parameters, the describer read it)
# --------------------------------------------------------------------------------------------


@cache
def field_types(cls: type) -> dict[str, Any]:
    """The field types of a section, resolved (the annotations are strings here)."""
    return typing.get_type_hints(cls)


def optional_of(tp: Any) -> Any:
    """The section type of ``Section | None``, else None."""
    args = typing.get_args(tp)
    if len(args) == 2 and type(None) in args:
        (inner,) = [a for a in args if a is not type(None)]
        if dataclasses.is_dataclass(inner):
            return inner
    return None


def is_section(tp: Any) -> bool:
    return dataclasses.is_dataclass(tp) or optional_of(tp) is not None


def section_type(tp: Any) -> Any:
    return optional_of(tp) or tp


def list_item_type(tp: Any) -> Any:
    if typing.get_origin(tp) is list:
        (item,) = typing.get_args(tp)
        return item
    return None


def fields_of(cls: type) -> dict[str, dataclasses.Field]:
    return {f.name: f for f in dataclasses.fields(cls)}
