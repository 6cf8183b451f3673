"""The cell-list neighbour search against an O(N^2) search."""

import numpy as np
from helpers.reference import brute_force_neighbours

from surfview.physics.neighbours import NeighbourGrid
from surfview.physics.particles import BODY, FLUID, GHOST, WALL

H = 0.02


def listed(grid: NeighbourGrid, i: int) -> set[int]:
    if not hasattr(grid, "_sets"):
        grid._sets = grid.neighbour_sets()
    return grid._sets[i]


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


def test_walls_pair_only_with_fluid():
    rng = np.random.default_rng(3)
    pos = rng.uniform(0.0, 0.2, size=(800, 3))
    kind = np.where(rng.random(len(pos)) < 0.5, FLUID, WALL).astype(np.int8)
    grid = NeighbourGrid([0, 0, 0], [0.2, 0.2, 0.2], H, len(pos))
    grid.build(pos, kind)
    reference = brute_force_neighbours(pos, 2 * H)
    for i in range(len(pos)):
        expected = (reference[i] if kind[i] == FLUID
                    else {j for j in reference[i] if kind[j] == FLUID})
        assert listed(grid, i) == expected


def assert_solid_pairs_last(grid: NeighbourGrid, kind: np.ndarray) -> int:
    """Each slot lists its pairs of fluid (ghosts counted as fluid) before those with a solid
    end (a wall or board particle), which begin at ``solid_from``; returns how many of the
    latter there are."""
    n = len(grid.order)
    slot = np.arange(grid.pairs.shape[1])[None, :]
    listed_ = slot < grid.count[:n, None]
    owner = np.broadcast_to(kind[grid.order][:, None], listed_.shape)
    partner = kind[np.where(listed_, grid.pairs[:n], 0)]  # (unlisted places hold anything)
    solid = lambda k: (k == WALL) | (k == BODY)  # noqa: E731
    with_solid = listed_ & (solid(owner) | solid(partner))
    assert np.array_equal(with_solid, listed_ & (slot >= grid.solid_from[:n, None]))
    assert not (listed_ & solid(owner) & solid(partner)).any()
    return int(with_solid.sum())


def test_pairs_with_a_solid_end_come_last_in_each_slot():
    """Fluid, ghosts, walls and board particles mixed: every pair is found, and the pairs with
    a wall or board particle are listed after the others, where the boundary pressure reads
    them (``solid_from``)."""
    rng = np.random.default_rng(8)
    pos = rng.uniform(0.0, 0.2, size=(900, 3))
    kind = rng.choice(np.array([FLUID, WALL, BODY, GHOST], dtype=np.int8), size=len(pos),
                      p=[0.55, 0.25, 0.1, 0.1])
    grid = NeighbourGrid([0, 0, 0], [0.2, 0.2, 0.2], H, len(pos))
    grid.build(pos, kind)
    assert assert_solid_pairs_last(grid, kind) > 500
    reference = brute_force_neighbours(pos, 2 * H)
    for i in range(len(pos)):
        expected = (reference[i] if kind[i] == FLUID
                    else {j for j in reference[i] if kind[j] == FLUID})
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


def test_a_list_filled_to_its_capacity_keeps_every_pair():
    """A slot with exactly ``capacity`` partners, and candidates after its last partner, keeps
    them all (the list grows only past its capacity, and truncates nothing at it)."""
    rng = np.random.default_rng(6)
    pos = rng.uniform(0.0, 0.15, size=(600, 3))
    kind = np.where(rng.random(len(pos)) < 0.7, FLUID, WALL).astype(np.int8)
    roomy = NeighbourGrid([0, 0, 0], [0.15, 0.15, 0.15], H, len(pos), capacity=200)
    roomy.build(pos, kind)
    full = int(roomy.count.max())
    grid = NeighbourGrid([0, 0, 0], [0.15, 0.15, 0.15], H, len(pos), capacity=full)
    grid.build(pos, kind)
    assert grid.capacity == full and int(grid.count.max()) == full  # filled, not grown
    reference = brute_force_neighbours(pos, 2 * H)
    for i in range(len(pos)):
        expected = (reference[i] if kind[i] == FLUID
                    else {j for j in reference[i] if kind[j] == FLUID})
        assert listed(grid, i) == expected


