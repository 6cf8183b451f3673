"""Mutation check: plant small physics bugs in a copy of the package and run the fast tests on each.

A test suite is only as good as the bugs it catches. Each mutation below is one line of the
package changed the way a slip would change it (a sign, a dropped factor, a constant, a
swapped argument); the tests that cover that code must fail on every one. Run it after any
change to the kernels, the board or the tests:

    python studies/mutations.py                  # every mutation, its tests on each
    python studies/mutations.py --list           # what each plants and recompiles
    python studies/mutations.py --only 1 4 7     # some of them
    python studies/mutations.py --jobs 1         # one at a time (default: two, on two copies)
    python studies/mutations.py --tests tests/physics/test_kernel.py  # one selection for all
    python studies/mutations.py --plant slips.json   # slips of your own instead of the list

Each mutation names the test files (or tests) that cover the code it changes, and only those
run on it; ``--tests`` runs one selection on all of them instead. The copy is the working tree
(tracked and untracked files, not ``.git``), with the compiled numba cache carried over (file
times kept), so that only what a mutation changes recompiles. What it changes is more than its
own module: numba compiles a jitted function together with the jitted functions it calls from
other modules (``inline="always"`` or not), and its cache is keyed on its own file alone, so a
mutated ``kernel.cubic_w`` would live on in ``interpolation``'s and ``fluid``'s cached code. The
cache of the mutated module and of every module that imports it, directly or not, is therefore
set aside while the mutation runs (``--list`` names those with compiled code), and put back
after. The package is imported from the copy (``PYTHONPATH``), never from this tree, and this
tree is never written. Prints a Markdown table: mutation, caught or not, the first failing
test, and the wall time of its tests; exits 1 if any mutation survives (``.ci/run`` runs it
after the test suite).
"""

from __future__ import annotations

import argparse
import os
import queue
import shutil
import subprocess
import sys
import tempfile
import threading
import time
from dataclasses import dataclass
from pathlib import Path

from surfview import compile_cache

REPO = Path(__file__).resolve().parents[1]

# The fast tests: physics unit and reference tests, a few seconds of simulation each, under a
# minute in all on two cores once numba's cache is warm. Run on the unmutated copy (and by
# ``--tests``); each mutation runs the files it names.
FAST_TESTS = [
    "tests/physics/test_kernel.py",
    "tests/physics/test_fluid_equations.py",
    "tests/physics/test_neighbours.py",
    "tests/physics/test_conservation.py",
    "tests/physics/test_rigid_body.py",
    "tests/simulation/test_board_forces.py",
    "tests/control/test_controller.py",
    "tests/scene/test_config.py",
    "tests/control/test_pid.py",
    "tests/simulation/test_probes.py",
    "tests/simulation/test_run_control.py",
    "tests/physics/test_open_boundary.py",
    "tests/simulation/test_wall_parking.py",
    "tests/scene/test_smoothing_ratio.py",
]

# the test that catches each: a mutation runs only it (not the whole file, whose tests before
# it would compile the kernels the mutation set aside for nothing)
FLUID = "tests/physics/test_fluid_equations.py::test_"
FLUID_BOUNDARY = (FLUID + "boundary_pressure_matches_naive",)
FLUID_MOMENTUM = (FLUID + "momentum_matches_naive",)
FLUID_CONTINUITY = (FLUID + "continuity_matches_naive",)
BOARD = "tests/simulation/test_board_forces.py::test_"
BOARD_MASS = (BOARD + "the_surfers_mass_rides_on_the_board_in_its_mass_and_inertia",)
BOARD_ARCHIMEDES = (BOARD + "a_held_submerged_box_feels_archimedes_from_the_first_step",)
# the board's step alone against its Python reference: a slip in it compiles the board's step,
# not the whole compiled step (60 s a mutation instead of 8; tests/simulation/test_board_step.py)
BOARD_ALONE = ("tests/simulation/test_board_step.py::test_the_board_step_alone_follows_the_python_"
               "one_from_each_state",)
RUN_CONTROL = "tests/simulation/test_run_control.py::test_"
# (the rules themselves: the suite's test_each_edge_of_the_watchdog_ends_a_compiled_call_... shows
# that both the compiled steps and the step-by-step loop end where they say)
COMPILED_EDGES = ("tests/simulation/test_compiled_steps.py::test_the_rules_that_end_a_compiled_"
                  "call_at_their_edges",)


@dataclass(frozen=True)
class Mutation:
    label: str
    path: str
    old: str
    new: str
    # the tests that cover the mutated code (files or node ids): only they run on it
    tests: tuple[str, ...]


