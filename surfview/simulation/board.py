"""The board in the run: couples the fluid forces, the surfer's weight and the controller to the
rigid body, once per step.

Per step (paper Fig. 3): the fluid forces on the board particles, computed with the rest of the
SPH step, are summed into a force and a torque; the controller (Eq. 22) advances theta from the
observed Z and V; the weight shift (Eq. 25, or the PID law that ``controller.law`` names) splits
the surfer's weight W between the nose and tail contacts; the rigid body moves; its particles
are placed from the new pose before the next step.

Fluid -> board force on a board particle k (``board.coupling``):

* ``momentum`` (default): F_k = m_k a_k with a_k the SPH acceleration the particle receives from
  its fluid neighbours by the same pairwise terms that act on the fluid, so the board receives
  exactly the opposite of what the fluid receives from it and a submerged body feels
  Archimedes' buoyancy.
* ``paper``: Eq. 20 read literally, F_k = -m_k c_V sum_j m_j (p_j/rho_j^2) grad W_kj with
  m_k = 0.008 kg and c_V = h^3/V(E_k), V(E_k) = m_k/rho_b, i.e. m_k c_V = rho_b h^3 (rho_b dx^3
  at h/dx other than the paper's 1, the volume of one particle): only the
  fluid's own pressure terms, scaled to the board's density, one tenth of the reaction at
  rho_b = 100.

Both add the board's weight M g with M = rho_b x (board volume), and a penalty contact with the
walls (:mod:`surfview.physics.contact`) so that the board cannot pass through the bed.
"""

from __future__ import annotations

from typing import NamedTuple

import numba as nb
import numpy as np

from ..control import gains as live
from ..control.gains import LiveGains
from ..control.ode_controller import OdeController, integral_step, theta_rate
from ..control.weight_shift import make_weight_shift, shift_ratio, unclipped_ratio
from ..physics.contact import WallContact, contact_resultant
from ..physics.particles import WALL
from ..physics.rigid_body import (
    HOLD_CODES,
    Hold,
    RigidBody,
    advance_rigid,
    cross3,
    matvec,
    pitch_of,
    quat_to_matrix,
    store_body_motion,
)
from ..physics.stepper import Stepper
from ..scene.build import board_extent, contact_points
from ..scene.schema import HoldMode, SceneConfig

# rows of the loads array, each a force and a torque about the centre of mass
LOAD_NAMES = ("fluid", "weight", "contact", "nose", "tail")
FLUID_LOAD, WEIGHT_LOAD, CONTACT_LOAD, NOSE_LOAD, TAIL_LOAD = range(len(LOAD_NAMES))
# the board's tracking state: the weight ratio T, and |Z - Z~| summed over the steps since release
TRACK_RATIO, TRACK_ERROR_SUM, TRACK_ERROR_STEPS = range(3)


RELEASE_SLACK = 1e-12  # s: the fixed-step clock start + k dt meets 0 only to round-off


@nb.njit(cache=True, nogil=True)
def is_released(t: float) -> bool:
    """Whether the board is free at simulated time ``t``: from the release at t = 0 on (the
    relaxation before it holds the board and keeps the controller idle), to round-off."""
    return t >= -RELEASE_SLACK


