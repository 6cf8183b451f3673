"""Mutation check: plant small physics bugs in a copy of the package and run the fast tests on each.

A test suite is only as good as the bugs it catches. Each mutation below is one line of the
package changed the way a slip would change it (a sign, a dropped factor, a constant); the fast
tests must fail on every one. Run it after any change to the kernels, the board or the tests:

    python studies/mutations.py                  # every mutation, the fast tests on each
    python studies/mutations.py --list           # the mutations and what each plants
    python studies/mutations.py --only 1 4 7     # some of them
    python studies/mutations.py --tests tests/test_kernel.py   # another test selection

A mutation may name the test files that cover the code it changes; only those run on it (a
subset can only catch less). The copy is the working tree (tracked and untracked files, not
``.git``), with the compiled numba cache of the unchanged modules carried over (file times
kept), so that only a mutated module recompiles. The package is imported from the copy
(``PYTHONPATH``), never from this tree, and this tree is never written. Prints a Markdown table:
mutation, caught or not, the first failing test, and the wall time of the fast tests on it;
exits 1 if any mutation survives (``.ci/run`` runs it after the test suite).
"""

from __future__ import annotations

import argparse
import os
import shutil
import subprocess
import sys
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]

# The fast tests: physics unit and reference tests, a few seconds of simulation each, under a
# minute in all on two cores once numba's cache is warm (about 30 s).
FAST_TESTS = [
    "tests/test_kernel.py",
    "tests/test_fluid_equations.py",
    "tests/test_neighbours.py",
    "tests/test_conservation.py",
    "tests/test_rigid_body.py",
    "tests/test_board_forces.py",
    "tests/test_controller.py",
    "tests/test_config.py",
    "tests/test_pid.py",
    "tests/test_run_control.py",
    "tests/test_open_boundary.py",
    "tests/test_wall_parking.py",
]


@dataclass(frozen=True)
class Mutation:
    label: str
    path: str
    old: str
    new: str
    # the fast tests to run on it when not all of them: the files (or tests) that cover the
    # mutated code (a subset can only catch less: it never passes a mutation the full set would
    # not)
    tests: tuple[str, ...] = ()