MUTATIONS = [
    Mutation("wall/board pressure: sign of the gravity term flipped",
             "surfview/physics/fluid.py", "g_sum[w] += rf * wk", "g_sum[w] -= rf * wk",
             FLUID_BOUNDARY),
    Mutation("board pressure: the board's acceleration with the wrong sign",
             "surfview/physics/rigid_body.py",
             "return (a[0] + al1 * rz - al2 * ry + om1 * wz - om2 * wy,",
             "return (-a[0] + al1 * rz - al2 * ry + om1 * wz - om2 * wy,", FLUID_BOUNDARY),
    Mutation("surfer's carried mass left out of the board's inertia",
             "surfview/physics/rigid_body.py",
             "self.inertia += inertia_tensor((point - self.com_local)[None, :], m)", "pass",
             BOARD_MASS),
    Mutation("surfer's carried mass left out altogether",
             "surfview/simulation/board.py",
             "if c.surfer is None or not c.surfer.carried:", "if True:", BOARD_MASS),
    Mutation("fluid force on the board flipped",
             "surfview/simulation/step.py",
             "resultant(w.acc[:m], p.mass[:m], 1.0, index, p.pos, board.com, load)",
             "resultant(w.acc[:m], p.mass[:m], -1.0, index, p.pos, board.com, load)",
             BOARD_ARCHIMEDES),
    Mutation("wall friction factor (wall_viscosity) ignored",
             "surfview/physics/fluid.py", "visc *= wall_viscosity", "visc *= 1.0", FLUID_MOMENTUM),
    Mutation("planar torque sign flipped",
             "surfview/physics/rigid_body.py",
             "w0[0] + dt * k_body[0] / inertia[0, 0]",
             "w0[0] - dt * k_body[0] / inertia[0, 0]", ("tests/physics/test_rigid_body.py",)),
    Mutation("Tait exponent gamma = 7 changed in the schema's default",
             "surfview/scene/schema.py", "gamma: float = param(7.0,", "gamma: float = param(6.0,",
             ("tests/scene/test_config.py",)),
    Mutation("Fourtakas hydrostatic correction scaled by 0.6",
             "surfview/physics/fluid.py", "hydro = rho0 / (c * c) if",
             "hydro = 0.6 * rho0 / (c * c) if", FLUID_CONTINUITY),
    Mutation("Fourtakas hydrostatic correction scaled by 1.4",
             "surfview/physics/fluid.py", "hydro = rho0 / (c * c) if",
             "hydro = 1.4 * rho0 / (c * c) if", FLUID_CONTINUITY),
    Mutation("Tait EOS without its -1 (pressure rho0 c^2/gamma at rest)",
             "surfview/physics/fluid.py", "return b * ((rho / rho0) ** gamma - 1.0)",
             "return b * (rho / rho0) ** gamma",
             # (the step's p/rho^2 are the boundary pass's: fluid.boundary_pressure sets them)
             (*FLUID_MOMENTUM, FLUID + "boundary_pressure_matches_naive")),
    Mutation("artificial viscosity on receding pairs too",
             "surfview/physics/fluid.py", "mu = h * min(vr, 0.0) / (r2 + eta2)",
             "mu = h * vr / (r2 + eta2)", FLUID_MOMENTUM),
    Mutation("continuity: the neighbour's share of a pair dropped",
             "surfview/physics/fluid.py", "drho[j] += rate_j", "drho[j] += 0.0 * rate_j",
             FLUID_CONTINUITY),
    Mutation("controller: b = 46/mu changed to 40/mu",
             "surfview/control/ode_controller.py", "B_GAIN = 46.0",
             "B_GAIN = 40.0", ("tests/control/test_controller.py",)),
    Mutation("weight shift: sign of sigma flipped",
             "surfview/control/weight_shift.py",
             "t = 0.5 - sigma * (pitch_observed", "t = 0.5 + sigma * (pitch_observed",
             ("tests/control/test_controller.py",)),
    Mutation("kernel: normalisation 1/(pi h^3) off by a factor 10/7",
             "surfview/physics/kernel.py", "sigma = 1.0 / (math.pi * h * h * h)",
             "sigma = 10.0 / (7.0 * math.pi * h * h * h)",
             ("tests/physics/test_kernel.py", "tests/simulation/test_probes.py")),
    Mutation("pair search: a wall skips a row whose fluid lies only in its last cell",
             "surfview/physics/neighbours.py",
             "fluid_before[row + x_hi + 1] == fluid_before[row + x_lo]",
             "fluid_before[row + x_hi] == fluid_before[row + x_lo]",
             ("tests/physics/test_neighbours.py::test_walls_pair_only_with_fluid",)),
    Mutation("kept pair list: kept until the particles have moved three skins",
             "surfview/physics/kept_pairs.py",
             "return moved >= (1.0 - 1e-9) * skin or 2.0 * spread >= (1.0 - 1e-9) * skin",
             "return moved >= 3.0 * skin",
             ("tests/physics/test_neighbours.py::test_the_kept_pair_list_is_built_again_exactly_when_a_"
              "pair_may_have_come_within_2h",)),
    Mutation("kept pair list: the filter lets a wall pair with a wall",
             "surfview/physics/kept_pairs.py",
             "kept = ((j >= 0) & (any_kind | (kind[j] == FLUID))", "kept = ((j >= 0)",
             ("tests/physics/test_neighbours.py::test_the_pair_list_kept_over_steps_holds_every_pair_"
              "of_a_fresh_search_at_every_step",)),
    Mutation("pair list: a fluid particle's pairs all listed among those with a solid end",
             "surfview/physics/neighbours.py",
             "solid_from[s] = 0 if (owner == WALL or owner == BODY) else k", "solid_from[s] = 0",
             ("tests/physics/test_neighbours.py::test_pairs_with_a_solid_end_come_last_in_each_slot",)),
    Mutation("the step: the inflow buffer not advanced (no layer laid)",
             "surfview/simulation/step.py",
             "boundary.upstream[0] += boundary.inflow_speed * dt",
             "boundary.upstream[0] += 0.0 * dt",
             ("tests/physics/test_open_boundary.py::"
              "test_the_particle_arrays_do_not_reallocate_as_layers_enter",)),
    Mutation("parked walls never chosen again as the water moves",
             "surfview/simulation/step.py", "if run.moved[0] >= run.park_distance:",
             "if run.moved[0] >= 1e9 * run.park_distance:",
             ("tests/simulation/test_wall_parking.py::test_a_parked_wall_comes_back_when_water_reaches_it",)),
    Mutation("open boundary: ghosts beyond h kept instead of removed",
             "surfview/physics/open_boundary.py", "if kind == GHOST and outside > h:",
             "if kind == GHOST and outside > 1e9 * h:", ("tests/physics/test_open_boundary.py",)),
    Mutation("inflow buffer densities from the height, not the depth below the inflow's top",
             "surfview/simulation/simulation.py",
             "density=lambda y: hydrostatic_density(top - y, c),",
             "density=lambda y: hydrostatic_density(y, c),",
             ("tests/physics/test_open_boundary.py",)),
    Mutation("the lattice at spacing h whatever the smoothing ratio",
             "surfview/scene/build.py",
             'smoothing ratio."""\n    dx = config.physics.dx',
             'smoothing ratio."""\n    dx = config.physics.h',
             ("tests/scene/test_smoothing_ratio.py",)),
    Mutation("walls keep their layers when the support 2h reaches past them",
             "surfview/scene/build.py",
             "return max(wall.layers, support_layers(smoothing_ratio))",
             "return wall.layers", ("tests/scene/test_smoothing_ratio.py",)),
    Mutation("pressure probe: dry threshold 0 instead of the free surface's fraction",
             "surfview/simulation/observables.py",
             "wet_fraction=interpolation.SURFACE_FRACTION)", "wet_fraction=0.0)",
             ("tests/simulation/test_probes.py",)),
    Mutation("pressure probe on a surface: the hydrostatic term carried the wrong way",
             "surfview/simulation/observables.py",
             "shifts.append(ph.rho0 * float(np.dot(ph.gravity, point - sample)))",
             "shifts.append(ph.rho0 * float(np.dot(ph.gravity, sample - point)))",
             ("tests/simulation/test_probes.py",)),
    Mutation("height probe: not clipped to its line's length",
             "surfview/simulation/observables.py",
             'heights = np.minimum(interpolation.surface_heights(phi, lines["dy"]), lines["top"])',
             'heights = interpolation.surface_heights(phi, lines["dy"])',
             ("tests/simulation/test_probes.py",)),
    Mutation("time step: free-fall speed sqrt(g H) instead of sqrt(2 g H)",
             "surfview/simulation/timestep.py", "u_fall = math.sqrt(2.0 * g * max(height, 0.0))",
             "u_fall = math.sqrt(g * max(height, 0.0))",
             (RUN_CONTROL + "paper_time_step_is_admitted",)),
    Mutation("time step: the adaptive step with the speed and the acceleration swapped",
             "surfview/simulation/timestep.py",
             "config.time.cfl, u_max, a_max)", "config.time.cfl, a_max, u_max)",
             (RUN_CONTROL + "each_limit_binds_in_turn_refuses_a_step_above_it_and_sets_the_"
              "adaptive_step",)),
    Mutation("watchdog: the density band stops a step only when both edges are crossed",
             "surfview/simulation/watchdog.py",
             "(stats.min_density < lo or stats.max_density > hi)",
             "(stats.min_density < lo and stats.max_density > hi)",
             (RUN_CONTROL + "each_watchdog_edge_stops_a_step_alone",)),
    Mutation("watchdog: removals counted by the largest cause, not their sum",
             "surfview/simulation/watchdog.py",
             "    count = sum(recent.values())", "    count = max(recent.values())",
             (RUN_CONTROL + "removals_stop_the_run_once_every_cause_together_passes_the_"
              "fraction",)),
    Mutation("watchdog: the removal budget counted since the start, not over the window",
             "surfview/simulation/watchdog.py",
             "self._events[0][0] <= now - self.window:", "self._events[0][0] <= -math.inf:",
             (RUN_CONTROL + "the_removal_budget_counts_the_last_window_not_since_the_start",)),
    Mutation("watchdog: every particle too fast taken for splash, in the water too",
             "surfview/physics/stepper.py",
             "    return fast[neighbours < fewer_than]", "    return fast",
             (RUN_CONTROL + "a_particle_too_fast_inside_the_water_still_stops_the_run",)),
    Mutation("build: fluid under a ramp's surface judged against its flat part alone",
             "surfview/scene/build.py",
             "return over & (y < ramp_surface(wall, z) + reach)",
             "return over & (y < wall.max[1] + reach)",
             ("tests/scene/test_scene_build.py::test_the_surf_block_loses_exactly_its_lattice_points_"
              "under_the_ramp",)),
    Mutation("build: the board's room not taken from the fluid",
             "surfview/scene/build.py",
             '        out.append(("board", lambda pts: inside_board(config, pts, reach)))',
             "        pass",
             ("tests/scene/test_scene_build.py::test_a_slab_and_the_board_take_their_room_from_a_"
              "block",)),
    Mutation("viewer: a frame sent whenever one is ready, whatever time has passed",
             "surfview/viewer/app.py",
             "    return sim_time - drawn_time >= (1.0 - 1e-9) / FRAME_RATE",
             "    return True",
             ("tests/viewer/test_viewer.py::test_a_frame_is_due_once_a_frame_s_worth_of_simulated_"
              "time_passed",)),
    Mutation("resolution report: the observed order with its sign turned",
             "surfview/sweeps/resolution.py",
             'coarse["order"] = math.log(e1 / e2)', 'coarse["order"] = math.log(e2 / e1)',
             ("tests/sweeps/test_report.py::test_a_sweep_over_h_gets_its_error_against_run_time",)),
    Mutation("sweep: a run that could not write its outputs is not run again on resume",
             "surfview/sweeps/sweep.py", 'rerun = ("interrupted", RUNNING, OUTPUT_FAILED)',
             'rerun = ("interrupted", RUNNING)',
             ("tests/sweeps/test_sweep.py::test_a_resumed_sweep_keeps_every_finished_status_and_"
              "redoes_the_runs_cut_short",)),
    Mutation("surfer: nose and tail swapped (T W applied at the tail)",
             "surfview/simulation/board.py",
             "NOSE_LOAD, nose, cross3(arm + matvec(rotation, board.nose_local), nose))",
             "NOSE_LOAD, nose, cross3(arm + matvec(rotation, board.tail_local), nose))",
             BOARD_ALONE),
    Mutation("board's weight: its torque about the centre of mass with the wrong arm",
             "surfview/simulation/board.py",
             "_set_load(loads, WEIGHT_LOAD, weight, cross3(arm, weight))",
             "_set_load(loads, WEIGHT_LOAD, weight, cross3(-arm, weight))", BOARD_ALONE),
    Mutation("board step: the tail carries T W instead of (1 - T) W",
             "surfview/simulation/board.py", "tail = (1.0 - ratio) * w * board.down",
             "tail = ratio * w * board.down", BOARD_ALONE),
    Mutation("board step: the controller reads the board's height instead of its Z",
             "surfview/simulation/board.py",
             "theta += dt * theta_rate(position[2], v[2], theta,",
             "theta += dt * theta_rate(position[1], v[2], theta,", BOARD_ALONE),
    Mutation("boundary pass: ghosts' p/rho^2 and volume not set",
             "surfview/physics/fluid.py", "if kind[i] == FLUID or kind[i] == GHOST:\n",
             "if kind[i] == FLUID:\n", FLUID_BOUNDARY),
    Mutation("regularisation: its pass only when Antuono's diffusion and shifting are both on",
             "surfview/physics/fluid.py",
             "return antuono or k.shifting > 0.0",
             "return antuono and k.shifting > 0.0",
             ("tests/physics/test_regularisation.py::test_the_moments_pass_runs_for_antuono_s_diffusion_"
              "or_for_shifting_each_alone",)),
    Mutation("compiled steps (and a GPU batch's): a particle outside the domain does not end "
             "the call",
             "surfview/simulation/step.py",
             "or stats[STEP_OUTSIDE] > 0", "", COMPILED_EDGES),
    Mutation("compiled steps: a value not finite does not end the call",
             "surfview/simulation/step.py",
             "(stats[STEP_NOT_FINITE] > 0 or stats[STEP_OUTSIDE] > 0",
             "(stats[STEP_OUTSIDE] > 0", COMPILED_EDGES),
    Mutation("compiled steps: a density below the band does not end the call",
             "surfview/simulation/step.py",
             "or stats[STEP_MIN_DENSITY] < rho_low or", "or", COMPILED_EDGES),
    Mutation("compiled steps: a speed past the limit does not end the call",
             "surfview/simulation/step.py",
             "or stats[STEP_MAX_SPEED] > speed_limit)", ")", COMPILED_EDGES),
    Mutation("compiled steps: a board below domain.min does not end the call",
             "surfview/simulation/step.py",
             "if point[d] < lower[d] or point[d] > upper[d]:", "if point[d] > upper[d]:",
             COMPILED_EDGES),
    Mutation("gpu batch: every run kicked with the first run's time step",
             "surfview/physics/cuda/kernels.py", "dt = dts[i // cap]", "dt = dts[0]",
             ("tests/physics/test_cuda_backend.py::test_each_run_of_a_batch_is_kicked_and_moved_with_"
              "its_own_time_step",)),
    Mutation("gpu batch: an inflow layer that overflows its run's share written into the next",
             "surfview/physics/cuda/batch.py", "if n + k > self.cap:", "if n > self.cap:",
             ("tests/physics/test_cuda_backend.py::test_an_inflow_layer_larger_than_a_run_s_room_grows_"
              "every_share",)),
    Mutation("shifting: the largest shift a tenth of h, not of the spacing",
             "surfview/scene/build.py", "shift_limit=float(SHIFT_LIMIT * ph.dx)",
             "shift_limit=float(SHIFT_LIMIT * ph.h)", ("tests/scene/test_smoothing_ratio.py",)),
    Mutation("numba's cache: only the direct importers of an edited module dropped",
             "surfview/compile_cache.py", "todo.append(name)", "pass",
             ("tests/test_compile_cache.py",)),
    Mutation("numba's cache: a fresh NUMBA_CACHE_DIR drops the cache beside the sources",
             "surfview/compile_cache.py", "for path in cache_files(modules[name], kind):",
             "for path in cache_files(modules[name]):", ("tests/test_compile_cache.py",)),
    Mutation("SIGTERM not handled as Ctrl-C: the run killed with its summary 'running'",
             "surfview/cli.py", "    sigterm_as_interrupt()  # (serve", "    pass  # (serve",
             ("tests/cli/test_cli.py::test_ctrl_c_and_sigterm_end_the_run_as_interrupted_with_"
              "outputs_kept",)),
    Mutation("sweep: a SIGTERM to the sweep not passed on to its workers",
             "surfview/sweeps/sweep.py", "                    worker.terminate()",
             "                    pass",
             ("tests/sweeps/test_sweep.py::test_sigterm_ends_a_sweep_and_its_workers_and_a_resume_"
              "redoes_only_the_run_cut_short",)),
    Mutation("sweep: a worker waiting for its next run dies of the interrupt with a traceback",
             "surfview/interrupts.py", '        if _WORKER["busy"]:\n            deliver(err)',
             "        if True:\n            deliver(err)",
             ("tests/sweeps/test_sweep.py::test_sigterm_ends_a_sweep_and_its_workers_and_a_resume_"
              "redoes_only_the_run_cut_short",)),
    Mutation("an interrupt while a row is handed out: the observers after it never get it",
             "surfview/simulation/loop.py", "for obs in self.observers[self.handed:]:",
             "for obs in self.observers[len(self.observers):]:",
             ("tests/simulation/test_run_control.py::test_an_interrupt_while_a_row_is_handed_out_leaves_"
              "every_observer_every_row_once",)),
    Mutation("progress bar: its end one relaxation short of the run's",
             "surfview/simulation/progress.py", "self.end = max(sim.time, 0.0) + self.duration",
             "self.end = sim.time + self.duration",
             ("tests/cli/test_cli.py::test_the_progress_bar_runs_from_the_relaxation_to_the_run_s_"
              "end",)),
    Mutation("SPHERIC Test 2: a first passage taken from the sample after the level",
             "surfview/validation/spheric2.py", "return float(times[i - 1] + (level - a)",
             "return float(times[i] + (level - a)", ("tests/simulation/test_probes.py",)),
    Mutation("kept pair list: the relative-displacement rule without its factor 2 (rebuilt at a "
             "spread of one skin, not half)",
             "surfview/physics/kept_pairs.py",
             "or 2.0 * spread >= (1.0 - 1e-9) * skin",
             "or spread >= (1.0 - 1e-9) * skin",
             ("tests/physics/test_neighbours.py::test_the_kept_pair_list_is_built_again_exactly_when_a_"
              "pair_may_have_come_within_2h",)),
    Mutation("kept pair list: the largest-displacement (wall) rule dropped, only the spread rule "
             "left",
             "surfview/physics/kept_pairs.py",
             "return moved >= (1.0 - 1e-9) * skin or 2.0 * spread",
             "return 2.0 * spread",
             ("tests/physics/test_neighbours.py::test_the_kept_pair_list_is_built_again_exactly_when_a_"
              "pair_may_have_come_within_2h",)),
    Mutation("kept pair list: displacements measured over fluid only (ghosts and the board "
             "ignored)",
             "surfview/physics/kept_pairs.py",
             "if i < 0 or kind[i] == WALL:",
             "if i < 0 or kind[i] != FLUID:",
             ("tests/physics/test_neighbours.py::test_the_kept_pair_list_is_built_again_exactly_when_a_"
              "pair_may_have_come_within_2h",)),
    Mutation("Antuono's gradient: the singular-L threshold 1e-2 lowered to 1e-4",
             "surfview/physics/regularisation.py",
             "SINGULAR_L = 1e-2",
             "SINGULAR_L = 1e-4",
             ("tests/physics/test_regularisation.py::test_the_renormalised_gradient_is_zero_where_det_l_"
              "is_under_one_hundredth",)),
    Mutation("integral's saturation test: the proportional law's unclipped T with sigma's sign "
             "flipped",
             "surfview/control/weight_shift.py",
             "return 0.5 - gains[live.SIGMA] * error",
             "return 0.5 + gains[live.SIGMA] * error",
             ("tests/control/test_pid.py::test_what_the_outer_integral_reads_is_each_law_s_t_before_its_"
              "clip",)),
    Mutation("integral's saturation test: the PID law's unclipped T without its integral term",
             "surfview/control/weight_shift.py",
             "return 0.5 - (gains[live.SIGMA] * error + state[PID_INTEGRAL]",
             "return 0.5 - (gains[live.SIGMA] * error",
             ("tests/control/test_pid.py::test_what_the_outer_integral_reads_is_each_law_s_t_before_its_"
              "clip",)),
    Mutation("PID: the derivative taken at the first step too (no previous error guard)",
             "surfview/control/weight_shift.py",
             "if state[PID_HAS_LAST_ERROR] != 0.0 and dt > 0:",
             "if dt > 0:",
             ("tests/control/test_pid.py::test_the_first_step_has_no_derivative_and_the_second_the_"
              "filtered_slope",)),
    Mutation("live values: a key accepted under the wrong section (surfer.sigma sets "
             "controller.sigma)",
             "surfview/control/gains.py",
             "if name not in _SECTION or _SECTION[name] != section:",
             "if name not in _SECTION:",
             ("tests/control/test_controller.py::test_a_live_value_is_set_under_its_own_section_only",)),
    Mutation("report: best setting ranked by mean error first, runs lost second",
             "surfview/sweeps/report.py",
             "return min(ranked, key=lambda s: (s[\"lost\"], s[\"mean\"]))",
             "return min(ranked, key=lambda s: (s[\"mean\"], s[\"lost\"]))",
             ("tests/sweeps/test_report.py::test_the_best_setting_lost_the_fewest_runs_and_then_has_the_"
              "lowest_mean",)),
    Mutation("report: worst overshoot reported as the smallest",
             "surfview/sweeps/report.py",
             "overshoot=(float(np.nanmax(overshoots))",
             "overshoot=(float(np.nanmin(overshoots))",
             ("tests/sweeps/test_report.py::test_the_worst_overshoot_is_the_largest_over_the_runs_that_"
              "kept_their_board",)),
    Mutation("report: a run that never settles counted as settling at once",
             "surfview/sweeps/report.py",
             "s if math.isfinite(s) else d for s, d in settling",
             "s if math.isfinite(s) else 0.0 for s, d in settling",
             ("tests/sweeps/test_report.py::test_a_run_that_never_settles_counts_its_whole_duration_in_"
              "the_mean_settling",)),
    Mutation("table1: best sigma chosen among all, not only those whose runs all completed",
             "surfview/sweeps/report.py",
             "held = [(m, s) for m, s in finite if every_completed[s]]",
             "held = finite",
             ("tests/sweeps/test_report.py::test_table1_names_the_best_sigma_among_those_whose_runs_all_"
              "completed",)),
    Mutation("report: off the wave judged on the board's height (index 1) instead of its Z (index "
             "2)",
             "surfview/sweeps/report.py",
             "return not region[\"min\"][2] <= z_end <= region[\"max\"][2]",
             "return not region[\"min\"][1] <= z_end <= region[\"max\"][1]",
             ("tests/sweeps/test_report.py::test_off_the_wave_is_judged_on_the_board_s_z_against_the_"
              "region_along_the_flow",)),
    Mutation("report: a lost board needs both an early stop and an end off the wave",
             "surfview/sweeps/report.py",
             "summary.get(\"status\") != COMPLETED or off_the_wave(summary))",
             "summary.get(\"status\") != COMPLETED and off_the_wave(summary))",
             ("tests/sweeps/test_report.py::test_a_board_is_lost_if_its_run_stopped_early_or_if_it_"
              "ended_off_the_wave",)),
    Mutation("report: a setting's mean taken over the targets that ran, with some not run",
             "surfview/sweeps/report.py",
             "complete = errors and not missing and all(",
             "complete = errors and all(",
             ("tests/sweeps/test_report.py::test_a_setting_with_a_target_not_yet_run_has_no_mean_and_"
              "cannot_be_best",)),
    Mutation("index.html: the runs table drops its first run",
             "surfview/sweeps/report_html.py",
             "for r in rows[1:])",
             "for r in rows[2:])",
             ("tests/sweeps/test_report.py::test_index_html_shows_a_row_for_every_run_and_the_tables_of_"
              "the_report",)),
    Mutation("index.html: comparison.md left out of the page",
             "surfview/sweeps/report_html.py",
             "TABLES = (\"table1.md\", \"comparison.md\", \"spheric2.md\")",
             "TABLES = (\"table1.md\", \"spheric2.md\")",
             ("tests/sweeps/test_report.py::test_index_html_shows_a_row_for_every_run_and_the_tables_of_"
              "the_report",)),
    Mutation("free boundary: the inflow buffer keeps ghosts beyond h across the flow too",
             "surfview/physics/open_boundary.py",
             "and across <= 0.0)",
             ")",
             ("tests/physics/test_open_boundary.py::test_in_the_inflow_buffer_a_ghost_beyond_h_is_kept_"
              "only_inside_the_cross_section",)),
    Mutation("free boundary: leaving through the region's bottom (y) not counted as outside",
             "surfview/physics/open_boundary.py",
             "across = max(0.0, below_x, below_y)",
             "across = max(0.0, below_x)",
             ("tests/physics/test_open_boundary.py::test_a_particle_outside_a_face_by_up_to_h_is_a_ghost_"
              "and_beyond_h_is_removed",)),
    Mutation("inflow: at most one layer laid per step however far the buffer travelled",
             "surfview/physics/open_boundary.py",
             "while self.upstream_z - self.dx >= self.upstream_start - 1e-12:",
             "if self.upstream_z - self.dx >= self.upstream_start - 1e-12:",
             ("tests/physics/test_open_boundary.py::test_a_step_that_carries_the_buffer_several_spacings_"
              "lays_as_many_layers",)),
    Mutation("a tank gets a lid (the open top's cut dropped)",
             "surfview/scene/build.py",
             "outer_hi[1] = wall.max[1]  # open top: the side walls end at the rim",
             "pass  # open top: the side walls end at the rim",
             ("tests/scene/test_scene_build.py::test_a_tank_s_walls_end_at_its_rim_and_leave_the_top_"
              "open",)),
    Mutation("free boundary without an inflow: every ghost upstream of the region kept as the "
             "buffer's",
             "surfview/physics/open_boundary.py",
             "            return np.inf",
             "            return -np.inf",
             ("tests/physics/test_open_boundary.py::test_without_an_inflow_a_particle_beyond_h_below_the_"
              "region_is_removed",)),
    Mutation("checkpoint: the live values not restored (a slider's change lost on resume)",
             "surfview/simulation/checkpoint.py",
             'sim.live.values[:] = checkpoint.arrays["live"]',
             'pass',
             ("tests/simulation/test_checkpoints.py::test_a_run_killed_after_a_slider_change_and_"
              "resumed_gives_the_rows_of_one_run",)),
    Mutation("riemann: P*'s jump at a wall taken along the pair, not the wall's normal",
             "surfview/physics/riemann.py",
             "rho_f, 2.0 * approach, c)",
             "rho_f, -2.0 * vr / r, c)",
             ("tests/physics/test_riemann.py::test_water_sliding_along_a_bed_feels_no_drag",)),
    Mutation("riemann: U*'s diffusion on the whole pressure difference, not its departure "
             "from hydrostatic",
             "surfview/physics/riemann.py",
             "spread = r * (p_i - p_j - rho_ij * g_dot_r) / (rho_ij * c)",
             "spread = r * (p_i - p_j) / (rho_ij * c)",
             ("tests/physics/test_riemann.py::test_still_water_on_a_bed_is_in_balance",)),
]


