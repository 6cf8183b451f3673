"""physics.backend: cuda against the cpu backend.

Without a GPU the kernels run in numba-cuda's simulator (NUMBA_ENABLE_CUDASIM=1, in processes of
their own: it must be chosen before numba.cuda is first imported), on scenes small enough for
its speed: a 485-particle dam break with density-band removals (20 steps), the still tank at
h = 0.06 (641 particles, 10 steps) and surf cut down to 260 particles with its inflow, free
boundary, board, surfer and controller (20 steps). The
simulator runs the very kernels a GPU would, so the agreement to round-off checks the gather
sums, the cell list, the device's open boundary and compaction, and the board's placement and
reduction. What it cannot check, that each kernel types and compiles on the CUDA target, is
checked by compiling every kernel with the argument types the simulator saw to PTX for an H100
(sm_90) through NVVM, which needs no GPU. A test that needs a real GPU skips without one.
"""

from __future__ import annotations

import csv
import importlib.util
import json
import os
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
from helpers import REPO, run_cli

AGREEMENT_SCRIPT = REPO / "tests" / "helpers" / "cuda_agreement.py"  # run as a script
IN_CI = os.environ.get("CI") == "true"
SIMULATOR = {"NUMBA_ENABLE_CUDASIM": "1"}
ROUND_OFF = 1e-12  # relative to the largest value of the field


def _need_numba_cuda() -> None:
    if importlib.util.find_spec("numba_cuda") is None:
        reason = "numba-cuda is not installed (pip install -e '.[cuda]')"
        if IN_CI:
            pytest.fail(f"{reason}: CI installs the cuda extra")
        pytest.skip(reason)


def _gpu_present() -> bool:
    check = subprocess.run([sys.executable, "-c",
                            "from numba import cuda; print(cuda.is_available())"],
                           capture_output=True, text=True, timeout=120,
                           env={k: v for k, v in os.environ.items()
                                if k != "NUMBA_ENABLE_CUDASIM"})
    return check.stdout.strip() == "True"


def _agreement(out: Path, simulator: bool, signatures: Path | None = None) -> dict:
    env = {k: v for k, v in os.environ.items() if k != "NUMBA_ENABLE_CUDASIM"}
    if simulator:
        env.update(SIMULATOR)
    command = [sys.executable, str(AGREEMENT_SCRIPT), str(out)]
    if signatures is not None:
        command += ["--signatures", str(signatures)]
    done = subprocess.run(command, capture_output=True, text=True, timeout=900, env=env,
                          cwd=REPO)
    assert done.returncode == 0, done.stderr[-3000:]
    return json.loads(out.read_text())


# Every agreement case on both backends, the cuda one in the simulator (single-threaded Python:
# a minute of one core), split in two processes that start in the background when the tests are
# collected (conftest.py); with the kernels' argument types.
AGREEMENT = {"cuda-agreement-1": "dambreak,still_tank,surf_paper",
             "cuda-agreement-2": "surf,batch,batch_steps"}


def agreement(test):
    """The test reads the simulator's agreement cases (the ``simulated`` fixture)."""
    for name, cases in AGREEMENT.items():
        test = pytest.mark.background(
            name, "python", str(AGREEMENT_SCRIPT), "{out}/agreement.json",
            "--signatures", "{out}/signatures.pkl", "--cases", cases,
            env={**SIMULATOR, "NUMBA_NUM_THREADS": "1"}, cost=40)(test)
    return test


@pytest.fixture
def simulated(background):
    """Every case's differences between the backends, and the kernels' argument types (a
    pickle of both processes' types)."""
    import pickle

    _need_numba_cuda()
    results, signatures = {}, {}
    for name in AGREEMENT:
        done = background(name)
        assert done.returncode == 0, done.stderr[-3000:]
        results.update(json.loads((done.out / "agreement.json").read_text()))
        with open(done.out / "signatures.pkl", "rb") as f:
            for kernel, types in pickle.load(f).items():
                signatures.setdefault(kernel, set()).update(types)
    merged = done.out.parent / "signatures.pkl"
    with open(merged, "wb") as f:
        pickle.dump(signatures, f)
    return results, merged


