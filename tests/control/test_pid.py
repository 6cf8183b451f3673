"""The PID weight shift (controller.law: pid): its law, anti-windup, derivative filter, and that it
is the paper's proportional law exactly when K_i = K_d = 0."""

import math
from types import SimpleNamespace

import numpy as np
import pytest
from helpers.reference import shift_ratio_of

from surfview.control.weight_shift import (
    WEIGHT_SHIFT_LAWS,
    PidShift,
    ProportionalShift,
    make_weight_shift,
    weight_ratio,
)
from surfview.errors import ConfigError
from surfview.scene.live import check_live_value, live_parameters
from surfview.scene.loader import load_scene
from surfview.simulation.loop import run
from surfview.simulation.simulation import Simulation


def gains(sigma=10.0, ki=0.0, kd=0.0, tau=0.02, theta_max=0.35):
    return SimpleNamespace(sigma=sigma, ki=ki, kd=kd, derivative_filter=tau, theta_max=theta_max)


def test_the_registry_names_both_laws_and_refuses_others():
    assert set(WEIGHT_SHIFT_LAWS) == {"proportional", "pid"}
    assert isinstance(make_weight_shift("pid"), PidShift)
    with pytest.raises(ValueError, match="controller.law = 'fuzzy'"):
        make_weight_shift("fuzzy")


def test_pid_without_integral_and_derivative_is_the_proportional_law_bit_for_bit():
    rng = np.random.default_rng(0)
    pid, prop, g = PidShift(), ProportionalShift(), gains(sigma=7.3)
    for pitch, theta in rng.uniform(-0.3, 0.3, size=(500, 2)):
        t_prop = shift_ratio_of(prop, g, pitch, theta, 5e-4)
        assert shift_ratio_of(pid, g, pitch, theta, 5e-4) == t_prop
        assert shift_ratio_of(prop, g, pitch, theta, 5e-4) == weight_ratio(7.3, pitch, theta, 0.35)


def test_integral_action_removes_a_steady_error_the_proportional_law_leaves():
    """Pitch plant d(pitch)/dt = k (T - T_trim): the board needs T = 0.8 to hold still. The
    proportional law settles where 0.5 - sigma e = 0.8, i.e. e = -0.03; the PID law at e = 0."""
    def settle(law, g):
        pitch, theta, dt = 0.0, 0.0, 1e-3
        for _ in range(20000):
            t = shift_ratio_of(law, g, pitch, theta, dt)
            pitch += dt * 5.0 * (t - 0.8)
        return pitch - theta

    assert settle(ProportionalShift(), gains()) == pytest.approx(-0.03, abs=1e-4)
    assert abs(settle(PidShift(), gains(ki=20.0))) < 1e-5


@pytest.mark.parametrize("side", [+1.0, -1.0])
def test_the_integral_stops_winding_up_while_t_is_saturated(side):
    """A small error held for 5 s: T reaches its bound when 0.5 + 0.1 - K_i I = 1 (nose up,
    side +1) or 0 (side -1), i.e. K_i I = -0.4 or +0.4, and the integral stays there instead
    of winding on to K_i I = -/+2.5."""
    ki, e, dt = 50.0, -0.01 * side, 1e-3
    pid, g = PidShift(), gains(sigma=10.0, ki=ki)
    for _ in range(5000):
        t = shift_ratio_of(pid, g, e, 0.0, dt)
    bound = 1.0 if side > 0 else 0.0
    step = ki * abs(e) * dt  # the integral halts within one step of the bound
    assert t == pytest.approx(bound, abs=step)
    assert pid.integral_term == pytest.approx(-0.4 * side, abs=step)
    # on the error's reversal T leaves its bound at once: 0.5 - (-/+0.1 -/+ 0.4) = 1 -/+ 0.2
    # (a wound-up integral term of -/+2.5 would hold it there: 0.5 + 0.1 + 2.5 > 1)
    t = shift_ratio_of(pid, g, -e, 0.0, dt)
    assert t == pytest.approx(0.5 + 0.5 * side - 0.2 * side, abs=2 * step)
    assert not pid.saturated


def test_the_integral_keeps_integrating_an_error_that_leads_out_of_saturation():
    """T saturated by a derivative kick while the error already points back: the integral must
    follow that error (a law that freezes it whenever T is saturated would not)."""
    ki, dt = 50.0, 1e-3
    pid, g = PidShift(), gains(sigma=1.0, ki=ki, kd=1.0, tau=0.05)
    for _ in range(1000):  # nose-down error: the integral term settles where T meets 0
        shift_ratio_of(pid, g, 0.2, 0.0, dt)
    before = pid.integral_term
    # the error falls to +0.01 in one step: D swings far negative and holds T above 1, while
    # the error (still positive) drives T down, back into [0, 1]
    t = shift_ratio_of(pid, g, 0.01, 0.0, dt)
    assert t == 1.0 and pid.saturated
    assert pid.integral_term == pytest.approx(before + ki * 0.01 * dt, rel=1e-12)


def test_a_change_of_k_i_while_running_changes_the_integral_rate_not_its_value():
    pid, dt = PidShift(), 1e-3
    for _ in range(1000):
        shift_ratio_of(pid, gains(ki=0.0), -0.01, 0.0, dt)
    assert pid.integral_term == 0.0  # K_i = 0: nothing accumulates to jump later
    t0 = shift_ratio_of(pid, gains(ki=0.0), -0.01, 0.0, dt)
    t1 = shift_ratio_of(pid, gains(ki=20.0), -0.01, 0.0, dt)
    assert t1 - t0 == pytest.approx(20.0 * 0.01 * dt, rel=1e-9)


