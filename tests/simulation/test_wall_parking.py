"""Walls far from everything that moves are left out of the step, and nothing changes for it:
the same scene stepped with and without parking ends in the same state to round-off."""

import numpy as np

from surfview.physics.particles import FLUID, WALL
from surfview.scene.loader import load_scene
from surfview.simulation.simulation import Simulation

SURF_SHORT = ["relaxation.duration=0.5"]


def by_id(state):
    order = np.argsort(state.ids)
    return {name: getattr(state, name)[order] for name in ("ids", "pos", "vel", "rho", "kind")}


def test_parking_far_walls_changes_nothing_over_2000_steps():
    """`surf` from its start, 2,000 steps (0.5 s held, 0.5 s released): the inflow fills the
    ramp, the board is released and pitches; parked walls come back as the sheet reaches
    them. Positions agree within 1e-9 m, velocities within 1e-6 m/s, densities within 1e-5 of
    rho0 (round-off of a different summation order, grown over 2,000 steps), and the board's
    pose within 1e-9."""
    runs = []
    for park in (True, False):
        sim = Simulation(load_scene("surf", SURF_SHORT))
        sim.stepper.park_far_walls = park
        sim.stepper.particles_changed()
        least, everything = sim.state.n, True
        for _ in range(2000):
            sim.step()
            least = min(least, sim.stepper.active)
            everything &= sim.stepper.active == sim.state.n
        runs.append((sim, least, everything))
    (parked, least, _), (full, _, everyone) = runs
    assert everyone  # without parking every particle takes part
    walls = int((parked.state.kind == WALL).sum())
    assert least < parked.state.n - 0.3 * walls  # a third of the walls at least sat out
    a, b = by_id(parked.state), by_id(full.state)
    assert np.array_equal(a["ids"], b["ids"]) and np.array_equal(a["kind"], b["kind"])
    fluid = a["kind"] == FLUID
    assert np.abs(a["pos"] - b["pos"])[fluid].max() < 1e-9
    assert np.abs(a["vel"] - b["vel"])[fluid].max() < 1e-6
    assert np.abs(a["rho"] - b["rho"])[fluid].max() < 1e-2
    pa, pb = parked.board.body, full.board.body
    assert np.abs(pa.position - pb.position).max() < 1e-9
    assert np.abs(pa.orientation - pb.orientation).max() < 1e-9


def test_a_parked_wall_comes_back_when_water_reaches_it(tmp_path):
    """A dam break: the far wall of the tank sits out until the surge nears it, then takes
    part (its pressure pushes the water back) -- the run matches the unparked one."""
    scene_runs = []
    for park in (True, False):
        sim = Simulation(load_scene("dambreak"))
        sim.stepper.park_far_walls = park
        sim.stepper.particles_changed()
        far_wall_active = []
        for _ in range(1000):  # 0.5 s: the surge reaches the far wall (x = 1 m)
            sim.step()
            s, m = sim.state, sim.stepper.active
            far = (s.kind[:m] == WALL) & (s.pos[:m, 0] > 0.99)
            far_wall_active.append(int(far.sum()))
        scene_runs.append((sim, far_wall_active))
    (parked, seen), (full, _) = scene_runs
    assert seen[0] == 0 and seen[-1] > 0  # parked at first, back once the water came
    a, b = by_id(parked.state), by_id(full.state)
    fluid = a["kind"] == FLUID
    assert np.abs(a["pos"] - b["pos"])[fluid].max() < 1e-9
    assert a["pos"][fluid, 0].max() > 0.9  # the water really reached it
