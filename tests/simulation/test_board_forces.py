"""The loads on the board, one step at a time: the fluid's force and torque against hydrostatics,
and the surfer's mass in the board's mass and inertia. Each test builds a scene and steps it
once or not at all, so a wrong sign or a dropped term fails in seconds, not after a run."""

import numpy as np
import pytest

from surfview.physics.rigid_body import Hold
from surfview.scene.build import contact_points
from surfview.scene.loader import load_scene
from surfview.simulation.simulation import Simulation

RHO0, G, DX = 1000.0, 9.81, 0.02
HELD_BOX = ["board.size=[0.16, 0.08, 0.16]", "board.center=[0.15, 0.1, 0.3]",
            "board.density=100", "relaxation.hold=fixed"]
SURFACE = 0.2  # the still water's surface in floating-board


def first_step_force(overrides):
    sim = Simulation(load_scene("floating-board", overrides))
    sim.step()
    force, torque = sim.board.fluid_force()
    return sim, force, torque


@pytest.mark.parametrize("coupling, low, high", [
    # the walls' extrapolated pressure on the box's faces is rho0 g depth from the first step
    # (the water starts in hydrostatic balance): rho0 V g up within 3 % (the held-box test over
    # 0.8 s gives the same within 5 %)
    ("momentum", 0.97, 1.03),
    # Eq. 20 literally: rho_b h^3 of each neighbour's pressure term, about rho_b/rho0 of the
    # reaction at rho_b = 100
    ("paper", 0.03, 0.3),
])
def test_a_held_submerged_box_feels_archimedes_from_the_first_step(coupling, low, high):
    """The fluid pushes a held, submerged box up with rho0 V g (or the paper coupling's
    fraction of it) from the first step, and sideways with nothing."""
    sim, force, _ = first_step_force(HELD_BOX + [f"board.coupling={coupling}"])
    archimedes = RHO0 * len(sim.board.body.local) * DX**3 * G
    assert low * archimedes < force[1] < high * archimedes
    assert abs(force[0]) < 1e-9 * archimedes and abs(force[2]) < 0.01 * archimedes


@pytest.mark.parametrize("pitch", [0.3, -0.3])
def test_a_tilted_board_half_in_the_water_feels_buoyancy_at_its_centre_of_buoyancy(pitch):
    """Held with its centre at the surface and the nose down (pitch > 0) or up: the fluid's
    torque about the centre of mass is the buoyancy's, r_B x F with r_B the mean offset of the
    submerged particles (within 15 %), and it turns the deeper end up."""
    sim, force, torque = first_step_force([f"board.center=[0.15, {SURFACE}, 0.3]",
                                           f"board.pitch={pitch}", "relaxation.hold=fixed"])
    body = sim.board.body
    pos = sim.state.pos[sim.stepper.body_index]
    submerged = pos[:, 1] < SURFACE
    assert 0.3 < submerged.mean() < 0.7
    arm = pos[submerged].mean(axis=0) - body.center_of_mass
    assert force[1] > 0
    assert torque[0] == pytest.approx(np.cross(arm, force)[0], rel=0.15)
    # the deeper end is the nose (-z) when pitch > 0; a torque about +x lifts the -z end
    assert np.sign(torque[0]) == np.sign(pitch)


def test_the_surfers_mass_rides_on_the_board_in_its_mass_and_inertia():
    """surfer.carried: W/g at the two contact points adds to M, moves the centre of mass up
    toward the feet and adds (W/2g) |r|^2 about it for each foot -- twenty times the board's
    own pitch inertia on `surf`."""
    config = load_scene("surf", ["physics.h=0.04", "relaxation.duration=0"])
    sim = Simulation(config)
    body = sim.board.body
    m_b = config.board.density * config.physics.h**3
    points = body.local
    feet = np.array(contact_points(config))
    foot_mass = 0.5 * config.surfer.weight / G
    assert body.mass == pytest.approx(m_b * len(points) + 2 * foot_mass)
    com = (m_b * points.sum(axis=0) + foot_mass * feet.sum(axis=0)) / body.mass
    assert np.allclose(body.com_local, com)
    assert com[1] > 0.5 * points[:, 1].max()  # the surfer dominates: the centre rises
    # pitch (about x) inertia, written out: sum m (y^2 + z^2) about the centre of mass
    own = m_b * (((points - com)[:, 1:] ** 2).sum())
    surfer = foot_mass * (((feet - com)[:, 1:] ** 2).sum())
    assert body.inertia[0, 0] == pytest.approx(own + surfer)
    assert surfer > 10 * own
    # and it is what a torque meets
    body.held = Hold.FREE
    body.step(np.zeros(3), np.array([0.01, 0.0, 0.0]), 1e-3)
    assert body.omega_body[0] == pytest.approx(1e-3 * 0.01 / (own + surfer))


