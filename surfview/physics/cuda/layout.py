"""The device layout of a batch's particles and work arrays, and the step's statistics as the
host reads them (see :mod:`surfview.physics.cuda`)."""

from __future__ import annotations

import numpy as np
from numba import cuda

from .. import fluid
from ..particles import ParticleState
from ..stepper import StepStats

# the host state's fields and the device arrays that hold them, as 2-D rows
FIELDS = ParticleState.FIELDS


def field_buffers(capacity: int) -> dict:
    """Device arrays for the ParticleState fields of ``capacity`` particles."""
    return {"pos": cuda.device_array((capacity, 3)), "vel": cuda.device_array((capacity, 3)),
            "rho": cuda.device_array(capacity), "mass": cuda.device_array(capacity),
            "kind": cuda.device_array(capacity, dtype=np.int8),
            "ids": cuda.device_array(capacity, dtype=np.int64),
            "local": cuda.device_array((capacity, 3))}


def work_buffers(capacity: int) -> dict:
    """The step's work arrays for ``capacity`` particle rows: rates, pressure terms, the cell
    list's bookkeeping and the slot-order copies the pair loops read."""
    return {"acc": cuda.device_array((capacity, 3)),
            "body_pressure": cuda.device_array((capacity, 3)),
            "drho": cuda.device_array(capacity), "p_over_rho2": cuda.device_array(capacity),
            "volume": cuda.device_array(capacity),
            "cell_of": cuda.device_array(capacity, dtype=np.int64),
            "rank": cuda.device_array(capacity, dtype=np.int32),
            "order": cuda.device_array(capacity, dtype=np.int64),
            "keep": cuda.device_array(capacity, dtype=np.int32),
            "index": cuda.device_array(capacity + 1, dtype=np.int64),
            "spos": cuda.device_array((capacity, 3)), "svel": cuda.device_array((capacity, 3)),
            "srho": cuda.device_array(capacity), "sp": cuda.device_array(capacity),
            "svol": cuda.device_array(capacity), "smass": cuda.device_array(capacity),
            "skind": cuda.device_array(capacity, dtype=np.int8)}


def stats_vectors(raw: np.ndarray) -> np.ndarray:
    """Rows of the device's raw statistics [..., N_STATS] as :func:`reduce_stats`' six values
    [..., 6], in the order of :class:`StepStats` (speeds and accelerations, not their
    squares)."""
    out = np.empty((*raw.shape[:-1], 6))
    out[..., 0] = np.sqrt(raw[..., fluid.STAT_MAX_SPEED2])
    out[..., 1] = np.sqrt(raw[..., fluid.STAT_MAX_ACC2])
    out[..., 2] = raw[..., fluid.STAT_MIN_RHO]
    out[..., 3] = raw[..., fluid.STAT_MAX_RHO]
    out[..., 4] = raw[..., fluid.STAT_NOT_FINITE]
    out[..., 5] = raw[..., fluid.STAT_OUTSIDE]
    return out


def stats_of(raw: np.ndarray) -> StepStats:
    """A run's :class:`StepStats` from its row of the device's raw statistics."""
    return StepStats.from_vector(stats_vectors(raw))
