"""numba's cache kept to the sources (surfview/compile_cache.py): an edit to a function that a
cached kernel of another module calls is compiled again, and the rest of the cache stays."""

import json
import os
import subprocess
import sys
import textwrap

from helpers import REPO

from surfview.compile_cache import KEEP_VARIABLE, cache_files

PACKAGE = {
    "__init__.py": """
        from pathlib import Path

        from surfview.compile_cache import drop_stale_caches

        DROPPED = drop_stale_caches(Path(__file__).parent)
        """,
    "helper.py": """
        import numba as nb


        @nb.njit(cache=True)
        def value():
            return 1.0
        """,
    "kernel.py": """
        import numba as nb

        from .helper import value


        @nb.njit(cache=True)
        def twice():
            return 2.0 * value()
        """,
    "late.py": """
        def through_a_function():
            from . import helper  # a function-local import counts too
            return helper.value()
        """,
    "other.py": """
        import numba as nb


        @nb.njit(cache=True)
        def one():
            return 1.0
        """,
}

PROBE = ("import json, pkgx; from pkgx.kernel import twice; from pkgx.other import one; "
         "print(json.dumps([twice(), one(), pkgx.DROPPED]))")


def run_probe(where, keep=False):
    env = {k: v for k, v in os.environ.items() if k not in ("NUMBA_CACHE_DIR", KEEP_VARIABLE)}
    env["PYTHONPATH"] = os.pathsep.join([str(where), str(REPO), env.get("PYTHONPATH", "")])
    if keep:
        env[KEEP_VARIABLE] = "1"
    done = subprocess.run([sys.executable, "-c", PROBE], cwd=where, env=env,
                          capture_output=True, text=True, timeout=120)
    assert done.returncode == 0, done.stderr[-2000:]
    return json.loads(done.stdout.strip().splitlines()[-1])


def test_an_edit_to_a_called_function_is_compiled_again_and_the_rest_of_the_cache_stays(
        tmp_path):
    package = tmp_path / "pkgx"
    package.mkdir()
    for name, text in PACKAGE.items():
        (package / name).write_text(textwrap.dedent(text).lstrip())
    twice, one, dropped = run_probe(tmp_path)
    assert (twice, one) == (2.0, 1.0)
    assert set(dropped) == {"pkgx", "pkgx.helper", "pkgx.kernel", "pkgx.late", "pkgx.other"}
    assert cache_files(package / "kernel.py") and cache_files(package / "other.py")
    other_cache = {p: p.stat().st_mtime_ns for p in cache_files(package / "other.py")}

    helper = package / "helper.py"
    helper.write_text(helper.read_text().replace("return 1.0", "return 5.0"))
    # numba alone: kernel.py is unchanged, so its cached code, with the old value() in it, runs
    assert run_probe(tmp_path, keep=True)[0] == 2.0
    twice, one, dropped = run_probe(tmp_path)
    assert twice == 10.0 and one == 1.0
    assert dropped == ["pkgx.helper", "pkgx.kernel", "pkgx.late"]
    assert {p: p.stat().st_mtime_ns for p in cache_files(package / "other.py")} == other_cache
    assert run_probe(tmp_path) == [10.0, 1.0, []]  # the digests written: nothing more to drop
