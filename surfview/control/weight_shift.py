"""The surfer's weight shift between nose and tail (paper Eqs. 23-25), and a PID alternative.

    F_c1 = T W at the nose contact,  F_c2 = (1 - T) W at the tail contact, both along gravity,
    T = 0.5 - sigma (theta^ - min(theta, theta_m)),

theta^ the observed pitch (< 0 nose up; the nose is the upstream end), theta the controller's
target, theta_m the largest target allowed: the paper's clip "to prevent a surfing board
becomes too inclined that can cause a surfing board sunk", which caps the nose-down side,
where the nose would dig into the oncoming water (pearl) and sink the board.
T is clipped to [0, 1]: a surfer can put all of the weight on one foot but
cannot pull the board up with the other. When the board is more nose-up than the target
(theta^ < theta), T > 0.5 puts more weight on the nose, which turns the nose down.

The paper closes by proposing a PID weight distribution to remove the overshoot it sees from
sigma = 20 on. :class:`PidShift` is that law, with the error e = theta^ - min(theta, theta_m):

    T = 0.5 - (K_p e + K_i I + K_d D),   dI/dt = e (held while T is saturated, see below),
    tau_f dD/dt = de/dt - D               (a first-order filtered derivative)

K_p is sigma. Anti-windup by conditional integration (Astrom & Hagglund, *Advanced PID
Control*, 2006, Sec. 3.5): while the unclipped T lies outside [0, 1], the integral is not
advanced in the direction that drives T further out, so it cannot wind up while one foot
already carries the whole weight. With K_i = K_d = 0 it is the proportional law bit for bit.

Laws are chosen by name (``controller.law``) from :data:`WEIGHT_SHIFT_LAWS`.
"""

from __future__ import annotations

import math
from typing import Protocol

import numba as nb
import numpy as np

from . import gains as live


@nb.njit(cache=True, nogil=True)
def weight_ratio(sigma: float, pitch_observed: float, theta: float, theta_max: float) -> float:
    """T of Eq. 25, clipped to [0, 1]."""
    t = 0.5 - sigma * (pitch_observed - bounded_target(theta, theta_max))
    return min(max(t, 0.0), 1.0)


@nb.njit(cache=True, nogil=True)
def bounded_target(theta: float, theta_max: float) -> float:
    """The target the weight shift steers to: min(theta, theta_m) (Eq. 25)."""
    return min(theta, theta_max)


# the PID law's state, one float64 array (see PidShift)
PID_INTEGRAL, PID_DERIVATIVE, PID_LAST_ERROR, PID_HAS_LAST_ERROR, PID_SATURATED = range(5)


@nb.njit(cache=True, nogil=True)
def pid_ratio(state, sigma, ki, kd, tau_f, theta_max, pitch_observed, theta, dt) -> float:
    """T of the PID law (module docstring), advancing ``state`` (indices PID_*) by dt."""
    error = pitch_observed - bounded_target(theta, theta_max)
    if not math.isfinite(error):  # an undefined pitch: even weight, and the state starts afresh
        state[:] = 0.0
        return 0.5
    if state[PID_HAS_LAST_ERROR] != 0.0 and dt > 0:
        # backward Euler of tau_f dD/dt = de/dt - D: stable for any dt, D -> de/dt as tau_f -> 0
        slope = (error - state[PID_LAST_ERROR]) / dt
        state[PID_DERIVATIVE] += dt / (tau_f + dt) * (slope - state[PID_DERIVATIVE])
    state[PID_LAST_ERROR] = error
    state[PID_HAS_LAST_ERROR] = 1.0
    increment = ki * error * dt
    candidate = state[PID_INTEGRAL] + increment
    t = 0.5 - (sigma * error + candidate + kd * state[PID_DERIVATIVE])
    # conditional integration: keep the step only if it does not push T further out of [0, 1]
    winding = (t > 1.0 and increment < 0.0) or (t < 0.0 and increment > 0.0)
    if not winding:
        state[PID_INTEGRAL] = candidate
    t = 0.5 - (sigma * error + state[PID_INTEGRAL] + kd * state[PID_DERIVATIVE])
    state[PID_SATURATED] = 0.0 if 0.0 <= t <= 1.0 else 1.0
    return min(max(t, 0.0), 1.0)


