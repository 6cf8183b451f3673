"""Going back and branching in the viewer, in a real headless Chromium: the run keeps a state
every 0.25 s; "Branch here" goes back to one and goes on with the sliders as they are, the plots
keep the earlier branch's line beside the new one, the run folder and the recording keep both;
Reset goes back to the release without relaxing again, and a second viewer of the same scene
starts from the relaxed state the first kept."""

from __future__ import annotations

import csv
import json

import numpy as np
import pytest
from helpers import rrd_verify
from rerun.chunk import RrdReader

# the viewer tests' browser fixture and helpers (the fixture is a parameter below)
from test_viewer import THREADS, browser, free_port, new_page, type_value, wait_for  # noqa: F401

OVERRIDES: dict = {}  # the scene as it is: its relaxation forms the sheet


def _times(path) -> np.ndarray:
    with open(path, newline="") as fh:
        return np.array([float(row["t"]) for row in csv.DictReader(fh)])


def _entities(path) -> set[str]:
    return {chunk.entity_path for chunk in RrdReader(path).stream().to_chunks()}


def test_branch_with_another_sigma_keeps_both_and_reset_needs_no_relaxation(browser,  # noqa: F811
                                                                              tmp_path):
    from surfview.viewer.app import ViewerApp

    rec = tmp_path / "rec"
    viewer = ViewerApp("surf", {**OVERRIDES, "run.recordings": str(rec)}, port=free_port(),
                       out_root=tmp_path / "runs", preset="live", threads=THREADS)
    first, recording = viewer.output_dir, viewer.recording
    try:
        live = viewer.live
        wait_for(lambda: live.timeline() and live.timeline()[-1] >= 1.0, 180,
                 "states kept up to t = 1 s")
        assert live.timeline()[:3] == pytest.approx([0.0, 0.25, 0.5], abs=2e-3)
        page = new_page(browser)
        page.goto(viewer.url)
        page.get_by_role("button", name="Branch here").wait_for(timeout=30_000)
        live.pause()  # (typed paused: headless Chromium draws in software on these cores)
        type_value(page, "σ (weight shift gain)", 20)
        wait_for(lambda: live.sim.parameter("controller.sigma") == 20.0, 20, "sigma = 20")
        left_at = live.sim_time
        type_value(page, "Go back to t [s]", 0.5)
        wait_for(lambda: viewer.back_slider.value == 0.5, 20, "the slider at 0.5 s")
        page.get_by_role("button", name="Branch here").click()
        wait_for(lambda: live.branches, 30, "the branch")
        branch = live.branches[0]
        assert branch["from_time"] == pytest.approx(0.5, abs=2e-3)
        assert branch["values"]["controller.sigma"] == 20.0
        assert live.sim.parameter("controller.sigma") == 20.0 and not live.paused
        wait_for(lambda: live.sim_time > left_at + 0.2, 180, "the branch past where the first "
                 "one was left")
        # the plot: the new branch and the earlier one, on one time axis, apart after 0.5 s
        wait_for(lambda: np.isfinite(np.asarray(viewer._plots["position"].data[3],
                                                dtype=float)).any(), 30, "the faded line")
        grid, z_now, _, z_then = (np.asarray(a, dtype=float)
                                  for a in viewer._plots["position"].data)
        later = (grid > 0.7) & (grid < left_at) & np.isfinite(z_now) & np.isfinite(z_then)
        assert later.any() and np.abs(z_now[later] - z_then[later]).max() > 1e-4
        before = (grid < 0.45) & np.isfinite(z_now) & np.isfinite(z_then)
        assert np.allclose(z_now[before], z_then[before])  # one history before the branch

        release_steps = live.release.steps
        page.get_by_role("button", name="Reset").click()
        wait_for(lambda: viewer.live is not live and viewer.live.sim is not None, 60,
                 "the reset run")
        again = viewer.live
        assert again.start_state is live.release  # from the release, no relaxing again
        # (the relaxation ends up to half a step before t = 0: the release's time, not 0)
        assert again.sim.time >= live.release.time and again.steps >= release_steps > 0
        assert again.sim.parameter("controller.sigma") == 20.0  # the sliders' values
        page.close()
    finally:
        viewer.stop()

    summary = json.loads((first / "summary.json").read_text())
    assert [b["from_time"] for b in summary["branches"]] == [branch["from_time"]]
    assert summary["branches"][0]["values"]["controller.sigma"] == 20.0
    earlier = _times(first / summary["branches"][0]["earlier_rows"])
    now = _times(first / "timeseries.csv")
    assert earlier[-1] >= left_at - 0.05 and np.all(np.diff(now) > 0)
    assert now[-1] > left_at + 0.2
    assert rrd_verify(recording).returncode == 0
    assert {"/metrics/position/Z", "/metrics/position/Z/branch1",
            "/metrics/error/abs_error/branch1"} <= _entities(recording)

    # a second viewer of the same scene starts from the relaxed state the first one kept
    second = ViewerApp("surf", {**OVERRIDES, "run.record": False}, port=free_port(),
                       out_root=tmp_path / "runs2", preset="live", threads=THREADS)
    try:
        assert second.live.start_state is not None
        assert second.live.start_state.path.parent.name == "relaxed"
        wait_for(lambda: second.live.sim is not None, 60, "the second viewer's run")
        kept = second.live.start_state
        assert second.live.sim.time >= kept.time and second.live.steps >= kept.steps > 0
        wait_for(lambda: second.live.sim_time > 0.05, 60, "the second viewer's run to step")
        assert second.live.sim.relaxation.kept_from == str(kept.path)
    finally:
        second.stop()
