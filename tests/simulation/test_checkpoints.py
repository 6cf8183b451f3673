"""Checkpoints: a run stopped part-way and continued from its checkpoint gives the rows of the
run done in one go, bit for bit, a live change before the stop included; the file is whole or
absent, readable with NumPy alone, and one of another scene, configuration or version is
refused by name."""

from __future__ import annotations

import json
import zipfile

import numpy as np
import pytest

from surfview.api import resume_checkpoint
from surfview.record.observers import observers_for
from surfview.scene.loader import load_scene
from surfview.simulation import checkpoint
from surfview.simulation.loop import run
from surfview.simulation.simulation import Simulation

# the viewer's preview of surf, relaxed briefly: the board released on the sheet, the
# controller acting, in a few seconds of stepping
SURF = {"physics.h": 0.035, "physics.sound_speed": 15.0, "time.dt": 0.0011,
        "relaxation.duration": 0.033, "run.record": False, "run.checkpoint_every": 0.044,
        "observe.sample_interval": 0.0055}
DURATION = 0.22


class Steer:
    """A run control that moves sigma at one step (a slider) and, at another, stops the run as
    a kill does: by an error nothing in the loop catches, so no checkpoint is written then."""

    def __init__(self, change_at: int | None = None, kill_at: int | None = None):
        self.change_at, self.kill_at = change_at, kill_at

    def steps_until_due(self, sim) -> int:
        marks = [m - sim.steps for m in (self.change_at, self.kill_at)
                 if m is not None and m > sim.steps]
        return min(marks, default=1_000_000)

    def between_steps(self, sim) -> bool:
        if sim.steps == self.change_at:
            sim.set_parameter("controller.sigma", 20.0, "slider")
        if sim.steps == self.kill_at:
            raise _Killed
        return True


class _Killed(Exception):
    pass


def _run(folder, control, config=None, resume=None):
    config = config or load_scene("surf", SURF)
    sim = Simulation(config)
    if resume is not None:
        checkpoint.restore(sim, resume)
    saving = checkpoint.Checkpointing(config.run.checkpoint_every,
                                      folder / checkpoint.FILE_NAME)
    made = observers_for(config, folder, checkpoints=saving)
    try:
        return run(sim, DURATION, made.observers, control, saving, resume)
    except _Killed:
        made.writer._file.close()  # (a killed process's files are closed by its end)
        return None


@pytest.fixture(scope="module")
def straight(tmp_path_factory):
    """The run done in one go, the slider moved at step 60 (t = 0.033 s after the release)."""
    folder = tmp_path_factory.mktemp("straight")
    result = _run(folder, Steer(change_at=60))
    assert result.status == "completed"
    return folder


def test_a_run_killed_after_a_slider_change_and_resumed_gives_the_rows_of_one_run(
        straight, tmp_path):
    folder = tmp_path / "killed"
    assert _run(folder, Steer(change_at=60, kill_at=145)) is None
    rows_at_kill = (folder / "timeseries.csv").read_bytes()
    saved = checkpoint.read(folder)
    assert 0 < saved.time < 145 * 0.0011  # the last periodic checkpoint, before the kill
    assert len(rows_at_kill) > saved.meta["observers"]["RunDirectory"]["csv_bytes"]
    config, saved = resume_checkpoint(folder)
    result = _run(folder, Steer(change_at=60), config, saved)
    assert result.status == "completed"
    assert (folder / "timeseries.csv").read_bytes() == (straight / "timeseries.csv").read_bytes()
    summary = json.loads((folder / "summary.json").read_text())
    assert [r["from_step"] for r in summary["resumes"]] == [saved.steps]
    assert summary["live_values"]["end"]["controller.sigma"] == 20.0
    assert [c["key"] for c in summary["parameter_changes"]] == ["controller.sigma"]
    straight_summary = json.loads((straight / "summary.json").read_text())
    assert summary["scene_figures"] == straight_summary["scene_figures"]