def test_each_pair_listed_once_and_chunks_cover_every_pair():
    """Pairs are found by their lower slot only, and no pair spans more than one chunk edge."""
    rng = np.random.default_rng(5)
    pos = rng.uniform(0.0, 0.25, size=(1000, 3))
    kind = np.full(len(pos), FLUID, dtype=np.int8)
    grid = NeighbourGrid([0, 0, 0], [0.25, 0.25, 0.25], H, len(pos))
    grid.build(pos, kind)
    slot_of = np.empty(len(pos), dtype=np.int64)
    slot_of[grid.order] = np.arange(len(pos))
    seen = set()
    for s in range(len(pos)):
        for j in grid.pairs[s, : grid.count[s]]:
            t = slot_of[j]
            assert t > s and t - s < grid.chunk_len
            pair = (int(grid.order[s]), int(j))
            assert pair not in seen and pair[::-1] not in seen
            seen.add(pair)
    assert len(seen) == sum(len(n) for n in brute_force_neighbours(pos, 2 * H)) // 2


def test_a_cluster_in_a_large_grid_bins_into_its_own_box():
    """The particles occupy a corner of a large grid: only the block of cells they span is
    cleared and summed, and pairs across its faces, and a particle sitting exactly on a cell
    edge, are still found."""
    rng = np.random.default_rng(6)
    pos = rng.uniform(0.40, 0.52, size=(900, 3))
    pos[:20] = np.round(pos[:20] / H) * H  # on cell edges, where round-off decides the cell
    kind = np.where(rng.random(len(pos)) < 0.7, FLUID, WALL).astype(np.int8)
    grid = NeighbourGrid([0, 0, 0], [2.0, 2.0, 2.0], H, len(pos))
    grid.build(pos, kind)
    assert np.prod(grid.box_dims) < np.prod(grid.dims) / 100
    assert np.all(grid.box_origin >= grid.origin)
    reference = brute_force_neighbours(pos, 2 * H)
    for i in range(len(pos)):
        expected = (reference[i] if kind[i] == FLUID
                    else {j for j in reference[i] if kind[j] == FLUID})
        assert listed(grid, i) == expected


def test_no_serial_cached_kernel_calls_a_parallel_one():
    """numba saves a serial cached kernel that calls a parallel one with a note to start the
    threading layer when it loads, and loses the note when the parallel callee came from the
    cache in the process that compiled the caller (numba issue 8578). Two runs compiling into a
    cold cache at once wrote such an entry for ``bin_particles`` (then calling the parallel
    ``cell_indices``), and every later process whose first kernel it was died with SIGSEGV
    (reproduced with a cold ``NUMBA_CACHE_DIR``: the callee cached alone, the caller compiled
    around it, then a fresh process). So no serial kernel of the package calls a parallel one;
    Python calls the two in turn."""
    import ast
    from pathlib import Path

    import surfview.physics

    kernels = {}
    for path in Path(surfview.physics.__file__).parent.glob("*.py"):
        for node in ast.parse(path.read_text()).body:
            if not isinstance(node, ast.FunctionDef):
                continue
            for deco in node.decorator_list:
                if isinstance(deco, ast.Call) and getattr(deco.func, "attr", "") == "njit":
                    options = {k.arg: getattr(k.value, "value", None) for k in deco.keywords}
                    called = {getattr(call.func, "id", getattr(call.func, "attr", None))
                              for call in ast.walk(node) if isinstance(call, ast.Call)}
                    kernels[f"{path.stem}.{node.name}"] = (node.name, options, called)
    parallel = {name for name, options, _ in kernels.values() if options.get("parallel")}
    assert {"cell_indices", "momentum", "continuity"} <= parallel  # the scan sees them
    offenders = {qualified: sorted(called & parallel)
                 for qualified, (_, options, called) in kernels.items()
                 if options.get("cache") and not options.get("parallel") and called & parallel}
    assert offenders == {}


def _pair_keys(grid: NeighbourGrid, ids: np.ndarray) -> np.ndarray:
    """Every listed pair as one sorted integer key of the two particles' ids."""
    counts = grid.count.astype(np.int64)
    first = np.repeat(grid.order, counts)
    second = np.concatenate([grid.pairs[s, :c] for s, c in enumerate(counts)]) if counts.sum() \
        else np.zeros(0, dtype=np.int64)
    a, b = ids[first], ids[second]
    lo, hi = np.minimum(a, b), np.maximum(a, b)
    return np.sort(lo * (1 << 32) + hi)


