"""The ghost-point free boundary, the inflow buffer and the board-wall contact."""

import csv
import json

import numpy as np
import pytest
from helpers import run_cli

from surfview.physics.contact import WallContact
from surfview.physics.open_boundary import InflowSpec, OpenBoundary
from surfview.physics.particles import FLUID, GHOST, ParticleState
from surfview.scene.loader import load_scene
from surfview.simulation.loop import run
from surfview.simulation.simulation import Simulation

H = 0.02


def state_of(points, kind, velocity=(0.0, 0.0, 1.0)):
    n = len(points)
    pos = np.asarray(points, dtype=np.float64)
    vel = np.tile(np.asarray(velocity, dtype=np.float64), (n, 1))
    return ParticleState(pos, vel, np.full(n, 1003.0), np.full(n, 0.008),
                         np.asarray(kind, dtype=np.int8), np.arange(n), np.zeros((n, 3)))


def test_ghost_rules_of_the_paper():
    """Outside by up to h: a ghost at rho0 with its velocity; beyond h: removed; back inside:
    fluid again."""
    ob = OpenBoundary([0, 0, 0], [1, 1, 1], H, H, 1000.0, 0.008)
    s = state_of([[0.5, 0.5, 0.5], [0.5, 0.5, 1.01], [0.5, 0.5, 1.03], [0.5, 0.5, 0.99]],
                 [FLUID, FLUID, GHOST, GHOST])
    assert ob.update(s, 1e-4)
    assert s.n == 3 and ob.removed == 1  # the ghost 1.5 h out is gone
    kinds = dict(zip(s.ids.tolist(), s.kind.tolist(), strict=True))
    assert kinds == {0: FLUID, 1: GHOST, 3: FLUID}
    leaving = s.ids.tolist().index(1)
    assert s.rho[leaving] == 1000.0 and s.vel[leaving, 2] == 1.0


def test_inflow_lays_a_layer_per_spacing_travelled():
    spec = InflowSpec(z=0.0, x_range=(0.0, 0.1), y_range=(0.0, 0.04), speed=2.0,
                      density=lambda y: np.full(len(y), 1000.0))
    ob = OpenBoundary([0, 0, 0], [0.1, 0.5, 1.0], H, H, 1000.0, 0.008, spec)
    buffer = ob.initial_buffer()
    assert len(buffer["pos"]) == 3 * 5 * 2  # three layers of the 5 x 2 cross-section
    s = state_of(buffer["pos"], buffer["kind"], (0.0, 0.0, 2.0))
    dt = 1e-3
    for _ in range(100):  # 0.1 s at 2 m/s: 0.2 m = 10 spacings
        s.pos += dt * s.vel
        ob.update(s, dt)
    assert ob.added == 10 * 10
    entered = (s.kind == FLUID).sum()
    assert entered == pytest.approx(100, abs=10)
    assert ((s.kind == GHOST) & (s.pos[:, 2] < 0)).sum() == 30  # the buffer stays full


CHANNEL = """
scene: {name: channel}
domain: {min: [-0.2, -0.2, -0.3], max: [0.3, 0.6, 0.8]}
fluid:
  - {min: [0, 0, 0], max: [0.1, 0.06, 0.4], velocity: [0, 0, 2.5]}
walls:
  - {kind: ramp, min: [-0.04, 0, -0.1], max: [0.14, 0, 0.5]}
  - {kind: slab, min: [-0.04, -0.04, -0.1], max: [0.0, 0.2, 0.5]}
  - {kind: slab, min: [0.1, -0.04, -0.1], max: [0.14, 0.2, 0.5]}
inflow: {z: 0.0, x: [0.0, 0.1], y: [0.0, 0.06], speed: 2.5}
free_boundary: {min: [0.0, -0.1, 0.0], max: [0.1, 0.4, 0.4]}
"""