def test_a_run_resumed_in_its_relaxation_gives_the_rows_of_one_run(straight, tmp_path):
    folder = tmp_path / "relaxing"
    config = load_scene("surf", {**SURF, "run.checkpoint_every": 0.0055})
    assert _run(folder, Steer(change_at=60, kill_at=20), config) is None  # t = -0.011 s
    saved = checkpoint.read(folder)
    assert saved.time < 0 and saved.meta["loop"]["relax_energies"]
    config, saved = resume_checkpoint(folder)
    result = _run(folder, Steer(change_at=60), config, saved)
    assert result.status == "completed"
    assert (folder / "timeseries.csv").read_bytes() == (straight / "timeseries.csv").read_bytes()
    summary = json.loads((folder / "summary.json").read_text())
    straight_summary = json.loads((straight / "summary.json").read_text())
    assert summary["relaxation"] == straight_summary["relaxation"]


def test_the_checkpoint_is_numpy_readable_and_names_what_it_holds(straight):
    path = straight / checkpoint.FILE_NAME
    with np.load(path) as npz:  # NumPy alone, no pickles
        meta = json.loads(npz["meta.json"])
        pos = npz["stepper.particles.pos"]
        theta = npz["board.controller_state"]
    assert meta["format"] == checkpoint.FORMAT and meta["version"] == checkpoint.VERSION
    assert meta["scene"] == "surf" and meta["config"]["physics"]["h"] == 0.035
    assert meta["why"] == "end" and meta["simulation"]["time"] == pytest.approx(DURATION, 0.01)
    assert pos.shape[1] == 3 and pos.shape[0] == meta["simulation"]["particle_count"]
    assert theta.shape == (2,)  # theta and the outer integral J


def test_a_write_cut_short_leaves_the_previous_checkpoint_whole(straight, tmp_path,
                                                                  monkeypatch):
    path = tmp_path / checkpoint.FILE_NAME
    first = checkpoint.read(straight)
    checkpoint.write(path, first)
    before = path.read_bytes()

    def disk_full(*args, **kwargs):
        raise OSError(28, "No space left on device")

    monkeypatch.setattr(np.lib.format, "write_array", disk_full)
    with pytest.raises(OSError):
        checkpoint.write(path, first)
    assert path.read_bytes() == before
    assert sorted(p.name for p in tmp_path.iterdir()) == [checkpoint.FILE_NAME]


@pytest.mark.parametrize("damage", ["truncated", "garbage", "version", "not_ours"])
def test_a_damaged_checkpoint_is_one_clear_error(straight, tmp_path, damage):
    path = tmp_path / checkpoint.FILE_NAME
    good = (straight / checkpoint.FILE_NAME).read_bytes()
    if damage == "truncated":
        path.write_bytes(good[: len(good) // 2])
    elif damage == "garbage":
        path.write_bytes(b"\0" * 1000)
    else:
        saved = checkpoint.read(straight)
        if damage == "version":
            saved.meta["version"] = checkpoint.VERSION + 1
        else:
            saved.meta["format"] = "something-else"
        checkpoint.write(path, saved)
    with pytest.raises(checkpoint.CheckpointError) as err:
        checkpoint.read(tmp_path)
    said = str(err.value)
    assert "\n" not in said and str(path) in said
    expected = {"truncated": "not a whole checkpoint", "garbage": "not a whole checkpoint",
                "version": "format version", "not_ours": "not a surfview checkpoint"}[damage]
    assert expected in said


def test_a_checkpoint_of_another_configuration_is_refused_naming_the_key(straight):
    saved = checkpoint.read(straight)
    with pytest.raises(checkpoint.CheckpointError, match=r"physics\.sound_speed = 15\.0"):
        checkpoint.refuse_other(saved, load_scene("surf", {**SURF, "physics.sound_speed": 20}))
    with pytest.raises(checkpoint.CheckpointError, match="scene 'surf', not 'dambreak'"):
        checkpoint.refuse_other(saved, load_scene("dambreak"))
    # how long it goes on, and how often it saves, may change
    checkpoint.refuse_other(saved, load_scene("surf", {**SURF, "run.duration": 5.0,
                                                       "run.checkpoint_every": 0.5}))


def test_the_archive_holds_no_pickle_and_no_compression(straight):
    with zipfile.ZipFile(straight / checkpoint.FILE_NAME) as archive:
        infos = archive.infolist()
    assert infos[0].filename == "meta.json"
    assert all(i.compress_type == zipfile.ZIP_STORED for i in infos)
    with np.load(straight / checkpoint.FILE_NAME, allow_pickle=False) as npz:
        for name in npz.files:
            if name != "meta.json":
                assert npz[name].dtype != object, name