MUTATIONS = [
    Mutation("wall/board pressure: sign of the gravity term flipped",
             "surfview/physics/fluid.py", "g_sum[w] += rf * wk", "g_sum[w] -= rf * wk"),
    Mutation("board pressure: the board's acceleration with the wrong sign",
             "surfview/physics/fluid.py",
             "return (motion[0] + al1 * rz - al2 * ry + om1 * wz - om2 * wy,",
             "return (-motion[0] + al1 * rz - al2 * ry + om1 * wz - om2 * wy,"),
    Mutation("surfer's carried mass left out of the board's inertia",
             "surfview/physics/rigid_body.py",
             "self.inertia += inertia_tensor((point - self.com_local)[None, :], m)", "pass"),
    Mutation("surfer's carried mass left out altogether",
             "surfview/simulation/loop.py",
             "if c.surfer is None or not c.surfer.carried:", "if True:"),
    Mutation("fluid force on the board flipped",
             "surfview/physics/stepper.py",
             "resultant(values, weights, scale, self.body_index,",
             "resultant(values, weights, -scale, self.body_index,"),
    Mutation("wall friction factor (wall_viscosity) ignored",
             "surfview/physics/fluid.py", "visc *= wall_viscosity", "visc *= 1.0"),
    Mutation("planar torque sign flipped",
             "surfview/physics/rigid_body.py",
             "w0[0] + dt * k_body[0] / self.inertia[0, 0]",
             "w0[0] - dt * k_body[0] / self.inertia[0, 0]"),
    Mutation("Tait exponent gamma = 7 changed in the schema's default",
             "surfview/scene/schema.py", "gamma: float = param(7.0,", "gamma: float = param(6.0,"),
    Mutation("Fourtakas hydrostatic correction scaled by 0.6",
             "surfview/physics/fluid.py", "hydro = rho0 / (c * c) if",
             "hydro = 0.6 * rho0 / (c * c) if"),
    Mutation("Fourtakas hydrostatic correction scaled by 1.4",
             "surfview/physics/fluid.py", "hydro = rho0 / (c * c) if",
             "hydro = 1.4 * rho0 / (c * c) if"),
    Mutation("Tait EOS without its -1 (pressure rho0 c^2/gamma at rest)",
             "surfview/physics/fluid.py", "return b * ((rho / rho0) ** gamma - 1.0)",
             "return b * (rho / rho0) ** gamma"),
    Mutation("artificial viscosity on receding pairs too",
             "surfview/physics/fluid.py", "mu = h * min(vr, 0.0) / (r2 + eta2)",
             "mu = h * vr / (r2 + eta2)"),
    Mutation("continuity: the neighbour's share of a pair dropped",
             "surfview/physics/fluid.py", "drho[j] += rate_j", "drho[j] += 0.0 * rate_j"),
    Mutation("controller: b = 46/mu changed to 40/mu",
             "surfview/control/ode_controller.py", "return 46.0 / self.mu",
             "return 40.0 / self.mu"),
    Mutation("weight shift: sign of sigma flipped",
             "surfview/control/weight_shift.py",
             "t = 0.5 - sigma * (pitch_observed", "t = 0.5 + sigma * (pitch_observed"),
    Mutation("kernel: normalisation 1/(pi h^3) off by a factor 10/7",
             "surfview/physics/kernel.py", "sigma = 1.0 / (math.pi * h * h * h)",
             "sigma = 10.0 / (7.0 * math.pi * h * h * h)"),
    Mutation("parked walls never chosen again as the water moves",
             "surfview/physics/stepper.py", "if self._moved >= 0.9 * self.skin:",
             "if self._moved >= 1e9 * self.skin:",
             tests=("tests/test_wall_parking.py::test_a_parked_wall_comes_back_when_water_reaches_it",)),
    Mutation("open boundary: ghosts beyond h kept instead of removed",
             "surfview/physics/open_boundary.py", "if kind == GHOST and outside > h:",
             "if kind == GHOST and outside > 1e9 * h:", tests=("tests/test_open_boundary.py",)),
]


def tracked_files() -> list[str]:
    listed = subprocess.run(["git", "ls-files", "--cached", "--others", "--exclude-standard"],
                            cwd=REPO, capture_output=True, text=True, check=True)
    return [line for line in listed.stdout.splitlines() if line]


def make_copy(dest: Path) -> None:
    """The working tree and the package's numba cache (times kept, so the index still matches)."""
    for name in tracked_files():
        src = REPO / name
        if src.is_file():
            target = dest / name
            target.parent.mkdir(parents=True, exist_ok=True)
            shutil.copy2(src, target)
    for cache in (REPO / "surfview").rglob("__pycache__"):
        target = dest / cache.relative_to(REPO)
        shutil.copytree(cache, target, copy_function=shutil.copy2, dirs_exist_ok=True)


def run_tests(copy: Path, tests: list[str], timeout: float,
              collect_only: bool = False) -> tuple[bool, str, float]:
    """(passed, first failing test or '', seconds)."""
    env = dict(os.environ, PYTHONPATH=str(copy), PYTHONDONTWRITEBYTECODE="1")
    started = time.perf_counter()
    extra = ["--collect-only"] if collect_only else []
    try:
        proc = subprocess.run([sys.executable, "-m", "pytest", "-q", "-x", "-p", "no:cacheprovider",
                               "-m", "not slow", *extra, *tests], cwd=copy, env=env,
                              capture_output=True, text=True, timeout=timeout)
    except subprocess.TimeoutExpired:
        return False, f"(timed out after {timeout:.0f} s)", time.perf_counter() - started
    seconds = time.perf_counter() - started
    failed = ""
    for line in proc.stdout.splitlines():
        if line.startswith(("FAILED ", "ERROR ")):
            failed = line.split(" ", 1)[1].split(" - ")[0]
            break
    if proc.returncode not in (0, 1) and not failed:
        failed = f"(pytest exit {proc.returncode})"
    return proc.returncode == 0, failed, seconds