class BoardArrays(NamedTuple):
    """What the board's compiled step (:func:`advance_board`) reads and writes besides its
    pose, by name: the body's mass properties, gravity, the bed's contact, the surfer, the
    controller and the weight shift with their states, the live values, and the arrays the
    step writes. :meth:`BoardSystem.step_arrays` makes it; the compiled steps (one run's and
    a batch's) pass it on whole."""

    com_local: np.ndarray        # [3] centre of mass in the body frame
    mass: float                  # the body's mass M, the surfer's carried mass included
    inertia: np.ndarray          # [3, 3] about the centre of mass, body frame
    inertia_inv: np.ndarray      # [3, 3]
    board_mass: float            # rho_b x the board's volume: its weight's mass
    gravity: np.ndarray          # [3] g
    down: np.ndarray             # [3] the unit vector along g, along which W acts
    walls: np.ndarray            # [k, 3] the contact's wall particles, sorted by cell
    wall_cell_start: np.ndarray  # the contact's cell offsets
    wall_origin: np.ndarray      # [3]
    wall_dims: np.ndarray        # [3]
    contact_reach: float         # the contact's reach (one spacing) [m]
    contact_k: float             # its penalty stiffness
    contact_c: float             # its damping
    has_surfer: bool
    nose_local: np.ndarray       # [3] the nose contact, body frame
    tail_local: np.ndarray       # [3] the tail contact
    has_controller: bool
    controller_state: np.ndarray  # theta, J
    law: int                     # weight_shift.LAW_CODES
    law_state: np.ndarray        # the law's own state
    gains: np.ndarray            # the live values (surfview.control.gains)
    loads: np.ndarray            # [5, 6] written: each load's force and torque (LOAD_NAMES)
    tracking: np.ndarray         # [3] written: T, sum |Z - Z~|, the steps summed


class BoardRun(NamedTuple):
    """A run's board as the compiled step reads and writes it (:meth:`BoardSystem.run_record`;
    ``present`` False: a run without one, the rest not read): its pose (copies, written by the
    step and given back to the body), how it is held and coupled, and its
    :class:`BoardArrays`."""

    present: bool
    hold_relaxing: int        # the relaxation's hold code (rigid_body.HOLD_CODES)
    planar: bool
    fluid_scale: float        # the fluid load's factor (board.coupling)
    com: np.ndarray           # [3] centre of mass
    com_velocity: np.ndarray  # [3]
    omega_body: np.ndarray    # [3] body-frame angular velocity
    orientation: np.ndarray   # [4] quaternion wxyz
    arrays: BoardArrays
    domain_min: np.ndarray    # [3] the board's frame origin must stay within these
    domain_max: np.ndarray    # [3]


def no_board(domain_min, domain_max) -> BoardRun:
    """:class:`BoardRun` of a run without a board: never read, of the board's types, so that
    one compiled specialization serves both."""
    z3 = np.zeros(3)
    no_state = np.zeros(1)
    arrays = BoardArrays(
        z3.copy(), 1.0, np.eye(3), np.eye(3), 0.0, z3.copy(), z3.copy(), np.zeros((1, 3)),
        np.zeros(2, dtype=np.int64), z3.copy(), np.ones(3, dtype=np.int64), 1.0, 0.0, 0.0,
        False, z3.copy(), z3.copy(), False, no_state, 0, no_state.copy(), np.zeros(9),
        np.zeros((5, 6)), np.zeros(3))
    return BoardRun(False, 0, False, 1.0, z3.copy(), z3.copy(), z3.copy(),
                    np.array([1.0, 0.0, 0.0, 0.0]), arrays, domain_min, domain_max)