def _assert_round_off(result: dict) -> None:
    assert result["ids_match"] and result["kinds_match"], result
    assert result["particles"][0] == result["particles"][1]
    for field in ("pos", "vel", "rho"):
        difference, scale = result[field]
        assert difference <= ROUND_OFF * scale, (field, difference, scale)
    for name in result:
        if name.startswith("stats."):
            cpu, gpu = result[name]
            assert gpu == pytest.approx(cpu, rel=ROUND_OFF), name


@agreement
@pytest.mark.parametrize("case", ["dambreak", "still_tank", "surf", "surf_paper"])
def test_the_cuda_backend_steps_as_the_cpu_backend_to_round_off(simulated, case):
    result = simulated[0][case]
    _assert_round_off(result)
    assert result["steps"] >= 10


@agreement
def test_removals_on_the_device_remove_the_same_particles(simulated):
    """The density band removes the dam break's bottom layer; the free boundary turns surf's
    outflow to ghosts and removes them; the inflow lays a new layer: the same particles, by
    id, on both backends."""
    dambreak, surf = simulated[0]["dambreak"], simulated[0]["surf"]
    assert dambreak["removed_out_of_band"][0] > 0
    assert dambreak["removed_out_of_band"][1] == dambreak["removed_out_of_band"][0]
    assert surf["removed"][0] > 0 and surf["removed"][1] == surf["removed"][0]
    assert surf["added"][0] > 0 and surf["added"][1] == surf["added"][0]


@agreement
@pytest.mark.parametrize("case", ["surf", "surf_paper"])  # either coupling
def test_the_board_moves_as_on_the_cpu(simulated, case):
    surf = simulated[0][case]
    difference, scale = surf["board.position"]
    assert difference <= ROUND_OFF * scale
    difference, scale = surf["board.force"]
    assert difference <= 1e-10 * scale
    cpu_theta, gpu_theta = surf["board.theta"]
    assert gpu_theta == pytest.approx(cpu_theta, rel=ROUND_OFF)
    difference, scale = surf["loads_about_a_point"]  # (out of step, about another point)
    assert scale > 0 and difference <= 1e-10 * scale


@agreement
def test_few_launches_per_step(simulated):
    """The fluid step is 13 launches (binning 8, boundary, momentum, kick, continuity, update);
    the board adds 2 and the open boundary 1; a removal 5 (6 with a board), and the density
    band's flags 1 (surfview.physics.cuda's docstring)."""
    assert set(simulated[0]["still_tank"]["launches"]) == {13}
    assert min(simulated[0]["dambreak"]["launches"]) == 13
    assert max(simulated[0]["dambreak"]["launches"]) == 13 + 1 + 5
    surf = simulated[0]["surf"]["launches"]
    assert min(surf) == 16 and max(surf) == 16 + 6


@agreement
def test_a_batch_steps_each_run_as_the_cpu_steps_it_alone(simulated):
    """Two runs of the small surf in one batch (cuda_agreement.BATCH): a different controller
    setting and time step, a run that fails in its 12th step after the forces and leaves in
    mid-step while the other goes on to 20, density-band removals in one run only, and every
    run's share of the rows grown (moved) after 6 steps. Each agrees to round-off with the
    same run alone on the cpu, over the steps it finished."""
    batch = simulated[0]["batch"]
    assert batch["failures"] == []
    assert batch["cap"][1] > batch["cap"][0]
    first, second = batch["runs"]
    for run in (first, second):
        _assert_round_off(run)
        difference, scale = run["board.position"]
        assert difference <= ROUND_OFF * scale
        cpu_theta, gpu_theta = run["board.theta"]
        assert gpu_theta == pytest.approx(cpu_theta, rel=ROUND_OFF)
    assert first["steps"] == [11, 11] and second["steps"] == [20, 20]
    assert first["board.theta"][0] != second["board.theta"][0]  # the settings differ
    assert first["removed_out_of_band"][0] == 0 and second["removed_out_of_band"][0] > 0
    assert second["removed_out_of_band"][1] == second["removed_out_of_band"][0]
    assert first["removed"][0] > 0 and first["removed"][1] == first["removed"][0]


