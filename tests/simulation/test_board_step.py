"""The board's compiled step against the same step written plainly in Python, at every step
of a run.

:func:`surfview.simulation.board.advance_board` does the board's whole step in one compiled call:
loads, contact, controller (Eq. 22), weight shift (Eq. 25 or PID), rigid body. ``reference_advance``
below is that step as a sequence of plain calls (``tests/helpers/reference.py``'s controller
step and weight shift, ``RigidBody.step``, numpy products), as the board stepped before it was
compiled. ``surf`` at the live preview's h runs 2,000 compiled steps, board free and the
controller on, a slider moved half-way; after each, the board is put back as it was before the
step and ``reference_advance`` takes the same step from it, with the fluid's load that step
found; the two must agree within 1e-9 (they do the same operations in the same order, R r by
``matvec`` in both, and agree bit for bit on this machine; the tolerance leaves room for another
compiler's round-off). The compiled run then goes on from its own state. Comparing each step
from one state, rather than two runs, keeps the fluid out of it: the CPU's step is compiled
whole, so a second run could not take the board's step any other way.
"""

import numpy as np
import pytest
from helpers.reference import controller_integrate, controller_step, shift_ratio_of

from surfview.control.weight_shift import unclipped_ratio
from surfview.physics.rigid_body import Hold, cross3, matvec
from surfview.scene.loader import load_scene
from surfview.scene.schema import HoldMode
from surfview.simulation.board import FLUID_LOAD, LOAD_NAMES, TRACK_ERROR_STEPS, TRACK_ERROR_SUM
from surfview.simulation.simulation import Simulation

STEPS = 2000
PREVIEW = ["physics.h=0.04", "relaxation.duration=0.02", "run.record=false"]


def reference_advance(board, dt: float, released: bool) -> None:
    """The board's step from the Python objects, writing what ``BoardSystem.advance`` writes."""
    b = board.body
    com = b.center_of_mass
    position, rotation = b.position, b.rotation
    arm = position - com
    loads = {"fluid": board.fluid_force()}
    weight = board.board_mass * board.gravity
    loads["weight"] = (weight, cross3(arm, weight))
    pos, vel, index = board.stepper.body_points(b)
    push, board.touching = board.contact.resultant(pos, vel, index, com)
    loads["contact"] = (push[:3], push[3:])
    w = board.gains.weight
    if board.controller is not None and released:
        z, v = float(position[2]), float(b.velocity[2])
        theta = controller_step(board.controller, z, v, dt)
        board.weight_ratio = shift_ratio_of(board.weight_shift, board.gains, b.pitch(), theta, dt)
        shift = board.weight_shift
        controller_integrate(board.controller, z, dt,
                             unclipped_ratio(shift.law, shift.state, board.gains.values,
                                             b.pitch(), theta))
    for name, local, share in (("nose", board.nose_local, board.weight_ratio),
                               ("tail", board.tail_local, 1.0 - board.weight_ratio)):
        f = share * w * board.down
        loads[name] = (f, cross3(arm + matvec(rotation, local), f))
    used = ["fluid", "weight"] + (["contact"] if board.touching else []) + ["nose", "tail"]
    force, torque = loads["fluid"][0].copy(), loads["fluid"][1].copy()
    for name in used[1:]:
        force += loads[name][0]
        torque += loads[name][1]
    for k, name in enumerate(LOAD_NAMES):
        board.load_rows[k] = np.concatenate(loads[name])
    hold = board.config.relaxation.hold if board.config.relaxation else HoldMode.FLOATING
    b.held = Hold.FREE if released else Hold(hold)
    com_velocity, omega = b.com_velocity.copy(), b.omega.copy()
    b.step(force, torque, dt)
    motion = board.stepper.body_motion
    motion[0:3] = (b.com_velocity - com_velocity) / dt
    motion[3:6] = (b.omega - omega) / dt
    motion[6:9] = b.omega
    motion[9:12] = b.center_of_mass
    if released and board.controller is not None:
        board.tracking[TRACK_ERROR_SUM] += abs(float(b.position[2]) - board.gains.z_target)
        board.tracking[TRACK_ERROR_STEPS] += 1


LAWS = {"proportional": [], "pid": ["controller.law=pid", "controller.ki=20", "controller.kd=0.05"],
        "integral": ["controller.integral=2"]}
