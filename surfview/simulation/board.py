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
  m_k = 0.008 kg and c_V = h^3/V(E_k), V(E_k) = m_k/rho_b, i.e. m_k c_V = rho_b h^3: only the
  fluid's own pressure terms, scaled to the board's density, one tenth of the reaction at
  rho_b = 100.

Both add the board's weight M g with M = rho_b x (board volume), and a penalty contact with the
walls (:mod:`surfview.physics.contact`) so that the board cannot pass through the bed.
"""

from __future__ import annotations

import numpy as np

from ..control.ode_controller import OdeController
from ..control.weight_shift import make_weight_shift
from ..physics.contact import WallContact
from ..physics.particles import WALL
from ..physics.rigid_body import Hold, RigidBody, cross3
from ..physics.stepper import FluidStepper
from ..scene.schema import HoldMode, SceneConfig


def board_extent(config: SceneConfig) -> np.ndarray:
    """The box the board's particles fill: whole spacings, as the lattice rounds the size."""
    dx = config.physics.h
    return np.round(np.asarray(config.board.size) / dx) * dx


def contact_points(config: SceneConfig) -> tuple[np.ndarray, np.ndarray]:
    """Body-frame nose (-z, upstream) and tail (+z) contact points on the board's top surface
    (raised by the rocker there, in the particles' frame)."""
    from ..scene.build import board_points, rocker_lift

    w, top, length = 0.5 * board_extent(config)
    inset = config.surfer.contact_inset if config.surfer else 0.0
    if config.board.rocker > 0:
        lattice_z = board_points(config)[:, 2]
        shift = rocker_lift(config, lattice_z).mean()
        top_nose = top + float(rocker_lift(config, -length + inset)) - shift
        top_tail = top + float(rocker_lift(config, length - inset)) - shift
    else:
        top_nose = top_tail = top
    return (np.array([0.0, top_nose, -length + inset]), np.array([0.0, top_tail, length - inset]))


class BoardSystem:
    """The rigid board, the surfer on it and, if the scene has one, the controller."""

    def __init__(self, config: SceneConfig, stepper: FluidStepper, body: RigidBody):
        self.config = config
        self.stepper = stepper
        self.body = body
        self.gravity = np.asarray(config.physics.gravity, dtype=np.float64)
        g = np.linalg.norm(self.gravity)
        self.down = self.gravity / g if g > 0 else np.array([0.0, -1.0, 0.0])
        self.paper = config.board.coupling == "paper"
        stepper.paper_coupling = self.paper
        dx = config.physics.h
        self.paper_mass = config.board.density * dx**3  # m_k c_V of Eq. 20
        self.extent = board_extent(config)
        self.nose_local, self.tail_local = contact_points(config)
        c = config.controller
        # the controller reads its gains from the live section, as the weight shift does
        self.controller = OdeController(c, theta=c.theta_target) if c is not None else None
        self.weight_shift = make_weight_shift(c.law) if c is not None else None
        self.weight_ratio = 0.5
        self.force = np.zeros(3)
        self.torque = np.zeros(3)
        self.loads: dict[str, tuple[np.ndarray, np.ndarray]] = {}  # the last step's terms
        self.error_sum = 0.0
        self.error_steps = 0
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
        """Total fluid force and torque (about the centre of mass) on the board."""
        # paper: m_k c_V times the pressure sum of Eq. 20; else the reaction m_k a_k of what
        # the fluid receives
        scale = self.paper_mass if self.paper else 1.0
        loads = self.stepper.body_resultant(self.paper, scale, self.body.center_of_mass)
        return loads[:3].copy(), loads[3:].copy()

    def advance(self, dt: float, released: bool) -> None:
        """Controller, weight shift and rigid-body step, from the forces of this step.

        The loads on the board, each a force and a torque about the centre of mass, kept by
        name in ``loads``: ``fluid`` (Eq. 20 or the reaction, ``board.coupling``),
        ``weight`` (M g at the particles' centroid), ``contact`` (the bed's penalty push, when
        touching), ``nose`` and ``tail`` (T W and (1 - T) W at the contact points)."""
        b = self.body
        com = b.center_of_mass
        position, rotation = b.position, b.rotation  # (each a product: read once per step)
        arm = position - com  # from the centre of mass to the frame origin
        loads = {"fluid": self.fluid_force()}
        weight = self.board_mass * self.gravity
        loads["weight"] = (weight, cross3(arm, weight))
        pos, vel, index = self.stepper.body_points(b)
        push, self.touching = self.contact.resultant(pos, vel, index, com)
        if self.touching:
            loads["contact"] = (push[:3], push[3:])
        if self.config.surfer is not None:
            w = self.config.surfer.weight
            if self.controller is not None and released:
                z, v = float(position[2]), float(b.velocity[2])
                self.controller.step(z, v, dt)
                self.weight_ratio = self.weight_shift.ratio(self.config.controller, b.pitch(),
                                                            self.controller.theta, dt)
            for name, local, share in (("nose", self.nose_local, self.weight_ratio),
                                       ("tail", self.tail_local, 1.0 - self.weight_ratio)):
                f = share * w * self.down
                loads[name] = (f, cross3(arm + rotation @ local, f))
        self.loads = loads
        terms = list(loads.values())
        force, torque = terms[0][0].copy(), terms[0][1].copy()
        for f, t in terms[1:]:
            force += f
            torque += t
        self.force, self.torque = force, torque
        hold = self.config.relaxation.hold if self.config.relaxation else HoldMode.FLOATING
        b.held = Hold.FREE if released else Hold(hold)
        com_velocity, omega = b.com_velocity.copy(), b.omega.copy()
        b.step(force, torque, dt)
        # the boundary pressure of each board particle accounts for its own acceleration
        motion = self.stepper.body_motion
        motion[0:3] = (b.com_velocity - com_velocity) / dt
        omega_now = b.omega
        motion[3:6] = (omega_now - omega) / dt
        motion[6:9] = omega_now
        motion[9:12] = b.center_of_mass
        if released and self.controller is not None:
            self.error_sum += abs(float(self.body.position[2]) - self.controller.z_target)
            self.error_steps += 1

    # -- what the run reports ----------------------------------------------------------------

    @property
    def mean_abs_error(self) -> float:
        """Mean of |Z - Z~| over every step since release (the paper's error measure)."""
        return self.error_sum / self.error_steps if self.error_steps else float("nan")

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
        return out

    def columns(self) -> list[str]:
        cols = ["z", "y", "v", "theta_observed"]
        if self.controller is not None:
            cols += ["theta_target", "T", "abs_error"]
        return cols
