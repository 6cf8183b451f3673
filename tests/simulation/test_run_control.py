"""Time-step checks before a run and the watchdog during it."""

import csv
import json
import math

import numpy as np
import pytest
from helpers import InjectNaN

from surfview.errors import ConfigError
from surfview.physics.stepper import StepStats
from surfview.record.outputs import RunDirectory
from surfview.scene.loader import load_scene
from surfview.simulation import timestep, watchdog
from surfview.simulation.loop import run
from surfview.simulation.simulation import Simulation


def test_courant_limit_formula():
    lim = timestep.limits(h=0.02, c=20.0, alpha=0.05, cfl=0.6, u_max=2.0, a_max=9.81)
    assert lim.courant == pytest.approx(0.6 * 0.02 / 22.0)
    assert lim.force == pytest.approx(0.25 * math.sqrt(0.02 / 9.81))
    assert lim.viscous == pytest.approx(0.125 * 0.02**2 / (0.05 * 0.02 * 20.0 / 10))
    assert lim.binding[0] == "courant"


def test_paper_time_step_is_admitted():
    """dt = 0.0005 s passes the check on the dam break: the Courant limit binds, at 0.6 h /
    (c + u_max) with u_max the free fall sqrt(2 |g| H) from the column's top to the lowest
    particle (the tank's floor, 0.42 m below: 2.87 m/s), and the step lies below it."""
    config = load_scene("dambreak")
    sim = Simulation(config)
    state = sim.state
    fluid = state.kind == 0
    fall = state.pos[fluid, 1].max() - state.pos[:, 1].min()
    assert sim.limits.u_max == pytest.approx(math.sqrt(2 * 9.81 * fall))
    assert sim.limits.u_max == pytest.approx(2.87, abs=0.01)
    assert sim.limits.a_max == pytest.approx(9.81)
    name, limit = sim.limits.binding
    assert name == "courant" and limit == pytest.approx(0.6 * 0.02 / (20 + sim.limits.u_max))
    assert config.time.dt < limit
    assert sim.next_dt() == config.time.dt


def test_a_flow_faster_than_its_free_fall_sets_the_speed_estimate():
    """surf's sheet enters at 2.5 m/s, faster than a fall over its 0.1 m of height: the
    estimate takes the initial speed."""
    sim = Simulation(load_scene("surf", ["physics.h=0.04"]))
    state = sim.state
    fluid = state.kind == 0
    assert math.sqrt(2 * 9.81 * (state.pos[fluid, 1].max() - state.pos[:, 1].min())) < 2.5
    assert sim.limits.u_max == pytest.approx(2.5)


@pytest.mark.parametrize("binding, overrides, u_max, a_max", [
    ("courant", [], 2.0, 9.81),
    # a weak sound speed and a strong acceleration: the force limit
    ("force", ["time.cfl=2", "physics.sound_speed=1"], 0.1, 1000.0),
    # a large Courant number and the strongest artificial viscosity: the viscous limit
    ("viscous", ["time.cfl=2", "physics.viscosity_alpha=1"], 0.0, 9.81),
])
def test_each_limit_binds_in_turn_refuses_a_step_above_it_and_sets_the_adaptive_step(
        binding, overrides, u_max, a_max):
    """The three limits written out (Monaghan 1992, 1989, 2005): each binds where its physics
    is the fastest, a fixed dt 1 % above it is refused naming it, 1 % below admitted, and the
    adaptive step takes it from the measured maxima."""
    config = load_scene("dambreak", overrides)
    h, c = config.physics.h, config.physics.sound_speed
    alpha, cfl = config.physics.viscosity_alpha, config.time.cfl
    by_hand = {"courant": cfl * h / (c + u_max), "force": 0.25 * math.sqrt(h / a_max),
               "viscous": 0.125 * h * h / (alpha * h * c / 10.0)}
    assert min(by_hand, key=by_hand.get) == binding
    assert timestep.adaptive_step(config, u_max, a_max) == pytest.approx(by_hand[binding])
    lim = timestep.limits(h, c, alpha, cfl, u_max, a_max)
    assert lim.binding == (binding, pytest.approx(by_hand[binding]))
    config.time.dt = 1.01 * by_hand[binding]
    with pytest.raises(timestep.UnstableTimeStep, match=f"exceeds the {binding} limit"):
        timestep.check_fixed_step(config, lim)
    config.time.allow_unstable = True
    timestep.check_fixed_step(config, lim)  # the override admits it
    config.time.allow_unstable = False
    config.time.dt = 0.99 * by_hand[binding]
    timestep.check_fixed_step(config, lim)


