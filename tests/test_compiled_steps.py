"""Many steps in one compiled call give the run that the step-by-step loop gives.

:mod:`surfview.simulation.compiled_steps` runs up to ``MAX_STEPS_PER_CALL`` steps of a CPU run
in one compiled call: the parking of far walls, the board, the open boundary with its removals,
the watchdog's statistics. Each test runs a scene twice through :func:`run`, once one step per
call (``MAX_STEPS_PER_CALL = 1``, the loop as it was) and once with the compiled calls, and
compares every particle, the board and the controller at the end. The same kernels do the same
operations in the same order either way, so the runs agree bit for bit on this machine; the
tests allow 1e-9 relative for another compiler's round-off.
"""

import numpy as np
import pytest
from helpers import board_state

from surfview.scene.loader import load_scene
from surfview.simulation import loop
from surfview.simulation.loop import Simulation, run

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


def both_ways(monkeypatch, scene, overrides, duration, changes=None):
    """The same run one step per call and compiled; returns (stepwise, compiled)."""
    sims = []
    for per_call in (1, loop.MAX_STEPS_PER_CALL):
        monkeypatch.setattr(loop, "MAX_STEPS_PER_CALL", per_call)
        sim = Simulation(load_scene(scene, overrides))
        control = SliderMoves(changes) if changes else None
        result = run(sim, duration, control=control)
        assert result.status == "completed", result.reason
        sims.append(sim)
    stepwise, compiled = sims
    assert stepwise.compiled_steps.calls == 0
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
        assert np.allclose(x, y, rtol=1e-9, atol=1e-12), (field, np.abs(x - y).max())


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


def test_antuono_diffusion_and_shifting_run_the_same_compiled(monkeypatch):
    """The pass of renormalised gradients and shifts (``density_diffusion: antuono``,
    ``shifting: 2``) inside the compiled steps as in the step-by-step loop; the shifts did move
    the particles (against the same run without them)."""
    overrides = ["physics.density_diffusion=antuono", "physics.shifting=2", "run.record=false"]
    a, b = both_ways(monkeypatch, "dambreak", overrides, 0.1)
    assert_same_particles(a, b)
    plain = Simulation(load_scene("dambreak", ["physics.density_diffusion=antuono",
                                               "run.record=false"]))
    assert run(plain, 0.1).status == "completed"
    order_a, order_p = np.argsort(a.state.ids), np.argsort(plain.state.ids)
    apart = np.abs(a.state.pos[order_a] - plain.state.pos[order_p]).max()
    assert apart > 1e-4  # (m: a tenth of a millimetre; the spacing is 2 cm)