def test_without_carried_mass_the_board_has_its_own_mass_only():
    config = load_scene("surf", ["physics.h=0.04", "relaxation.duration=0",
                                 "surfer.carried=false"])
    body = Simulation(config).board.body
    m_b = config.board.density * config.physics.h**3
    assert body.mass == pytest.approx(m_b * len(body.local))
    assert np.allclose(body.com_local, 0.0, atol=1e-12)


def test_a_live_change_of_w_changes_the_weight_and_the_carried_mass_keeping_the_motion():
    """The W slider means a heavier (or lighter) surfer: the contact forces are T W and
    (1 - T) W with the new W, and with ``surfer.carried`` the board's mass and inertia are those
    of a board built with that W; the board's pose and rigid velocity do not jump."""
    overrides = ["physics.h=0.04", "relaxation.duration=0"]
    sim = Simulation(load_scene("surf", overrides))
    for _ in range(5):
        sim.step()
    body = sim.board.body
    body.omega_body[:] = [0.3, 0.0, 0.0]  # a board in motion: its velocity field must carry over
    probe = body.world(np.array([[0.0, 0.0, 0.1], [0.0, 0.01, -0.1]]))
    before_pose = body.position.copy(), body.orientation.copy()
    before_velocity = body.point_velocity(probe)
    sim.set_parameter("surfer.weight", 12.0, "slider")
    fresh = Simulation(load_scene("surf", overrides + ["surfer.weight=12"])).board.body
    assert body.mass == pytest.approx(fresh.mass)
    assert np.allclose(body.inertia, fresh.inertia) and np.allclose(body.com_local,
                                                                    fresh.com_local)
    assert np.allclose(body.position, before_pose[0]) and np.allclose(body.orientation,
                                                                      before_pose[1])
    assert np.allclose(body.point_velocity(probe), before_velocity, atol=1e-12)
    # the surfer's forces: T W + (1 - T) W = W, straight down
    sim.step()
    board = sim.board
    weight_only = board.force - board.fluid_force()[0] - board.board_mass * board.gravity
    if not board.touching:
        assert weight_only[1] == pytest.approx(-12.0, rel=1e-9)
    assert sim.parameter_log[-1][2:] == ("surfer.weight", 12.0, "slider")


@pytest.mark.parametrize("ratio", [1.0, 0.0, 0.3])
def test_each_load_acts_where_it_should_and_the_weight_on_the_nose_turns_it_down(ratio):
    """One step of surf with the board held and the surfer's ratio T set: T W acts straight
    down at the nose contact (the upstream end, -z, on the top surface), (1 - T) W at the tail
    (+z), the board's weight M g at its particles' centroid, each as a force and its torque
    about the centre of mass. All the weight on the nose turns the nose down (the pitch grows,
    paper Eq. 25: T > 0.5 when the board is more nose-up than its target), on the tail up."""
    sim = Simulation(load_scene("surf", ["physics.h=0.04", "relaxation.duration=0.01"]))
    board = sim.board
    board.weight_ratio = ratio  # held: the weight shift does not act before the release
    sim.step()
    body, loads, w = board.body, board.loads, sim.config.surfer.weight
    com = body.center_of_mass
    particles = sim.state.pos[sim.stepper.body_index]
    local, half = body.local, 0.5 * sim.config.physics.h  # faces: half a spacing out
    for name, share, point, end in (("nose", ratio, board.nose_local, local[:, 2].min() - half),
                                    ("tail", 1 - ratio, board.tail_local,
                                     local[:, 2].max() + half)):
        force, torque = loads[name]
        assert np.allclose(force, [0.0, -share * w, 0.0], atol=1e-12)
        # in the board's frame: on the top face, at that end (upstream is -z)
        assert point[2] == pytest.approx(end) and point[1] == pytest.approx(local[:, 1].max()
                                                                            + half)
        assert np.allclose(torque, np.cross(body.world(point) - com, force), atol=1e-12)
    force, torque = loads["weight"]
    assert np.allclose(force, board.board_mass * np.array([0.0, -G, 0.0]))
    assert np.allclose(torque, np.cross(particles.mean(axis=0) - com, force), atol=1e-12)
    # the surfer's two loads alone, on the board at rest: which way does the pitch go?
    surfer = loads["nose"][1] + loads["tail"][1]
    pitch = body.pitch()
    body.held = Hold.FREE
    body.velocity[:] = 0.0
    body.omega_body[:] = 0.0
    body.step(np.zeros(3), surfer, 1e-3)
    body.step(np.zeros(3), np.zeros(3), 1e-3)
    turned = body.pitch() - pitch
    if ratio > 0.5:
        assert turned > 0  # nose down
    else:
        assert turned < 0  # nose up
