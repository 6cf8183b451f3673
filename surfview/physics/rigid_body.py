"""A rigid body made of particles: the surfboard (paper Eqs. 13-19).

Mass and inertia come from the particles, each of mass m_b = rho_b dx^3 at body-frame offset r_k
from the centre of mass (paper Eqs. 13, 18, 19):

    M = sum_k m_b,        J = sum_k m_b (|r_k|^2 I - r_k r_k^T)

(diagonal terms J_11 = sum m_b (r_2^2 + r_3^2) ..., off-diagonal J_12 = -sum m_b r_1 r_2 ...).
Translation follows Newton, M dU/dt = F (Eq. 15); rotation Euler's equations in the body frame
(Eq. 16),

    J dw/dt = K - w x (J w),     w, K the angular velocity and torque in body coordinates,

and the orientation is a unit quaternion q (w, x, y, z order), advanced by the exponential map
of the body-frame rotation. Each step the particles are placed from the pose,
x_k = X + R(q) r_k, so the shape never drifts, and given the rigid velocity U + omega x (x_k - X).

The board's pitch, as the paper reads it: the angle of its long axis (body z; the nose is the
-z end, upstream, facing the oncoming water) to the horizontal, negative when the nose is
higher than the tail.
"""

from __future__ import annotations

import enum
import math
from typing import NamedTuple

import numba as nb
import numpy as np


class Hold(enum.Enum):
    """How a body is held while the water settles (``relaxation.hold``)."""

    FREE = "free"  # not held: the equations of motion apply
    FLOATING = "floating"  # held along the flow and in attitude; free to find its floating height
    FIXED = "fixed"  # does not move


