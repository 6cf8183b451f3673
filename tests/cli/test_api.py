"""surfview from Python: ``surfview.run`` and ``surfview.sweep`` as a notebook calls them."""

import json

import numpy as np
import pytest

import surfview


def test_run_returns_the_summary_and_the_timeseries_it_wrote(tmp_path):
    result = surfview.run("dambreak", set={"physics.h": 0.04}, duration=0.05,
                          out=tmp_path / "run", record=False)
    assert result.status == "completed" == result.summary["status"]
    assert result.summary == json.loads((tmp_path / "run" / "summary.json").read_text())
    assert result.summary["parameters"]["physics"]["h"] == 0.04
    assert result.recording is None and not list(tmp_path.glob("**/*.rrd"))
    t = result.timeseries["t"]
    assert t[0] == 0.0 and abs(t[-1] - 0.05) < 1e-9
    assert len(result.timeseries["front_x"]) == len(t)
    assert np.all(result.timeseries["front_x"] >= 0.2 - 1e-9)  # the column's width a


def test_run_records_as_the_scene_says(tmp_path):
    result = surfview.run("still-tank", set={"run.recordings": str(tmp_path / "rec")},
                          duration=0.01, out=tmp_path / "run")
    assert result.recording is not None and result.recording.is_file()
    assert result.summary["recording"] == str(result.recording)


def test_a_bad_key_raises_the_error_the_command_line_prints(tmp_path):
    with pytest.raises(surfview.ConfigError, match="unknown key 'physics.sound_sped'.*sound_speed"):
        surfview.run("dambreak", set={"physics.sound_sped": 30}, out=tmp_path / "run")
    assert not (tmp_path / "run").exists()


def test_sweep_returns_the_report_s_table_and_resumes(tmp_path):
    spec = tmp_path / "tiny.yaml"
    spec.write_text("scene: dambreak\nset: {run.duration: 0.03}\n"
                    "runs:\n  - {physics.h: 0.05}\n  - {physics.h: 0.04}\n")
    out = tmp_path / "out"
    first = surfview.sweep(spec, out=out)
    assert [row["physics.h"] for row in first.table] == ["0.05", "0.04"]
    assert {row["status"] for row in first.table} == {"completed"}
    assert out / "runs.csv" in first.files
    again = surfview.sweep(spec, out=out)  # finished runs are kept, not redone
    assert [s["started_utc"] for s in again.summaries] == \
        [s["started_utc"] for s in first.summaries]
