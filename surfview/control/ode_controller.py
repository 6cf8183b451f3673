"""The paper's ODE controller (Eq. 22 with mu_v = mu_z = 0; Septiawan 2018), and an outer
integral that removes its steady offset.

The target inclination theta is a state of its own, driven by the observed position Z and
velocity V of the board along the flow:

    dtheta/dt = a (Z - Z~) + b V + c (theta - theta~),   a = 60/mu, b = 46/mu, c = -12

On the paper's linear plant dZ/dt = V, dV/dt = -mu (theta - theta~) the closed loop has the
characteristic polynomial s^3 + 12 s^2 + 46 s + 60 = (s + 6)(s^2 + 6 s + 10): eigenvalues -6 and
-3 +/- i whatever mu. With mu > 0 (the paper's 5), a board downstream of its target (Z > Z~)
drives theta up, toward nose-down (theta > 0, the nose being the upstream end), which on the
paper's plant slows the board (dV/dt = -mu (theta - theta~)) and brings it back upstream.

**The steady offset.** A real board is at rest at its own trim theta_trim, not at theta~:
dV/dt = -k (theta - theta_trim). Eq. 22 then settles where dtheta/dt = 0 with V = 0 and
theta = theta_trim, that is a (Z - Z~) = 12 (theta_trim - theta~): Z - Z~ = (mu / 5)
(theta_trim - theta~), one or two centimetres on ``surf``. No weight-shift law removes it (it is
the controller's own equilibrium); an integral of the position error does:

    dtheta/dt = a (Z - Z~ + J) + b V + c (theta - theta~),   dJ/dt = k_I (Z - Z~)

(``controller.integral`` = k_I [1/s]; 0, the default, is the paper's Eq. 22 bit for bit).
J is the integral entering the position error beside Z - Z~, that is an effective target
Z~ - J: the outer loop moves the target the inner loop steers to until the board sits on the
real one. That form is chosen over a term of its own in the theta equation because its gain
is then independent of mu (a = 60/mu multiplies both), and J, in metres, reads as the target's
shift. J is integrated as k_I (Z - Z~) dt, so that a live change of k_I changes its rate, not
its value. Anti-windup by conditional integration (as :mod:`surfview.control.weight_shift`'s
PID): J is held while the weight shift is saturated (T outside [0, 1]) or theta is capped by
theta_m and the step would push it further that way, and while the board is farther than
``controller.integral_band`` (0.05 m) from its target: the approach from a release 0.2 m away
is the proportional loop's, and an integral wound up over it overshoots the target
(:func:`integral_step`).

**Stability.** States (J, e = Z - Z~, V, phi = theta - theta_trim) on the plant dZ/dt = V,
dV/dt = -k phi, with r = k / mu (1 on the paper's plant):

    s^4 + 12 s^3 + 46 r s^2 + 60 r s + 60 r k_I = 0

All coefficients are positive for k_I > 0, and the Routh-Hurwitz condition of a quartic
s^4 + a3 s^3 + a2 s^2 + a1 s + a0, a3 a2 a1 > a1^2 + a3^2 a0, reads 33120 r^2 > 3600 r^2 +
8640 r k_I: the loop is stable for

    0 < k_I < 41 r / 12 = 3.42 k / mu

(:func:`integral_gain_limit`). The weight shift's own lag (theta^ following theta) is not in
this plant, so the real loop's margin is smaller; ``surfview check`` warns past the limit for
the smallest k the scene shows (:data:`surfview.simulation.stability.PLANT_GAIN_RANGE`).
"""

from __future__ import annotations

import numba as nb
import numpy as np

A_GAIN = 60.0  # a = A_GAIN / mu
B_GAIN = 46.0  # b = B_GAIN / mu
C_THETA = -12.0
# k_I < INTEGRAL_LIMIT k / mu: the Routh-Hurwitz bound of the loop with the integral (above)
INTEGRAL_LIMIT = 41.0 / 12.0


@nb.njit(cache=True, nogil=True)
def theta_rate(z: float, v: float, theta: float, integral: float, z_target: float,
               theta_target: float, mu: float) -> float:
    """dtheta/dt of Eq. 22 with the outer integral J (``integral`` [m]):
    a (Z - Z~ + J) + b V + c (theta - theta~), a = 60/mu, b = 46/mu."""
    return (A_GAIN / mu * (z - z_target + integral) + B_GAIN / mu * v
            + C_THETA * (theta - theta_target))


@nb.njit(cache=True, nogil=True)
def integral_step(integral: float, error: float, gain: float, band: float, dt: float,
                  theta: float, theta_max: float, ratio_unclipped: float) -> float:
    """J after one step, J + k_I (Z - Z~) dt (``gain`` k_I, ``error`` Z - Z~), or J where that
    would wind up: J integrates only while abs(Z - Z~) < ``band`` (the approach from afar is
    the proportional loop's); a larger J raises theta and so T (Eq. 25), so J does not grow
    while T >= 1 or theta is capped (theta >= theta_m, which the weight shift does not
    follow), nor shrink while T <= 0 (``ratio_unclipped``: T before its clip to [0, 1])."""
    if not abs(error) < band:
        return integral
    increment = gain * error * dt
    if increment > 0.0 and (ratio_unclipped >= 1.0 or theta >= theta_max):
        return integral
    if increment < 0.0 and ratio_unclipped <= 0.0:
        return integral
    return integral + increment


def integral_gain_limit(mu: float, plant_gain: float) -> float:
    """The largest stable k_I [1/s] on the plant dV/dt = -k theta (k = ``plant_gain``): the
    Routh-Hurwitz bound 41 k / (12 mu) of the module docstring (0 when k / mu <= 0: no k_I)."""
    return max(INTEGRAL_LIMIT * plant_gain / mu, 0.0)


class OdeController:
    """The states theta [rad] and J [m], advanced by Eq. 22 and its integral with the gains of
    ``gains``: any object with ``z_target`` Z~ [m], ``theta_target`` theta~ [rad] and ``mu``
    [1/s^2 per rad], read at every step. In a run the compiled board step
    (:func:`surfview.simulation.board.advance_board`) advances :attr:`state` with
    :func:`theta_rate` and :func:`integral_step`, reading the live gains."""

    def __init__(self, gains, theta: float):
        self.gains = gains
        # theta and J, as the compiled board step advances them
        self.state = np.array([float(theta), 0.0])

    @property
    def theta(self) -> float:
        return float(self.state[0])

    @theta.setter
    def theta(self, value: float) -> None:
        self.state[0] = value

    @property
    def integral(self) -> float:
        """J [m], the outer loop's shift of the position error (0 without the integral)."""
        return float(self.state[1])

    @property
    def z_target(self) -> float:
        return self.gains.z_target

    @property
    def theta_target(self) -> float:
        return self.gains.theta_target

    @property
    def mu(self) -> float:
        return self.gains.mu

    @property
    def a(self) -> float:
        return A_GAIN / self.mu

    @property
    def b(self) -> float:
        return B_GAIN / self.mu

    def rate(self, z: float, v: float) -> float:
        return theta_rate(z, v, self.theta, self.integral, self.z_target, self.theta_target,
                          self.mu)