@agreement
def test_a_batch_steps_all_its_runs_with_one_set_of_launches(simulated):
    """20 steps of the longer run, 12 of them with the shorter one beside it: each phase was
    done 20 times for both runs, not 31 or 32 times, one run after the other."""
    phases = simulated[0]["batch"]["phases"]
    assert phases == {"forces": 20, "advance": 20, "boundary": 20}


@agreement
def test_a_batch_stepped_as_a_sweep_steps_it_takes_the_steps_of_one_at_a_time(simulated):
    """The two runs of cuda_agreement.BATCH_STEPS through the run loop (several steps to a
    meeting of the runs, their boards stepped by one compiled function for both) against the
    same batch one step at a time: the same particles, fields, boards, controllers, weight
    shifts and counts, bit for bit, over 26 and 34 steps with the release, inflow layers,
    outflow removals and density-band removals (calls cut short) among them."""
    result = simulated[0]["batch_steps"]
    first, second = result["runs"]
    for run, steps in ((first, 26), (second, 34)):
        assert run["steps"] == [steps, steps] and run["times"][0] == run["times"][1]
        assert run["ids_equal"] and run["kinds_equal"], run
        assert run["pos"] == run["vel"] == run["rho"] == run["board"] == 0.0, run
        for name in ("particles", "removed", "added", "removed_out_of_band", "particle_steps"):
            assert run[name][0] == run[name][1], (name, run)
        assert run["calls"] < steps / 3  # the batched path took them, not one step per call
    assert first["removed"][0] > 0 and first["added"][0] > 0
    assert second["removed_out_of_band"][0] > 0
    # every device phase once per step of the longer run, both runs in each
    assert {k: result["phases"][k] for k in ("forces", "advance", "boundary")} == {
        "forces": 34, "advance": 34, "boundary": 34}


@agreement
def test_every_kernel_compiles_for_a_gpu(simulated, tmp_path):
    """Each kernel, with the argument types the simulator saw, compiles to PTX for sm_90."""
    _, signatures = simulated
    out = tmp_path / "compiled.json"
    env = {k: v for k, v in os.environ.items() if k != "NUMBA_ENABLE_CUDASIM"}
    done = subprocess.run([sys.executable, str(AGREEMENT_SCRIPT), str(out),
                           "--compile", str(signatures)], capture_output=True, text=True,
                          timeout=600, env=env, cwd=REPO)
    if done.returncode != 0 and "nvvm" in done.stderr.lower() and not IN_CI:
        pytest.skip("NVVM (libnvvm) is not installed: pip install -e '.[cuda]' brings it")
    assert done.returncode == 0, done.stderr[-3000:]
    compiled = json.loads(out.read_text())
    for name in ("count_cells", "boundary_pressure", "momentum", "continuity", "update",
                 "place_body", "body_resultant", "free_boundary", "compact"):
        assert compiled.get(name, 0) >= 1, name


# A batch's kick and update kernels on two runs of three rows each (the simulator, 4 threads a
# block), every fluid row with u = (1, 2, 3) m/s, a = (1, 1, 1) m/s^2 and drho = 100 kg/m^3/s:
# each run's rows must move by their own run's dt (0.001 and 0.0025 s), as the CPU's step
# x <- x + dt (u + dt a), rho <- rho + dt drho gives them.
OWN_STEP_PROBE = """
import json
import numpy as np
from surfview.physics.cuda import kernels
from surfview.physics.particles import FLUID
from surfview.scene.build import fluid_constants
from surfview.scene.loader import load_scene

cap, runs = 3, 2
n = cap * runs
k = fluid_constants(load_scene("dambreak"))
order = np.arange(n)
kind = np.full(n, FLUID, dtype=np.int8)
pos, vel = np.zeros((n, 3)), np.tile([1.0, 2.0, 3.0], (n, 1))
acc, svel = np.ones((n, 3)), np.zeros((n, 3))
rho, drho = np.full(n, 1000.0), np.full(n, 100.0)
mass, p_over_rho2, volume = np.full(n, 0.008), np.zeros(n), np.zeros(n)
dts = np.array([0.001, 0.0025])
stats = np.zeros((runs, 6))
domain = np.array([-1.0, -1.0, -1.0, 1.0, 1.0, 1.0])
kernels.kick[2, 4](order, n, cap, vel, acc, kind, svel, dts, runs, stats)
kernels.update[(1, runs), (4, 1)](cap, np.full(runs, cap), pos, vel, acc, rho, drho, mass, kind,
                                  p_over_rho2, volume, dts, k, domain, stats)
print(json.dumps({"pos": pos.tolist(), "vel": vel.tolist(), "rho": rho.tolist()}))
"""


