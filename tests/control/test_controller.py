"""The paper's ODE controller (Eq. 22) and the weight shift (Eq. 25)."""

from types import SimpleNamespace

import numpy as np
import pytest
from helpers.reference import (
    closed_loop_matrix,
    controller_integrate,
    controller_step,
    integral_loop_matrix,
    shift_ratio_of,
)

from surfview.control.ode_controller import OdeController, integral_gain_limit, integral_step
from surfview.control.weight_shift import weight_ratio


def linearised_loop(mu: float) -> np.ndarray:
    """d/dt (Z - Z~, V, theta - theta~) read off the controller itself: its rate's derivatives
    in Z, V and theta (exact, the rate is linear), with the paper's plant dZ/dt = V,
    dV/dt = -mu (theta - theta~)."""
    ctrl = OdeController(SimpleNamespace(z_target=-0.4, theta_target=-0.07, mu=mu), theta=-0.07)
    base = ctrl.rate(z=-0.4, v=0.0)
    d_z = ctrl.rate(z=-0.4 + 1.0, v=0.0) - base
    d_v = ctrl.rate(z=-0.4, v=1.0) - base
    ctrl.theta += 1.0
    d_theta = ctrl.rate(z=-0.4, v=0.0) - base
    assert base == 0.0  # at the target, at rest, at theta~: nothing moves
    return np.array([[0.0, 1.0, 0.0], [0.0, 0.0, -mu], [d_z, d_v, d_theta]])


@pytest.mark.parametrize("mu", [0.1, 1.0, 5.0, 50.0, 1000.0])
def test_closed_loop_eigenvalues_are_minus_6_and_minus_3_plus_minus_i(mu):
    """The controller's own rate on the paper's plant: characteristic polynomial
    s^3 + 12 s^2 + 46 s + 60 = (s + 6)(s^2 + 6 s + 10) whatever mu."""
    A = linearised_loop(mu)
    eig = np.sort_complex(np.linalg.eigvals(A))
    assert np.allclose(eig, np.sort_complex(np.array([-6, -3 - 1j, -3 + 1j])), atol=1e-6)
    assert np.allclose(A, closed_loop_matrix(mu), rtol=1e-12)


def test_response_on_the_paper_plant_matches_the_exact_solution():
    """dZ/dt = V, dV/dt = -mu (theta - theta~), theta from the controller: the discrete loop
    follows exp(A t) x0 (A from closed_loop_matrix)."""
    mu, z_target, theta_target = 5.0, -0.4, -0.07
    ctrl = OdeController(SimpleNamespace(z_target=z_target, theta_target=theta_target, mu=mu),
                         theta=theta_target)
    z, v = -0.1, 0.0
    dt, steps = 1e-4, 30000
    for _ in range(steps):
        theta = controller_step(ctrl, z, v, dt)
        v += dt * (-mu * (theta - theta_target))
        z += dt * v
    A = closed_loop_matrix(mu)
    w, P = np.linalg.eig(A)
    x0 = np.array([-0.1 - z_target, 0.0, 0.0])
    exact = (P @ np.diag(np.exp(w * dt * steps)) @ np.linalg.solve(P, x0)).real
    assert z - z_target == pytest.approx(exact[0], abs=1e-3 * abs(x0[0]))
    assert ctrl.theta - theta_target == pytest.approx(exact[2], abs=1e-3)
    assert abs(z - z_target) < 0.01 * abs(x0[0])  # it converged, as -3 +/- i promise


def test_positive_position_error_turns_theta_toward_nose_down():
    ctrl = OdeController(SimpleNamespace(z_target=-0.4, theta_target=-0.07, mu=5.0), theta=-0.07)
    assert ctrl.rate(z=-0.3, v=0.0) > 0  # theta grows: nose down (theta < 0 is nose up)
    assert ctrl.rate(z=-0.5, v=0.0) < 0


