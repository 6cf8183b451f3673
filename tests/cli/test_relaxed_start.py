"""A relaxed start as a user meets it: the first ``surfview run`` of a configuration that relaxes
keeps its state at the release, the next one starts from it, at t = 0, with the same rows byte
for byte; ``--fresh`` relaxes again; another configuration does not take it; a damaged one is
set aside and the scene relaxes."""

from __future__ import annotations

import json
import os
from pathlib import Path

from helpers import run_cli

SURF = ["surf", "--preset", "live", "--set", "relaxation.duration=0.1", "--duration", "0.2",
        "--no-record", "--quiet"]
KEPT = "started at the release from the relaxed state kept in"


def _run(out, *extra):
    done = run_cli("run", *SURF, *extra, "--out", str(out))
    assert done.returncode == 0, done.stderr
    summary = json.loads((out / "summary.json").read_text())
    return done, summary


def test_the_second_run_starts_from_the_first_ones_relaxed_state_with_the_same_rows(tmp_path):
    done, first = _run(tmp_path / "first")
    assert KEPT not in done.stderr and "kept_from" not in first["relaxation"]
    kept = list(Path(os.environ["SURFVIEW_CACHE_DIR"]).rglob("*.npz"))
    assert len(kept) == 1 and kept[0].parent.name == "relaxed", kept

    done, second = _run(tmp_path / "second")
    assert KEPT in done.stderr, done.stderr
    assert second["relaxation"]["kept_from"] == str(kept[0])
    # the state is the relaxation's, bit for bit: the rows, the report and the step count
    assert ((tmp_path / "second" / "timeseries.csv").read_bytes()
            == (tmp_path / "first" / "timeseries.csv").read_bytes())
    assert {k: v for k, v in second["relaxation"].items() if k != "kept_from"} == \
        first["relaxation"]
    assert second["steps"] == first["steps"]

    done, fresh = _run(tmp_path / "fresh", "--fresh")
    assert KEPT not in done.stderr and "kept_from" not in fresh["relaxation"]

    done, other = _run(tmp_path / "other", "--set", "controller.sigma=20")
    assert KEPT not in done.stderr, "a relaxed state of another configuration was taken"


def test_a_damaged_relaxed_state_is_set_aside_and_the_scene_relaxes(tmp_path):
    _run(tmp_path / "first")
    kept, = Path(os.environ["SURFVIEW_CACHE_DIR"]).rglob("*.npz")
    kept.write_bytes(kept.read_bytes()[:1000])
    done, again = _run(tmp_path / "again")
    assert KEPT not in done.stderr and "set aside" in done.stderr
    assert ((tmp_path / "again" / "timeseries.csv").read_bytes()
            == (tmp_path / "first" / "timeseries.csv").read_bytes())
    assert kept.stat().st_size > 1000  # kept anew by the run that relaxed