def test_each_run_of_a_batch_is_kicked_and_moved_with_its_own_time_step():
    """The sweep's GPU batch steps runs of different dt (time.dt is not among what a batch
    shares): the kick u <- u + dt_r a and the update x <- x + dt_r u, rho <- rho + dt_r drho
    take each row's own run's dt_r, on the kernels the GPU runs (under the simulator)."""
    _need_numba_cuda()
    env = {**{k: v for k, v in os.environ.items() if k != "NUMBA_ENABLE_CUDASIM"}, **SIMULATOR}
    done = subprocess.run([sys.executable, "-c", OWN_STEP_PROBE], capture_output=True,
                          text=True, timeout=300, env=env, cwd=REPO)
    assert done.returncode == 0, done.stderr[-3000:]
    got = {name: np.array(value) for name, value in json.loads(done.stdout).items()}
    for run, dt in enumerate((0.001, 0.0025)):
        rows = slice(3 * run, 3 * run + 3)
        kicked = np.array([1.0, 2.0, 3.0]) + dt
        assert np.allclose(got["vel"][rows], kicked, rtol=0, atol=1e-15)
        assert np.allclose(got["pos"][rows], dt * kicked, rtol=0, atol=1e-15)
        assert np.allclose(got["rho"][rows], 1000.0 + dt * 100.0, rtol=0, atol=1e-12)


# Two still tanks at h = 0.06 m in one batch (the simulator); run 0 gets a layer of 5 rows more
# than the room left in its share: every share must grow, run 1's rows stay its own, and run
# 0's old rows and new layer are where they belong.
OVERFLOW_PROBE = """
import json
import numpy as np
from surfview.physics.cuda import CudaBatch
from surfview.scene.loader import load_scene
from surfview.simulation.simulation import Simulation

batch = CudaBatch()
sims = [Simulation(load_scene("still-tank", ["physics.h=0.06", "physics.backend=cuda"]),
                   batch=batch) for _ in range(2)]
batch.seal()
cap, n0, n1 = batch.cap, batch.counts[0], batch.counts[1]
before = [batch.fields_of(r, ("pos",))[0] for r in range(2)]
k = cap - n0 + 5
layer = {"pos": np.full((k, 3), 0.1), "vel": np.zeros((k, 3)), "rho": np.full(k, 1000.0),
         "mass": np.full(k, 0.2), "kind": np.zeros(k, dtype=np.int8),
         "ids": np.arange(10**6, 10**6 + k), "local": np.zeros((k, 3))}
batch.append(0, layer)
after = [batch.fields_of(r, ("pos",))[0] for r in range(2)]
print(json.dumps({"cap": [cap, batch.cap], "counts": [n0, n1, *batch.counts], "k": k,
                  "run0_old": bool(np.array_equal(after[0][:n0], before[0])),
                  "run0_layer": bool(np.all(after[0][n0:] == 0.1)),
                  "run1": bool(np.array_equal(after[1], before[1]))}))
"""


def test_an_inflow_layer_larger_than_a_run_s_room_grows_every_share():
    """CudaBatch.append: a layer that does not fit in its run's share makes room for it in
    every run's share first, so that it is not written into the next run's rows."""
    _need_numba_cuda()
    env = {**{k: v for k, v in os.environ.items() if k != "NUMBA_ENABLE_CUDASIM"}, **SIMULATOR}
    done = subprocess.run([sys.executable, "-c", OVERFLOW_PROBE], capture_output=True,
                          text=True, timeout=300, env=env, cwd=REPO)
    assert done.returncode == 0, done.stderr[-3000:]
    got = json.loads(done.stdout.strip().splitlines()[-1])
    (cap, grown), (n0, n1, now0, now1), k = got["cap"], got["counts"], got["k"]
    assert grown >= n0 + k > cap
    assert (now0, now1) == (n0 + k, n1)
    assert got["run0_old"] and got["run0_layer"] and got["run1"]