def test_fixed_step_above_courant_limit_is_refused():
    with pytest.raises(timestep.UnstableTimeStep) as err:
        Simulation(load_scene("dambreak", ["time.dt=0.001"]))
    message = str(err.value)
    assert "time.dt = 0.001" in message and "courant limit" in message
    safe = float(message.split("use time.dt=")[1].split()[0])
    Simulation(load_scene("dambreak", [f"time.dt={safe}"]))  # the suggested step is accepted


def test_larger_sound_speed_tightens_the_limit():
    """At c = 40 m/s the Courant limit 0.6 h/(c + u_max) falls below the paper's dt = 0.0005 s
    that c = 20 admits; the refusal names that limit and suggests a step below it."""
    admitted = Simulation(load_scene("dambreak"))
    u_max = admitted.limits.u_max
    with pytest.raises(timestep.UnstableTimeStep) as err:
        Simulation(load_scene("dambreak", ["physics.sound_speed=40"]))
    message = str(err.value)
    limit = float(message.split("courant limit of ")[1].split()[0])
    suggested = float(message.split("use time.dt=")[1].split()[0])
    stiffer = 0.6 * 0.02 / (40 + u_max)
    assert limit == pytest.approx(stiffer, rel=0.02)
    assert suggested <= stiffer < 0.0005 < admitted.limits.binding[1]


def test_override_runs_an_unstable_step():
    """time.allow_unstable: a dt twice the Courant limit (refused without it, above) is built
    and stepped at that dt."""
    sim = Simulation(load_scene("dambreak", ["time.dt=0.001", "time.allow_unstable=true"]))
    assert sim.limits.binding[1] < 0.001 / 1.5
    stats = sim.step()
    assert sim.steps == 1 and sim.time == pytest.approx(0.001)
    assert stats.not_finite == 0 and stats.max_speed > 0


def test_adaptive_step_follows_the_flow():
    sim = Simulation(load_scene("dambreak", ["time.stepping=adaptive"]))
    first = sim.next_dt()
    assert first == pytest.approx(sim.limits.courant)
    for _ in range(50):
        stats = sim.step()
    # at rest-to-slow flow the measured u_max is below the free-fall estimate: a larger step
    assert sim.next_dt() > first
    # the next step is the binding limit of the last step's measured maxima
    u, a = stats.max_speed, stats.max_acceleration
    assert 0 < u < sim.limits.u_max and a > 0
    assert sim.next_dt() == pytest.approx(min(0.6 * 0.02 / (20 + u), 0.25 * math.sqrt(0.02 / a),
                                              0.125 * 0.02**2 / (0.05 * 0.02 * 20 / 10)))


def test_injected_nan_ends_the_run_as_diverged_with_outputs_kept(tmp_path):
    sim = Simulation(load_scene("dambreak", ["observe.sample_interval=0.005"]))
    writer = RunDirectory(tmp_path)
    result = run(sim, 0.1, [InjectNaN(), writer])
    assert result.status == "diverged"
    assert "NaN" in result.reason
    # the NaN was set after the sample at t = 0.01 s and found by the very next step
    assert result.failed_at["step"] == 21
    summary = json.loads((tmp_path / "summary.json").read_text())
    assert summary["status"] == "diverged"
    assert summary["failed_at"]["time"] == pytest.approx(0.0105)
    with open(tmp_path / "timeseries.csv") as fh:
        rows = list(csv.DictReader(fh))
    assert [float(r["t"]) for r in rows[:3]] == pytest.approx([0.0, 0.005, 0.01])
    # the three good samples; the NaN state where it failed is not sampled (no NaN in outputs),
    # its step and time are in summary.json
    assert len(rows) == 3
    assert "nan" not in (tmp_path / "timeseries.csv").read_text().lower()