class BoardSystem:
    """The rigid board, the surfer on it and, if the scene has one, the controller."""

    def __init__(self, config: SceneConfig, stepper: Stepper, body: RigidBody,
                 gains: LiveGains | None = None):
        self.config = config
        self.stepper = stepper
        self.body = body
        self.gravity = np.asarray(config.physics.gravity, dtype=np.float64)
        g = np.linalg.norm(self.gravity)
        self.down = self.gravity / g if g > 0 else np.array([0.0, -1.0, 0.0])
        self.paper = config.board.coupling == "paper"
        stepper.paper_coupling = self.paper
        dx = config.physics.dx
        self.paper_mass = config.board.density * dx**3  # m_k c_V of Eq. 20
        self.extent = board_extent(config)
        self.nose_local, self.tail_local = contact_points(config)
        c = config.controller
        # the live values (Simulation.set_parameter writes them), read by the controller and the
        # weight shift whether compiled or not
        # the run's live values (Simulation.live), which its step reads
        self.gains = gains if gains is not None else LiveGains(c, config.surfer)
        self.controller = OdeController(self.gains, theta=c.theta_target) if c is not None else None
        self.weight_shift = make_weight_shift(c.law) if c is not None else None
        self._no_state = np.zeros(1)  # the state arrays' place without a controller
        # the last step's loads, rows *_LOAD (force, torque), and T with the error's sum, rows
        # TRACK_*: written by the compiled step
        self.load_rows = np.zeros((len(LOAD_NAMES), 6))
        self.tracking = np.array([0.5, 0.0, 0.0])
        self.board_mass = body.particle_total  # the board's own, without the surfer
        self.z_start = float(body.position[2])
        # Board-wall contact: stiff enough that the board and surfer resting on a tenth of the
        # board's particles sink at most a tenth of a spacing, critically damped.
        s = stepper.state
        n = len(body.local)
        load = self.board_mass * g + (config.surfer.weight if config.surfer else 0.0)
        k = load / (0.1 * n * 0.1 * dx)
        self.contact = WallContact(s.pos[s.kind == WALL], dx, k, 2.0 * np.sqrt(k * body.mass / n))
        self.touching = 0

    def bottom_local(self) -> np.ndarray:
        """Body-frame corners of the board's bottom face [4, 3]."""
        w, t, length = 0.5 * self.extent
        return np.array([[sx * w, -t, sz * length] for sx in (-1, 1) for sz in (-1, 1)])

    # -- placement ---------------------------------------------------------------------------

    def place_particles(self) -> None:
        """Put the board particles where the pose says, with the rigid-body velocity."""
        self.stepper.place_body(self.body)

    # -- one step ----------------------------------------------------------------------------

    def fluid_force(self) -> tuple[np.ndarray, np.ndarray]:
        """The fluid's force and torque (about the centre of mass) on the board in the last
        step, as the step used it: m_k c_V times the pressure sum of Eq. 20 (``paper``), else
        the reaction m_k a_k of what the fluid receives."""
        row = self.load_rows[FLUID_LOAD]
        return row[:3].copy(), row[3:].copy()

    def advance(self, dt: float, released: bool) -> None:
        """Controller, weight shift and rigid-body step, from the forces of this step, in one
        compiled call (:func:`advance_board`); the loads on the board by name in ``loads``."""
        b = self.body
        b.held = Hold.FREE if released else self.relaxation_hold
        fluid_load = self.stepper.body_resultant(self.paper, self.fluid_scale, b.center_of_mass)
        pos, vel, index = self.stepper.body_points(b)
        com, com_velocity, omega_body, orientation, self.touching = advance_board(
            float(dt), released, HOLD_CODES[b.held], b.planar, fluid_load, pos, vel, index,
            b.center_of_mass, b.com_velocity, b.omega_body, b.orientation, b.rotation,
            self.step_arrays(), self.stepper.body_motion)
        b.set_motion(com, com_velocity, omega_body, orientation)

    def checkpoint(self) -> dict[str, np.ndarray]:
        """The board's state, for a checkpoint: the body's motion and mass properties (a
        surfer's weight changed live moves them), the controller's and the weight shift's
        states, the last step's loads and the tracking sums."""
        b = self.body
        saved = {"com": b.center_of_mass, "com_velocity": b.com_velocity,
                 "omega_body": b.omega_body, "orientation": b.orientation,
                 "com_local": b.com_local, "inertia": b.inertia, "inertia_inv": b.inertia_inv,
                 "mass": np.array(b.mass), "held": np.array(HOLD_CODES[b.held]),
                 "controller_state": self.controller_state, "law_state": self.law_state,
                 "load_rows": self.load_rows, "tracking": self.tracking,
                 "touching": np.array(self.touching)}
        return {k: np.array(v) for k, v in saved.items()}

    def restore(self, saved: dict[str, np.ndarray]) -> None:
        """Take a :meth:`checkpoint` (of a board of the same scene)."""
        b = self.body
        b.mass = float(saved["mass"])
        for name in ("com_local", "inertia", "inertia_inv"):
            setattr(b, name, np.array(saved[name]))
        b.held = next(h for h, code in HOLD_CODES.items() if code == int(saved["held"]))
        b.orientation = saved["orientation"]
        b.set_motion(np.array(saved["com"]), np.array(saved["com_velocity"]),
                     np.array(saved["omega_body"]), b.orientation)
        for name in ("controller_state", "law_state", "load_rows", "tracking"):
            getattr(self, name)[...] = saved[name]
        self.touching = int(saved["touching"])

    @property
    def relaxation_hold(self) -> Hold:
        """How the body is held before the release (``relaxation.hold``; floating without a
        relaxation section)."""
        return Hold(self.config.relaxation.hold if self.config.relaxation else HoldMode.FLOATING)

    @property
    def fluid_scale(self) -> float:
        """The factor of the fluid's load: m_k c_V of Eq. 20 (``paper`` coupling), else 1."""
        return self.paper_mass if self.paper else 1.0

    def step_arrays(self) -> BoardArrays:
        """:func:`advance_board`'s :class:`BoardArrays` for this board (the arrays are the
        board's own: what the step writes lands in them)."""
        b, contact = self.body, self.contact
        return BoardArrays(
            b.com_local, b.mass, b.inertia, b.inertia_inv, self.board_mass, self.gravity,
            self.down, contact.sorted, contact.cell_start, contact.origin, contact.dims,
            contact.reach, contact.k, contact.c, self.config.surfer is not None,
            self.nose_local, self.tail_local, self.controller is not None,
            self.controller_state, self.law, self.law_state, self.gains.values,
            self.load_rows, self.tracking)

    def run_record(self, domain_min, domain_max) -> BoardRun:
        """The board as the compiled step reads it: its pose copied (the body keeps value
        semantics; :meth:`take_motion` gives the step's results back)."""
        b = self.body
        return BoardRun(True, HOLD_CODES[self.relaxation_hold], bool(b.planar),
                        float(self.fluid_scale), b.center_of_mass.copy(),
                        b.com_velocity.copy(), b.omega_body.copy(), b.orientation.copy(),
                        self.step_arrays(), domain_min, domain_max)

    def take_motion(self, record: BoardRun, released: bool, touching: int) -> None:
        """Take the pose the compiled step left in ``record``, held as at its last step."""
        self.touching = touching
        self.body.held = Hold.FREE if released else self.relaxation_hold
        self.body.set_motion(record.com, record.com_velocity, record.omega_body,
                             record.orientation)

    @property
    def controller_state(self) -> np.ndarray:
        """The controller's state array (theta), for the compiled step; unused without one."""
        return self.controller.state if self.controller is not None else self._no_state

    @property
    def law(self) -> int:
        """The weight-shift law's code (``weight_shift.LAW_CODES``)."""
        return self.weight_shift.law if self.weight_shift is not None else 0

    @property
    def law_state(self) -> np.ndarray:
        """The weight-shift law's state array, for the compiled step."""
        return self.weight_shift.state if self.weight_shift is not None else self._no_state

    @property
    def loads(self) -> dict[str, tuple[np.ndarray, np.ndarray]]:
        """The last step's loads, each (force, torque about the centre of mass): ``fluid``
        (Eq. 20 or the reaction, ``board.coupling``), ``weight`` (M g at the particles'
        centroid), ``contact`` (the bed's penalty push, when touching), ``nose`` and ``tail``
        (T W and (1 - T) W at the contact points, with a surfer)."""
        names = ["fluid", "weight"]
        if self.touching:
            names.append("contact")
        if self.config.surfer is not None:
            names += ["nose", "tail"]
        return {name: (self.load_rows[LOAD_NAMES.index(name), :3].copy(),
                       self.load_rows[LOAD_NAMES.index(name), 3:].copy()) for name in names}

    @property
    def force(self) -> np.ndarray:
        """The last step's resultant force on the board."""
        return self._resultant[:3].copy()

    @property
    def torque(self) -> np.ndarray:
        """... and torque about its centre of mass."""
        return self._resultant[3:].copy()

    @property
    def _resultant(self) -> np.ndarray:
        return sum(self.load_rows[LOAD_NAMES.index(name)] for name in self.loads)

    @property
    def weight_ratio(self) -> float:
        """T of the weight shift (0.5 until the controller acts)."""
        return float(self.tracking[TRACK_RATIO])

    @weight_ratio.setter
    def weight_ratio(self, value: float) -> None:
        self.tracking[TRACK_RATIO] = value

    @property
    def error_steps(self) -> int:
        return int(self.tracking[TRACK_ERROR_STEPS])

    # -- what the run reports ----------------------------------------------------------------

    @property
    def mean_abs_error(self) -> float:
        """Mean of |Z - Z~| over every step since release (the paper's error measure)."""
        steps = self.tracking[TRACK_ERROR_STEPS]
        return float(self.tracking[TRACK_ERROR_SUM] / steps) if steps else float("nan")

    def sample(self) -> dict[str, float]:
        out = {
            "z": float(self.body.position[2]),
            "y": float(self.body.position[1]),
            "v": float(self.body.velocity[2]),
            "theta_observed": self.body.pitch(),
        }
        if self.controller is not None:
            out["theta_target"] = float(self.controller.theta)
            out["T"] = float(self.weight_ratio)
            out["abs_error"] = abs(out["z"] - self.controller.z_target)
            out["integral"] = self.controller.integral  # J: the target's shift (0 without)
        return out

    def columns(self) -> list[str]:
        cols = ["z", "y", "v", "theta_observed"]
        if self.controller is not None:
            cols += ["theta_target", "T", "abs_error", "integral"]
        return cols