# Two still tanks at h = 0.06 m in one batch (the simulator), watchdog.too_fast = remove; in
# run 1 one particle is lifted 0.3 m above the water and thrown up at 15 m/s (over 0.5 c):
# removing it must take that particle alone, from run 1's share, and leave run 0 whole.
LONE_SPLASH_PROBE = """
import json
import numpy as np
from surfview.physics.cuda import CudaBatch
from surfview.scene.loader import load_scene
from surfview.simulation.simulation import Simulation

batch = CudaBatch()
config = load_scene("still-tank", ["physics.h=0.06", "physics.backend=cuda",
                                   "watchdog.too_fast=remove"])
sims = [Simulation(config, batch=batch) for _ in range(2)]
batch.seal()
before = [batch.fields_of(r, ("ids",))[0].copy() for r in range(2)]
row = int(np.nonzero(sims[1].state.kind == 0)[0][7])
thrown = int(before[1][row])
pos, vel = batch.fields_of(1, ("pos", "vel"))
pos[row] = [0.2, 0.55, 0.1]
vel[row] = [0.0, 15.0, 0.0]
batch._d["pos"][batch.cap + row] = pos[row]
batch._d["vel"][batch.cap + row] = vel[row]
batch._changed()
removed, fastest = sims[1].stepper.remove_lone_fast_fluid(10.0, 0.12, 8.4)
after = [batch.fields_of(r, ("ids",))[0] for r in range(2)]
print(json.dumps({"removed": removed, "fastest": fastest,
                  "run0": bool(np.array_equal(after[0], before[0])),
                  "run1": sorted(set(before[1].tolist()) - set(after[1].tolist())),
                  "thrown": thrown}))
"""


def test_a_lone_splash_particle_is_removed_on_the_device_from_its_own_run():
    """CudaStepper.remove_lone_fast_fluid: the host picks the lone fast particle from its copy,
    the device removes it, and only it: run 0 keeps every particle, run 1 loses the one."""
    _need_numba_cuda()
    env = {**{k: v for k, v in os.environ.items() if k != "NUMBA_ENABLE_CUDASIM"}, **SIMULATOR}
    done = subprocess.run([sys.executable, "-c", LONE_SPLASH_PROBE], capture_output=True,
                          text=True, timeout=300, env=env, cwd=REPO)
    assert done.returncode == 0, done.stderr[-3000:]
    got = json.loads(done.stdout.strip().splitlines()[-1])
    assert got["removed"] == 1 and got["fastest"] < 1.0
    assert got["run0"] and got["run1"] == [got["thrown"]]


def test_the_cli_runs_the_still_tank_on_the_cuda_backend(tmp_path):
    """``surfview run --backend cuda`` as a user runs it (here in the simulator): the same
    samples as the cpu backend's, probes included, and the backend in summary.json."""
    _need_numba_cuda()
    rows = {}
    for backend in ("cpu", "cuda"):
        out = tmp_path / backend
        done = run_cli("run", "still-tank", "--backend", backend, "--set", "physics.h=0.06",
                       "--duration", "0.005", "--no-record", "--quiet", "--out", str(out),
                       env=SIMULATOR if backend == "cuda" else None)
        assert done.returncode == 0, done.stderr
        summary = json.loads((out / "summary.json").read_text())
        assert summary["status"] == "completed"
        assert summary["parameters"]["physics"]["backend"] == backend
        with open(out / "timeseries.csv") as f:
            rows[backend] = list(csv.DictReader(f))
    assert len(rows["cpu"]) == len(rows["cuda"]) >= 2
    for cpu, gpu in zip(rows["cpu"], rows["cuda"], strict=True):
        assert cpu.keys() == gpu.keys()
        for key in cpu:
            a, b = float(cpu[key]), float(gpu[key])
            assert b == pytest.approx(a, rel=1e-9, abs=1e-9) or (np.isnan(a) and np.isnan(b)), \
                key