def tracked_files() -> list[str]:
    listed = subprocess.run(["git", "ls-files", "--cached", "--others", "--exclude-standard"],
                            cwd=REPO, capture_output=True, text=True, check=True)
    return [line for line in listed.stdout.splitlines() if line]


def make_copy(dest: Path) -> None:
    """The working tree and the package's numba cache (times kept, so the index still matches)."""
    for name in tracked_files():
        src = REPO / name
        if src.is_file():
            target = dest / name
            target.parent.mkdir(parents=True, exist_ok=True)
            shutil.copy2(src, target)
    for cache in (REPO / "surfview").rglob("__pycache__"):
        target = dest / cache.relative_to(REPO)
        shutil.copytree(cache, target, copy_function=shutil.copy2, dirs_exist_ok=True)


# -- what a mutation recompiles ----------------------------------------------------------------

def module_name(path: Path) -> str:
    """``surfview/physics/kernel.py`` -> ``surfview.physics.kernel``."""
    return compile_cache.module_name(REPO / "surfview", path)


def package_imports() -> dict[str, set[str]]:
    """Each module of the package and the package's modules it imports."""
    return compile_cache.package_imports(REPO / "surfview")


def recompiled_modules(path: str, graph: dict[str, set[str]]) -> list[str]:
    """The mutated module and every module that imports it, directly or through others: the
    modules whose compiled numba code may hold the mutated code."""
    return sorted(compile_cache.with_importers({module_name(REPO / path)}, graph))


