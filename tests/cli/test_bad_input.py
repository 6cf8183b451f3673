"""Bad input at every entry point -- ``run``, ``check``, ``serve``, ``sweep``, ``--set`` and the
live parameters behind the sliders: a one-line error naming the key, the value and what is
allowed, exit code 2, and nothing written."""

from __future__ import annotations

import math

import pytest
from helpers import limit_file_size, run_cli, warm_numba_cache

from surfview.errors import ConfigError
from surfview.scene.loader import load_scene
from surfview.simulation.simulation import Simulation

SCENE_FILES = {
    "malformed": ("scene: {name: x\n", "invalid YAML at line 2"),
    "empty": ("", "is empty"),
    "unknown-key": ("scene: {name: x}\nphysics: {sound_spede: 20}\n",
                    "did you mean 'sound_speed'"),
    "python-tag": ("scene: !!python/object/apply:os.system ['echo owned']\n",
                   "tags that build Python objects are refused"),
    "path-outside": ("scene: {name: x}\nrun: {recordings: ../../elsewhere}\n",
                     "may only name a folder inside the working directory"),
    "name-a-path": ("scene: {name: ../../x}\n",
                    "scene.name = '../../x': used in output file names"),
    "wrong-type": ("scene: {name: x}\nphysics: {h: fine}\n",
                   "physics.h = 'fine': must be a number"),
    "duplicate-key": ("scene: {name: x}\nphysics: {h: 0.02}\nphysics: {h: 0.04}\n",
                      "key 'physics' is given twice (first at line 2)"),
}

OVERRIDES = {
    "wrong-type": ("physics.h=abc", "physics.h = 'abc': must be a number (> 0 and <= 1)"),
    "nan": ("physics.h=.nan", "physics.h = nan: must be a finite number (> 0 and <= 1)"),
    "inf": ("run.duration=.inf", "run.duration = inf: must be a finite number (> 0 and <= 10000)"),
    "nan-text": ("physics.h=nan", "physics.h = 'nan': must be a number (> 0 and <= 1)"),
    "negative": ("physics.h=-0.02", "physics.h = -0.02: must be > 0"),
    "unknown": ("controler.sigma=1", "unknown key 'controler'; did you mean 'controller'?"),
    "choice": ("controller.law=fuzzy", "controller.law = 'fuzzy'"),
    "no-value": ("controller.sigma", "must look like KEY=VALUE"),
}


def assert_refused(result, words, folder, before):
    assert result.returncode == 2, (result.returncode, result.stdout, result.stderr)
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("error: "), result.stderr
    assert "Traceback" not in result.stderr
    assert words in lines[0], lines[0]
    assert sorted(p.name for p in folder.iterdir()) == before, "something was written"


@pytest.mark.parametrize("command", ["run", "check", "serve"])
@pytest.mark.parametrize("case", sorted(SCENE_FILES))
def test_a_bad_scene_file_is_refused_at_every_entry_point(tmp_path, command, case):
    text, words = SCENE_FILES[case]
    (tmp_path / "scene.yaml").write_text(text)
    extra = ["--port", "0"] if command == "serve" else []
    result = run_cli(command, "scene.yaml", *extra, cwd=tmp_path, timeout=120)
    assert_refused(result, words, tmp_path, ["scene.yaml"])


@pytest.mark.parametrize("command", ["run", "check", "serve", "config"])
@pytest.mark.parametrize("case", sorted(OVERRIDES))
def test_a_bad_override_is_refused_at_every_entry_point(tmp_path, command, case):
    override, words = OVERRIDES[case]
    result = run_cli(command, "surf", "--set", override, cwd=tmp_path, timeout=120)
    assert_refused(result, words, tmp_path, [])