def _tiny_surf_sweep(tmp_path: Path, duration: float = 0.01, diverging: bool = True) -> Path:
    """Two runs of the small surf (cuda_agreement.TINY_SURF), 15 steps by default: a different
    target and (``diverging``) a density band so narrow that the second run stops as diverged
    at its second step."""
    import yaml
    from helpers.cuda_agreement import TINY_SURF

    fixed = dict(item.split("=", 1) for item in TINY_SURF[1])
    fixed = {key: yaml.safe_load(value) for key, value in fixed.items()
             if key != "controller.z_target"}
    fixed.update({"run.duration": duration, "observe.sample_interval": 0.002})
    second = {"controller.z_target": -0.1}
    if diverging:
        second["watchdog.density_band"] = 0.01
    sweep = {"scene": "surf", "name": "tiny-batch", "set": fixed,
             "runs": [{"controller.z_target": -0.2}, second]}
    path = tmp_path / "tiny.yaml"
    path.write_text(yaml.safe_dump(sweep))
    return path


def test_a_sweep_on_the_cuda_backend_runs_as_one_batch_with_the_cpu_results(tmp_path):
    """``surfview sweep --backend cuda`` steps its two runs as one batch (the default), and
    every run ends as on the cpu backend, with the same samples: the one that diverges leaves
    the batch and the other goes on to its end."""
    _need_numba_cuda()
    path = _tiny_surf_sweep(tmp_path)
    found = {}
    for backend in ("cpu", "cuda"):
        out = tmp_path / backend
        done = run_cli("sweep", str(path), "--backend", backend, "--out", str(out),
                       "--no-record", env=SIMULATOR if backend == "cuda" else None)
        assert done.returncode == 0, done.stderr
        for run in sorted((out / "runs").iterdir()):
            summary = json.loads((run / "summary.json").read_text())
            with open(run / "timeseries.csv") as f:
                found[backend, run.name] = (summary, list(csv.DictReader(f)))
    names = sorted({name for _, name in found})
    assert len(names) == 2
    statuses = set()
    for name in names:
        (cpu, cpu_rows), (gpu, gpu_rows) = found["cpu", name], found["cuda", name]
        assert gpu["status"] == cpu["status"] and gpu["failed_at"] == cpu["failed_at"], name
        assert gpu["batch_runs"] == 2 and "batch_runs" not in cpu
        statuses.add(cpu["status"])
        assert len(cpu_rows) == len(gpu_rows)
        if cpu["status"] == "completed":
            assert len(cpu_rows) >= 5 and gpu["steps"] == cpu["steps"] == 15
        for a_row, b_row in zip(cpu_rows, gpu_rows, strict=True):
            for key in a_row:
                a, b = float(a_row[key]), float(b_row[key])
                assert b == pytest.approx(a, rel=1e-9, abs=1e-9) or (np.isnan(a) and np.isnan(b))
    assert statuses == {"completed", "diverged"}


def test_ctrl_c_ends_a_batched_sweep_with_every_run_interrupted(tmp_path):
    """Ctrl-C (SIGINT to the sweep's process group) while a batch steps: every run of it ends
    as interrupted, which a resumed sweep runs again, and the sweep exits 130."""
    import signal

    from helpers import restore_sigint

    _need_numba_cuda()
    path = _tiny_surf_sweep(tmp_path, duration=1.0, diverging=False)
    out = tmp_path / "out"
    proc = subprocess.Popen([sys.executable, "-m", "surfview", "sweep", str(path), "--backend",
                             "cuda", "--out", str(out), "--no-record"], cwd=REPO,
                            env={**os.environ, **SIMULATOR}, stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True, preexec_fn=restore_sigint,
                            start_new_session=True)
    try:
        deadline = time.monotonic() + 300
        while time.monotonic() < deadline:
            series = list((out / "runs").glob("*/timeseries.csv")) if out.exists() else []
            if len(series) == 2 and all(f.read_text().count("\n") >= 3 for f in series):
                break  # both runs released and sampled
            time.sleep(0.2)
        os.killpg(proc.pid, signal.SIGINT)
        _, stderr = proc.communicate(timeout=120)
    finally:
        if proc.poll() is None:  # never leave a sweep behind, whatever failed
            os.killpg(proc.pid, signal.SIGKILL)
            proc.wait()
    assert proc.returncode == 130, stderr
    summaries = [json.loads(f.read_text()) for f in (out / "runs").glob("*/summary.json")]
    assert len(summaries) == 2
    from surfview.sweeps.sweep import finished

    for summary in summaries:
        assert summary["status"] == "interrupted" and summary["batch_runs"] == 2
        assert 0 < summary["sim_time"] < 1.0
        assert finished(out, summary["sweep_point"]) is None  # a resumed sweep runs it again


