"""K runs of one scene on the device at once (:class:`CudaBatch`): the device layout and its
growth, the lockstep meetings, the phases of a step launched once for all runs, removals,
and the host copies (see :mod:`surfview.physics.cuda`)."""

from __future__ import annotations

import logging
import math
import time

import numpy as np
from numba import cuda

from ..fluid import (
    N_STATS,
)
from ..particles import BODY, ParticleState
from ..rigid_body import POSE_CENTRE
from ..stepper import Stepper
from .binning import (
    clear_cells,
    count_cells,
    scan_chunks,
    scan_offsets,
    scan_totals,
    scatter,
    sort_cells,
    to_slots,
)
from .kernels import (
    body_resultant,
    boundary_pressure,
    compact,
    continuity,
    flag_fluid,
    free_boundary,
    kick,
    momentum,
    place_body,
    pressure_terms,
    pressure_terms_of,
    remap,
    update,
)
from .launch import FRAME, SCAN_WIDTH, Launch, simulated
from .layout import FIELDS, field_buffers, stats_of, work_buffers
from .lockstep import BatchError, Lockstep

# -- the batch -------------------------------------------------------------------------------

log = logging.getLogger(__name__)


class CudaBatch(Lockstep):
    """The device's particles of K runs of one scene, stepped by one set of launches.

    Each run is a :class:`CudaFluidStepper` (its ``Simulation`` sees only that), registered
    before :meth:`seal` allocates the device arrays: run r owns rows r cap .. r cap + n_r of
    every particle array and the cells r ncell .. (r + 1) ncell of the cell list. The runs may
    differ in anything the fluid kernels do not read (the controller, the surfer, the time
    step, the duration, the watchdog), not in the fluid's parameters or the domain.

    The runs step in lockstep, each in a thread of its own: a step's three device phases
    (``forces``: the board's placement, binning, boundary pressure, momentum and the board's
    loads; ``advance``: kick, continuity, update; ``boundary``: the free-boundary rules and the
    compaction) are each done once for all runs, by the last run to arrive at it
    (:meth:`meet`), while the others wait. What only one run does now and then (a watchdog's
    removal, a new inflow layer, a copy of its particles to the host) it does at once, under
    the device lock. A run that ends leaves the batch (:meth:`leave`) and the others go on.
    """

    def __init__(self):
        self.launch = Launch(simulated())
        self.views: list[Stepper] = []
        self.sealed = False
        self.launches = 0  # kernel launches since construction
        self.profile: dict[str, float] | None = None
        self.version = 0  # counts the device operations that change the particles
        super().__init__()  # the lockstep's meeting and the device lock
        self._last_lap = 0.0

    # -- joining -----------------------------------------------------------------------------

    def register(self, view: Stepper) -> int:
        """Add a run (before :meth:`seal`); its index in the batch."""
        if self.sealed:
            raise BatchError("this batch is sealed: its device arrays exist, no run can join")
        self.views.append(view)
        return len(self.views) - 1

    def withdraw(self, view: Stepper) -> None:
        """Remove a run registered by a Simulation that then failed to build (before seal)."""
        if not self.sealed and view in self.views:
            self.views.remove(view)
            for r, v in enumerate(self.views):
                v.run = r

    def seal(self) -> None:
        """Allocate the device arrays for the registered runs and copy their particles up."""
        if self.sealed:
            return
        if not self.views:
            raise BatchError("a batch needs at least one run")
        first = self.views[0]
        for v in self.views[1:]:
            if v.constants != first.constants:
                raise BatchError(f"runs {first.run} and {v.run} of a batch differ in the fluid's "
                                 f"parameters (physics.*); batch only runs that share them")
            if not (np.array_equal(v.lower, first.lower) and np.array_equal(v.upper, first.upper)):
                raise BatchError(f"runs {first.run} and {v.run} of a batch differ in "
                                 f"domain.min/max; batch only runs that share the domain")
        self.runs = len(self.views)
        self.constants = first.constants
        self.cell_size = 2.0 * first.constants.h
        dims = np.maximum(np.ceil((first.upper - first.lower) / self.cell_size).astype(np.int64),
                          1)
        self.dims = dims
        self.ncell = int(np.prod(dims))
        self.grid = (*(float(v) for v in first.lower), 1.0 / self.cell_size,
                     *(float(v) for v in dims))
        self.domain = (*(float(v) for v in first.lower), *(float(v) for v in first.upper), 1.0)
        k = self.runs
        cells = k * self.ncell
        self._cell_count = cuda.device_array(cells, dtype=np.int32)
        self._fluid_count = cuda.device_array(cells, dtype=np.int32)
        self._cell_start = cuda.device_array(cells + 1, dtype=np.int64)
        self._stats = cuda.device_array((k, N_STATS), dtype=np.float64)
        self._counts = cuda.device_array((k, 2), dtype=np.int32)
        self._no_counts = np.zeros((k, 2), dtype=np.int32)
        self._loads = cuda.device_array((k, 6), dtype=np.float64)
        self.frames_host = np.zeros((k, FRAME))
        self._frames = cuda.to_device(self.frames_host)
        self.dts_host = np.zeros(k)
        self._dts = cuda.to_device(self.dts_host)
        self.regions_host = np.zeros((k, 8))
        self._regions = cuda.to_device(self.regions_host)
        self._totals = cuda.device_array(SCAN_WIDTH, dtype=np.int64)
        self.counts = [v.host_state.n for v in self.views]
        largest = max(max(v.host_state.capacity, v.host_state.n) for v in self.views)
        cap = largest if k == 1 else max(largest, int(1.25 * max(self.counts)) + 64)
        self._layout(max(cap, 1), [v.host_state for v in self.views])
        self._active = set(range(k))
        self.sealed = True

    def _layout(self, cap: int, states: list[ParticleState]) -> None:
        """Device buffers with ``cap`` rows per run, filled from the host's ``states``."""
        self.cap = cap
        k = self.runs
        self._d = field_buffers(k * cap)
        self._spare = None  # second set for compaction, made when first needed
        self._w = work_buffers(k * cap)
        body_rows = []
        starts = [0]
        for r, s in enumerate(states):
            n = self.counts[r]
            for name in FIELDS:
                if n:
                    self._d[name][r * cap:r * cap + n] = np.ascontiguousarray(
                        getattr(s, name)[:n])
            rows = np.flatnonzero(s.kind[:n] == BODY)
            body_rows.append(r * cap + rows)
            starts.append(starts[-1] + len(rows))
        index = np.concatenate(body_rows).astype(np.int64)
        self.body_count = len(index)
        self._body_index = cuda.to_device(index) if len(index) else \
            cuda.device_array(1, dtype=np.int64)
        self.body_start_host = np.asarray(starts, dtype=np.int64)
        self._body_start = cuda.to_device(self.body_start_host)
        self._n_of = cuda.to_device(np.asarray(self.counts, dtype=np.int64))
        self._n_after = cuda.device_array(k, dtype=np.int64)
        self._rows(pressure_terms, max(self.counts), self.cap, self._n_of, self._d["rho"],
                   self._d["mass"], self.constants, self._w["p_over_rho2"], self._w["volume"])
        self.version += 1

    def _grow(self, cap: int) -> None:
        """Room for ``cap`` particles per run (rare: a run's inflow outgrew its share): new
        buffers, every run's rows copied into its new share on the device."""
        old, old_cap, k = self._d, self.cap, self.runs
        self.cap = cap
        self._d = field_buffers(k * cap)
        self._spare = None
        self._w = work_buffers(k * cap)
        for r, n in enumerate(self.counts):
            if n:
                for name in FIELDS:
                    self._d[name][r * cap:r * cap + n].copy_to_device(
                        old[name][r * old_cap:r * old_cap + n])
        if self.body_count:
            rows = self._body_index.copy_to_host()
            self._body_index = cuda.to_device((rows // old_cap) * cap + rows % old_cap)
        self._rows(pressure_terms, max(self.counts), self.cap, self._n_of, self._d["rho"],
                   self._d["mass"], self.constants, self._w["p_over_rho2"], self._w["volume"])
        self._changed()

    # -- launches ----------------------------------------------------------------------------

    def _launch(self, kernel, n, *args) -> None:
        """Launch over n items (the kernel strides over what the grid does not cover)."""
        self._run(kernel, self.launch.over(n), *args)

    def _rows(self, kernel, n, *args) -> None:
        """Launch over the particle rows of every run: a grid of (blocks, runs), n rows at most
        per run."""
        blocks, threads = self.launch.over(n)
        self._run(kernel, ((blocks, self.runs), (threads, 1)), *args)

    def _run(self, kernel, shape, *args) -> None:
        kernel[shape](*args)
        self.launches += 1

    def _lap(self, phase: str) -> None:
        if self.profile is not None:
            cuda.synchronize()
            now = time.perf_counter()
            self.profile[phase] = self.profile.get(phase, 0.0) + now - self._last_lap
            self._last_lap = now

    def _changed(self) -> None:
        self.version += 1

    def count_phase(self, phase: str) -> None:
        """One more ``phase`` done for all runs (:attr:`phases`), by a "steps" meeting."""
        self.phases[phase] = self.phases.get(phase, 0) + 1

    def _upload_counts(self) -> None:
        self._n_of.copy_to_device(np.asarray(self.counts, dtype=np.int64))

    # -- lockstep (surfview.physics.cuda.lockstep) -------------------------------------------

    def leave(self, run: int) -> None:
        """A run ended: the batch goes on without it (its rows are no longer stepped)."""
        with self._meeting:
            if run not in self._active:
                return
            self._active.discard(run)
            self._requests.pop(run, None)
            if self._error is not None:
                return
            try:
                with self.device_lock:
                    self.counts[run] = 0
                    self._upload_counts()
                    self._changed()
                if self._active and self._requests and self._active <= set(self._requests):
                    if self._gathering:
                        self._meeting.notify_all()  # a waiting run takes the lead
                    else:
                        self._execute()
            except BaseException as err:  # recorded: the waiting runs raise it
                self._error = self._error or err
                self._meeting.notify_all()
                log.exception("the batch failed as run %d left it", run)

    # -- the phases (every run's request at once) --------------------------------------------

    def _forces(self, frames: dict) -> dict:
        """The board's placement, binning, boundary pressure, accelerations; with boards, each
        run's fluid force and torque (unscaled) about its centre of mass."""
        for r, frame in frames.items():
            self.frames_host[r] = frame
        paper = self.paper_of(frames)
        loads = self.device_forces(paper)
        if loads is None:
            return {}
        return {r: (paper, loads[r]) for r in frames}

    def device_forces(self, paper: bool) -> np.ndarray | None:
        """The forces phase of every run from the frames in :attr:`frames_host` (each run's
        board pose and motion, ``FRAME`` numbers): the board's placement, binning, boundary
        pressure, accelerations; with boards, every run's fluid force and torque (unscaled)
        about its centre of mass [runs, 6] (None without boards)."""
        self._last_lap = time.perf_counter()
        self._frames.copy_to_device(self.frames_host)
        d, w = self._d, self._w
        if self.body_count:
            self._launch(place_body, self.body_count, self._body_index, self.body_count,
                         self.cap, d["local"], self._frames, d["pos"], d["vel"])
            self._lap("board")
        self._bin()
        self._lap("neighbours")
        n = self._slots
        self._launch(boundary_pressure, n, w["order"], n, self.cap, self.ncell,
                     self._cell_start, self._fluid_count, self.grid, w["spos"], w["srho"],
                     w["sp"], w["svol"], w["skind"], w["smass"], self.constants, self._frames,
                     d["rho"], w["p_over_rho2"], w["volume"])
        self._lap("boundary")
        self._launch(momentum, n, w["order"], n, self.cap, self.ncell, self._cell_start,
                     self.grid, w["spos"], w["svel"], w["srho"], w["sp"], w["smass"], w["skind"],
                     self.constants, paper, w["acc"], w["body_pressure"])
        self._lap("momentum")
        self._changed()
        if not self.body_count:
            return None
        values = w["body_pressure"] if paper else w["acc"]
        self._run(body_resultant, (self.runs, self.launch.reduce_threads), self._body_index,
                  self._body_start, values, d["mass"], not paper, d["pos"], self._frames,
                  self._loads)
        loads = self._loads.copy_to_host()
        self._lap("board")
        return loads

    def paper_of(self, runs) -> bool:
        """Whether the runs ``runs`` (indices) couple their boards as the paper's Eq. 20 does
        (one choice for all of them, else BatchError)."""
        choices = {self.views[r].paper_coupling for r in runs}
        if len(choices) > 1:
            raise BatchError("the runs of a batch differ in board.coupling; batch only runs "
                             "that share it")
        return bool(choices.pop()) if choices else False

    def _bin(self) -> None:
        w, d = self._w, self._d
        cells = self.runs * self.ncell
        self._launch(clear_cells, cells, cells, self._cell_count, self._fluid_count)
        self._rows(count_cells, max(self.counts), d["pos"], d["kind"], self.cap, self._n_of,
                   self.grid, self.ncell, w["cell_of"], w["rank"], self._cell_count,
                   self._fluid_count)
        self._scan(self._cell_count, cells, self._cell_start)
        self._rows(scatter, max(self.counts), w["cell_of"], w["rank"], self._cell_start,
                   self.cap, self._n_of, w["order"])
        self._launch(sort_cells, cells, self._cell_start, cells, d["kind"], w["order"])
        # the slots binned now: the advance phase walks the same ones even if a run left the
        # batch in between (its rows are then dead, and stepping them harms no other run)
        self._slots = n = sum(self.counts)
        self._launch(to_slots, n, w["order"], n, d["pos"], d["vel"], d["rho"], w["p_over_rho2"],
                     w["volume"], d["mass"], d["kind"], w["spos"], w["svel"], w["srho"], w["sp"],
                     w["svol"], w["smass"], w["skind"])

    def _scan(self, values, n: int, out) -> None:
        """out[i] = sum of values[:i] for i in 0..n: chunk totals, their scan, each chunk's."""
        width = max(1, min(self.launch.scan_width, n))
        chunk = max(1, (n + width - 1) // width)
        width = max(1, (n + chunk - 1) // chunk)
        totals = self._totals
        self._launch(scan_totals, width, values, n, chunk, width, totals)
        self._run(scan_offsets, (1, width), totals, width)
        self._launch(scan_chunks, width, values, n, chunk, width, totals, out)

    def _advance(self, dts: dict) -> dict:
        """Kick, continuity with the kicked velocities, drift, each run with its time step;
        each run's statistics."""
        for r, dt in dts.items():
            self.dts_host[r] = dt
        raw = self.device_advance()
        return {r: stats_of(raw[r]) for r in dts}

    def device_advance(self) -> np.ndarray:
        """The advance phase of every run, each with its time step in :attr:`dts_host`: kick,
        continuity with the kicked velocities, drift. Every run's raw statistics [runs,
        N_STATS] (``fluid.STAT_*``: squared speed and acceleration; :func:`stats_of`)."""
        self._last_lap = time.perf_counter()
        self._dts.copy_to_device(self.dts_host)
        d, w = self._d, self._w
        n = self._slots
        self._launch(kick, max(n, self.runs), w["order"], n, self.cap, d["vel"], w["acc"],
                     w["skind"], w["svel"], self._dts, self.runs, self._stats)
        self._launch(continuity, n, w["order"], n, self.cap, self.ncell, self._cell_start,
                     self.grid, w["spos"], w["svel"], w["srho"], w["svol"], w["skind"],
                     self.constants, w["drho"])
        self._lap("continuity")
        self._rows(update, max(self.counts), self.cap, self._n_of, d["pos"], d["vel"], w["acc"],
                   d["rho"], w["drho"], d["mass"], d["kind"], w["p_over_rho2"], w["volume"],
                   self._dts, self.constants, self.domain, self._stats)
        raw = self._stats.copy_to_host()
        self._lap("update")
        self._changed()
        return raw

    def _boundary(self, regions: dict) -> dict:
        """The free-boundary rules of every run and one compaction for all; each run's
        (converted, removed)."""
        for r, region in regions.items():
            self.regions_host[r] = region
        counts = self.device_boundary()
        return {r: (int(counts[r, 0]), int(counts[r, 1])) for r in regions}

    def device_boundary(self) -> np.ndarray:
        """The boundary phase of every run, each with its region in :attr:`regions_host`
        (lower, upper, h, the inflow buffer's upstream end): the free-boundary rules and one
        compaction for all. Every run's (converted, removed) [runs, 2]."""
        self._regions.copy_to_device(self.regions_host)
        self._counts.copy_to_device(self._no_counts)
        d, w = self._d, self._w
        self._rows(free_boundary, self.cap, self.cap, self._n_of, d["pos"], d["kind"], d["rho"],
                   d["mass"], self._regions, self.constants, w["keep"], self._counts,
                   w["p_over_rho2"], w["volume"])
        counts = self._counts.copy_to_host()
        self._changed()
        if counts[:, 1].any():
            self._compact()
        return counts

    # -- what one run does at once -----------------------------------------------------------

    def _compact(self) -> None:
        """Drop the particles whose keep flag is 0 (every row of every run flagged), each run
        keeping its share of the rows and its particles' order."""
        w = self._w
        rows = self.runs * self.cap
        self._scan(w["keep"], rows, w["index"])
        if self._spare is None:
            self._spare = field_buffers(rows)
        self._rows(compact, max(self.counts), self.cap, self._n_of, w["keep"], w["index"],
                   self._n_after, *(self._d[name] for name in FIELDS),
                   *(self._spare[name] for name in FIELDS))
        self._d, self._spare = self._spare, self._d
        if self.body_count:
            self._launch(remap, self.body_count, self._body_index, self.body_count, self.cap,
                         w["index"])
        self._n_of, self._n_after = self._n_after, self._n_of
        self.counts = [int(v) for v in self._n_of.copy_to_host()]
        self._rows(pressure_terms, max(self.counts), self.cap, self._n_of, self._d["rho"],
                   self._d["mass"], self.constants, w["p_over_rho2"], w["volume"])
        self._changed()

    def remove_fluid(self, run: int, band, domain) -> int:
        """Remove run ``run``'s fluid outside the density band = (lo, hi) or, when
        domain[6] > 0, outside domain[0:3]..domain[3:6] (:func:`flag_fluid`); how many."""
        with self.device_lock:
            self._counts.copy_to_device(self._no_counts)
            d = self._d
            self._rows(flag_fluid, self.cap, self.cap, self._n_of, d["pos"], d["rho"],
                       d["kind"], run, band, domain, self._w["keep"], self._counts)
            removed = int(self._counts.copy_to_host()[run, 1])
            if removed:
                self._compact()
            return removed

    def remove_rows(self, run: int, rows) -> int:
        """Remove run ``run``'s fluid particles at ``rows`` (host-chosen): their densities are
        set below any band, and :meth:`remove_fluid` takes them; how many."""
        with self.device_lock:
            rho = self._d["rho"]
            for row in rows:
                rho[run * self.cap + int(row)] = -math.inf
            return self.remove_fluid(run, (-1.0e300, math.inf), (*self.domain[:6], 0.0))

    def append(self, run: int, fields: dict) -> None:
        """Add particles (an inflow layer) after run ``run``'s live ones."""
        with self.device_lock:
            k = len(fields["pos"])
            n = self.counts[run]
            if n + k > self.cap:
                self._grow(max(n + k, int(ParticleState.GROWTH * self.cap) + 64))
            first = run * self.cap + n
            for name in FIELDS:
                host = np.ascontiguousarray(np.asarray(fields[name]).astype(
                    self._d[name].dtype))
                self._d[name][first:first + k] = host
            self.counts[run] = n + k
            self._upload_counts()
            self._launch(pressure_terms_of, k, first, k, self._d["rho"], self._d["mass"],
                         self.constants, self._w["p_over_rho2"], self._w["volume"])
            self._changed()

    def copy_to_host(self, run: int, state: ParticleState, seen: int) -> int:
        """Run ``run``'s particles into its host ``state`` unless ``seen`` is the present
        version; the version the copy reflects."""
        with self.device_lock:
            if seen == self.version:
                return seen
            n = self.counts[run]
            first = run * self.cap
            state.resize(n)
            for name in FIELDS:
                if n:
                    getattr(state, name)[:] = self._d[name][first:first + n].copy_to_host()
            return self.version

    def fields_of(self, run: int, names: tuple[str, ...]) -> list[np.ndarray]:
        """Particle fields of run ``run`` by name, copied to the host (a few, where the whole
        host copy is not needed)."""
        with self.device_lock:
            first = run * self.cap
            n = self.counts[run]
            return [self._d[name][first:first + n].copy_to_host() for name in names]

    def rows_of(self, run: int, name: str) -> np.ndarray:
        """A work array's rows of run ``run`` (``acc``), on the host."""
        with self.device_lock:
            first = run * self.cap
            return self._w[name][first:first + self.counts[run]].copy_to_host()

    def body_rows(self, run: int) -> np.ndarray:
        """Run ``run``'s board particles' rows in its own share (its host copy's indices)."""
        with self.device_lock:
            lo, hi = self.body_start_host[run], self.body_start_host[run + 1]
            if hi == lo:
                return np.zeros(0, dtype=np.int64)
            return self._body_index[lo:hi].copy_to_host() - run * self.cap

    def resultant_now(self, run: int, paper: bool, center) -> np.ndarray:
        """Run ``run``'s unscaled board loads about ``center`` at the present state, out of
        step."""
        with self.device_lock:
            self.frames_host[run, POSE_CENTRE:POSE_CENTRE + 3] = center
            self._frames.copy_to_device(self.frames_host)
            values = self._w["body_pressure"] if paper else self._w["acc"]
            self._run(body_resultant, (self.runs, self.launch.reduce_threads),
                      self._body_index, self._body_start, values, self._d["mass"], not paper,
                      self._d["pos"], self._frames, self._loads)
            return self._loads.copy_to_host()[run]