def test_the_inflow_buffer_carries_the_sheet_s_hydrostatic_profile_into_the_channel(tmp_path):
    """The buffer's ghosts, at the start and in every layer laid later, have the density of
    the fluid at their height: the Tait EOS inverted for rho0 g (top - y) below the inflow's
    top, densest at the bed (measured: 1001.22 at y = 0.01, 1000.25 at y = 0.05 kg/m^3)."""
    scene = tmp_path / "channel.yaml"
    scene.write_text(CHANNEL)
    sim = Simulation(load_scene(str(scene)))
    state = sim.state
    fluid = state.kind == FLUID
    heights = np.unique(np.round(state.pos[fluid, 1], 9))
    assert len(heights) == 3
    profile = {}
    for y in heights:
        rho = state.rho[fluid & np.isclose(state.pos[:, 1], y)]
        assert np.ptp(rho) < 1e-9  # one density per height in the block
        profile[y] = rho[0]
    assert profile[heights[0]] > profile[heights[-1]] + 0.9  # denser at the bed

    def buffer_matches(rows) -> None:
        for y, rho in profile.items():
            at = rows & np.isclose(sim.state.pos[:, 1], y)
            assert at.sum() == 5 * (rows.sum() // 15)  # the cross-section's 5 columns
            assert np.allclose(sim.state.rho[at], rho, rtol=0, atol=1e-9), y

    start = state.kind == GHOST
    assert start.sum() == 3 * 5 * 3  # three layers of the 5 x 3 cross-section
    buffer_matches(start)
    first = set(state.ids[start].tolist())
    for _ in range(20):  # 0.01 s at 2.5 m/s: more than a spacing, so a layer is laid upstream
        sim.step()
    state = sim.state
    laid = (state.kind == GHOST) & (state.pos[:, 2] < 0) \
        & ~np.isin(state.ids, np.array(sorted(first)))
    assert laid.sum() >= 15
    buffer_matches(laid)


def test_inflow_and_outflow_balance_in_a_flat_channel(tmp_path):
    """Water enters and leaves a flat channel 0.4 m long at 2.5 m/s for 0.6 s (3.75 transits).
    Counting the fluid alone (the walls would hide a loss): once the first water has crossed
    (0.2 s), the count stays within one inflow layer (5 x 3 = 15 particles, 5 %) of its mean,
    does not drift, and the mean is within 8 % of the 300 particles it started with (measured:
    313-325, the layers entering in steps while the outlet removes particle by particle)."""
    scene = tmp_path / "channel.yaml"
    scene.write_text(CHANNEL)
    sim = Simulation(load_scene(str(scene)))
    times, counts = [], []

    class Count:
        def on_start(self, sim): ...
        def on_sample(self, sim, row):
            times.append(row["t"])
            counts.append(row["fluid_particles"])
        def on_end(self, sim, result): self.result = result

    obs = Count()
    run(sim, 0.6, [obs])
    assert obs.result.status == "completed"
    times, counts = np.array(times), np.array(counts)
    assert counts[0] == 300
    steady = counts[times >= 0.2]
    layer = 15
    assert np.abs(steady - steady.mean()).max() <= layer
    third, fourth = steady[: len(steady) // 2], steady[len(steady) // 2:]
    assert abs(third.mean() - fourth.mean()) < 0.02 * steady.mean()
    assert abs(steady.mean() / counts[0] - 1) < 0.08
    assert sim.open_boundary.added > 1000 and sim.open_boundary.removed > 1000


def test_wall_contact_pushes_out_and_never_pulls():
    walls = np.array([[0.0, -0.01, 0.0]])
    contact = WallContact(walls, H, stiffness=100.0, damping=1.0)
    inside, _ = contact.forces(np.array([[0.0, 0.0, 0.0]]), np.array([[0.0, -1.0, 0.0]]))
    assert inside[0, 1] > 0
    away, touching = contact.forces(np.array([[0.0, 0.005, 0.0]]), np.array([[0.0, 5.0, 0.0]]))
    assert away[0, 1] >= 0.0 and touching == 1
    far, touching = contact.forces(np.array([[0.0, 0.05, 0.0]]), np.zeros((1, 3)))
    assert touching == 0 and not far.any()


def test_surf_run_writes_the_control_series_and_the_paper_error(tmp_path):
    """0.05 s of relaxation and 0.05 s on the wave: the control columns in timeseries.csv, and
    the paper's error, mean |Z - Z~| over every step since the release (100), which the
    sampled abs_error = |z - Z~| integrated over the run approximates (measured: within
    0.1 %; the samples are 20 steps apart)."""
    proc = run_cli("run", "surf", "--duration", "0.05", "--set", "relaxation.duration=0.05",
                   "--out", str(tmp_path), "--no-record", "--quiet")
    assert proc.returncode == 0, proc.stderr
    with open(tmp_path / "timeseries.csv") as fh:
        rows = list(csv.DictReader(fh))
    for column in ("t", "z", "v", "theta_target", "theta_observed", "T", "abs_error"):
        assert column in rows[0]
    summary = json.loads((tmp_path / "summary.json").read_text())
    assert summary["status"] == "completed"
    figures = summary["scene_figures"]
    assert figures["z_start"] == -0.4 and figures["z_target"] == -0.4
    assert figures["error_steps"] == 100
    t = np.array([float(r["t"]) for r in rows])
    z = np.array([float(r["z"]) for r in rows])
    error = np.array([float(r["abs_error"]) for r in rows])
    assert t[0] == 0.0 and t[-1] == pytest.approx(0.05)
    assert np.allclose(error, np.abs(z + 0.4), rtol=0, atol=2e-9)  # z: 9 digits in the CSV
    assert error[-1] > 0  # the released board moves
    sampled_mean = (0.5 * (error[1:] + error[:-1]) * np.diff(t)).sum() / (t[-1] - t[0])
    assert figures["mean_abs_error"] == pytest.approx(sampled_mean, rel=0.02)
    assert summary["relaxation"]["duration"] == 0.05


class NumpyOpenBoundary(OpenBoundary):
    """The free-boundary rules as they were written in NumPy before they were compiled: the
    reference the compiled pass must reproduce particle for particle (the inflow's feeding,
    unchanged, is shared)."""

    def update(self, state, dt):
        pos, kind = state.pos, state.kind
        below = np.maximum(self.lower - pos, 0.0)
        above = np.maximum(pos - self.upper, 0.0)
        outside = np.maximum(below, above).max(axis=1)
        changed = False
        leaving = (kind == FLUID) & (outside > 0.0)
        if leaving.any():
            kind[leaving] = GHOST
            state.rho[leaving] = self.rho0
            changed = True
        back = (kind == GHOST) & (outside == 0.0)
        if back.any():
            kind[back] = FLUID
            changed = True
        gone = (kind == GHOST) & (outside > self.h)
        if self.inflow is not None:
            buffer_zone = ((pos[:, 2] >= self.inflow.z - (self.inflow.layers + 1) * self.dx)
                           & (pos[:, 2] < self.lower[2]) & (above.max(axis=1) == 0.0)
                           & (below[:, 0] == 0.0) & (below[:, 1] == 0.0))
            gone &= ~buffer_zone
        if gone.any():
            self.removed += int(gone.sum())
            state.keep(~gone)
            changed = True
        return self.feed(state, dt) or changed  # the inflow was not rewritten


def test_the_compiled_open_boundary_matches_the_numpy_rules_step_by_step(tmp_path):
    """The flat channel stepped twice, once with each implementation: the same particles
    enter and leave (same ids), the same count every step, and the same state to the bit."""
    scene = tmp_path / "channel.yaml"
    scene.write_text(CHANNEL)
    compiled = Simulation(load_scene(str(scene)))
    reference = Simulation(load_scene(str(scene)))
    ob = compiled.open_boundary
    ref = NumpyOpenBoundary(ob.lower, ob.upper, ob.h, ob.dx, ob.rho0, ob.particle_mass,
                            ob.inflow)
    ref.upstream_z = ob.upstream_z
    reference.open_boundary = ref
    for _ in range(400):  # 0.2 s: the first water crosses the outlet
        compiled.step()
        reference.step()
        assert compiled.state.n == reference.state.n
        assert np.array_equal(compiled.state.ids, reference.state.ids)
    assert ob.added == ref.added == 25 * 15  # 0.2 s at 2.5 m/s: 25 layers of 5 x 3
    assert ob.removed == ref.removed > 0
    for name in ("pos", "vel", "rho", "kind"):
        assert np.array_equal(getattr(compiled.state, name), getattr(reference.state, name)), name


def test_the_particle_arrays_do_not_reallocate_as_layers_enter(tmp_path):
    """The state's buffers grow geometrically: once grown to hold the channel's steady count,
    the 75 layers that enter in 0.6 s are written into the room already there."""
    scene = tmp_path / "channel.yaml"
    scene.write_text(CHANNEL)
    sim = Simulation(load_scene(str(scene)))
    buffers = []
    for _ in range(1200):
        sim.step()
        buffers.append(id(sim.state._buffers["pos"]))
    assert sim.open_boundary.added == 75 * 15
    assert sim.state.reallocations <= 1
    assert len(set(buffers)) <= 2
    assert sim.state.capacity >= sim.state.n


@pytest.mark.parametrize("gone", ["none", "all", "first", "last", "half"])
def test_removing_particles_keeps_the_others_in_order_in_every_field(gone):
    """ParticleState.keep moves every field's kept rows to the front in one pass, in order,
    whichever rows go (none, all, only the first or the last, every other one)."""
    n = 50
    rng = np.random.default_rng(7)
    state = ParticleState(rng.normal(size=(n, 3)), rng.normal(size=(n, 3)), rng.random(n),
                          rng.random(n), rng.integers(0, 4, n).astype(np.int8),
                          rng.permutation(n).astype(np.int64), rng.normal(size=(n, 3)))
    keep = {"none": np.ones(n, bool), "all": np.zeros(n, bool),
            "first": np.arange(n) != 0, "last": np.arange(n) != n - 1,
            "half": np.arange(n) % 2 == 0}[gone]
    before = {name: getattr(state, name).copy() for name in ParticleState.FIELDS}
    state.keep(keep)
    assert state.n == keep.sum()
    for name in ParticleState.FIELDS:
        assert np.array_equal(getattr(state, name), before[name][keep]), name


# -- the free boundary's rules at each face's edge, and the inflow's layers --------------------
#
# The region is the cube 0..5h: a particle is put at the middle of a face (the other two
# coordinates at the cube's centre), then moved along the face's outward normal by ``out``
# (negative: inside). Expected outcomes are written from SPEC's rule, not from the code.

REGION_LOWER, REGION_UPPER = np.zeros(3), np.full(3, 5 * H)
FACES = {"x below": (0, -1), "x above": (0, +1), "y below": (1, -1), "y above": (1, +1),
         "z below": (2, -1), "z above": (2, +1)}
RHO_BEFORE, RHO0 = 1003.0, 1000.0


def off_face(face, out, z=None):
    """A point ``out`` outside the middle of ``face`` of the region (inside where out < 0);
    ``z`` replaces its z (for a point in the inflow buffer, upstream of the region)."""
    axis, sign = FACES[face]
    point = 0.5 * (REGION_LOWER + REGION_UPPER)
    point[axis] = (REGION_UPPER if sign > 0 else REGION_LOWER)[axis] + sign * out
    if z is not None:
        point[2] = z
    return point


def outcome_of(points, kind, inflow=None):
    """Apply the free boundary once (no step: dt = 0, so the inflow lays nothing) to particles
    of one kind at ``points``, each at density RHO_BEFORE moving at (0, 0, 1): the kind each
    ends as, "removed" for those gone, with the density (a reset one reads RHO0)."""
    ob = OpenBoundary(REGION_LOWER, REGION_UPPER, H, H, RHO0, 0.008, inflow)
    s = state_of(points, [kind] * len(points))
    ob.update(s, 0.0)
    assert np.array_equal(s.vel, np.tile([0.0, 0.0, 1.0], (s.n, 1)))  # velocities kept
    ends = ["removed"] * len(points)
    for i, k, rho in zip(s.ids.tolist(), s.kind.tolist(), s.rho.tolist(), strict=True):
        ends[i] = ({FLUID: "fluid", GHOST: "ghost"}[k], rho)
    assert ob.removed == ends.count("removed")
    return ends


# the paper's rule for a particle of each kind at out = -0.5h (inside), 0.1h, 0.9h, 1.1h
OFFSETS = [-0.5 * H, 0.1 * H, 0.9 * H, 1.1 * H]
RULE = {FLUID: [("fluid", RHO_BEFORE), ("ghost", RHO0), ("ghost", RHO0), "removed"],
        GHOST: [("fluid", RHO_BEFORE), ("ghost", RHO_BEFORE), ("ghost", RHO_BEFORE),
                "removed"]}


@pytest.mark.parametrize("kind", [FLUID, GHOST], ids=["fluid", "ghost"])
@pytest.mark.parametrize("face", list(FACES))
def test_a_particle_outside_a_face_by_up_to_h_is_a_ghost_and_beyond_h_is_removed(face, kind):
    """SPEC's free boundary at every face of the region, no inflow: fluid outside by any
    distance (0.1h, 0.9h) becomes a ghost at rho0 with its velocity, a ghost there stays one
    with its own density, either is removed at 1.1h (fluid in the same pass: it becomes a
    ghost beyond h), and a ghost back inside (0.5h in) is fluid again, its density kept. The
    y-below face is where the water of a sheet falls out."""
    points = [off_face(face, out) for out in OFFSETS]
    assert outcome_of(points, kind) == RULE[kind]


@pytest.mark.parametrize("kind", [FLUID, GHOST], ids=["fluid", "ghost"])
def test_without_an_inflow_a_particle_beyond_h_below_the_region_is_removed(kind):
    """SPEC: beyond h outside the region a particle is deleted, upstream (z below) as at every
    other face, when there is no inflow buffer there to keep it (NumpyOpenBoundary above
    removes it): without an inflow the buffer's bound is +inf, so that no ghost upstream is
    taken for the buffer's and kept for ever."""
    assert outcome_of([off_face("z below", 1.1 * H)], kind) == ["removed"]


BUFFER_INFLOW = InflowSpec(z=0.0, x_range=(0.0, 5 * H), y_range=(0.0, 5 * H), speed=1.0,
                           density=lambda y: np.full(len(y), RHO0))
BUFFER_Z_MIN = -(3 + 1) * H  # the inlet z less (layers + 1) dx: the buffer's upstream end


@pytest.mark.parametrize("kind", [FLUID, GHOST], ids=["fluid", "ghost"])
@pytest.mark.parametrize("face", ["x below", "x above", "y below", "y above"])
def test_in_the_inflow_buffer_a_ghost_beyond_h_is_kept_only_inside_the_cross_section(face, kind):
    """Upstream of the region (z < 0, the inlet) the buffer's ghosts are more than h outside
    yet kept, but only while inside the region across the flow (x, y) and below its top.
    Half a spacing upstream (the first buffer layer, 0.5h below the region): outside a side
    face by 0.9h a particle is still within h of the region and kept as a ghost; by 1.1h it is
    removed. Deep in the buffer (2.5h upstream, beyond h already): kept inside the cross-section
    (0.5h in), removed as soon as it is outside a side face at all (0.1h). Fluid that arrives
    there is treated alike, turned into a ghost at rho0 first."""
    near, deep = -0.5 * H, -2.5 * H
    points = [off_face(face, out, z) for z, out in
              [(near, -0.5 * H), (near, 0.9 * H), (near, 1.1 * H), (deep, -0.5 * H),
               (deep, 0.1 * H)]]
    rho = RHO0 if kind == FLUID else RHO_BEFORE
    ghost = ("ghost", rho)
    assert outcome_of(points, kind, BUFFER_INFLOW) == [ghost, ghost, "removed", ghost,
                                                        "removed"]


@pytest.mark.parametrize("kind", [FLUID, GHOST], ids=["fluid", "ghost"])
def test_the_inflow_buffer_ends_upstream_at_layers_plus_one_spacings(kind):
    """The buffer's upstream face: inside the cross-section, a particle 0.1 spacing downstream
    of z = inlet - (layers + 1) dx is kept as a ghost, one 0.1 spacing upstream of it is
    removed; beyond the region's top (y above by 0.1h, however deep in the buffer) it is
    removed too, the top not being part of the buffer."""
    centre = 0.5 * (REGION_LOWER + REGION_UPPER)
    points = [[centre[0], centre[1], BUFFER_Z_MIN + 0.1 * H],
              [centre[0], centre[1], BUFFER_Z_MIN - 0.1 * H],
              off_face("y above", 0.1 * H, -2.5 * H)]
    rho = RHO0 if kind == FLUID else RHO_BEFORE
    assert outcome_of(points, kind, BUFFER_INFLOW) == [("ghost", rho), "removed", "removed"]


@pytest.mark.parametrize("travels,layers", [((2.0,), (2,)), ((3.0,), (3,)),
                                            ((2.5, 0.5), (2, 1))],
                         ids=["2dx", "3dx", "2.5dx then 0.5dx"])
def test_a_step_that_carries_the_buffer_several_spacings_lays_as_many_layers(travels, layers):
    """The inflow lays one layer of its 5 x 2 cross-section for every spacing dx the buffer
    travelled, however many that is in one step: V dt = 2 dx lays 2 layers at once, 3 dx lays
    3, and 2.5 dx lays 2 and carries the half spacing over, so that the next 0.5 dx lays the
    third. After each step the buffer and the water it fed stay one lattice, every layer dx
    from the next, none missing, the newest at the buffer's upstream end (the inlet less
    2.5 dx, the initial buffer's deepest layer)."""
    speed = 2.0
    spec = InflowSpec(z=0.0, x_range=(0.0, 0.1), y_range=(0.0, 0.04), speed=speed,
                      density=lambda y: np.full(len(y), RHO0))
    ob = OpenBoundary([0, 0, 0], [0.1, 0.5, 1.0], H, H, RHO0, 0.008, spec)
    buffer = ob.initial_buffer()
    s = state_of(buffer["pos"], buffer["kind"], (0.0, 0.0, speed))
    section = 5 * 2
    for travel, laid in zip(travels, layers, strict=True):
        dt = travel * H / speed
        known = set(s.ids.tolist())
        before = ob.added
        s.pos += dt * s.vel
        assert ob.update(s, dt)
        assert ob.added - before == laid * section
        new = ~np.isin(s.ids, np.array(sorted(known)))
        assert new.sum() == laid * section
        new_z = np.unique(np.round(s.pos[new, 2], 12))
        assert len(new_z) == laid
        assert -2.5 * H - 1e-12 <= new_z.min() < -1.5 * H  # the upstream end's spacing
        assert new_z.max() < s.pos[~new, 2].min()  # upstream of all the older ones
        all_z = np.unique(np.round(s.pos[:, 2], 12))
        assert np.allclose(np.diff(all_z), H)
    assert s.n == 3 * section + sum(layers) * section