class Rows:
    """An observer that keeps the times of the rows it is handed."""

    def __init__(self):
        self.times = []

    def on_start(self, sim): ...

    def on_sample(self, sim, row):
        self.times.append(row["t"])

    def on_end(self, sim, result): ...


class InterruptAtThirdRow(Rows):
    """Ctrl-C (or SIGTERM) arriving while the third row is handed to the observers."""

    def on_sample(self, sim, row):
        super().on_sample(sim, row)
        if len(self.times) == 3:
            raise KeyboardInterrupt


def test_an_interrupt_while_a_row_is_handed_out_leaves_every_observer_every_row_once():
    """The observers after the one the interrupt reached still get that row (the run's last),
    those before it do not get it twice."""
    sim = Simulation(load_scene("dambreak", ["observe.sample_interval=0.005"]))
    before, after = Rows(), Rows()
    result = run(sim, 0.1, [before, InterruptAtThirdRow(), after])
    assert result.status == "interrupted"
    assert before.times == after.times == pytest.approx([0.0, 0.005, 0.01])


def _stats(**changes) -> StepStats:
    sane = dict(max_speed=1.0, max_acceleration=10.0, min_density=1000.0, max_density=1000.0,
                not_finite=0, outside=0)
    return StepStats(**{**sane, **changes})


# dambreak: rho0 = 1000, watchdog.density_band = 0.2 (800..1200 kg/m^3), c = 20 m/s and
# watchdog.max_speed_fraction = 0.5 (10 m/s)
@pytest.mark.parametrize("changes, overrides, status, words", [
    ({}, [], None, ""),
    ({"min_density": 799.9}, [], "diverged", "left the band 800..1200"),
    ({"max_density": 1200.1}, [], "diverged", "left the band 800..1200"),
    ({"min_density": 800.1, "max_density": 1199.9}, [], None, ""),
    ({"min_density": 799.9}, ["watchdog.out_of_band=remove"], None, ""),  # removed instead
    ({"max_density": 1200.1}, ["watchdog.out_of_band=remove"], None, ""),
    ({"max_density": 1300.0}, ["watchdog.density_band=0.35"], None, ""),
    ({"not_finite": 1}, [], "diverged", "1 fluid particle(s) with NaN"),
    ({"max_speed": 10.01}, [], "diverged", "exceeds 10.00 m/s"),
    ({"max_speed": 9.99}, [], None, ""),
    ({"max_speed": 15.0}, ["watchdog.max_speed_fraction=0.8"], None, ""),
    ({"outside": 2}, [], "left_domain", "2 particle coordinate(s) outside"),
])
def test_each_watchdog_edge_stops_a_step_alone(changes, overrides, status, words):
    failure = watchdog.check(_stats(**changes), load_scene("dambreak", overrides))
    if status is None:
        assert failure is None
    else:
        assert failure.status == status and words in failure.reason


def _recent(out_of_band=0, out_of_domain=0, too_fast=0):
    return {"out_of_band": out_of_band, "out_of_domain": out_of_domain, "too_fast": too_fast}


def test_removals_stop_the_run_once_every_cause_together_passes_the_fraction():
    """watchdog.max_removed_fraction = 0.01 of 1,000 fluid particles: 10 removed within the
    window is allowed, 11 is not, whether they left the band, the domain, flew alone too fast
    or some of each; the reason names each cause's count and the window."""
    config = load_scene("dambreak", ["watchdog.out_of_band=remove"])
    for counts in ((10, 0, 0), (0, 10, 0), (0, 0, 10), (4, 3, 3)):
        assert watchdog.removed_too_many(_recent(*counts), 1000, config) is None
    for counts in ((11, 0, 0), (0, 11, 0), (0, 0, 11), (5, 3, 3)):
        failure = watchdog.removed_too_many(_recent(*counts), 1000, config)
        assert failure.status == "diverged"
        assert "11 fluid particles were removed within watchdog.removal_window = 1 s" in \
            failure.reason
    failure = watchdog.removed_too_many(_recent(5, 3, 3), 1000, config)
    assert ("5 for leaving the density band (watchdog.density_band = 0.2) and 3 for leaving "
            "domain.min..max and 3 alone in the air faster than 10.00 m/s") in failure.reason