def test_weight_ratio_saturates_and_follows_eq_25():
    assert weight_ratio(10.0, -0.07, -0.07, 0.2) == 0.5
    # nose too high: weight forward
    assert weight_ratio(10.0, -0.10, -0.07, 0.2) == pytest.approx(0.8)
    assert weight_ratio(100.0, -0.5, 0.0, 0.2) == 1.0
    assert weight_ratio(100.0, 0.5, 0.0, 0.2) == 0.0
    # the target is capped at theta_m
    assert weight_ratio(1.0, 0.2, 0.9, 0.2) == 0.5


def test_theta_m_caps_only_the_nose_down_target_in_both_laws():
    """Eq. 25's min(theta, theta_m): a nose-down target past theta_m is steered as theta_m, and
    any target below it, however nose-up, as itself."""
    for theta in np.linspace(-1.5, 0.19, 50):
        assert weight_ratio(1.0, 0.0, theta, 0.2) == pytest.approx(min(max(0.5 + theta, 0), 1))
    assert weight_ratio(1.0, 0.0, 0.3, 0.05) == pytest.approx(0.55)
    assert weight_ratio(1.0, 0.0, 0.01, 0.05) == pytest.approx(0.51)
    from surfview.control.weight_shift import WEIGHT_SHIFT_LAWS
    gains = SimpleNamespace(sigma=1.0, ki=0.0, kd=0.0, derivative_filter=0.02, theta_max=0.05)
    for law in WEIGHT_SHIFT_LAWS.values():
        assert shift_ratio_of(law(), gains, 0.0, 0.3, 5e-4) == pytest.approx(0.55)
        assert shift_ratio_of(law(), gains, 0.0, -0.3, 5e-4) == pytest.approx(0.2)


# -- the outer integral (controller.integral) ------------------------------------------------

def integral_loop(mu: float, k: float, k_i: float) -> np.ndarray:
    """d/dt (J, Z - Z~, V, theta - theta_trim) read off the controller itself (its rate's and
    its integral's derivatives, exact: both are linear away from saturation) on the plant
    dZ/dt = V, dV/dt = -k (theta - theta_trim)."""
    gains = SimpleNamespace(z_target=-0.4, theta_target=-0.07, mu=mu, integral=k_i,
                            integral_band=10.0, theta_max=1.0)
    ctrl = OdeController(gains, theta=-0.07)
    base = ctrl.rate(z=-0.4, v=0.0)
    d_z = ctrl.rate(z=-0.4 + 1.0, v=0.0) - base
    d_v = ctrl.rate(z=-0.4, v=1.0) - base
    ctrl.theta += 1.0
    d_theta = ctrl.rate(z=-0.4, v=0.0) - base
    ctrl.theta -= 1.0
    ctrl.state[1] = 1.0
    d_j = ctrl.rate(z=-0.4, v=0.0) - base
    ctrl.state[1] = 0.0
    j_rate = controller_integrate(ctrl, -0.4 + 1.0, 1.0, ratio_unclipped=0.5)  # dJ/dt per error
    assert base == 0.0
    return np.array([[0.0, j_rate, 0.0, 0.0], [0.0, 0.0, 1.0, 0.0], [0.0, 0.0, 0.0, -k],
                     [d_j, d_z, d_v, d_theta]])


@pytest.mark.parametrize("mu, k", [(5.0, 5.0), (5.0, 6.0), (5.0, 12.6), (1.0, 3.0)])
def test_the_integral_loop_is_stable_exactly_below_41_k_over_12_mu(mu, k):
    """The controller's own rates on dV/dt = -k theta: characteristic polynomial
    s^4 + 12 s^3 + 46 r s^2 + 60 r s + 60 r k_I (r = k / mu), stable for 0 < k_I < 41 r / 12
    (Routh-Hurwitz), with a pair of roots crossing the imaginary axis at the bound."""
    limit = integral_gain_limit(mu, k)
    assert limit == pytest.approx(41 / 12 * k / mu)
    r = k / mu
    for k_i in (0.05 * limit, 0.5 * limit, 0.97 * limit, 1.03 * limit, 2.0 * limit):
        A = integral_loop(mu, k, k_i)
        assert np.allclose(A, integral_loop_matrix(mu, k, k_i), rtol=1e-12)
        eig = np.linalg.eigvals(A)
        expected = np.roots([1.0, 12.0, 46.0 * r, 60.0 * r, 60.0 * r * k_i])
        assert np.allclose(np.sort_complex(eig), np.sort_complex(expected), atol=1e-8)
        assert (eig.real.max() < 0) == (k_i < limit), (k_i, limit, eig)
    at_limit = np.linalg.eigvals(integral_loop(mu, k, limit))
    assert np.abs(at_limit.real).min() < 1e-6  # the pair on the axis
    # k_I = 0 is the paper's loop with a root at the origin for the integral
    paper = np.sort_complex(np.linalg.eigvals(integral_loop(mu, mu, 0.0)))
    assert np.allclose(paper, np.sort_complex(np.array([-6, -3 - 1j, -3 + 1j, 0])), atol=1e-6)