COMPARED = ("com", "com_velocity", "omega_body", "orientation", "controller_state",
            "law_state", "load_rows", "tracking", "touching")


@pytest.mark.parametrize("law", sorted(LAWS))
def test_the_compiled_board_step_follows_the_python_one_over_2000_steps(law):
    sim = Simulation(load_scene("surf", [*PREVIEW, *LAWS[law]]))
    board = sim.board
    for step in range(STEPS):
        if step == STEPS // 2:  # a slider moved half-way: both read it from the same place
            sim.set_parameter("controller.sigma", 20.0, "test")
            sim.set_parameter("surfer.weight", 3.0, "test")
        dt, released = sim.next_dt(), sim.released
        before = board.checkpoint()
        sim.step()
        after, motion = board.checkpoint(), board.stepper.body_motion.copy()
        board.restore(before)  # the same step again, from the same state, in Python
        board.load_rows[FLUID_LOAD] = after["load_rows"][FLUID_LOAD]  # (the step's fluid load)
        reference_advance(board, dt, released)
        again = board.checkpoint()
        for key in COMPARED:
            assert np.allclose(again[key], after[key], rtol=1e-9, atol=1e-12), (step, key)
        assert np.allclose(board.stepper.body_motion, motion, rtol=1e-9, atol=1e-12), step
        board.restore(after)  # the compiled run goes on from its own state
        board.stepper.body_motion[:] = motion
    assert sim.released and board.error_steps > STEPS // 2
    # the controller did act: theta left its trim, T left 0.5
    assert board.controller.theta != pytest.approx(-0.07, abs=1e-4)
    assert board.weight_ratio != 0.5
    if law == "integral":  # the outer integral moved the target
        assert board.controller.integral != 0.0


class SpringLoad:
    """The fluid's load on a board without a fluid step: a spring and a damper about where the
    board starts, in height, along the wave and in pitch, so that the board moves, the
    controller sees its Z change and the weight shift acts, at the cost of the board's step
    alone (no compiled fluid step: a planted slip in the board's step then compiles only it)."""

    def __init__(self, board):
        self.board, self.rest = board, board.body.position.copy()
        self.weight = board.board_mass * float(np.linalg.norm(board.gravity))

    def __call__(self, paper: bool, scale: float, center) -> np.ndarray:
        b = self.board.body
        off, v = b.position - self.rest, b.velocity
        force = np.array([0.0, self.weight * (1.2 - 40.0 * off[1]) - 5.0 * v[1],
                          -20.0 * off[2] + 8.0 - 2.0 * v[2]])
        torque = np.array([-3.0 * b.pitch() - 0.3 * b.omega[0], 0.0, 0.0])
        return np.concatenate([force, torque])


@pytest.mark.parametrize("law", sorted(LAWS))
def test_the_board_step_alone_follows_the_python_one_from_each_state(law):
    """The same comparison on the board's step alone (``BoardSystem.advance``, the compiled
    :func:`advance_board`), driven by :class:`SpringLoad`: 600 steps, a slider moved half-way;
    loads by name, controller, weight shift and motion agree with the reference to 1e-9."""
    sim = Simulation(load_scene("surf", [*PREVIEW, *LAWS[law]]))
    board = sim.board
    board.stepper.body_resultant = SpringLoad(board)
    dt = sim.config.time.dt
    ratios, thetas = set(), set()
    for step in range(600):
        if step == 300:
            sim.set_parameter("controller.sigma", 20.0, "test")
            sim.set_parameter("surfer.weight", 3.0, "test")
        before = board.checkpoint()
        board.advance(dt, True)
        after, motion = board.checkpoint(), board.stepper.body_motion.copy()
        board.restore(before)
        board.load_rows[FLUID_LOAD] = after["load_rows"][FLUID_LOAD]
        reference_advance(board, dt, True)
        again = board.checkpoint()
        for key in COMPARED:
            assert np.allclose(again[key], after[key], rtol=1e-9, atol=1e-12), (step, key)
        assert np.allclose(board.stepper.body_motion, motion, rtol=1e-9, atol=1e-12), step
        board.restore(after)
        board.stepper.body_motion[:] = motion
        ratios.add(round(board.weight_ratio, 6))
        thetas.add(round(board.controller.theta, 6))
    assert len(ratios) > 10 and len(thetas) > 10  # the weight shift and the controller acted
