"""The cell-list neighbour search against an O(N^2) search."""

import numpy as np

from surfview.physics.neighbours import FLUID, WALL, NeighbourGrid, brute_force_neighbours

H = 0.02


def listed(grid: NeighbourGrid, i: int) -> set[int]:
    return set(grid.neighbours[i, : grid.count[i]].tolist())


def test_random_fluid_points_match_brute_force():
    rng = np.random.default_rng(1)
    pos = rng.uniform(0.0, 0.3, size=(1500, 3))
    kind = np.full(len(pos), FLUID, dtype=np.int8)
    grid = NeighbourGrid([0, 0, 0], [0.3, 0.3, 0.3], H, len(pos))
    grid.build(pos, kind)
    reference = brute_force_neighbours(pos, 2 * H)
    assert all(listed(grid, i) == reference[i] for i in range(len(pos)))


def test_points_outside_the_grid_lose_no_pair():
    """Particles beyond the grid are clamped into its edge cells and still find each other."""
    rng = np.random.default_rng(2)
    pos = rng.uniform(-0.2, 0.5, size=(1200, 3))
    kind = np.full(len(pos), FLUID, dtype=np.int8)
    grid = NeighbourGrid([0, 0, 0], [0.3, 0.3, 0.3], H, len(pos))
    grid.build(pos, kind)
    reference = brute_force_neighbours(pos, 2 * H)
    assert all(listed(grid, i) == reference[i] for i in range(len(pos)))


def test_walls_list_only_fluid_neighbours():
    rng = np.random.default_rng(3)
    pos = rng.uniform(0.0, 0.2, size=(800, 3))
    kind = np.where(rng.random(len(pos)) < 0.5, FLUID, WALL).astype(np.int8)
    grid = NeighbourGrid([0, 0, 0], [0.2, 0.2, 0.2], H, len(pos))
    grid.build(pos, kind)
    reference = brute_force_neighbours(pos, 2 * H)
    for i in range(len(pos)):
        expected = reference[i] if kind[i] == FLUID else {j for j in reference[i] if kind[j] == FLUID}
        assert listed(grid, i) == expected


def test_capacity_grows_instead_of_dropping_neighbours():
    """A cluster denser than the list capacity makes the list grow, not truncate."""
    rng = np.random.default_rng(4)
    pos = rng.uniform(0.0, 0.03, size=(300, 3))  # ~300 particles within 2h of each other
    kind = np.full(len(pos), FLUID, dtype=np.int8)
    grid = NeighbourGrid([0, 0, 0], [0.1, 0.1, 0.1], H, len(pos), capacity=8)
    grid.build(pos, kind)
    assert grid.capacity > 8
    reference = brute_force_neighbours(pos, 2 * H)
    assert all(listed(grid, i) == reference[i] for i in range(len(pos)))