def test_the_removal_budget_counts_the_last_window_not_since_the_start():
    """A window of 1 s: removals at t = 0.0 and 0.5 count at t = 0.9, the one at 0.0 no longer
    at t = 1.0 (it lies a whole window back) nor the one at 0.5 at t = 1.6; totals keep all."""
    removals = watchdog.Removals(1.0)
    removals.add("out_of_band", 4, 0.0)
    removals.add("too_fast", 0, 0.2)  # nothing removed: no event
    removals.add("too_fast", 3, 0.5)
    assert removals.recent(0.9) == _recent(4, 0, 3)
    assert removals.recent(1.0) == _recent(0, 0, 3)
    assert removals.recent(1.6) == _recent()
    assert removals.total == _recent(4, 0, 3)


def test_a_steady_trickle_of_splash_runs_on_and_a_burst_stops_the_run():
    """A run that loses one particle in 10,000 every 0.1 s (a steady splash) loses 1 % of a
    10,000-particle fluid in 100 s since t = 0, which the old rule judged divergence; within
    any 1-s window it loses 10 < 101, and it runs on. Ten times the rate in one window
    (101 removed within a second) stops it."""
    config = load_scene("dambreak", ["watchdog.out_of_band=remove"])
    removals = watchdog.Removals(config.watchdog.removal_window)
    for k in range(3000):  # 300 s
        removals.add("out_of_band", 1, 0.1 * k)
        assert watchdog.removed_too_many(removals.recent(0.1 * k), 10_000, config) is None
    assert removals.total["out_of_band"] == 3000
    removals.add("out_of_band", 92, 300.0)
    failure = watchdog.removed_too_many(removals.recent(300.0), 10_000, config)
    assert failure is not None and "101 fluid particles were removed" in failure.reason


def test_density_band_stops_a_compressed_run():
    sim = Simulation(load_scene("dambreak", ["watchdog.density_band=0.001"]))
    result = run(sim, 0.05)
    assert result.status == "diverged" and "density" in result.reason


def test_scene_starting_outside_its_domain_is_refused():
    with pytest.raises(ConfigError,
                       match=r"domain.min = .* particle\(s\) of the scene start outside"):
        Simulation(load_scene("dambreak", ["domain.max=[1.1, 0.35, 0.3]"]))


def test_particles_leaving_the_domain(tmp_path):
    scene = tmp_path / "rising.yaml"
    scene.write_text(
        "scene: {name: rising}\nphysics: {gravity: [0, 0, 0]}\n"
        "domain: {min: [-0.1, -0.1, -0.1], max: [0.2, 0.15, 0.2]}\n"
        "fluid:\n  - {min: [0, 0, 0], max: [0.1, 0.1, 0.1], velocity: [0, 1.0, 0], "
        "hydrostatic: false}\n"
    )
    sim = Simulation(load_scene(str(scene)))
    result = run(sim, 0.2)
    assert result.status == "left_domain"
    # the top layer (y = 0.09 m) crosses y = 0.15 m after 0.06 s
    assert result.failed_at["time"] == pytest.approx(0.06, abs=0.002)
    # and from the command line: exit 3, the status in summary.json
    from helpers import run_cli

    proc = run_cli("run", str(scene), "--duration", "0.2", "--out", str(tmp_path / "cli"),
                   "--no-record", "--quiet")
    assert proc.returncode == 3, proc.stderr
    summary = json.loads((tmp_path / "cli" / "summary.json").read_text())
    assert summary["status"] == "left_domain"