def test_a_batch_on_the_cpu_backend_is_refused_naming_the_fix(tmp_path):
    done = run_cli("sweep", str(_tiny_surf_sweep(tmp_path)), "--batch", "2", "--out",
                   str(tmp_path / "out"))
    assert done.returncode == 2
    assert "--batch 2" in done.stderr and "physics.backend = cpu" in done.stderr
    assert "--backend cuda" in done.stderr
    assert not (tmp_path / "out").exists()


def test_the_cuda_backend_without_a_gpu_says_so(tmp_path):
    """No GPU and no simulator: exit 2, naming the key and the two ways on."""
    _need_numba_cuda()
    if _gpu_present():
        pytest.skip("a GPU is present")
    env = {k: v for k, v in os.environ.items() if k != "NUMBA_ENABLE_CUDASIM"}
    done = subprocess.run([sys.executable, "-m", "surfview", "run", "dambreak", "--backend",
                           "cuda", "--duration", "0.001", "--no-record", "--quiet", "--out",
                           str(tmp_path / "run")], capture_output=True, text=True, timeout=300,
                          env=env, cwd=REPO)
    assert done.returncode == 2, done.stderr
    assert "physics.backend = cuda" in done.stderr
    assert "physics.backend = cpu" in done.stderr and "NUMBA_ENABLE_CUDASIM=1" in done.stderr


def test_an_unknown_backend_is_refused():
    from surfview.errors import ConfigError
    from surfview.scene.loader import load_scene

    with pytest.raises(ConfigError, match="physics.backend.*gpu.*cpu.*cuda"):
        load_scene("dambreak", ["physics.backend=gpu"])


def test_on_a_real_gpu_the_backends_agree(tmp_path):
    """The same cases on the GPU itself, when one is present."""
    _need_numba_cuda()
    if not _gpu_present():
        pytest.skip("no CUDA GPU here (numba.cuda.is_available() is False)")
    results = _agreement(tmp_path / "agreement.json", False)
    for result in results.values():
        _assert_round_off(result)


def test_a_batch_is_a_barrier_whose_last_arrival_does_the_work():
    """CudaBatch.gather: every active run waits; the last to arrive gets every request and
    does the work (the batch calls nothing of it), scatter hands each waiting run its share;
    abandon makes every waiting run raise, naming the leader's failure."""
    import threading

    from surfview.physics.cuda.batch import BatchError, CudaBatch

    batch = CudaBatch()
    batch._active = {0, 1, 2}  # (three sealed runs: the barrier alone is under test)
    got: dict[int, object] = {}

    def run(r: int, fail: bool = False) -> None:
        try:
            leader, value = batch.gather(r, "steps", r * 10)
            if leader:
                got["leader"], got["requests"] = r, value
                if fail:
                    batch.abandon(RuntimeError("the device fell over"))
                    return
                batch.scatter({k: v + 1 for k, v in value.items()})
            else:
                got[r] = value
        except BatchError as err:
            got[r] = err

    for fail in (False, True):
        got.clear()
        threads = [threading.Thread(target=run, args=(r, fail)) for r in range(3)]
        for t in threads[:2]:
            t.start()
        threads[0].join(0.5)
        assert threads[0].is_alive() and "leader" not in got  # two of three: all wait
        threads[2].start()
        for t in threads:
            t.join(10)
        assert got["requests"] == {0: 0, 1: 10, 2: 20}
        waiting = [r for r in range(3) if r != got["leader"]]
        if fail:
            assert all("the device fell over" in str(got[r]) for r in waiting)
        else:
            assert {r: got[r] for r in waiting} == {r: r * 10 + 1 for r in waiting}
            assert batch.phases["steps"] == 1
        batch._error = None  # (a failed batch stays failed; the next round starts afresh)
