"""The paper's ODE controller (Eq. 22 with mu_v = mu_z = 0; Septiawan 2018).

The target inclination theta is a state of its own, driven by the observed position Z and
velocity V of the board along the flow:

    dtheta/dt = a (Z - Z~) + b V + c (theta - theta~),   a = 60/mu, b = 46/mu, c = -12

On the paper's linear plant dZ/dt = V, dV/dt = -mu (theta - theta~) the closed loop has the
characteristic polynomial s^3 + 12 s^2 + 46 s + 60 = (s + 6)(s^2 + 6 s + 10): eigenvalues -6 and
-3 +/- i whatever mu. With mu > 0 (the paper's 5), a board downstream of its target (Z > Z~)
drives theta up, toward nose-down (theta > 0, the nose being the upstream end), which on the
paper's plant slows the board (dV/dt = -mu (theta - theta~)) and brings it back upstream.
"""

from __future__ import annotations

import numba as nb
import numpy as np

A_GAIN = 60.0  # a = A_GAIN / mu
B_GAIN = 46.0  # b = B_GAIN / mu
C_THETA = -12.0


@nb.njit(cache=True, nogil=True)
def theta_rate(z: float, v: float, theta: float, z_target: float, theta_target: float,
               mu: float) -> float:
    """dtheta/dt of Eq. 22: a (Z - Z~) + b V + c (theta - theta~), a = 60/mu, b = 46/mu."""
    return A_GAIN / mu * (z - z_target) + B_GAIN / mu * v + C_THETA * (theta - theta_target)


class OdeController:
    """The state theta [rad], advanced by Eq. 22 with the gains of ``gains``: any object with
    ``z_target`` Z~ [m], ``theta_target`` theta~ [rad] and ``mu`` [1/s^2 per rad], read at every
    step. In a run it is the scene's live controller section, which the weight shift reads too,
    so a slider's change reaches both from one place."""

    def __init__(self, gains, theta: float):
        self.gains = gains
        self.state = np.array([float(theta)])  # theta, as the compiled board step advances it

    @property
    def theta(self) -> float:
        return float(self.state[0])

    @theta.setter
    def theta(self, value: float) -> None:
        self.state[0] = value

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
        return theta_rate(z, v, self.theta, self.z_target, self.theta_target, self.mu)

    def step(self, z: float, v: float, dt: float) -> float:
        """Advance theta by dt from the observed Z and V; returns the new theta."""
        self.theta += dt * self.rate(z, v)
        return self.theta


def closed_loop_matrix(mu: float) -> np.ndarray:
    """d/dt (Z - Z~, V, theta - theta~) on the paper's linear plant dV/dt = -mu (theta - theta~)."""
    return np.array([[0.0, 1.0, 0.0],
                     [0.0, 0.0, -mu],
                     [A_GAIN / mu, B_GAIN / mu, C_THETA]])