LAW_CODES = {"proportional": 0, "pid": 1}  # shift_ratio's ``law``


@nb.njit(cache=True, nogil=True)
def shift_ratio(law, state, gains, pitch_observed, theta, dt) -> float:
    """T by the law of code ``law`` (:data:`LAW_CODES`) from the live values ``gains``
    (:mod:`surfview.control.gains`), for the compiled board step."""
    if law == 0:
        return weight_ratio(gains[live.SIGMA], pitch_observed, theta, gains[live.THETA_MAX])
    return pid_ratio(state, gains[live.SIGMA], gains[live.KI], gains[live.KD],
                     gains[live.DERIVATIVE_FILTER], gains[live.THETA_MAX], pitch_observed,
                     theta, dt)


@nb.njit(cache=True, nogil=True)
def unclipped_ratio(law, state, gains, pitch_observed, theta) -> float:
    """T of the law of code ``law`` before its clip to [0, 1], from the state its last step
    left (what the controller's integral reads to know whether the weight shift is
    saturated, :func:`surfview.control.ode_controller.integral_step`)."""
    error = pitch_observed - bounded_target(theta, gains[live.THETA_MAX])
    if law == 0:
        return 0.5 - gains[live.SIGMA] * error
    return 0.5 - (gains[live.SIGMA] * error + state[PID_INTEGRAL]
                  + gains[live.KD] * state[PID_DERIVATIVE])


class WeightShift(Protocol):
    """One weight-shift law: T from the observed pitch and the controller's target, each step,
    as :func:`shift_ratio` computes it from ``law`` and ``state`` with the live gains (read
    every step, so that a slider change applies at once)."""

    law: int
    state: np.ndarray


class ProportionalShift:
    """The paper's Eq. 25: T = 0.5 - sigma (theta^ - min(theta, theta_m)), clipped."""

    law = LAW_CODES["proportional"]

    def __init__(self) -> None:
        self.state = np.zeros(0)


class PidShift:
    """T = 0.5 - (K_p e + K_i I + K_d D), clipped to [0, 1]; see the module docstring.

    K_p = ``gains.sigma`` [1/rad], K_i = ``gains.ki`` [1/(rad s)], K_d = ``gains.kd`` [s/rad],
    tau_f = ``gains.derivative_filter`` [s]. State (``state``, :func:`pid_ratio`): the integral
    term K_i I (integrated as K_i e dt, so that a change of K_i while running changes its rate,
    not its value, and with K_i = 0 it stays 0), the filtered derivative D [rad/s] and the
    last error."""

    law = LAW_CODES["pid"]

    def __init__(self) -> None:
        self.state = np.zeros(5)

    @property
    def integral_term(self) -> float:
        """K_i I, dimensionless like T."""
        return float(self.state[PID_INTEGRAL])

    @property
    def derivative(self) -> float:
        return float(self.state[PID_DERIVATIVE])

    @property
    def last_error(self) -> float | None:
        return float(self.state[PID_LAST_ERROR]) if self.state[PID_HAS_LAST_ERROR] else None

    @property
    def saturated(self) -> bool:
        return bool(self.state[PID_SATURATED])


WEIGHT_SHIFT_LAWS: dict[str, type] = {"proportional": ProportionalShift, "pid": PidShift}


def make_weight_shift(law: str) -> WeightShift:
    """A fresh law (with zero state) by its name in :data:`WEIGHT_SHIFT_LAWS`."""
    try:
        return WEIGHT_SHIFT_LAWS[law]()
    except KeyError:
        raise ValueError(f"controller.law = {law!r}: one of "
                         f"{', '.join(WEIGHT_SHIFT_LAWS)}") from None