SWEEP_FILES = {
    "malformed": ("scene: surf\ngrid: {controller.sigma: [1, 2}\n", "invalid YAML at line 2"),
    "empty": ("", "a sweep file is a mapping"),
    "python-tag": ("scene: surf\ngrid:\n  controller.sigma: !!python/object/apply:os.system [x]\n",
                   "tags that build Python objects are refused"),
    "unknown-sweep-key": ("scene: surf\ngird: {controller.sigma: [1]}\n", "unknown key(s) gird"),
    "grid-key-missing": ("scene: surf\ngrid: {controller.sigmaa: [1, 2]}\n",
                         "unknown key 'controller.sigmaa'"),
    "nan-in-grid": ("scene: surf\ngrid: {controller.sigma: [1, .nan]}\n",
                    "controller.sigma = nan: must be a finite number"),
    "not-a-list": ("scene: surf\ngrid: {controller.sigma: 5}\n", "must be a non-empty list"),
    "path-outside": ("scene: surf\nset: {run.recordings: /tmp/elsewhere}\n"
                     "grid: {controller.sigma: [5]}\n", "a file may only name a folder inside"),
    "both": ("scene: surf\ngrid: {controller.sigma: [5]}\nruns: [{controller.sigma: 5}]\n",
             "either 'grid'"),
    "duplicate-key": ("scene: surf\ngrid: {controller.sigma: [5], controller.sigma: [10]}\n",
                      "key 'controller.sigma' is given twice"),
}


@pytest.mark.parametrize("case", sorted(SWEEP_FILES))
def test_a_bad_sweep_file_is_refused_before_any_run(tmp_path, case):
    text, words = SWEEP_FILES[case]
    (tmp_path / "sweep.yaml").write_text(text)
    result = run_cli("sweep", "sweep.yaml", cwd=tmp_path, timeout=120)
    assert_refused(result, words, tmp_path, ["sweep.yaml"])


def test_a_bad_set_on_a_sweep_is_refused_before_any_run(tmp_path):
    (tmp_path / "sweep.yaml").write_text("scene: surf\ngrid: {controller.sigma: [5, 10]}\n")
    result = run_cli("sweep", "sweep.yaml", "--set", "run.duration=-1", cwd=tmp_path, timeout=120)
    assert_refused(result, "run.duration = -1", tmp_path, ["sweep.yaml"])


@pytest.fixture(scope="module")
def small_surf():
    return Simulation(load_scene("surf", ["physics.h=0.04"]))


@pytest.mark.parametrize("key, value, words", [
    ("controller.sigma", 5000.0, "allowed while running: 0.1 .. 1000"),
    ("controller.sigma", math.nan, "allowed while running"),
    ("controller.z_target", math.inf, "allowed while running"),
    ("controller.mu", 0.0, "not 0"),
    ("controller.mu", "fast", "expected a number"),
    ("surfer.weight", -1.0, "allowed while running: 0 .. 20"),
    ("physics.h", 0.01, "cannot change while the scene runs"),
    ("controller.ki", 5.0, "applies only with controller.law: pid"),
])
def test_a_live_value_outside_its_range_never_reaches_the_run(small_surf, key, value, words):
    """What a slider (or a browser sending anything) may set: the declared live range only."""
    before = small_surf.live.as_dict()
    with pytest.raises(ConfigError, match=words):
        small_surf.set_parameter(key, value, "slider")
    assert small_surf.live.as_dict() == before
    assert small_surf.parameter_log == []


# -- numbers as people write them (YAML 1.2 floats; PyYAML's YAML 1.1 reads 1e-4 as a string) --

@pytest.mark.parametrize("text, value", [("1e-4", 1e-4), ("2E-4", 2e-4), ("-1.5e+2", -150.0),
                                         (".5", 0.5), ("1_000", 1000.0), ("3.", 3.0)])
def test_numbers_in_the_usual_notations_are_numbers(text, value):
    from surfview.scene.loader import parse_override, safe_load

    assert parse_override(f"run.duration={text}") == ("run.duration", value)
    assert safe_load(f"dt: {text}") == {"dt": value}
    assert safe_load("1") == 1 and isinstance(safe_load("1"), int)  # integers stay integers
    assert safe_load("1e4x") == "1e4x" and safe_load("yes") is True  # the rest as before