def imported_from(copy: Path) -> str:
    env = dict(os.environ, PYTHONPATH=str(copy))
    out = subprocess.run([sys.executable, "-c", "import surfview; print(surfview.__file__)"],
                         cwd=copy, env=env, capture_output=True, text=True, check=True)
    return out.stdout.strip()


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--list", action="store_true", help="list the mutations and stop")
    parser.add_argument("--only", type=int, nargs="+", help="numbers of the mutations to run")
    parser.add_argument("--tests", nargs="+", default=FAST_TESTS, help="test files to run")
    parser.add_argument("--timeout", type=float, default=600.0, help="seconds per test run")
    parser.add_argument("--after-suite", action="store_true",
                        help="the whole suite has just passed on this tree (.ci/run): the "
                        "unmutated copy is checked by collecting every fast test and running "
                        "the first file, not by running them all again")
    args = parser.parse_args(argv)
    chosen = [(k, m) for k, m in enumerate(MUTATIONS, 1) if not args.only or k in args.only]
    if args.list:
        for k, m in chosen:
            print(f"{k:2d}. {m.label}  ({m.path})")
        return 0
    tests = [t for t in args.tests if (REPO / t).exists()]
    default = [t for t in FAST_TESTS if (REPO / t).exists()]
    with tempfile.TemporaryDirectory(prefix="surfview-mutations-") as tmp:
        copy = Path(tmp) / "repo"
        make_copy(copy)
        where = imported_from(copy)
        if not where.startswith(str(copy)):
            print(f"the package is imported from {where}, not from the copy", file=sys.stderr)
            return 2
        if args.after_suite:
            ok, failed, seconds = run_tests(copy, tests, args.timeout, collect_only=True)
            if ok:
                ok, failed, more = run_tests(copy, tests[:1], args.timeout)
                seconds += more
            what = f"{len(tests)} test files collected, {tests[0]} run"
        else:
            ok, failed, seconds = run_tests(copy, tests, args.timeout)
            what = f"{len(tests)} test files"
        print(f"unmutated: {'pass' if ok else 'FAIL ' + failed} in {seconds:.0f} s ({what})",
              flush=True)
        if not ok:
            print("the fast tests must pass on the unmutated package first", file=sys.stderr)
            return 2
        print("\n| # | mutation | caught | first failing test | s |\n|---|---|---|---|---|")
        survivors = 0
        for k, m in chosen:
            target = copy / m.path
            original = target.read_text()
            if original.count(m.old) != 1:
                print(f"| {k} | {m.label} | not applied: the line is not in {m.path} once | | |")
                survivors += 1
                continue
            # the mutated module recompiles into its __pycache__: keep the unmutated cache
            cache = target.parent / "__pycache__"
            saved = Path(tmp) / "cache"
            if cache.exists():
                shutil.copytree(cache, saved, copy_function=shutil.copy2)
            target.write_text(original.replace(m.old, m.new))
            try:
                own = ([t for t in m.tests if t.split("::")[0] in tests]
                       if m.tests and tests == default else [])
                ok, failed, seconds = run_tests(copy, own or tests, args.timeout)
            finally:
                target.write_text(original)
                shutil.copystat(REPO / m.path, target)  # the cache index matches again
                if saved.exists():
                    shutil.rmtree(cache, ignore_errors=True)
                    shutil.move(saved, cache)
            survivors += ok
            print(f"| {k} | {m.label} | {'**no**' if ok else 'yes'} | {failed} | {seconds:.0f} |",
                  flush=True)
    print(f"\n{len(chosen) - survivors} of {len(chosen)} mutations caught")
    # the closing line CI reads: a mutation passes when a test caught it
    print(f"mutations: {len(chosen) - survivors} passed, {survivors} failed")
    return 1 if survivors else 0


if __name__ == "__main__":
    sys.exit(main())