def test_the_integral_removes_the_steady_offset_of_a_plant_trimmed_elsewhere():
    """On dV/dt = -k (theta - theta_trim) with theta_trim != theta~, Eq. 22 settles at
    Z - Z~ = 12 (theta_trim - theta~) / a = (mu / 5)(theta_trim - theta~); with k_I > 0 the
    board ends on Z~ and J at that offset (the inner loop steered to Z~ - J)."""
    mu, k, trim, theta_target, z_target = 5.0, 8.0, -0.03, -0.07, -0.4
    ends = {}
    for k_i in (0.0, 1.0):
        gains = SimpleNamespace(z_target=z_target, theta_target=theta_target, mu=mu,
                                integral=k_i, integral_band=0.05, theta_max=1.0)
        ctrl = OdeController(gains, theta=theta_target)
        z, v, dt = -0.2, 0.0, 1e-3
        for _ in range(60_000):
            theta = controller_step(ctrl, z, v, dt)
            controller_integrate(ctrl, z, dt, ratio_unclipped=0.5)
            v += dt * (-k * (theta - trim))
            z += dt * v
        ends[k_i] = (z - z_target, ctrl.integral)
    offset = (mu / 5.0) * (trim - theta_target)
    assert ends[0.0][0] == pytest.approx(offset, rel=1e-3)
    assert ends[0.0][1] == 0.0  # no integral: J stays 0, the paper's loop bit for bit
    assert abs(ends[1.0][0]) < 1e-4 * offset
    assert ends[1.0][1] == pytest.approx(offset, rel=1e-3)  # the target moved by J


def test_the_integral_holds_while_the_weight_shift_is_saturated_or_theta_capped():
    """Conditional integration: J does not grow while T >= 1 or theta >= theta_m (a larger J
    raises theta, hence T), nor shrink while T <= 0, nor move at all while the board is
    farther than the band from its target; otherwise it takes the whole step."""
    def step(error, theta=0.0, ratio=0.5, band=0.05):
        # J = 0.1, k_I = 2 1/s, dt = 0.5 s: a whole step adds error
        return integral_step(0.1, error, 2.0, band, 0.5, theta, 0.2, ratio)

    assert step(0.01) == pytest.approx(0.11)
    assert step(-0.01) == pytest.approx(0.09)
    assert step(0.01, ratio=1.2) == 0.1  # T saturated high
    assert step(-0.01, ratio=1.2) == pytest.approx(0.09)  # unwinds
    assert step(-0.01, ratio=-0.3) == 0.1  # T saturated low
    assert step(0.01, ratio=-0.3) == pytest.approx(0.11)
    assert step(0.01, theta=0.25) == 0.1  # theta past theta_m
    assert step(-0.01, theta=0.25) == pytest.approx(0.09)
    assert step(0.06) == 0.1 and step(-0.06) == 0.1  # beyond the band: the approach
    assert step(0.06, band=0.1) == pytest.approx(0.16)
    # at each rule's edge: the band's own width is outside it, T = 1 and T = 0 are saturated,
    # theta = theta_m is capped; just inside each, J takes the whole step
    assert step(0.05) == 0.1 and step(-0.05) == 0.1
    assert step(0.0499) == pytest.approx(0.1499) and step(-0.0499) == pytest.approx(0.0501)
    assert step(0.01, ratio=1.0) == 0.1 and step(0.01, ratio=0.999) == pytest.approx(0.11)
    assert step(-0.01, ratio=0.0) == 0.1 and step(-0.01, ratio=0.001) == pytest.approx(0.09)
    assert step(0.01, theta=0.2) == 0.1 and step(0.01, theta=0.199) == pytest.approx(0.11)
    assert step(0.0) == 0.1  # no error, no change