@nb.njit(cache=True, nogil=True)
def _set_load(loads, row, force, torque):
    for d in range(3):
        loads[row, d] = force[d]
        loads[row, 3 + d] = torque[d]


@nb.njit(cache=True, nogil=True)
def advance_board(dt, released, hold, planar, fluid_load, pos, vel, index, com, com_velocity,
                  omega_body, orientation, rotation, board, motion):
    """One step of the board (paper Fig. 3) from the fluid's load on it this step; ``board``
    is its :class:`BoardArrays`, whose fields the text below names.

    The loads, each a force and a torque about the centre of mass, into the rows of ``loads``
    (:data:`LOAD_NAMES`): the fluid's (given, ``fluid_load`` [6]), the board's weight M g at
    the particles' centroid, the bed's penalty contact (:mod:`surfview.physics.contact`) on
    the board particles ``index`` of ``pos``/``vel``, and with a surfer T W at the nose and
    (1 - T) W at the tail along gravity. Released, the controller advances theta by Eq. 22
    from the observed Z and V (``controller_state[0]``; its integral J, ``controller_state[1]``,
    after the weight shift), and the weight shift of code ``law``
    sets T (``tracking[TRACK_RATIO]``) from the observed pitch, with the live values
    ``gains`` (:mod:`surfview.control.gains`). Then the rigid body steps
    (:func:`advance_rigid`, ``hold`` one of its codes); ``motion`` gets the board's
    :class:`~surfview.physics.rigid_body.BodyMotion` (acceleration, angular acceleration,
    angular velocity, centre of mass) for the boundary pressure of its particles
    (``fluid.boundary_pressure``), and after release |Z - Z~| is
    added to ``tracking``. Returns the new (centre of mass, its velocity, body-frame angular
    velocity, orientation) and the number of touching contact pairs.
    """
    gains, loads, tracking = board.gains, board.loads, board.tracking
    state = board.controller_state  # theta, J
    position = com - matvec(rotation, board.com_local)  # the frame origin
    arm = position - com
    _set_load(loads, FLUID_LOAD, fluid_load[:3], fluid_load[3:])
    weight = board.board_mass * board.gravity
    _set_load(loads, WEIGHT_LOAD, weight, cross3(arm, weight))
    push = np.zeros(6)
    touching = contact_resultant(pos, vel, index, com, board.walls, board.wall_cell_start,
                                  board.wall_origin, board.contact_reach, board.wall_dims,
                                  board.contact_reach, board.contact_k, board.contact_c, push)
    _set_load(loads, CONTACT_LOAD, push[:3], push[3:])
    force = loads[FLUID_LOAD, :3] + loads[WEIGHT_LOAD, :3]
    torque = loads[FLUID_LOAD, 3:] + loads[WEIGHT_LOAD, 3:]
    if touching:
        force += loads[CONTACT_LOAD, :3]
        torque += loads[CONTACT_LOAD, 3:]
    omega = matvec(rotation, omega_body)
    if board.has_surfer:
        if board.has_controller and released:
            v = com_velocity + cross3(omega, arm)  # of the frame origin
            theta = state[0]
            integral = state[1]
            theta += dt * theta_rate(position[2], v[2], theta, integral, gains[live.Z_TARGET],
                                     gains[live.THETA_TARGET], gains[live.MU])
            state[0] = theta
            pitch = pitch_of(rotation)
            tracking[TRACK_RATIO] = shift_ratio(board.law, board.law_state, gains, pitch, theta,
                                                dt)
            # the outer integral after the weight shift, which says whether it is saturated
            state[1] = integral_step(
                integral, position[2] - gains[live.Z_TARGET], gains[live.INTEGRAL],
                gains[live.INTEGRAL_BAND], dt, theta, gains[live.THETA_MAX],
                unclipped_ratio(board.law, board.law_state, gains, pitch, theta))
        ratio = tracking[TRACK_RATIO]
        w = gains[live.WEIGHT]
        nose = ratio * w * board.down
        tail = (1.0 - ratio) * w * board.down
        _set_load(loads, NOSE_LOAD, nose, cross3(arm + matvec(rotation, board.nose_local), nose))
        _set_load(loads, TAIL_LOAD, tail, cross3(arm + matvec(rotation, board.tail_local), tail))
        force += loads[NOSE_LOAD, :3]
        torque += loads[NOSE_LOAD, 3:]
        force += loads[TAIL_LOAD, :3]
        torque += loads[TAIL_LOAD, 3:]
    new_com, new_velocity, new_omega_body, new_orientation = advance_rigid(
        com, com_velocity, omega_body, orientation, force, torque, dt, hold, planar, board.mass,
        board.inertia, board.inertia_inv, rotation)
    new_rotation = quat_to_matrix(new_orientation)
    omega_now = matvec(new_rotation, new_omega_body)
    store_body_motion(motion, 0, (new_velocity - com_velocity) / dt, (omega_now - omega) / dt,
                      omega_now, new_com)
    if released and board.has_controller:
        z_now = new_com[2] - matvec(new_rotation, board.com_local)[2]
        tracking[TRACK_ERROR_SUM] += abs(z_now - gains[live.Z_TARGET])
        tracking[TRACK_ERROR_STEPS] += 1.0
    return new_com, new_velocity, new_omega_body, new_orientation, touching


def surfer_point_masses(c: SceneConfig, weight: float | None = None) -> list:
    """The surfer's mass W/g carried on the board, half at each contact point
    (``surfer.carried``; W = ``weight``, else ``surfer.weight``); none without a surfer or
    with ``carried: false``."""
    if c.surfer is None or not c.surfer.carried:
        return []
    g = c.physics.weight_gravity
    w = c.surfer.weight if weight is None else weight
    return [(point, 0.5 * w / g) for point in contact_points(c)]
