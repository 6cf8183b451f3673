"""Many steps in one compiled call give the run that one step at a time gives.

:func:`surfview.simulation.compiled_steps.advance_steps` takes up to ``MAX_STEPS_PER_CALL``
steps of a CPU run in one call, each the step that :meth:`Simulation.step` takes alone
(:func:`surfview.simulation.step.take_step`), and hands back to Python between calls and where
a step needs it: the parking of far walls, the board, the open boundary with its removals, the
watchdog's statistics, the live values' changes. Each test runs a scene twice through
:func:`run`, once one step per call (``MAX_STEPS_PER_CALL = 1``) and once with many per call,
and compares every particle, the board and the controller at the end. The same step is taken
either way, so the runs agree bit for bit on this machine; the tests allow 1e-9 relative for
another compiler's round-off. (The CPU step against an implementation of its own: the cuda
backend's, ``tests/physics/test_cuda_backend.py``.)
"""

import numpy as np
import pytest
from helpers import InjectNaN, board_state

from surfview.scene.loader import load_scene
from surfview.simulation import loop
from surfview.simulation.loop import run
from surfview.simulation.simulation import Simulation

PREVIEW = ["physics.h=0.04", "run.record=false"]


class SliderMoves:
    """A run control that changes live values at given steps, as the viewer's sliders do."""

    def __init__(self, changes):
        self.changes = dict(changes)  # step -> [(key, value)]

    def steps_until_due(self, sim) -> int:
        ahead = [step - sim.steps for step in self.changes if step > sim.steps]
        return min(ahead, default=1_000_000)

    def between_steps(self, sim) -> bool:
        for key, value in self.changes.pop(sim.steps, []):
            sim.set_parameter(key, value, "test")
        return True


def each_way(monkeypatch, scene, overrides, duration, changes=None, observers=()):
    """The same run one step per call and compiled: [(stepwise sim, result), (compiled ...)]
    (``observers``: a function that makes a fresh list for each run)."""
    runs = []
    for per_call in (1, loop.MAX_STEPS_PER_CALL):
        monkeypatch.setattr(loop, "MAX_STEPS_PER_CALL", per_call)
        sim = Simulation(load_scene(scene, overrides))
        control = SliderMoves(changes) if changes else None
        result = run(sim, duration, observers() if observers else [], control=control)
        runs.append((sim, result))
    return runs


def both_ways(monkeypatch, scene, overrides, duration, changes=None):
    """The same run one step per call and compiled, both completed; returns (stepwise,
    compiled)."""
    runs = each_way(monkeypatch, scene, overrides, duration, changes)
    for _, result in runs:
        assert result.status == "completed", result.reason
    stepwise, compiled = (sim for sim, _ in runs)
    assert stepwise.compiled_steps.steps <= stepwise.compiled_steps.calls  # one at a time
    # the compiled calls did take the run, several steps at a time
    assert compiled.compiled_steps.steps > 0.8 * compiled.steps
    assert compiled.compiled_steps.calls < compiled.compiled_steps.steps / 4
    return stepwise, compiled


def assert_same_particles(a, b):
    assert a.steps == b.steps and a.time == b.time
    assert a.state.n == b.state.n and a.particle_steps == b.particle_steps
    assert np.array_equal(a.state.ids, b.state.ids)
    assert np.array_equal(a.state.kind, b.state.kind)
    for field in ("pos", "vel", "rho"):
        x, y = getattr(a.state, field), getattr(b.state, field)
        assert np.allclose(x, y, rtol=1e-9, atol=1e-12, equal_nan=True), (field,
                                                                          np.abs(x - y).max())


