"""Reference computations only the tests use: O(N^2) neighbours, the kernel over arrays, the
controller's closed-loop matrices from the paper's linearised equations, the schema's
parameters as a table, and a jittered block of every particle kind for the kernels' tests."""

from __future__ import annotations

import math

import numba as nb
import numpy as np

from surfview.control.ode_controller import A_GAIN, B_GAIN, C_THETA, integral_step
from surfview.control.weight_shift import ProportionalShift, pid_ratio, weight_ratio
from surfview.physics.kernel import cubic_dwdr_over_r, cubic_w
from surfview.physics.particles import BODY, FLUID, GHOST, WALL
from surfview.scene import schema
from surfview.scene.schema import (
    SceneConfig,
    describe_range,
    field_types,
    is_section,
    list_item_type,
    section_type,
)


def mixed_block(rng: np.random.Generator, spacing: float) -> tuple[np.ndarray, np.ndarray]:
    """An 8^3 lattice of ``spacing``, jittered by 0.1 of it: two layers of bed (walls), a slab
    of board inside the water, a row of ghosts beyond an open boundary, fluid elsewhere.
    (positions, kinds)."""
    k = np.arange(8)
    x, y, z = np.meshgrid(k, k, k, indexing="ij")
    lattice = np.stack([x.ravel(), y.ravel(), z.ravel()], axis=1)
    pos = lattice * spacing + rng.normal(0, 0.1 * spacing, lattice.shape)
    kind = np.full(len(pos), FLUID, dtype=np.int8)
    kind[lattice[:, 1] < 2] = WALL
    kind[np.all((lattice >= [3, 4, 3]) & (lattice <= [4, 4, 5]), axis=1)] = BODY
    kind[(lattice[:, 1] == 7) & (lattice[:, 0] == 0)] = GHOST
    return pos, kind


def close(actual: np.ndarray, expected: np.ndarray, tol: float = 1e-9) -> bool:
    """A kernel's result against its naive transcription: equal within ``tol`` of the
    expected values' largest magnitude (which must not be zero: a test of nothing)."""
    scale = np.abs(expected).max()
    assert scale > 0
    return np.allclose(actual, expected, rtol=tol, atol=tol * scale)


def brute_force_neighbours(pos: np.ndarray, radius: float) -> list[set[int]]:
    """O(N^2) reference: for each particle the set of others closer than ``radius``."""
    d2 = ((pos[:, None, :] - pos[None, :, :]) ** 2).sum(axis=2)
    close = d2 < radius * radius
    np.fill_diagonal(close, False)
    return [set(np.flatnonzero(row).tolist()) for row in close]


@nb.njit(cache=True)
def kernel_values(r: np.ndarray, h: float) -> np.ndarray:
    """W at an array of distances."""
    out = np.empty_like(r)
    for i in range(r.size):
        out[i] = cubic_w(r[i], h)
    return out


@nb.njit(cache=True)
def kernel_gradients(rij: np.ndarray, h: float) -> np.ndarray:
    """grad W for an [n, 3] array of separation vectors r_i - r_j."""
    out = np.empty_like(rij)
    for k in range(rij.shape[0]):
        r = math.sqrt(rij[k, 0] ** 2 + rij[k, 1] ** 2 + rij[k, 2] ** 2)
        f = cubic_dwdr_over_r(r, h)
        for d in range(3):
            out[k, d] = f * rij[k, d]
    return out


def closed_loop_matrix(mu: float) -> np.ndarray:
    """d/dt (Z - Z~, V, theta - theta~) on the paper's linear plant dV/dt = -mu (theta - theta~)."""
    return np.array([[0.0, 1.0, 0.0],
                     [0.0, 0.0, -mu],
                     [A_GAIN / mu, B_GAIN / mu, C_THETA]])


def integral_loop_matrix(mu: float, plant_gain: float, integral_gain: float) -> np.ndarray:
    """d/dt (J, Z - Z~, V, theta - theta_trim) with the integral, on dV/dt = -k (theta -
    theta_trim), k = ``plant_gain``; its characteristic polynomial is the module docstring's."""
    a, b = A_GAIN / mu, B_GAIN / mu
    return np.array([[0.0, integral_gain, 0.0, 0.0],
                     [0.0, 0.0, 1.0, 0.0],
                     [0.0, 0.0, 0.0, -plant_gain],
                     [a, a, b, C_THETA]])


def parameter_table() -> list[dict]:
    """Every declared parameter with its dotted key pattern, unit, range and meaning."""
    rows: list[dict] = []

    def walk(cls: type, prefix: str) -> None:
        for name, tp in field_types(cls).items():
            meta = schema.fields_of(cls)[name].metadata
            key = prefix + name
            item = list_item_type(tp)
            if is_section(tp):
                walk(section_type(tp), key + ".")
            elif item is not None and is_section(item):
                walk(item, key + ".N.")
            else:
                rows.append(dict(key=key, unit=meta.get("unit", ""), range=describe_range(meta),
                                 doc=meta.get("doc", "")))

    walk(SceneConfig, "")
    return rows


# -- the board's controller and weight shift, one call at a time -------------------------------
# What the compiled board step (surfview.simulation.board.advance_board) does to a controller's
# and a weight shift's state, written as plain calls on the objects: the tests' reference.


def controller_step(controller, z: float, v: float, dt: float) -> float:
    """Advance the controller's theta by dt from the observed Z and V (Eq. 22, explicit Euler);
    returns the new theta."""
    controller.theta += dt * controller.rate(z, v)
    return controller.theta


def controller_integrate(controller, z: float, dt: float, ratio_unclipped: float) -> float:
    """Advance the controller's J by k_I (Z - Z~) dt, held where it would wind up
    (:func:`integral_step`; ``ratio_unclipped``: the weight shift's T of this step before its
    clip); returns J."""
    g = controller.gains
    controller.state[1] = integral_step(controller.integral, z - g.z_target, g.integral,
                                        g.integral_band, dt, controller.theta, g.theta_max,
                                        ratio_unclipped)
    return controller.integral


def shift_ratio_of(shift, gains, pitch_observed: float, theta: float, dt: float) -> float:
    """T of a weight-shift law (``surfview.control.weight_shift``) for this step, from gains
    read by name: Eq. 25 for the proportional law, the PID law's (advancing its state)."""
    if isinstance(shift, ProportionalShift):
        return weight_ratio(gains.sigma, pitch_observed, theta, gains.theta_max)
    return pid_ratio(shift.state, gains.sigma, gains.ki, gains.kd, gains.derivative_filter,
                     gains.theta_max, float(pitch_observed), float(theta), float(dt))