def test_out_of_band_remove_drops_single_particles_and_stops_on_many():
    """DualSPHysics' RhopOut: a lone particle leaving the band is removed, the run goes on; when
    more than max_removed_fraction of the fluid goes that way the run is diverged."""
    config = load_scene("still-tank", ["watchdog.out_of_band=remove", "run.duration=0.005"])
    sim = Simulation(config)
    fluid = np.flatnonzero(sim.state.kind == 0)
    n_fluid = len(fluid)
    sim.state.rho[fluid[:3]] = 500.0  # three particles far outside the band
    result = run(sim, config.run.duration)
    assert result.status == "completed"
    assert sim.removed_out_of_band == 3
    assert int((sim.state.kind == 0).sum()) == n_fluid - 3

    sim = Simulation(config)
    fluid = np.flatnonzero(sim.state.kind == 0)
    sim.state.rho[fluid[: len(fluid) // 20]] = 500.0  # 5 % of the fluid
    result = run(sim, config.run.duration)
    assert result.status == "diverged"
    assert "max_removed_fraction" in result.reason and result.failed_at["step"] == 1


# -- the stability report's warnings ---------------------------------------------------------

WARNING_CASES = {
    # key: (overrides that must draw it, what the warning says)
    "physics.sound_speed": ([], "largest expected speed"),
    "time.dt": (["time.dt=0.0008", "time.allow_unstable=true"], "time.allow_unstable is set"),
    "time.cfl": (["time.cfl=1.6"], "past the measured edge"),
    "board.density": (["board.density=1", "surfer.weight=0"], "lighter than the water"),
    "board.size": (["board.size=[0.12, 0.02, 0.24]"], "thinner than 2 x physics.h"),
    "controller.mu": (["controller.mu=0.05"], "much faster or slower than designed"),
    "controller.theta_max": (["controller.theta_max=-0.2"], "capped before it can reach"),
    "controller.integral": (["controller.integral=5"], "unstable on dV/dt = -k theta"),
}


def warnings_for(overrides):
    from surfview.scene.build import build_particles, count_particles
    from surfview.simulation import stability

    config = load_scene("surf", overrides)
    state = build_particles(config)
    report = stability.stability_report(config, state.pos, state.vel, state.kind,
                                        count_particles(state))
    return {w.key: w.message for w in report.warnings}


@pytest.mark.parametrize("key", sorted(WARNING_CASES))
def test_each_fragile_setting_draws_its_warning_and_only_then(key):
    overrides, words = WARNING_CASES[key]
    found = warnings_for(overrides)
    assert key in found and words in found[key], found
    if overrides:  # the scene as shipped does not draw it
        assert key not in warnings_for([])
    else:  # the paper's c = 20 m/s is 8 x the inflow; 30 m/s is past the 10 x the check asks
        assert key not in warnings_for(["physics.sound_speed=30", "time.dt=0.0003"])


def test_an_integral_gain_within_its_stable_range_draws_no_warning():
    """41 k / (12 mu) at the smallest plant gain surf shows (k = 6 1/s^2, mu = 5) is 4.1 1/s."""
    assert "controller.integral" not in warnings_for(["controller.integral=4"])
    assert "4.1 1/s" in warnings_for(["controller.integral=4.2"])["controller.integral"]


# -- the watchdog's speed stop and the exit codes of a failed run ----------------------------

def test_a_particle_faster_than_half_the_sound_speed_stops_the_run_with_exit_3(tmp_path):
    """Weak compressibility needs u << c: the watchdog stops a run at the step where a fluid
    particle passes watchdog.max_speed_fraction (0.5) x c, as diverged, with the reason."""
    from helpers import run_cli

    out = tmp_path / "fast"
    proc = run_cli("run", "dambreak", "--set", "fluid.0.velocity=[11, 0, 0]", "--set",
                   "time.stepping=adaptive", "--duration", "0.1", "--out", str(out),
                   "--no-record", "--quiet")
    assert proc.returncode == 3, proc.stderr
    summary = json.loads((out / "summary.json").read_text())
    assert summary["status"] == "diverged"
    assert "exceeds 10.00 m/s (0.5 c)" in summary["reason"]
    assert summary["failed_at"]["step"] <= 2
    # just under the limit runs on
    ok = run_cli("run", "dambreak", "--set", "fluid.0.velocity=[8, 0, 0]", "--set",
                 "time.stepping=adaptive", "--duration", "0.001", "--out", str(tmp_path / "ok"),
                 "--no-record", "--quiet")
    assert ok.returncode == 0, ok.stderr


def test_a_board_that_leaves_the_domain_ends_the_run_with_exit_3(tmp_path):
    """A board beside the tank, over nothing, falls out of the domain's bottom: status
    body_left_domain at about t = sqrt(2 x 0.32 m / g) = 0.26 s, exit 3, outputs kept."""
    from helpers import run_cli

    out = tmp_path / "gone"
    proc = run_cli("run", "floating-board", "--set", "board.center=[0.42, 0.22, 0.3]",
                   "--set", "domain.max=[0.6, 0.6, 0.7]", "--set", "relaxation.duration=0",
                   "--duration", "1", "--out", str(out), "--no-record", "--quiet")
    assert proc.returncode == 3, proc.stderr
    summary = json.loads((out / "summary.json").read_text())
    assert summary["status"] == "body_left_domain"
    assert summary["failed_at"]["time"] == pytest.approx(math.sqrt(2 * 0.32 / 9.81), abs=0.02)
    assert (out / "timeseries.csv").read_text().count("\n") > 10


# -- the relaxation report ----------------------------------------------------------------------

def test_the_relaxation_says_whether_the_water_settled():
    """`settled`: the fluid's kinetic energy changed by under 5 % over the last fifth of the
    stage, or stayed below 1e-4 J/kg. Still water with a board held at its surface settles; a
    dam break given the same stage is still collapsing at its end."""
    calm = Simulation(load_scene("floating-board", ["relaxation.duration=0.3"]))
    run(calm, 0.001)
    assert calm.relaxation.settled is True
    assert calm.relaxation.kinetic_energy_per_kg < 1e-4
    assert calm.relaxation.duration == 0.3
    assert calm.relaxation.fluid_at_release == 4500
    falling = Simulation(load_scene("dambreak", ["relaxation.duration=0.2"]))
    run(falling, 0.001)
    assert falling.relaxation.settled is False
    assert falling.relaxation.kinetic_energy_change_last_fifth > 0.05
    assert falling.relaxation.kinetic_energy_per_kg > 1e-4
    # a stage of 20 steps is sampled often enough to see the column start to fall (every
    # 0.01 s it would hold one sample, and one sample never changes)
    brief = Simulation(load_scene("dambreak", ["relaxation.duration=0.01"]))
    run(brief, 0.001)
    assert brief.relaxation.settled is False
    assert brief.relaxation.kinetic_energy_change_last_fifth > 0.05


# -- live changes ------------------------------------------------------------------------------

def test_a_change_from_another_thread_is_applied_between_two_steps_and_logged(tmp_path):
    """The viewer's path: LiveRun.set_parameter from the page's thread while the stepper runs.
    The change lands at one step boundary (every step before it saw the old sigma, every step
    after the new), and summary.json lists it under parameter_changes with its step, time and
    source, and the values at the start and the end under live_values."""
    import time

    from surfview.viewer.session import LiveRun

    seen = []

    class Watch:
        def on_start(self, sim): ...
        def on_sample(self, sim, row): ...
        def on_end(self, sim, result): ...
        def on_step(self, sim):
            seen.append((sim.steps, sim.parameter("controller.sigma")))

    config = load_scene("surf", ["physics.h=0.04", "relaxation.duration=0.01"])
    writer = RunDirectory(tmp_path / "live")
    live = LiveRun(config, observers=[writer, Watch()]).start()
    try:
        deadline = time.monotonic() + 120
        while time.monotonic() < deadline and len(seen) < 30:
            time.sleep(0.01)
        live.set_parameter("controller.sigma", 30.0, "slider")
        while time.monotonic() < deadline and seen[-1][1] != 30.0:
            time.sleep(0.01)
        steps_now = len(seen)
        while time.monotonic() < deadline and len(seen) < steps_now + 5:
            time.sleep(0.01)
    finally:
        live.stop()
    (step, t, key, value, source), = live.sim.parameter_log
    assert (key, value, source) == ("controller.sigma", 30.0, "slider")
    assert all(sigma == 10.0 for s, sigma in seen if s <= step)
    assert all(sigma == 30.0 for s, sigma in seen if s > step)
    assert config.time.dt == 0.001  # the scene's 0.0005 s at h = 0.02, scaled to h = 0.04
    assert t == pytest.approx(-0.01 + step * config.time.dt, abs=1e-12)
    summary = json.loads((tmp_path / "live" / "summary.json").read_text())
    assert summary["parameter_changes"] == [
        {"step": step, "t": t, "key": "controller.sigma", "value": 30.0, "source": "slider"}]
    # the configuration as loaded, the values in force from the one record of them
    assert summary["parameters"]["controller"]["sigma"] == config.controller.sigma == 10.0
    live_values = summary["live_values"]
    assert live_values["start"]["controller.sigma"] == 10.0
    assert live_values["end"] == {**live_values["start"], "controller.sigma": 30.0}


def test_a_paused_live_run_serves_frames_for_as_long_as_it_is_paused():
    """Paused, the live run draws every frame the viewer asks for; 1,500 of them (more than
    Python's recursion limit, about a minute of a paused viewer) and it goes on when resumed."""
    import threading
    import time

    from surfview.simulation.simulation import Simulation
    from surfview.viewer.session import LiveRun

    config = load_scene("dambreak", ["physics.h=0.04"])
    live = LiveRun(config)
    sim = Simulation(config)
    live.pause()
    asked = []

    def viewer():
        while len(asked) < 1500:
            if not live._frame_wanted.is_set():
                asked.append(1)
                live.request_frame()
            time.sleep(0)  # let the stepping thread have the interpreter
        while live._frame_wanted.is_set():
            time.sleep(0)
        live.resume()

    helper = threading.Thread(target=viewer)
    helper.start()
    assert live.between_steps(sim) is True
    helper.join(30)
    assert live.latest_frame().serial >= 1500


def _tank_with_a_fast_particle(where, speed=15.0):
    """The still tank (c = 20 m/s: the watchdog's limit 10 m/s) with watchdog.too_fast =
    remove and one fluid particle at ``where`` moving up at ``speed``."""
    from surfview.physics.particles import FLUID

    sim = Simulation(load_scene("still-tank", ["watchdog.too_fast=remove"]))
    state = sim.state
    fluid = np.nonzero(state.kind == FLUID)[0]
    i = fluid[np.argmin(((state.pos[fluid] - where) ** 2).sum(axis=1))]
    state.pos[i] = where
    state.vel[i] = [0.0, speed, 0.0]
    return sim, int(state.ids[i])


def test_a_lone_splash_particle_too_fast_is_removed_and_counted_and_the_run_goes_on():
    """One particle 0.2 m above the water (no fluid within 2h) at 15 m/s: removed after the
    step, counted as too_fast, the step's largest speed then that of the water (still), and
    the watchdog passes."""
    from surfview.simulation.loop import check_step

    sim, moved = _tank_with_a_fast_particle([0.2, 0.5, 0.1])
    stats = sim.step()
    assert moved not in sim.state.ids
    assert sim.removals.total == {"out_of_band": 0, "out_of_domain": 0, "too_fast": 1}
    assert stats.max_speed < 1.0
    assert check_step(sim, stats) is None


def test_a_particle_too_fast_inside_the_water_still_stops_the_run():
    """The same speed given to a particle in the middle of the water (a full kernel of
    neighbours): that is the flow, not a splash; nothing is removed and the run stops as
    diverged, its reason saying the particle is in the water."""
    from surfview.simulation.loop import check_step

    sim, moved = _tank_with_a_fast_particle([0.21, 0.15, 0.11])
    stats = sim.step()
    assert moved in sim.state.ids and sim.removed == 0
    failure = check_step(sim, stats)
    assert failure.status == "diverged"
    assert "m/s in the water exceeds 10.00 m/s" in failure.reason


def test_a_run_whose_flow_diverges_still_stops_with_every_removal_on():
    """The dam break with out_of_band, out_of_domain and too_fast all on remove, and a band
    (0.05 %) the falling column leaves at once: the removals are no splash but most of the
    flow, more than 1 % of it within the window, and the run stops as diverged, saying so."""
    sim = Simulation(load_scene("dambreak", [
        "watchdog.out_of_band=remove", "watchdog.out_of_domain=remove",
        "watchdog.too_fast=remove", "watchdog.density_band=0.0005"]))
    result = run(sim, 0.1)
    assert result.status == "diverged"
    assert "fluid particles were removed within watchdog.removal_window = 1 s" in result.reason
    assert result.sim_time < 0.05
