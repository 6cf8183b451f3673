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


def test_the_drop_reaches_every_importer_through_others_and_each_rule_holds(tmp_path,
                                                                             monkeypatch):
    """drop_stale_caches on a package whose cache files are stand-ins (no numba compiles):
    with no digests every module's cache goes; with nothing changed none; an edit to base.py
    drops base, mid (which imports it) and top (which imports mid alone), and keeps other's;
    with SURFVIEW_KEEP_NUMBA_CACHE=1 nothing goes whatever changed; under a NUMBA_CACHE_DIR of
    its own a run leaves the cache beside the sources alone."""
    from surfview.compile_cache import drop_stale_caches

    monkeypatch.delenv(KEEP_VARIABLE, raising=False)
    package = tmp_path / "pkgy"
    package.mkdir()
    sources = {"__init__.py": "", "base.py": "X = 1\n", "mid.py": "from .base import X\n",
               "top.py": "def f():\n    from . import mid\n    return mid.X\n",
               "other.py": "Y = 2\n"}
    for name, text in sources.items():
        (package / name).write_text(text)
    cache = package / "__pycache__"
    cache.mkdir()

    def stand_ins() -> dict[str, bool]:
        for name in ("base", "mid", "top", "other"):
            for suffix in ("nbi", "1.nbc"):
                (cache / f"{name}.f-1.py311.{suffix}").touch()
        return present()

    def present() -> dict[str, bool]:
        return {name: (cache / f"{name}.f-1.py311.nbi").exists()
                for name in ("base", "mid", "top", "other")}

    stand_ins()
    assert drop_stale_caches(package) == ["pkgy", "pkgy.base", "pkgy.mid", "pkgy.other",
                                          "pkgy.top"]
    assert not any(present().values())
    stand_ins()
    assert drop_stale_caches(package) == []
    (package / "base.py").write_text("X = 3\n")
    assert drop_stale_caches(package) == ["pkgy.base", "pkgy.mid", "pkgy.top"]
    assert present() == {"base": False, "mid": False, "top": False, "other": True}
    assert not list(cache.glob("top.*"))  # the index and the data alike
    stand_ins()
    (package / "other.py").write_text("Y = 4\n")
    monkeypatch.setenv(KEEP_VARIABLE, "1")
    assert drop_stale_caches(package) == []
    assert all(present().values())
    monkeypatch.delenv(KEEP_VARIABLE)
    assert drop_stale_caches(package) == ["pkgy.other"]  # the edit is still seen
    # a run with a cache folder of its own (NUMBA_CACHE_DIR) finds no digests there: what it
    # drops is that folder's, and the cache beside the sources stays for the next run
    from numba.core import config

    stand_ins()
    monkeypatch.setattr(config, "CACHE_DIR", str(tmp_path / "elsewhere"))
    assert len(drop_stale_caches(package)) == 5
    assert all(present().values())
    monkeypatch.setattr(config, "CACHE_DIR", "")
    assert drop_stale_caches(package) == []