@pytest.mark.parametrize("law", ["proportional", "pid"])
def test_surf_with_the_board_free_and_the_controller_on_runs_the_same_compiled(monkeypatch,
                                                                              law):
    """The live preview's surf, 2,000 steps after a 0.02-s relaxation: inflow layers, outflow
    removals and the walls' parking all happen; sigma and W change half-way."""
    pid = ["controller.law=pid", "controller.ki=20", "controller.kd=0.05"] if law == "pid" else []
    changes = {1000: [("controller.sigma", 20.0), ("surfer.weight", 3.0)]}
    a, b = both_ways(monkeypatch, "surf", [*PREVIEW, "relaxation.duration=0.02", *pid], 1.98,
                     changes)
    assert a.steps == 2000
    assert a.open_boundary.removed > 100 and a.open_boundary.added > 100
    assert a.open_boundary.removed == b.open_boundary.removed
    assert_same_particles(a, b)
    assert np.allclose(board_state(a), board_state(b), rtol=1e-9, atol=1e-12)
    assert b.parameter_log == a.parameter_log


def test_the_paper_coupling_and_a_board_in_its_relaxation_run_the_same_compiled(monkeypatch):
    """Eq. 20's pressure sum on the board, and steps before the release (the board held
    fixed: held floating, the paper's coupling at this h throws the water past 0.5 c within
    0.1 s, stepped one by one as much as compiled)."""
    a, b = both_ways(monkeypatch, "surf", [*PREVIEW, "board.coupling=paper",
                                           "relaxation.duration=0.2", "relaxation.hold=fixed"],
                     0.1)
    assert_same_particles(a, b)
    assert np.allclose(board_state(a), board_state(b), rtol=1e-9, atol=1e-12)


def test_removals_by_the_watchdog_cut_a_compiled_call_and_run_the_same(monkeypatch):
    """A dam break whose density band is so narrow that particles leave it (removed, with
    ``out_of_band: remove``): every such step ends a compiled call and is finished in Python."""
    overrides = ["watchdog.density_band=0.01", "watchdog.out_of_band=remove",
                 "watchdog.max_removed_fraction=0.5", "run.record=false"]
    a, b = both_ways(monkeypatch, "dambreak", overrides, 0.15)
    assert a.removed_out_of_band > 0
    assert a.removed_out_of_band == b.removed_out_of_band
    assert_same_particles(a, b)


@pytest.mark.parametrize("options", [
    ["physics.density_diffusion=antuono"],
    ["physics.shifting=2"],
    ["physics.density_diffusion=antuono", "physics.shifting=2"],
    ["physics.scheme=riemann"],
], ids=["antuono", "shifting", "both", "riemann"])
def test_antuono_diffusion_and_shifting_each_alone_run_the_same_compiled(monkeypatch, options):
    """The pass of renormalised gradients and shifts inside the compiled steps as in the
    step-by-step loop, for each option alone and both together (the pass runs when either is
    on), and the Riemann scheme's equations; each changed the run (against the scene's
    Fourtakas diffusion, no shifting and the present scheme)."""
    a, b = both_ways(monkeypatch, "dambreak", [*options, "run.record=false"], 0.1)
    assert_same_particles(a, b)
    plain = Simulation(load_scene("dambreak", ["run.record=false"]))
    assert run(plain, 0.1).status == "completed"
    order_a, order_p = np.argsort(a.state.ids), np.argsort(plain.state.ids)
    if "physics.shifting=2" in options:
        apart = np.abs(a.state.pos[order_a] - plain.state.pos[order_p]).max()
        assert apart > 1e-4  # (m: a tenth of a millimetre; the spacing is 2 cm)
    else:
        denser = np.abs(a.state.rho[order_a] - plain.state.rho[order_p]).max()
        assert denser > 0.1  # (kg/m^3)


# -- every edge of the watchdog that ends a compiled call, one at a time ------------------------