def test_1e_minus_4_on_the_command_line_in_a_scene_file_and_in_a_sweep_file(tmp_path):
    result = run_cli("config", "dambreak", "--set", "time.dt=1e-4", cwd=tmp_path, timeout=120)
    assert result.returncode == 0, result.stderr
    assert "dt: 0.0001" in result.stdout
    text = (resources_scene("dambreak").replace("dt: 0.0005", "dt: 2e-4"))
    assert "dt: 2e-4" in text
    (tmp_path / "scene.yaml").write_text(text)
    assert load_scene(str(tmp_path / "scene.yaml")).time.dt == 2e-4
    from surfview.sweeps.sweep import load_sweep

    (tmp_path / "sweep.yaml").write_text("scene: dambreak\ngrid: {time.dt: [1e-4, 2.5E-4]}\n")
    sweep = load_sweep(tmp_path / "sweep.yaml")
    assert [p["time.dt"] for p in sweep.points] == [1e-4, 2.5e-4]


def resources_scene(name: str) -> str:
    from importlib import resources

    return (resources.files("surfview.scene") / "scenes" / f"{name}.yaml").read_text()


def test_an_allowed_origin_that_is_not_an_origin_is_refused(tmp_path):
    result = run_cli("serve", "surf", "--allow-origin", "lab.example.org/page", "--port", "0",
                     cwd=tmp_path, timeout=120)
    assert_refused(result, "--allow-origin 'lab.example.org/page' is not an origin", tmp_path, [])


@pytest.mark.parametrize("command", [
    ["run", "dambreak", "--duration", "0.01", "--no-record", "--out", "taken"],
    ["sweep", "sweep.yaml", "--out", "taken"],
    ["serve", "--port", "0", "--out", "taken"],
])
def test_an_output_folder_that_is_a_file_is_refused(tmp_path, command):
    (tmp_path / "taken").write_text("")
    (tmp_path / "sweep.yaml").write_text("scene: surf\ngrid: {controller.sigma: [5]}\n")
    result = run_cli(*command, cwd=tmp_path, timeout=120)
    assert_refused(result, "--out taken: a file of that name exists", tmp_path,
                   ["sweep.yaml", "taken"])


@pytest.mark.parametrize("command", ["run", "check", "config", "serve", "sweep"])
def test_a_file_that_is_not_utf8_text_is_refused(tmp_path, command):
    (tmp_path / "bad.yaml").write_bytes(b"\xff\xfe\x00scene")
    result = run_cli(command, "bad.yaml", cwd=tmp_path, timeout=120)
    assert_refused(result, "bad.yaml is not UTF-8 text (byte 0xff at offset 0)", tmp_path,
                   ["bad.yaml"])


@pytest.mark.parametrize("flags, words", [
    (["--port", "80000"], "--port 80000: a port is a number from 0 to 65535"),
    (["--port", "-1"], "--port -1: a port is a number from 0 to 65535"),
    (["--host", "no.such.host.invalid", "--port", "0"], "--host no.such.host.invalid: no such"),
])
def test_a_port_out_of_range_or_a_host_that_does_not_resolve_is_refused(tmp_path, flags, words):
    result = run_cli("serve", "surf", *flags, cwd=tmp_path, timeout=120)
    assert_refused(result, words, tmp_path, [])


def test_a_cold_numba_cache_that_cannot_be_written_is_named_in_one_line(tmp_path):
    """numba writes its compiled-code cache beside the package (or in NUMBA_CACHE_DIR) on the
    first run; on a full disk that write fails before any output, with an OSError that names
    no file. The one line names numba's cache file and the way around it."""
    import os
    import subprocess
    import sys

    from helpers import REPO

    result = subprocess.run(
        [sys.executable, "-m", "surfview", "run", "dambreak", "--duration", "0.01", "--no-record",
         "--out", str(tmp_path / "run"), "--quiet"], capture_output=True, text=True, timeout=300,
        cwd=REPO, env={**os.environ, "NUMBA_CACHE_DIR": str(tmp_path / "cold-cache")},
        preexec_fn=limit_file_size(4096))
    assert result.returncode == 2, result.stderr
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1 and "Traceback" not in result.stderr, result.stderr
    assert lines[0].startswith("error: numba could not write its compiled-code cache: "
                               + str(tmp_path / "cold-cache")), lines[0]
    assert "NUMBA_CACHE_DIR" in lines[0]