@nb.njit(cache=True, nogil=True)
def quat_multiply(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Hamilton product of two quaternions in (w, x, y, z) order."""
    return np.array([
        a[0] * b[0] - a[1] * b[1] - a[2] * b[2] - a[3] * b[3],
        a[0] * b[1] + a[1] * b[0] + a[2] * b[3] - a[3] * b[2],
        a[0] * b[2] - a[1] * b[3] + a[2] * b[0] + a[3] * b[1],
        a[0] * b[3] + a[1] * b[2] - a[2] * b[1] + a[3] * b[0],
    ])


@nb.njit(cache=True, nogil=True)
def quat_to_matrix(q: np.ndarray) -> np.ndarray:
    """Rotation matrix (body -> world) of a unit quaternion (w, x, y, z)."""
    w, x, y, z = q[0], q[1], q[2], q[3]
    return np.array([
        [1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
        [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
        [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)],
    ])


def quat_from_axis_angle(axis, angle: float) -> np.ndarray:
    axis = np.asarray(axis, dtype=np.float64)
    axis = axis / np.linalg.norm(axis)
    return np.concatenate([[np.cos(angle / 2)], np.sin(angle / 2) * axis])


@nb.njit(cache=True, nogil=True)
def quat_exp(rotation_vector: np.ndarray) -> np.ndarray:
    """The unit quaternion of a rotation by |v| about v (body frame)."""
    v = rotation_vector
    angle = np.sqrt(v[0] * v[0] + v[1] * v[1] + v[2] * v[2])
    if angle < 1e-15:
        return np.array([1.0, 0.5 * v[0], 0.5 * v[1], 0.5 * v[2]])
    s = np.sin(0.5 * angle) / angle
    return np.array([np.cos(0.5 * angle), s * v[0], s * v[1], s * v[2]])


def inertia_tensor(offsets: np.ndarray, particle_mass: float) -> np.ndarray:
    """J = sum m (|r|^2 I - r r^T) over offsets from the centre of mass (paper Eqs. 18-19)."""
    r2 = (offsets**2).sum(axis=1)
    return particle_mass * (r2.sum() * np.eye(3) - offsets.T @ offsets)


@nb.njit(cache=True, nogil=True)
def cross3(a, b):
    """a x b of two 3-vectors (np.cross costs tens of microseconds on one pair)."""
    return np.array([a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2],
                     a[0] * b[1] - a[1] * b[0]])


@nb.njit(inline="always", cache=True)
def add_load(sums, fx, fy, fz, rx, ry, rz):
    """sums[:3] += f and sums[3:] += r x f: one particle's force f at r from the centre."""
    sums[0] += fx
    sums[1] += fy
    sums[2] += fz
    sums[3] += ry * fz - rz * fy
    sums[4] += rz * fx - rx * fz
    sums[5] += rx * fy - ry * fx


@nb.njit(cache=True, nogil=True)
def resultant(values, weights, scale, index, pos, center, out):
    """Force and torque about ``center`` of per-particle forces f_k = scale w_k v_k over the
    particles ``index`` (``weights`` empty: w_k = 1): out[:3] = sum f_k, out[3:] = sum
    (x_k - center) x f_k. One pass, no temporary arrays."""
    for d in range(6):
        out[d] = 0.0
    weighted = weights.shape[0] > 0
    for k in index:
        w = scale * weights[k] if weighted else scale
        add_load(out, w * values[k, 0], w * values[k, 1], w * values[k, 2],
                 pos[k, 0] - center[0], pos[k, 1] - center[1], pos[k, 2] - center[2])


# -- a board's pose and motion stored flat ---------------------------------------------------
# The host's steppers, the batch's compiled board steps and the device's kernels all read a
# board's pose and motion from rows of numbers; these offsets and the functions below are the
# one place that says what the numbers are.

POSE_ROTATION = 0  # R, body -> world, row by row (9)
POSE_ORIGIN = 9  # the frame origin X, where the body-frame offsets start (3)
POSE_CENTRE = 12  # the centre of mass X_c (3)
POSE_VELOCITY = 15  # its velocity U (3)
POSE_OMEGA = 18  # the world angular velocity omega (3)
POSE_SIZE = 21


@nb.njit(inline="always", cache=True)
def store_pose(values, rotation, centre, velocity, omega_body, com_local):
    """values[:POSE_SIZE] = the pose of a body with rotation R [3, 3], centre of mass X_c and its
    velocity U, body-frame angular velocity and the centre's body-frame offset r_c: R, the frame
    origin X = X_c - R r_c, X_c, U and the world angular velocity omega = R omega_body."""
    for a in range(3):
        for b in range(3):
            values[POSE_ROTATION + 3 * a + b] = rotation[a, b]
        values[POSE_ORIGIN + a] = centre[a] - (rotation[a, 0] * com_local[0]
                                               + rotation[a, 1] * com_local[1]
                                               + rotation[a, 2] * com_local[2])
        values[POSE_CENTRE + a] = centre[a]
        values[POSE_VELOCITY + a] = velocity[a]
        values[POSE_OMEGA + a] = (rotation[a, 0] * omega_body[0] + rotation[a, 1] * omega_body[1]
                                  + rotation[a, 2] * omega_body[2])


@nb.njit(inline="always", cache=True)
def rigid_point(pose, lx, ly, lz):
    """x = X + R r and u = U + omega x (x - X_c) of the body-frame offset r = (lx, ly, lz)."""
    x = pose[POSE_ORIGIN] + pose[0] * lx + pose[1] * ly + pose[2] * lz
    y = pose[POSE_ORIGIN + 1] + pose[3] * lx + pose[4] * ly + pose[5] * lz
    z = pose[POSE_ORIGIN + 2] + pose[6] * lx + pose[7] * ly + pose[8] * lz
    rx, ry, rz = x - pose[POSE_CENTRE], y - pose[POSE_CENTRE + 1], z - pose[POSE_CENTRE + 2]
    om0, om1, om2 = pose[POSE_OMEGA], pose[POSE_OMEGA + 1], pose[POSE_OMEGA + 2]
    return (x, y, z, pose[POSE_VELOCITY] + om1 * rz - om2 * ry,
            pose[POSE_VELOCITY + 1] + om2 * rx - om0 * rz,
            pose[POSE_VELOCITY + 2] + om0 * ry - om1 * rx)


@nb.njit(cache=True, nogil=True)
def place_points(local, index, pose, pos, vel):
    """x_k = X + R r_k and u_k = U + omega x (x_k - X_c) for the particles ``index`` (body-frame
    offsets ``local``), written into ``pos`` and ``vel`` in place; ``pose`` as
    :func:`store_pose` stores it."""
    for k in index:
        (pos[k, 0], pos[k, 1], pos[k, 2], vel[k, 0], vel[k, 1],
         vel[k, 2]) = rigid_point(pose, local[k, 0], local[k, 1], local[k, 2])


class BodyMotion(NamedTuple):
    """What the boundary pressure of a board particle needs of the board's motion
    (:func:`surfview.physics.fluid.boundary_pressure`), world frame: the centre of mass's
    acceleration A and the angular acceleration alpha over the last step, the angular velocity
    omega and the centre of mass X_c now. Stored flat (``MOTION_SIZE`` numbers, in this order)
    by :func:`store_body_motion`, read by :func:`body_motion_at`."""

    acceleration: tuple
    angular_acceleration: tuple
    angular_velocity: tuple
    centre: tuple


MOTION_SIZE = 12


@nb.njit(inline="always", cache=True)
def store_body_motion(values, at, acceleration, angular_acceleration, angular_velocity, centre):
    """values[at : at + MOTION_SIZE] = the :class:`BodyMotion` of these four vectors."""
    for d in range(3):
        values[at + d] = acceleration[d]
        values[at + 3 + d] = angular_acceleration[d]
        values[at + 6 + d] = angular_velocity[d]
        values[at + 9 + d] = centre[d]


@nb.njit(inline="always", cache=True)
def body_motion_at(values, at):
    """The :class:`BodyMotion` stored in values[at : at + MOTION_SIZE]."""
    return BodyMotion((values[at], values[at + 1], values[at + 2]),
                      (values[at + 3], values[at + 4], values[at + 5]),
                      (values[at + 6], values[at + 7], values[at + 8]),
                      (values[at + 9], values[at + 10], values[at + 11]))


@nb.njit(inline="always", cache=True)
def rigid_acceleration(motion, x, y, z):
    """A + alpha x r + omega x (omega x r) at the point (x, y, z), r from the centre X_c, of the
    :class:`BodyMotion` ``motion``."""
    a, al, om, centre = (motion.acceleration, motion.angular_acceleration,
                         motion.angular_velocity, motion.centre)
    rx, ry, rz = x - centre[0], y - centre[1], z - centre[2]
    al0, al1, al2 = al
    om0, om1, om2 = om
    wx = om1 * rz - om2 * ry  # omega x r
    wy = om2 * rx - om0 * rz
    wz = om0 * ry - om1 * rx
    return (a[0] + al1 * rz - al2 * ry + om1 * wz - om2 * wy,
            a[1] + al2 * rx - al0 * rz + om2 * wx - om0 * wz,
            a[2] + al0 * ry - al1 * rx + om0 * wy - om1 * wx)


class RigidBody:
    """Pose and motion of a rigid body whose shape is a set of particles.

    ``local`` [N, 3] body-frame offsets from the centre of mass; ``planar`` keeps the motion in
    the y-z plane (translation in y and z, rotation about x), as the symmetric board on a sheet
    wave would be without numerical noise.
    """

    def __init__(self, local: np.ndarray, particle_mass: float, position, orientation,
                 planar: bool = False, point_masses=()):
        """``point_masses``: (body-frame point, mass) pairs carried by the body besides its
        particles (the surfer's feet); they add to M and J and move the centre of mass off the
        particles' centroid. ``position`` is the frame origin, the particles' centroid."""
        self.local = np.asarray(local, dtype=np.float64)
        self.particle_mass = float(particle_mass)
        self.particle_total = self.particle_mass * len(self.local)
        self._mass_properties(point_masses)
        self.orientation = np.asarray(orientation, dtype=np.float64)
        self.center_of_mass = (np.asarray(position, dtype=np.float64)
                               + self.rotation @ self.com_local)
        self.com_velocity = np.zeros(3)
        self.omega_body = np.zeros(3)
        self.planar = planar
        self.held = Hold.FREE

    def _mass_properties(self, point_masses) -> None:
        """M, the centre of mass in the body frame and J about it, from the particles and the
        carried point masses (paper Eqs. 13, 18, 19)."""
        points = np.array([p for p, _ in point_masses], dtype=np.float64).reshape(-1, 3)
        masses = np.array([m for _, m in point_masses], dtype=np.float64)
        self.mass = self.particle_total + masses.sum()
        self.com_local = (self.particle_mass * self.local.sum(axis=0)
                          + (masses[:, None] * points).sum(axis=0)) / self.mass
        self.inertia = inertia_tensor(self.local - self.com_local, self.particle_mass)
        for point, m in zip(points, masses, strict=True):
            self.inertia += inertia_tensor((point - self.com_local)[None, :], m)
        self.inertia_inv = np.linalg.inv(self.inertia)

    def set_point_masses(self, point_masses) -> None:
        """Change the carried point masses during a run (a heavier or lighter surfer): the pose
        and the rigid velocity field stay as they are; M, the centre of mass and J follow."""
        origin, origin_velocity, omega = self.position, self.velocity, self.omega
        self._mass_properties(point_masses)
        arm = self.rotation @ self.com_local
        self.center_of_mass = origin + arm
        self.com_velocity = origin_velocity + cross3(omega, arm)

    @property
    def position(self) -> np.ndarray:
        """The frame origin (the particles' centroid) in world coordinates."""
        return self.center_of_mass - matvec(self.rotation, self.com_local)

    @property
    def velocity(self) -> np.ndarray:
        """Velocity of the frame origin."""
        return self.com_velocity + cross3(self.omega, self.position - self.center_of_mass)

    @property
    def orientation(self) -> np.ndarray:
        """Unit quaternion (w, x, y, z), body -> world."""
        return self._orientation

    @orientation.setter
    def orientation(self, q) -> None:
        self._orientation = np.array(q, dtype=np.float64)
        self._rotation = quat_to_matrix(self._orientation)  # read many times per step

    @property
    def rotation(self) -> np.ndarray:
        return self._rotation

    @property
    def omega(self) -> np.ndarray:
        """Angular velocity in world coordinates."""
        return matvec(self.rotation, self.omega_body)

    def pose(self) -> np.ndarray:
        """The pose stored flat (:func:`store_pose`), as :func:`place_points` reads it."""
        values = np.empty(POSE_SIZE)
        store_pose(values, self.rotation, self.center_of_mass, self.com_velocity,
                   self.omega_body, self.com_local)
        return values

    def world(self, local: np.ndarray) -> np.ndarray:
        """World positions of body-frame points [n, 3]."""
        return self.position + local @ self.rotation.T

    def point_velocity(self, world_points: np.ndarray) -> np.ndarray:
        return self.com_velocity + np.cross(self.omega, world_points - self.center_of_mass)

    def angular_momentum(self) -> np.ndarray:
        """L = R J w (world frame)."""
        return self.rotation @ (self.inertia @ self.omega_body)

    def axis(self) -> np.ndarray:
        """The long axis toward the nose (body -z) in world coordinates."""
        return -self.rotation[:, 2]

    def pitch(self) -> float:
        """Observed inclination: angle of the long axis to the horizontal, < 0 nose up."""
        return pitch_of(self.rotation)

    def step(self, force: np.ndarray, torque: np.ndarray, dt: float) -> None:
        """Advance by dt under a world-frame force and a torque about the centre of mass
        (:func:`advance_rigid`, compiled: the board steps every fluid step)."""
        com, com_velocity, omega_body, orientation = advance_rigid(
            self.center_of_mass, self.com_velocity, self.omega_body, self.orientation,
            np.asarray(force, dtype=np.float64), np.asarray(torque, dtype=np.float64),
            float(dt), HOLD_CODES[self.held], self.planar, self.mass, self.inertia,
            self.inertia_inv, self.rotation)
        self.set_motion(com, com_velocity, omega_body, orientation)

    def set_motion(self, center_of_mass, com_velocity, omega_body, orientation) -> None:
        """Take the state a step computed (:func:`advance_rigid`'s results)."""
        self.center_of_mass, self.com_velocity, self.omega_body = (center_of_mass, com_velocity,
                                                                   omega_body)
        if orientation is not self._orientation:
            self._orientation = orientation
            self._rotation = quat_to_matrix(orientation)


@nb.njit(cache=True, nogil=True)
def pitch_of(rotation) -> float:
    """The pitch of a body of rotation R: the angle of its long axis toward the nose, -R[:, 2],
    to the horizontal, < 0 nose up (see the module docstring)."""
    dx, dy, dz = -rotation[0, 2], -rotation[1, 2], -rotation[2, 2]
    return -math.atan2(dy, math.sqrt(dx * dx + dz * dz))


HOLD_CODES = {Hold.FREE: 0, Hold.FLOATING: 1, Hold.FIXED: 2}  # advance_rigid's ``hold``


@nb.njit(cache=True, nogil=True)
def matvec(m, v):
    return np.array([m[0, 0] * v[0] + m[0, 1] * v[1] + m[0, 2] * v[2],
                     m[1, 0] * v[0] + m[1, 1] * v[1] + m[1, 2] * v[2],
                     m[2, 0] * v[0] + m[2, 1] * v[1] + m[2, 2] * v[2]])


@nb.njit(cache=True, nogil=True)
def _euler_rate(w, torque_body, inertia, inertia_inv):
    """dw/dt = J^-1 (K - w x (J w)), Euler's equations in the body frame (paper Eq. 16)."""
    return matvec(inertia_inv, torque_body - cross3(w, matvec(inertia, w)))


@nb.njit(cache=True, nogil=True)
def advance_rigid(center_of_mass, com_velocity, omega_body, orientation, force, torque, dt,
                  hold, planar, mass, inertia, inertia_inv, rotation):
    """One step of the rigid body under a world-frame force and a torque about the centre of
    mass; returns the new (centre of mass, its velocity, body-frame angular velocity,
    orientation), new arrays (the orientation is the one given when it does not change).

    Semi-implicit like the fluid: velocities first (Newton, M dU/dt = F, paper Eq. 15;
    Euler's equations, Eq. 16, by RK4 with the torque held over the step), then the pose
    from the new velocities, the orientation by the exponential map of the mean body-frame
    rotation. ``hold`` (:data:`HOLD_CODES`): 0 free; 1 floating, held along the flow and in
    attitude but free to find its floating height (y); 2 fixed, not moving. ``planar`` keeps
    the motion in the y-z plane (translation in y and z, rotation about x, which stays body
    x). ``rotation`` is R(orientation).
    """
    if hold == 2:
        return center_of_mass.copy(), np.zeros(3), np.zeros(3), orientation
    if hold == 1:
        velocity = np.array([0.0, com_velocity[1] + dt * force[1] / mass, 0.0])
        return center_of_mass + dt * velocity, velocity, np.zeros(3), orientation
    f = force.copy()
    k = torque.copy()
    if planar:
        f[0] = 0.0
        k[1] = 0.0
        k[2] = 0.0
    velocity = com_velocity + dt * f / mass
    k_body = matvec(rotation.T, k)
    w0 = omega_body
    if planar:
        w1 = np.array([w0[0] + dt * k_body[0] / inertia[0, 0], 0.0, 0.0])
    else:
        k1 = _euler_rate(w0, k_body, inertia, inertia_inv)
        k2 = _euler_rate(w0 + 0.5 * dt * k1, k_body, inertia, inertia_inv)
        k3 = _euler_rate(w0 + 0.5 * dt * k2, k_body, inertia, inertia_inv)
        k4 = _euler_rate(w0 + dt * k3, k_body, inertia, inertia_inv)
        w1 = w0 + dt / 6.0 * (k1 + 2.0 * k2 + 2.0 * k3 + k4)
    q = quat_multiply(orientation, quat_exp(0.5 * (w0 + w1) * dt))
    q /= np.sqrt(q[0] * q[0] + q[1] * q[1] + q[2] * q[2] + q[3] * q[3])
    return center_of_mass + dt * velocity, velocity, w1, q