TWO_BLOCKS = (
    "scene: {{name: two-blocks}}\nphysics: {{gravity: [0, 0, 0]}}\n"
    "time: {{stepping: fixed, dt: 0.0005}}\n"
    "domain: {{min: [-0.5, -0.5, -0.5], max: [0.6, 0.6, 0.7]}}\n"
    "watchdog: {{density_band: 0.0001}}\n"
    "fluid:\n"
    "  - {{min: [0, 0, 0], max: [0.1, 0.1, 0.1], velocity: [0, 0, {0}], hydrostatic: false}}\n"
    "  - {{min: [0, 0, 0.1], max: [0.1, 0.1, 0.2], velocity: [0, 0, {1}], hydrostatic: false}}\n"
)
FALLING = (
    "scene: {name: falling}\ntime: {stepping: fixed, dt: 0.0005}\n"
    "domain: {min: [-0.5, -0.5, -0.5], max: [0.6, 0.6, 0.6]}\n"
    "observe: {sample_interval: 0.005}\n"
    "fluid:\n  - {min: [0, 0, 0], max: [0.1, 0.1, 0.1], hydrostatic: false}\n"
)
THROWN_OUT = ["fluid=[{min: [0, 0, 0], max: [0.4, 0.3, 0.2]}, {min: [0.16, 0.5, 0.06], "
              "max: [0.24, 0.54, 0.14], velocity: [0, 6, 0], hydrostatic: false}]"]


# case: (scene, overrides, duration, observers, the status, a word of the reason)
EDGES = {
    # two blocks drawn apart at 2 mm/s: the water between them thins past 999.9 kg/m^3 in the
    # third step, before the sound it makes compresses any past 1000.1 (pushed together, the
    # other way round)
    "density below the band": (TWO_BLOCKS.format(-0.002, 0.002), [], 0.05, None, "diverged",
                               "left the band"),
    "density above the band": (TWO_BLOCKS.format(0.002, -0.002), [], 0.05, None, "diverged",
                               "left the band"),
    # free fall past 0.025 c = 0.5 m/s after 51 ms
    "speed past the limit": (FALLING, ["watchdog.max_speed_fraction=0.025"], 0.2, None,
                             "diverged", "exceeds 0.50 m/s"),
    "a value not finite": (FALLING, [], 0.05, lambda: [InjectNaN()], "diverged", "NaN"),
    # the block falls out through the domain's floor at y = -0.05 m after about 0.1 s
    "outside the domain, stop": (FALLING, ["domain.min=[-0.5, -0.05, -0.5]"], 0.2, None,
                                 "left_domain", "outside domain"),
    # 32 particles thrown up out of the still tank, removed one step after another
    "outside the domain, remove": ("still-tank", [*THROWN_OUT, "time.dt=0.0004",
                                                  "watchdog.out_of_domain=remove",
                                                  "watchdog.max_removed_fraction=0.05"],
                                   0.05, None, "completed", ""),
    # a board beside the tank, over nothing, falls out of the domain's bottom
    "the board outside the domain": ("floating-board", [
        "board.center=[0.42, 0.22, 0.3]", "domain.max=[0.6, 0.6, 0.7]",
        "relaxation.duration=0"], 0.4, None, "body_left_domain", "left the domain"),
}


@pytest.mark.parametrize("case", sorted(EDGES))
def test_each_edge_of_the_watchdog_ends_a_compiled_call_where_the_step_by_step_run_ends(
        monkeypatch, tmp_path, case):
    """A statistic past one limit at a time: the compiled calls stop at the step that crossed
    it, as the step-by-step loop does, with the same status, reason and particles; where
    the watchdog removes instead, the same particles go at the same steps."""
    scene, overrides, duration, observers, status, words = EDGES[case]
    if "\n" in scene:
        path = tmp_path / "scene.yaml"
        path.write_text(scene)
        scene = str(path)
    (a, ra), (b, rb) = each_way(monkeypatch, scene, [*overrides, "run.record=false"], duration,
                                observers=observers)
    assert ra.status == status and words in ra.reason, ra
    assert (rb.status, rb.reason, rb.failed_at) == (ra.status, ra.reason, ra.failed_at)
    assert b.compiled_steps.calls >= 1  # the compiled calls took the steps after the first
    assert b.compiled_steps.steps >= min(0.5 * b.steps, b.steps - 2)
    assert_same_particles(a, b)
    assert b.removed_out_of_domain == a.removed_out_of_domain
    if case == "outside the domain, remove":
        assert a.removed_out_of_domain == 32
    if case.startswith("density"):  # the one edge alone was crossed, after the first step
        lo, hi = a.last_stats.min_density, a.last_stats.max_density
        assert (lo < 999.9 < hi < 1000.1) if "below" in case else (999.9 < lo < 1000.1 < hi)
        assert a.steps >= 3


