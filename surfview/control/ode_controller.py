"""The paper's ODE controller (Eq. 22 with mu_v = mu_z = 0; Septiawan 2018).

The target inclination theta is a state of its own, driven by the observed position Z and
velocity V of the board along the flow:

    dtheta/dt = a (Z - Z~) + b V + c (theta - theta~),   a = 60/mu, b = 46/mu, c = -12

On the paper's linear plant dZ/dt = V, dV/dt = -mu (theta - theta~) the closed loop has the
characteristic polynomial s^3 + 12 s^2 + 46 s + 60 = (s + 6)(s^2 + 6 s + 10): eigenvalues -6 and
-3 +/- i whatever mu. A positive position error (Z > Z~) drives theta up, toward nose-down.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

C_THETA = -12.0


@dataclass
class OdeController:
    """State theta [rad] and the parameters Z~ [m], theta~ [rad], mu [1/s^2... per rad]."""

    z_target: float
    theta_target: float
    mu: float
    theta: float

    @property
    def a(self) -> float:
        return 60.0 / self.mu

    @property
    def b(self) -> float:
        return 46.0 / self.mu

    def rate(self, z: float, v: float) -> float:
        return self.a * (z - self.z_target) + self.b * v + C_THETA * (self.theta - self.theta_target)

    def step(self, z: float, v: float, dt: float) -> float:
        """Advance theta by dt from the observed Z and V; returns the new theta."""
        self.theta += dt * self.rate(z, v)
        return self.theta


def closed_loop_matrix(mu: float) -> np.ndarray:
    """d/dt (Z - Z~, V, theta - theta~) on the paper's linear plant dV/dt = -mu (theta - theta~)."""
    return np.array([[0.0, 1.0, 0.0],
                     [0.0, 0.0, -mu],
                     [60.0 / mu, 46.0 / mu, C_THETA]])