def test_the_derivative_is_filtered_with_its_time_constant():
    """e = r t from t = 0: the filtered derivative D approaches r as 1 - exp(-t/tau_f)."""
    tau, r, dt = 0.02, 0.5, 1e-4
    pid, g = PidShift(), gains(sigma=0.0, kd=1.0, tau=tau)
    values = []
    for n in range(2001):
        shift_ratio_of(pid, g, r * n * dt, 0.0, dt)
        values.append(pid.derivative)
    t_tau = round(tau / dt)
    assert values[t_tau] == pytest.approx(r * (1 - math.exp(-1)), rel=0.01)
    assert values[-1] == pytest.approx(r, rel=1e-4)
    # a one-step spike of the pitch reaches the weight shift attenuated by about dt/tau
    pid = PidShift()
    for _ in range(100):
        shift_ratio_of(pid, g, 0.0, 0.0, dt)
    shift_ratio_of(pid, g, 0.01, 0.0, dt)
    assert pid.derivative == pytest.approx(0.01 / dt * dt / (tau + dt), rel=1e-9)
    assert pid.derivative < 0.01 * (0.01 / dt)


def test_pid_gains_are_sliders_only_when_the_scene_uses_the_pid_law():
    keys = {p.key for p in live_parameters(load_scene("surf"))}
    assert "controller.sigma" in keys and "controller.ki" not in keys
    with pytest.raises(ConfigError, match="controller.law: pid"):
        check_live_value(load_scene("surf"), "controller.ki", 1.0)
    pid = load_scene("surf", ["controller.law=pid"])
    keys = {p.key for p in live_parameters(pid)}
    assert {"controller.ki", "controller.kd"} <= keys
    assert check_live_value(pid, "controller.ki", 20.0) == 20.0
    with pytest.raises(ConfigError, match="controller.ki"):
        check_live_value(pid, "controller.ki", -1.0)


def test_an_unknown_law_names_the_choices():
    with pytest.raises(ConfigError, match="proportional, pid"):
        load_scene("surf", ["controller.law=fuzzy"])


def _short_surf(extra):
    config = load_scene("surf", ["physics.h=0.04", "relaxation.duration=0.05", *extra])
    sim = Simulation(config)
    rows = []

    class Keep:
        def on_start(self, sim): ...
        def on_sample(self, sim, row): rows.append(row)
        def on_end(self, sim, result): ...

    result = run(sim, 0.1, [Keep()])
    return result, rows


def test_pid_with_zero_ki_kd_reproduces_a_proportional_surf_run_bit_for_bit():
    a, rows_a = _short_surf([])
    b, rows_b = _short_surf(["controller.law=pid", "controller.ki=0", "controller.kd=0"])
    assert a.status == b.status == "completed" and a.steps == b.steps
    assert len(rows_a) == len(rows_b) > 10
    for ra, rb in zip(rows_a, rows_b, strict=True):
        assert ra == rb  # every column of every sample, exactly
    assert any(abs(r["T"] - 0.5) > 1e-3 for r in rows_a)  # the weight shift was at work


def test_what_the_outer_integral_reads_is_each_law_s_t_before_its_clip():
    """unclipped_ratio: the proportional law's 0.5 - sigma (theta^ - min(theta, theta_m)) and
    the PID law's 0.5 - (sigma e + K_i I + K_d D) from its state, past [0, 1] where they are
    (the controller's integral holds while it is), theta capped at theta_m in both."""
    from surfview.control import gains as live
    from surfview.control.weight_shift import (
        LAW_CODES,
        PID_DERIVATIVE,
        PID_INTEGRAL,
        unclipped_ratio,
    )

    values = np.zeros(len(live.FIELDS))
    values[live.SIGMA], values[live.THETA_MAX], values[live.KD] = 10.0, 0.1, 0.5
    state = np.zeros(5)
    state[PID_INTEGRAL], state[PID_DERIVATIVE] = 0.3, 0.2
    proportional, pid = LAW_CODES["proportional"], LAW_CODES["pid"]
    assert unclipped_ratio(proportional, state, values, 0.2, 0.05) == pytest.approx(-1.0)
    assert unclipped_ratio(proportional, state, values, -0.2, 0.05) == pytest.approx(3.0)
    assert unclipped_ratio(proportional, state, values, 0.2, 0.3) == pytest.approx(-0.5)
    assert unclipped_ratio(pid, state, values, 0.2, 0.05) == pytest.approx(
        0.5 - (10.0 * 0.15 + 0.3 + 0.5 * 0.2))
    assert unclipped_ratio(pid, state, values, 0.2, 0.3) == pytest.approx(
        0.5 - (10.0 * 0.1 + 0.3 + 0.5 * 0.2))


def test_the_first_step_has_no_derivative_and_the_second_the_filtered_slope():
    """The PID law's derivative needs a previous error: its first step, whatever the error,
    adds nothing (no kick of K_d e / dt at the release); the second adds the backward-Euler
    filtered slope D = dt / (tau_f + dt) (e2 - e1) / dt."""
    from surfview.control.weight_shift import pid_ratio

    sigma, kd, tau, dt = 2.0, 0.05, 0.02, 0.01
    state = np.zeros(5)
    first = pid_ratio(state, sigma, 0.0, kd, tau, 1.0, 0.1, 0.0, dt)
    assert first == pytest.approx(0.5 - sigma * 0.1)
    second = pid_ratio(state, sigma, 0.0, kd, tau, 1.0, 0.12, 0.0, dt)
    derivative = dt / (tau + dt) * (0.12 - 0.1) / dt
    assert second == pytest.approx(0.5 - (sigma * 0.12 + kd * derivative))
