"""The rigid board: inertia from particles, Euler's equations, the quaternion, the pitch sign."""

import numpy as np
import pytest

from surfview.physics.rigid_body import (
    MOTION_SIZE,
    BodyMotion,
    RigidBody,
    body_motion_at,
    inertia_tensor,
    place_points,
    quat_from_axis_angle,
    quat_to_matrix,
    resultant,
    rigid_acceleration,
    store_body_motion,
)
from surfview.scene.build import lattice

DX = 0.02


def box(nx, ny, nz):
    size = np.array([nx, ny, nz]) * DX
    return lattice(-size / 2, size / 2, DX)


def test_inertia_of_a_particle_box_is_the_analytic_one():
    """Diagonal: sum over a lattice of n points of x^2 is dx^2 n (n^2 - 1)/12 per axis; the
    continuous box M (b^2 + c^2)/12 is the limit. Off-diagonal terms vanish on the axes."""
    nx, ny, nz = 6, 2, 12
    pts = box(nx, ny, nz)
    m = 0.0008
    J = inertia_tensor(pts, m)
    M = m * len(pts)
    s = {n: DX**2 * (n * n - 1) / 12 for n in (nx, ny, nz)}
    assert J[0, 0] == pytest.approx(M * (s[ny] + s[nz]))
    assert J[1, 1] == pytest.approx(M * (s[nx] + s[nz]))
    assert J[2, 2] == pytest.approx(M * (s[nx] + s[ny]))
    assert np.abs(J - np.diag(np.diag(J))).max() < 1e-15
    b, c = ny * DX, nz * DX
    assert J[0, 0] == pytest.approx(M * (b * b + c * c) / 12, rel=0.02)


def test_rotated_box_has_the_rotated_tensor_with_off_diagonal_terms():
    pts = box(6, 2, 12)
    R = quat_to_matrix(quat_from_axis_angle([1, 2, 3], 0.7))
    J0 = inertia_tensor(pts, 1.0)
    J = inertia_tensor(pts @ R.T, 1.0)
    assert np.allclose(J, R @ J0 @ R.T)
    assert abs(J[0, 1]) > 1e-3 * J[0, 0]  # Eq. 19's terms are really there


def test_torque_free_spin_conserves_angular_momentum_and_keeps_the_quaternion_unit():
    body = RigidBody(box(6, 2, 12), 0.0008, [0, 0, 0], quat_from_axis_angle([0, 1, 0], 0.3))
    body.omega_body = np.array([3.0, 0.2, 1.0])  # near the unstable middle axis: a tumble
    L0 = body.angular_momentum()
    energy0 = 0.5 * body.omega_body @ body.inertia @ body.omega_body
    for _ in range(4000):
        body.step(np.zeros(3), np.zeros(3), 5e-4)
    L1 = body.angular_momentum()
    assert np.linalg.norm(L1 - L0) < 1e-4 * np.linalg.norm(L0)
    energy1 = 0.5 * body.omega_body @ body.inertia @ body.omega_body
    assert energy1 == pytest.approx(energy0, rel=1e-6)
    assert np.linalg.norm(body.orientation) == pytest.approx(1.0, abs=1e-12)
    assert np.abs(body.omega_body - [3.0, 0.2, 1.0]).max() > 0.1  # it really precessed


def test_constant_force_gives_uniform_acceleration():
    body = RigidBody(box(2, 2, 2), 0.5, [0, 0, 0], [1, 0, 0, 0])
    for _ in range(1000):
        body.step(np.array([0.0, 0.0, 4.0]), np.zeros(3), 1e-3)
    assert body.velocity[2] == pytest.approx(4.0 / 4.0 * 1.0)
    assert body.position[2] == pytest.approx(0.5 * 1.0 * 1.0**2, rel=2e-3)


def test_pitch_is_negative_when_the_nose_is_up():
    """The nose is the upstream (-z) end: turned about +x by +0.1 it rises."""
    up = RigidBody(box(6, 2, 12), 1.0, [0, 0, 0], quat_from_axis_angle([1, 0, 0], 0.1))
    nose = up.world(np.array([[0.0, 0.0, -0.12]]))[0]
    tail = up.world(np.array([[0.0, 0.0, 0.12]]))[0]
    assert nose[1] > tail[1]
    assert up.pitch() == pytest.approx(-0.1)


def test_planar_motion_stays_in_the_y_z_plane():
    body = RigidBody(box(6, 2, 12), 0.0008, [0, 0, 0], [1, 0, 0, 0], planar=True)
    for _ in range(200):
        body.step(np.array([1.0, 2.0, 3.0]), np.array([0.01, 0.02, 0.03]), 1e-3)
    assert body.position[0] == 0.0 and body.velocity[0] == 0.0
    axis = body.axis()
    assert axis[0] == pytest.approx(0.0, abs=1e-12) and body.pitch() != 0.0


