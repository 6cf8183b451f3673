"""A sweep killed half-way: going on from the runs' checkpoints against running them again.

    python studies/sweep_resume.py [--duration 30] [--at 15] [--folder /tmp/sweep-resume]
                                   [--set KEY=VALUE ...]

Runs a sweep of two `surf` runs at the live preset's resolution (sigma = 10, Z~ = -0.4 and
-0.3, ``--duration`` s each, one worker), kills it and its worker with SIGKILL once the first
run has finished and the second has saved a checkpoint at ``--at`` s or later, and copies the
sweep folder. In the copy the killed run's checkpoint is deleted, so that its resume starts it
from t = 0 as a sweep did before checkpoints. Both folders are then resumed with the same
command, one after the other, and the wall time of each resume is printed, with whether the
killed run's time series came out byte for byte the same both ways. ``--set`` adds keys to the
sweep's ``set`` (a coarser h, a shorter relaxation, checkpoints more often for short runs).
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import signal
import subprocess
import sys
import time
import zipfile
from pathlib import Path

# the live preset's resolution (surfview/scene/presets.py), Table 1's sigma = 10
SETTINGS = {"physics.h": "0.035", "physics.sound_speed": "15.0", "time.dt": "0.0011"}
GRID = """\
grid:
  controller.sigma: [10]
  controller.z_target: [-0.4, -0.3]
"""


def sweep_file(duration: float, overrides: list[str]) -> str:
    settings = {**SETTINGS, "run.duration": str(duration),
                **dict(item.split("=", 1) for item in overrides)}
    lines = [f"  {key}: {value}" for key, value in settings.items()]
    return "\n".join(["scene: surf", "name: sweep-resume", "set:", *lines, GRID])


def saved_time(path: Path) -> float:
    """The simulated time of a checkpoint (-1 while it is not whole)."""
    try:
        with zipfile.ZipFile(path) as archive:
            return json.loads(archive.read("meta.json"))["simulation"]["time"]
    except (OSError, KeyError, zipfile.BadZipFile, json.JSONDecodeError):
        return -1.0


def status(run: Path) -> str:
    try:
        return json.loads((run / "summary.json").read_text()).get("status", "")
    except (OSError, json.JSONDecodeError):
        return ""


def sweep_command(spec: Path, out: Path) -> list[str]:
    return [sys.executable, "-m", "surfview", "sweep", str(spec), "--out", str(out),
            "--workers", "1", "--no-record"]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--duration", type=float, default=30.0)
    parser.add_argument("--at", type=float, default=15.0)
    parser.add_argument("--folder", type=Path, default=Path("/tmp/sweep-resume"))
    parser.add_argument("--set", dest="overrides", action="append", default=[],
                        metavar="KEY=VALUE")
    args = parser.parse_args()
    shutil.rmtree(args.folder, ignore_errors=True)
    args.folder.mkdir(parents=True)
    spec = args.folder / "sweep.yaml"
    spec.write_text(sweep_file(args.duration, args.overrides))
    out, again = args.folder / "out", args.folder / "out-from-zero"

    began = time.monotonic()
    sweep = subprocess.Popen(sweep_command(spec, out), start_new_session=True,
                             stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    while True:
        runs = [p for p in out.glob("runs/*") if p.is_dir()]
        finished = [r for r in runs if status(r) not in ("", "running")]
        in_flight = [r for r in runs if r not in finished
                     and saved_time(r / "checkpoint.npz") >= args.at]
        if finished and in_flight:
            break
        if sweep.poll() is not None:
            sys.exit("the sweep ended before it could be killed half-way: raise --duration")
        time.sleep(0.05)
    os.killpg(sweep.pid, signal.SIGKILL)
    sweep.wait()
    killed = in_flight[0]
    print(f"killed after {time.monotonic() - began:.1f} s, {killed.name} saved at "
          f"t = {saved_time(killed / 'checkpoint.npz'):.2f} s")

    shutil.copytree(out, again)
    (again / "runs" / killed.name / "checkpoint.npz").unlink()
    for folder, label in ((out, "from its checkpoint"), (again, "from t = 0")):
        began = time.monotonic()
        subprocess.run(sweep_command(spec, folder), check=True, stdout=subprocess.DEVNULL,
                       stderr=subprocess.DEVNULL)
        print(f"resumed {label}: {time.monotonic() - began:.1f} s")
    same = ((out / "runs" / killed.name / "timeseries.csv").read_bytes()
            == (again / "runs" / killed.name / "timeseries.csv").read_bytes())
    print(f"the killed run's timeseries.csv byte for byte the same both ways: {same}")


if __name__ == "__main__":
    main()