def compiled(module: str) -> bool:
    """Whether a module of the package holds numba-compiled code."""
    source = REPO / (module.replace(".", "/") + ".py")
    text = source.read_text() if source.is_file() else ""
    return "njit" in text or "cuda.jit" in text


def cache_files(copy: Path, module: str) -> list[Path]:
    """numba's cache files (index and data) of a module in the copy."""
    parts = module.split(".")
    folder = copy.joinpath(*parts[:-1], "__pycache__")
    return sorted(p for p in folder.glob(f"{parts[-1]}.*") if p.suffix in (".nbi", ".nbc"))


# -- running -----------------------------------------------------------------------------------

def run_tests(copy: Path, tests: list[str], timeout: float, threads: int,
              collect_only: bool = False) -> tuple[bool, str, float]:
    """(passed, first failing test or '', seconds)."""
    # (the caches of what a mutation recompiles are set aside here, the rest kept as it is)
    env = dict(os.environ, PYTHONPATH=str(copy), PYTHONDONTWRITEBYTECODE="1",
               NUMBA_NUM_THREADS=str(threads), **{compile_cache.KEEP_VARIABLE: "1"})
    started = time.perf_counter()
    extra = ["--collect-only"] if collect_only else []
    try:
        proc = subprocess.run([sys.executable, "-m", "pytest", "-q", "-x", "-p", "no:cacheprovider",
                               "-m", "not slow", *extra, *tests], cwd=copy, env=env,
                              capture_output=True, text=True, timeout=timeout)
    except subprocess.TimeoutExpired:
        return False, f"(timed out after {timeout:.0f} s)", time.perf_counter() - started
    seconds = time.perf_counter() - started
    failed = ""
    for line in proc.stdout.splitlines():
        if line.startswith(("FAILED ", "ERROR ")):
            failed = line.split(" ", 1)[1].split(" - ")[0]
            break
    if proc.returncode not in (0, 1) and not failed:
        failed = f"(pytest exit {proc.returncode})"
    return proc.returncode == 0, failed, seconds