class Rows:
    """An observer that keeps every row it is handed."""

    def __init__(self):
        self.rows = []

    def on_start(self, sim): ...

    def on_sample(self, sim, row):
        self.rows.append(dict(row))

    def on_end(self, sim, result): ...


def test_the_compiled_calls_stop_at_each_sample_s_step_and_sample_the_same_rows(monkeypatch):
    """Samples every 1.3 ms at a 0.5-ms step (the first step at or past each multiple: 1.5,
    3.0, 4.0, 5.5 ms ...) and at the run's end: the compiled calls end at those steps, so the
    dam break's rows are the step-by-step loop's, time and values alike."""
    made = []
    each_way(monkeypatch, "dambreak", ["observe.sample_interval=0.0013", "run.record=false"],
             0.05, observers=lambda: made.append(Rows()) or made[-1:])
    rows_a, rows_b = made[0].rows, made[1].rows
    times = [row["t"] for row in rows_a]
    expected, next_time = [0.0], 0.0013
    for step in range(1, 101):
        t = step * 0.0005
        if t >= next_time - 1e-12:
            expected.append(t)
            next_time += 0.0013 * max(1, int((t - next_time) // 0.0013) + 1)
    expected.append(0.05)  # and the state where the run ended, between two samples
    assert times == pytest.approx(expected, abs=1e-12)
    assert rows_b == rows_a


def test_the_fewest_steps_to_reach_a_time_at_the_fixed_step():
    """Simulation.steps_to_reach: the fewest steps (at least one) after which the time is at or
    past the target, from where the run is; round-off at an exact multiple does not add one."""
    from surfview.scene.loader import load_scene
    from surfview.simulation.simulation import Simulation

    sim = Simulation(load_scene("dambreak", ["run.record=false"]))  # dt = 0.5 ms from t = 0
    assert sim.steps_to_reach(0.005) == 10
    assert sim.steps_to_reach(0.0051) == 11
    assert sim.steps_to_reach(0.0049) == 10
    assert sim.steps_to_reach(0.0) == 1 and sim.steps_to_reach(-1.0) == 1
    sim.steps = 7
    assert sim.steps_to_reach(0.005) == 3
    assert sim.steps_to_reach(0.0035) == 1  # where the run is: one step all the same
    assert sim.steps_to_reach(float("inf")) == 2**62


def test_the_rules_that_end_a_compiled_call_at_their_edges():
    """needs_the_watchdog and outside_box, the two rules both the CPU's compiled steps and the
    GPU batch's end a call on, at each edge: a density on the band's edge is in it (the
    watchdog stops strictly outside), a speed at the limit is allowed, one value not finite
    or one coordinate outside ends the call; a board's origin on a face of the domain is in it,
    a hair beyond any of the six faces is out."""
    from surfview.simulation.step import needs_the_watchdog, outside_box

    lo, hi, limit = 990.0, 1010.0, 5.0
    sane = np.array([1.0, 10.0, 1000.0, 1000.0, 0.0, 0.0])  # (StepStats' order)

    def ends(column=None, value=None):
        stats = sane.copy()
        if column is not None:
            stats[column] = value
        return needs_the_watchdog(stats, lo, hi, limit)

    assert not ends()
    assert not ends(2, 990.0) and ends(2, 989.999)  # the least density
    assert not ends(3, 1010.0) and ends(3, 1010.001)  # the largest
    assert not ends(0, 5.0) and ends(0, 5.001)  # the largest speed
    assert ends(4, 1.0) and ends(5, 1.0)  # a value not finite; a coordinate outside
    assert not ends(1, 1e9)  # the acceleration is the time step's, not the watchdog's
    lower, upper = np.array([-1.0, -2.0, -3.0]), np.array([1.0, 2.0, 3.0])
    for d in range(3):
        for edge, beyond in ((lower[d], -1e-9), (upper[d], 1e-9)):
            point = np.zeros(3)
            point[d] = edge
            assert not outside_box(point, lower, upper)
            point[d] = edge + beyond
            assert outside_box(point, lower, upper), (d, edge)