def test_the_integral_gain_is_a_live_slider_that_reaches_the_board_step_s_values():
    """Declared live in the schema like sigma, Z~ and mu: the viewer builds its slider from
    it, a change is checked, and LiveGains carries it to the array the compiled step reads."""
    from surfview.control import gains as live
    from surfview.control.gains import LiveGains
    from surfview.errors import ConfigError
    from surfview.scene.live import check_live_value, live_parameters
    from surfview.scene.loader import load_scene

    config = load_scene("surf")
    assert config.controller.integral == 0.0  # off: the paper's controller
    slider = {p.key: p for p in live_parameters(config)}["controller.integral"]
    assert slider.label == "k_I (position integral gain)" and slider.unit == "1/s"
    assert slider.minimum == 0.0 and slider.maximum > integral_gain_limit(5.0, 6.0)
    assert check_live_value(config, "controller.integral", 1.5) == 1.5
    for bad in (-0.1, 1e3):
        with pytest.raises(ConfigError, match="controller.integral"):
            check_live_value(config, "controller.integral", bad)
    gains = LiveGains(config.controller, config.surfer)
    gains.set("controller.integral", 1.5)
    assert gains.values[live.INTEGRAL] == 1.5 and gains.integral == 1.5
    assert gains.values[live.WEIGHT] == config.surfer.weight  # the others where they were


def test_a_live_value_is_set_under_its_own_section_only():
    """LiveGains takes controller.<gain> and surfer.weight; the same name under the other
    section (surfer.sigma, controller.weight) or a name it does not hold is refused, and
    nothing is written."""
    from surfview.control import gains as live
    from surfview.control.gains import LiveGains
    from surfview.scene.loader import load_scene

    config = load_scene("surf")
    gains = LiveGains(config.controller, config.surfer)
    before = gains.values.copy()
    for key in ("surfer.sigma", "controller.weight", "controller.nothing", "board.mu"):
        with pytest.raises(KeyError, match=key):
            gains.set(key, 3.0)
    assert np.array_equal(gains.values, before)
    gains.set("surfer.weight", 3.0)
    gains.set("controller.sigma", 7.0)
    assert gains.values[live.WEIGHT] == 3.0 and gains.values[live.SIGMA] == 7.0


def test_each_term_of_eq_22_alone():
    """dtheta/dt = a (Z - Z~ + J) + b V + c (theta - theta~) with a = 60/mu, b = 46/mu,
    c = -12, one term at a time (the others' inputs at their zero): each is its own
    coefficient times its own input, and together they add."""
    from surfview.control.ode_controller import theta_rate

    mu = 4.0
    z, v, theta, j, z_target, theta_target = 0.3, 0.7, 0.11, 0.05, -0.2, -0.07
    assert theta_rate(z, 0.0, theta_target, 0.0, z_target, theta_target, mu) == pytest.approx(
        60.0 / mu * (z - z_target))
    assert theta_rate(z_target, 0.0, theta_target, j, z_target, theta_target, mu) == \
        pytest.approx(60.0 / mu * j)
    assert theta_rate(z_target, v, theta_target, 0.0, z_target, theta_target, mu) == \
        pytest.approx(46.0 / mu * v)
    assert theta_rate(z_target, 0.0, theta, 0.0, z_target, theta_target, mu) == pytest.approx(
        -12.0 * (theta - theta_target))
    assert theta_rate(z, v, theta, j, z_target, theta_target, mu) == pytest.approx(
        60.0 / mu * (z - z_target + j) + 46.0 / mu * v - 12.0 * (theta - theta_target))