def imported_from(copy: Path) -> str:
    env = dict(os.environ, PYTHONPATH=str(copy), **{compile_cache.KEEP_VARIABLE: "1"})
    out = subprocess.run([sys.executable, "-c", "import surfview; print(surfview.__file__)"],
                         cwd=copy, env=env, capture_output=True, text=True, check=True)
    return out.stdout.strip()


def plant(copy: Path, mutation: Mutation, graph: dict[str, set[str]], tests: list[str] | None,
          timeout: float, threads: int) -> tuple[bool, str, float]:
    """Run the tests on ``copy`` with ``mutation`` planted, with the cache of every module it
    recompiles set aside; the copy as it was afterwards. (passed, first failure, seconds)."""
    target = copy / mutation.path
    original = target.read_text()
    if original.count(mutation.old) != 1:
        return True, f"not applied: the line is not in {mutation.path} once", 0.0
    aside = Path(tempfile.mkdtemp(prefix="cache-", dir=copy.parent))
    moved: list[tuple[Path, Path]] = []
    for module in recompiled_modules(mutation.path, graph):
        for path in cache_files(copy, module):
            kept = aside / f"{len(moved)}-{path.name}"
            shutil.move(path, kept)
            moved.append((path, kept))
    target.write_text(original.replace(mutation.old, mutation.new))
    try:
        return run_tests(copy, tests or list(mutation.tests), timeout, threads)
    finally:
        target.write_text(original)
        shutil.copystat(REPO / mutation.path, target)  # the cache index matches again
        for module in recompiled_modules(mutation.path, graph):
            for path in cache_files(copy, module):  # what the mutated code compiled
                path.unlink()
        for path, kept in moved:
            shutil.move(kept, path)
        shutil.rmtree(aside, ignore_errors=True)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--list", action="store_true", help="list the mutations and stop")
    parser.add_argument("--only", type=int, nargs="+", help="numbers of the mutations to run")
    parser.add_argument("--tests", nargs="+",
                        help="test files to run on every mutation (default: each its own)")
    parser.add_argument("--jobs", type=int, default=min(2, os.cpu_count() or 1),
                        help="mutations tested at once, each on a copy of its own, with the "
                        "cores shared among them (default: 2, or 1 on one core)")
    parser.add_argument("--plant", type=Path, metavar="FILE",
                        help="a JSON list of slips to plant instead of the list above, each "
                        '{"label", "path", "old", "new", "tests": [...]} (the old text once '
                        "in its file)")
    parser.add_argument("--timeout", type=float, default=600.0, help="seconds per test run")
    parser.add_argument("--after-suite", action="store_true",
                        help="the whole suite has just passed on this tree (.ci/run): the "
                        "unmutated copy is checked by collecting every fast test and running "
                        "the first file, not by running them all again")
    args = parser.parse_args(argv)
    graph = package_imports()
    mutations = MUTATIONS
    if args.plant is not None:
        import json

        mutations = [Mutation(m["label"], m["path"], m["old"], m["new"], tuple(m["tests"]))
                     for m in json.loads(args.plant.read_text())]
    chosen = [(k, m) for k, m in enumerate(mutations, 1) if not args.only or k in args.only]
    if args.list:
        for k, m in chosen:
            others = [name.rpartition(".")[2] for name in recompiled_modules(m.path, graph)
                      if name != module_name(REPO / m.path) and compiled(name)]
            also = f"; recompiles {', '.join(others)}" if others else ""
            print(f"{k:2d}. {m.label}  ({m.path}{also})")
        return 0
    for k, m in chosen:
        missing = [t for t in m.tests if not (REPO / t.split("::")[0]).exists()]
        if missing:
            print(f"mutation {k} names tests that do not exist: {', '.join(missing)}",
                  file=sys.stderr)
            return 2
    fast = [t for t in FAST_TESTS if (REPO / t).exists()]
    jobs = max(1, min(args.jobs, len(chosen)))
    threads = max(1, (os.cpu_count() or 1) // jobs)
    with tempfile.TemporaryDirectory(prefix="surfview-mutations-") as tmp:
        copies = [Path(tmp) / f"repo{j}" for j in range(jobs)]
        for copy in copies:
            make_copy(copy)
        where = imported_from(copies[0])
        if not where.startswith(str(copies[0])):
            print(f"the package is imported from {where}, not from the copy", file=sys.stderr)
            return 2
        unmutated = args.tests or fast
        if args.after_suite:
            ok, failed, seconds = run_tests(copies[0], unmutated, args.timeout,
                                            os.cpu_count() or 1, collect_only=True)
            if ok:
                ok, failed, more = run_tests(copies[0], unmutated[:1], args.timeout,
                                             os.cpu_count() or 1)
                seconds += more
            what = f"{len(unmutated)} test files collected, {unmutated[0]} run"
        else:
            ok, failed, seconds = run_tests(copies[0], unmutated, args.timeout,
                                            os.cpu_count() or 1)
            what = f"{len(unmutated)} test files"
        print(f"unmutated: {'pass' if ok else 'FAIL ' + failed} in {seconds:.0f} s ({what})",
              flush=True)
        if not ok:
            print("the tests must pass on the unmutated package first", file=sys.stderr)
            return 2
        print(f"\n{len(chosen)} mutations, {jobs} at a time with {threads} numba thread(s) "
              f"each\n\n| # | mutation | caught | first failing test | s |\n|---|---|---|---|---|",
              flush=True)
        started = time.perf_counter()
        todo: queue.Queue = queue.Queue()
        for item in chosen:
            todo.put(item)
        results: dict[int, tuple[bool, str, float]] = {}
        printed = [0]
        lock = threading.Lock()

        def work(copy: Path) -> None:
            while True:
                try:
                    k, m = todo.get_nowait()
                except queue.Empty:
                    return
                result = plant(copy, m, graph, args.tests, args.timeout, threads)
                with lock:
                    results[k] = result
                    # the table in the mutations' order, each row once those before it are in
                    while printed[0] < len(chosen) and chosen[printed[0]][0] in results:
                        row, mutation = chosen[printed[0]]
                        survived, failed, seconds = results[row]
                        print(f"| {row} | {mutation.label} | {'**no**' if survived else 'yes'} "
                              f"| {failed} | {seconds:.0f} |", flush=True)
                        printed[0] += 1

        workers = [threading.Thread(target=work, args=(copy,)) for copy in copies]
        for worker in workers:
            worker.start()
        for worker in workers:
            worker.join()
    survivors = sum(results[k][0] for k, _ in chosen)
    print(f"\n{len(chosen) - survivors} of {len(chosen)} mutations caught in "
          f"{time.perf_counter() - started:.0f} s")
    # the closing line CI reads: a mutation passes when a test caught it
    print(f"mutations: {len(chosen) - survivors} passed, {survivors} failed")
    return 1 if survivors else 0


if __name__ == "__main__":
    sys.exit(main())