def test_rocker_raises_the_ends_and_the_contacts_follow():
    from surfview.scene.build import board_points, contact_points
    from surfview.scene.loader import load_scene

    flat = load_scene("surf")
    bent = load_scene("surf", ["board.rocker=0.02"])
    p0, p1 = board_points(flat), board_points(bent)
    assert np.allclose(p1.mean(axis=0), 0.0, atol=1e-12)  # still centred on the centroid
    ends = np.abs(p1[:, 2]) == np.abs(p1[:, 2]).max()
    middle = np.abs(p1[:, 2]) == np.abs(p1[:, 2]).min()
    lift = (p1[ends, 1] - p0[ends, 1]).mean() - (p1[middle, 1] - p0[middle, 1]).mean()
    z_end, z_mid = np.abs(p1[:, 2]).max(), np.abs(p1[:, 2]).min()
    assert lift == pytest.approx(0.02 * ((2 * z_end / 0.24) ** 2 - (2 * z_mid / 0.24) ** 2))
    nose0, _ = contact_points(flat)
    nose1, tail1 = contact_points(bent)
    assert nose1[1] == pytest.approx(tail1[1]) and nose1[1] > nose0[1]


def test_planar_rotation_follows_the_torque_as_the_full_equations_do():
    """A torque about x: the planar step (rotation about x only) and Euler's equations in 3-D
    give the same spin and pose, and a positive torque about x turns the nose (-z) up."""
    planar = RigidBody(box(6, 2, 12), 0.0008, [0, 0, 0], [1, 0, 0, 0], planar=True)
    full = RigidBody(box(6, 2, 12), 0.0008, [0, 0, 0], [1, 0, 0, 0])
    torque = np.array([2e-4, 0.0, 0.0])
    for _ in range(200):
        planar.step(np.zeros(3), torque, 1e-3)
        full.step(np.zeros(3), torque, 1e-3)
    spin = 0.2 * torque[0] / planar.inertia[0, 0]  # omega = K t / J_xx
    assert planar.omega_body[0] == pytest.approx(spin, rel=1e-9)
    assert np.allclose(planar.omega_body, full.omega_body, rtol=1e-9, atol=1e-12)
    assert np.allclose(planar.orientation, full.orientation, atol=1e-12)
    assert planar.pitch() == pytest.approx(-0.5 * spin * 0.2, rel=0.01) and planar.pitch() < 0


def test_the_stored_pose_places_the_particles_as_the_body_moves_them():
    """place_points from RigidBody.pose (the rows both backends read): x = X + R r and
    u = U + omega x (x - X_c), as the body's own world() and point_velocity() have them, with
    the centre of mass off the particles' centroid (a carried point mass)."""
    local = box(6, 2, 12)
    body = RigidBody(local, 0.0008, [0.1, -0.2, 0.3], quat_from_axis_angle([1, 2, 3], 0.7),
                     point_masses=[(np.array([0.0, 0.02, -0.05]), 0.5)])
    body.com_velocity = np.array([0.4, -0.1, 0.2])
    body.omega_body = np.array([1.5, -0.3, 0.8])
    pos, vel = np.zeros_like(local), np.zeros_like(local)
    place_points(local, np.arange(len(local)), body.pose(), pos, vel)
    assert np.allclose(pos, body.world(local), atol=1e-14)
    assert np.allclose(vel, body.point_velocity(pos), atol=1e-14)


def test_a_stored_body_motion_reads_back_and_gives_the_rigid_acceleration():
    """store_body_motion then body_motion_at give the BodyMotion back; rigid_acceleration of it
    is A + alpha x r + omega x (omega x r), and the resultant of unit forces is their sum and
    moment."""
    a, alpha, omega, centre = ([1.0, -2.0, 0.5], [0.3, 0.1, -0.4], [2.0, -1.0, 0.5],
                               [0.2, 0.1, -0.3])
    values = np.zeros(MOTION_SIZE + 3)
    store_body_motion(values, 3, np.array(a), np.array(alpha), np.array(omega), np.array(centre))
    motion = body_motion_at(values, 3)
    assert motion == BodyMotion(tuple(a), tuple(alpha), tuple(omega), tuple(centre))
    point = np.array([0.7, -0.4, 0.9])
    r = point - centre
    expected = np.array(a) + np.cross(alpha, r) + np.cross(omega, np.cross(omega, r))
    assert np.allclose(rigid_acceleration(motion, *point), expected, atol=1e-14)
    pos = np.array([point, -point])
    forces = np.array([[1.0, 0.0, 0.0], [0.0, 2.0, 0.0]])
    out = np.zeros(6)
    resultant(forces, np.empty(0), 1.5, np.arange(2), pos, np.array(centre), out)
    moment = sum(np.cross(x - centre, 1.5 * f) for x, f in zip(pos, forces, strict=True))
    assert np.allclose(out, np.concatenate([1.5 * forces.sum(axis=0), moment]), atol=1e-14)