def test_outputs_that_cannot_grow_mid_run_end_it_with_one_line_and_whole_files(tmp_path):
    """The time series outgrows the file-size limit while the run goes: the run ends with exit 2
    and one line naming the file, every row left in the file is whole, the summary parses, and
    no temporary file is left beside it."""
    import csv
    import json
    import subprocess
    import sys

    from helpers import REPO

    out = tmp_path / "run"
    command = [sys.executable, "-m", "surfview", "run", "dambreak", "--duration", "1",
               "--no-record", "--set", "observe.sample_interval=0.002", "--quiet"]
    warm_numba_cache([*command, "--out", str(tmp_path / "warm")])
    result = subprocess.run([*command, "--out", str(out)], capture_output=True, text=True,
                            timeout=300, cwd=REPO, preexec_fn=limit_file_size(8000))
    assert result.returncode == 2, (result.returncode, result.stderr)
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("error: at t = "), result.stderr
    assert "timeseries.csv" in lines[0] and "ulimit -f" in lines[0], lines[0]
    rows = list(csv.reader(open(out / "timeseries.csv", newline="")))
    assert len(rows) > 10 and all(len(r) == len(rows[0]) for r in rows), rows[-1]
    assert (out / "timeseries.csv").stat().st_size <= 8000
    json.loads((out / "summary.json").read_text())
    assert sorted(p.name for p in out.iterdir()) == ["summary.json", "timeseries.csv"]


def test_a_full_disk_mid_run_ends_it_with_one_error_line(tmp_path):
    """The same on a real file system that fills up (a 256-KiB tmpfs; needs mount rights),
    with the recording on it: exit 2, one error line from surfview, no traceback."""
    import subprocess
    import sys

    from helpers import REPO

    disk = tmp_path / "disk"
    disk.mkdir()
    mounted = subprocess.run(["mount", "-t", "tmpfs", "-o", "size=256k", "tmpfs", str(disk)],
                             capture_output=True, text=True)
    if mounted.returncode != 0:
        pytest.skip(f"cannot mount a small tmpfs here: {mounted.stderr.strip()}")
    try:
        result = subprocess.run(
            [sys.executable, "-m", "surfview", "run", "dambreak", "--duration", "2",
             "--out", str(disk / "run"), "--recordings", str(disk / "rec"), "--quiet"],
            capture_output=True, text=True, timeout=300, cwd=REPO)
        assert result.returncode == 2, (result.returncode, result.stderr)
        assert "Traceback" not in result.stderr, result.stderr
        ours = [line for line in result.stderr.splitlines() if line.startswith("error: ")]
        assert len(ours) == 1 and "No space left on device" in ours[0], result.stderr
        rows = (disk / "run" / "timeseries.csv").read_text().splitlines()
        assert all(r.count(",") == rows[0].count(",") for r in rows)
        assert not list((disk / "run").glob("*.tmp"))
    finally:
        subprocess.run(["umount", str(disk)], capture_output=True)


@pytest.mark.parametrize("scene, override, said", [
    ("floating-board", "board.size=[0.005, 0.04, 0.24]", "the board has no particles"),
    ("still-tank", "fluid=[]", "the scene has no fluid"),
    ("still-tank", "fluid=[{min: [-0.04, 0.0, 0.0], max: [0.0, 0.1, 0.2]}]",
     "every block of fluid lies inside a wall"),
    ("still-tank", "physics.backend=cuda\nphysics.density_diffusion=antuono",
     "physics.density_diffusion = antuono runs on the cpu backend only"),
    ("still-tank", "physics.backend=cuda\nphysics.shifting=2",
     "physics.shifting = 2 runs on the cpu backend only"),
    ("still-tank", "physics.backend=cuda\nphysics.scheme=riemann",
     "physics.scheme = riemann runs on the cpu backend only"),
])
def test_a_scene_that_cannot_be_built_is_refused_alike_by_run_and_check(scene, override, said):
    """One refusal (surfview/scene/validate.py), the same words from the run and from check."""
    overrides = override.split("\n")
    with pytest.raises(ConfigError, match=said):
        Simulation(load_scene(scene, overrides))
    checked = run_cli("check", scene, *(a for o in overrides for a in ("--set", o)))
    assert checked.returncode == 2 and "not runnable: " in checked.stderr
    assert said in checked.stderr and "Traceback" not in checked.stderr
