"""The surfer's weight shift between nose and tail (paper Eqs. 23-25).

    F_c1 = T W at the nose contact,  F_c2 = (1 - T) W at the tail contact, both along gravity,
    T = 0.5 - sigma (theta^ - min(theta, theta_m)),

theta^ the observed pitch (< 0 nose up), theta the controller's target, theta_m the largest
target allowed. T is clipped to [0, 1]: a surfer can put all of the weight on one foot but
cannot pull the board up with the other. When the board is more nose-up than the target
(theta^ < theta), T > 0.5 puts more weight on the nose, which turns the nose down.
"""

from __future__ import annotations


def weight_ratio(sigma: float, pitch_observed: float, theta: float, theta_max: float) -> float:
    """T of Eq. 25, clipped to [0, 1]."""
    t = 0.5 - sigma * (pitch_observed - min(theta, theta_max))
    return min(max(t, 0.0), 1.0)
