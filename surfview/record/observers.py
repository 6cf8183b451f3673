"""The observers every run has, built in one place for ``surfview run``, ``surfview serve`` and
the sweeps: the run folder's writer (:class:`RunDirectory`) and, when the scene records, the
rerun recorder (:class:`RerunRecorder`), in the order they must see the run."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

from ..scene.schema import SceneConfig
from .outputs import RunDirectory
from .recorder import RerunRecorder, recording_path


@dataclass
class RunObservers:
    """A run's writer, its recorder (None when it records nothing) and the recording's path."""

    writer: RunDirectory
    recorder: RerunRecorder | None
    recording: Path | None

    @property
    def observers(self) -> list:
        """The recorder first: its file exists before the first summary.json names it, so a
        run killed at any moment leaves no summary pointing at a recording that does not
        exist."""
        return [self.writer] if self.recorder is None else [self.recorder, self.writer]


def observers_for(config: SceneConfig, out: Path, overrides=(), extra_summary: dict | None = None,
                  record: bool = True, recording_folder: Path | None = None,
                  limit_mb: float | None = None, checkpoints=None) -> RunObservers:
    """The writer of the run folder ``out`` (its summary.json holding ``extra_summary`` and the
    recording's path) and, when ``record`` and the scene's ``run.record`` are on, a recorder
    into ``recording_folder`` (the scene's ``run.recordings`` by default), whose parameter log
    names ``overrides`` as set on the command line; ``limit_mb`` as :class:`RerunRecorder`
    takes it (None: the scene's ``run.recording_limit_mb``); ``checkpoints``: the run's
    :class:`~surfview.simulation.checkpoint.Checkpointing`, which the summary reports."""
    recording = None
    if record and config.run.record:
        folder = Path(config.run.recordings) if recording_folder is None else recording_folder
        recording = recording_path(folder, config.scene.name)
    extra = {**(extra_summary or {}), "recording": str(recording) if recording else None}
    recorder = (RerunRecorder(recording, overrides, limit_mb=limit_mb)
                if recording is not None else None)
    return RunObservers(RunDirectory(out, extra, checkpoints), recorder, recording)
