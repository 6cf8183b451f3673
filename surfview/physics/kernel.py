"""The cubic spline kernel of the paper (Eq. 3), in 3-D.

    W(r, h) = 1/(pi h^3) * { 1 - 3/2 q^2 + 3/4 q^3      0 <= q < 1
                           { 1/4 (2 - q)^3              1 <= q < 2
                           { 0                          q >= 2,      q = |r|/h

which is the paper's (1/4pi)[(2-q)^3 - 4(1-q)^3] expanded; support radius 2h (Monaghan &
Lattanzio 1985). The gradient is grad W = (dW/dr) r/|r| with

    dW/dr = 1/(pi h^4) * { -3 q + 9/4 q^2     0 <= q < 1
                         { -3/4 (2 - q)^2     1 <= q < 2
"""

from __future__ import annotations

import math

import numba as nb

SUPPORT = 2.0  # kernel support radius in units of h


@nb.njit(inline="always", cache=True, fastmath=True)
def cubic_w(r: float, h: float) -> float:
    """Kernel value W(r, h) [1/m^3]."""
    q = r / h
    sigma = 1.0 / (math.pi * h * h * h)
    if q < 1.0:
        return sigma * (1.0 - 1.5 * q * q + 0.75 * q * q * q)
    if q < 2.0:
        t = 2.0 - q
        return sigma * 0.25 * t * t * t
    return 0.0


@nb.njit(inline="always", cache=True, fastmath=True)
def cubic_dwdr_over_r(r: float, h: float) -> float:
    """(dW/dr)/r [1/m^5], so that grad_i W_ij = (r_i - r_j) * cubic_dwdr_over_r(|r_ij|, h).

    Returns 0 at r = 0 (the self term has no gradient) and beyond the support.
    """
    # Branch-free (neighbour loops would mispredict the q < 1 test half the time):
    # W = sigma [t2^3/4 - t1^3] with t2 = max(2 - q, 0), t1 = max(1 - q, 0), so
    # dW/dq = sigma [3 t1^2 - 3/4 t2^2]; the guard on r keeps the self pair at zero.
    q = r / h
    t2 = max(2.0 - q, 0.0)
    t1 = max(1.0 - q, 0.0)
    dw = (3.0 * t1 * t1 - 0.75 * t2 * t2) / (math.pi * h * h * h * h)
    return dw / max(r, 1e-30 * h) if r > 0.0 else 0.0