def test_the_pair_list_kept_over_steps_holds_every_pair_of_a_fresh_search_at_every_step():
    """The live preview's surf, 600 steps from its start (the inflow laid, the outflow
    removed, ghosts turned to fluid, the walls chosen again, the board released at step 40):
    at every step the pairs the kept list gives (VerletPairs) are those a fresh search of the
    same particles lists, each once, while the candidates are built again only every few
    steps."""
    from surfview.scene.loader import load_scene
    from surfview.simulation.simulation import Simulation

    sim = Simulation(load_scene("surf", ["physics.h=0.04", "relaxation.duration=0.02"]))
    stepper = sim.stepper
    fresh = NeighbourGrid(stepper.lower, stepper.upper, stepper.constants.h, stepper.active)
    steps, compared = 600, 0
    for _ in range(steps):
        sim.step()  # (its forces used the kept list at the step's start)
        m = stepper.active
        s = sim.state
        stepper.kept_pairs.refresh(s.pos[:m], s.kind[:m], s.ids[:m], stepper.grid)
        fresh.build(s.pos[:m], s.kind[:m])
        kept, new = _pair_keys(stepper.grid, s.ids[:m]), _pair_keys(fresh, s.ids[:m])
        assert len(kept) == len(new) and np.array_equal(kept, new), sim.steps
        assert (assert_solid_pairs_last(stepper.grid, s.kind[:m])
                == assert_solid_pairs_last(fresh, s.kind[:m]) > 0)
        compared += 1
    assert compared == steps
    assert sim.open_boundary.removed > 0 and sim.open_boundary.added > 0
    assert stepper.kept_pairs.builds < steps / 2  # kept, not built every step


def test_the_kept_pair_list_is_built_again_exactly_when_a_pair_may_have_come_within_2h():
    """VerletPairs' rule on its edges (skin s): the candidates within 2h + s miss no pair while
    no moving particle has moved s (toward a wall, which does not move) and no two have moved
    s toward each other, that is while the largest displacement is under s and twice the
    largest distance of a displacement from the centre of their bounding box is under s. A
    ghost and a board particle move as fluid does; a wall is not counted; a particle the list
    does not know, or no build yet, means a build, a particle gone does not."""
    from surfview.physics.kept_pairs import KEPT_BUILT, KEPT_VALID, N_KEPT, list_is_stale

    skin = 0.004
    rng = np.random.default_rng(5)
    kind = np.array([FLUID, FLUID, GHOST, BODY, WALL, FLUID], dtype=np.int8)
    built_pos = rng.uniform(0.0, 0.1, (len(kind), 3))
    ids = np.arange(10, 10 + len(kind))
    state = np.zeros(N_KEPT)

    def stale(pos, ids=ids, valid=1.0):
        state[KEPT_VALID], state[KEPT_BUILT] = valid, len(kind)
        where = np.zeros(100, dtype=np.int64)
        current = np.zeros(len(kind), dtype=np.int64)
        return bool(list_is_stale(state, skin, pos, kind[:len(pos)], ids, np.arange(10, 16),
                                  where, current, built_pos))

    def moved(*moves):
        pos = built_pos.copy()
        for row, d in moves:
            pos[row] += d
        return pos

    x = np.array([1.0, 0.0, 0.0])
    assert not stale(built_pos)
    assert stale(built_pos, valid=0.0)
    # all moving particles carried the same way: the largest displacement decides at s
    together = [(row, 0.999 * skin * x) for row in (0, 1, 2, 3, 5)]
    assert not stale(moved(*together))
    assert stale(moved(*[(row, skin * x) for row in (0, 1, 2, 3, 5)]))
    # one alone (a ghost, a board particle or fluid) moving s: toward a still neighbour
    for row in (0, 2, 3):
        assert not stale(moved((row, 0.999 * skin * x))), row
        assert stale(moved((row, skin * x))), row
    assert not stale(moved((4, 10 * skin * x)))  # a wall's own position is not read
    # two moving apart (or toward each other) by d each: 2 d is what their distance changed
    assert not stale(moved((0, 0.4999 * skin * x), (1, -0.4999 * skin * x)))
    assert stale(moved((0, 0.5 * skin * x), (1, -0.5 * skin * x)))
    # a particle gone leaves its pairs behind (the filter drops them); one the list does not
    # know has none listed
    assert not stale(built_pos[:5], ids=ids[:5])
    assert stale(built_pos, ids=np.array([10, 11, 12, 13, 14, 99]))
