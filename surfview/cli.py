"""The ``surfview`` command: one entry point, each subcommand importing only what it needs.

Exit codes: 0 the command did its work, 2 bad input (the message names the key, the value and
what is allowed), 3 the run diverged or left its domain, 130 interrupted.
"""

from __future__ import annotations

import argparse
import errno
import logging
import sys
from pathlib import Path

EXIT_OK = 0
EXIT_BAD_INPUT = 2
EXIT_DIVERGED = 3
EXIT_INTERRUPTED = 130


def _add_scene_args(p: argparse.ArgumentParser, optional: bool = False) -> None:
    p.add_argument("scene", nargs="?" if optional else None,
                   help="a bundled scene name (see `surfview scenes`) or a YAML file"
                   + (" (none with --resume)" if optional else ""))
    p.add_argument("--set", dest="overrides", action="append", default=[], metavar="KEY=VALUE",
                   help="override a dotted key, e.g. --set physics.sound_speed=30 (repeatable)")


def _add_preset_arg(p: argparse.ArgumentParser) -> None:
    from .scene.presets import PRESETS

    p.add_argument("--preset", choices=tuple(PRESETS), default="scene",
                   help="; ".join(f"{name}: {pre.summary}" for name, pre in PRESETS.items())
                   + " (--set overrides it; docs/resolution.md)")


def _overrides(args) -> dict:
    """The preset's overrides, then the command line's --set (parsed here, once: the rest of
    the program takes typed values)."""
    from .scene.loader import parse_overrides
    from .scene.presets import with_preset

    return with_preset(getattr(args, "preset", "scene"), parse_overrides(args.overrides))


def _add_backend_arg(p: argparse.ArgumentParser, fresh: bool = False) -> None:
    p.add_argument("--backend", choices=("cpu", "cuda"),
                   help="where the fluid step runs (physics.backend): cpu, or cuda on an NVIDIA "
                   "GPU (pip install -e '.[cuda]')")
    if fresh:  # (a command that starts a run)
        p.add_argument("--fresh", action="store_true",
                       help="relax the scene again even when its relaxed state is kept (a "
                       "scene that relaxes starts from the one its configuration saved last, "
                       "in ~/.cache/surfview/relaxed or $SURFVIEW_CACHE_DIR)")


def _load(args):
    """The scene named on the command line with its overrides, validated."""
    return _resolve(args)[0]


def _resolve(args):
    """:func:`_load`, and how the fixed step followed an overridden h (None if it did not)."""
    from .scene.loader import resolve_scene

    overrides = _overrides(args)
    if getattr(args, "duration", None) is not None:
        overrides["run.duration"] = float(args.duration)
    if getattr(args, "allow_unstable", False):
        overrides["time.allow_unstable"] = True
    if getattr(args, "no_record", False):
        overrides["run.record"] = False
    if getattr(args, "recordings", None):
        overrides["run.recordings"] = str(args.recordings)
    return resolve_scene(args.scene, overrides)


def cmd_scenes(args) -> int:
    from .scene.loader import bundled_scenes, read_yaml

    for name, path in bundled_scenes().items():
        info = read_yaml(path).get("scene", {}) or {}
        print(f"{name:16s} {info.get('description', '')}")
    return EXIT_OK


def cmd_config(args) -> int:
    from .scene.loader import dump_yaml

    sys.stdout.write(dump_yaml(_load(args), describe=args.describe))
    return EXIT_OK


def cmd_check(args) -> int:
    """The scene's stability report (surfview/simulation/stability.py); exit 2 if it cannot run."""
    config, scaled = _resolve(args)  # bad input is refused before the engine is imported
    from .errors import ConfigError
    from .scene import validate
    from .scene.loader import load_scene
    from .scene.schema import Stepping
    from .simulation import stability
    from .simulation.simulation import Simulation

    problems = validate.scene_problems(config)
    if problems:
        for problem in problems:
            print(f"not runnable: {problem}", file=sys.stderr)
        return EXIT_BAD_INPUT
    stability.refuse_if_too_large(config)
    # the scene built once, as `surfview run` builds it (its inflow buffer counted); the time
    # step is judged by the report, so the build itself may take any step
    try:
        built = Simulation(load_scene(args.scene, {**_overrides(args),
                                                   "time.allow_unstable": True}))
    except stability.NotRunnable:
        raise
    except ConfigError as err:  # what only the built particles show (validate.particle_problems)
        print(f"not runnable: {err}", file=sys.stderr)
        return EXIT_BAD_INPUT
    state, counts = built.state, built.counts
    report = stability.stability_report(config, state.pos, state.vel, state.kind, counts)
    for line in stability.format_report(config, report):
        print(line)
        if scaled is not None and line.startswith("stepping fixed"):
            print(f"  {scaled.describe()}")
    for line in validate.fluid_overlap_notes(config):
        print(line)
    if not report.runnable:
        for problem in report.problems:
            print(f"not runnable: {problem}", file=sys.stderr)
        return EXIT_BAD_INPUT
    if config.time.stepping == Stepping.FIXED and report.dt > report.limits.binding[1]:
        print("runs anyway: time.allow_unstable is set")
    return EXIT_OK


def cmd_run(args) -> int:
    resume = None
    if args.resume is not None:
        config, resume = _resumed(args)
    elif args.scene is None:
        print("error: name a scene (surfview scenes lists them), or --resume DIR",
              file=sys.stderr)
        return EXIT_BAD_INPUT
    else:
        config, scaled = _resolve(args)  # bad input is refused before the engine is imported
        if scaled is not None and not args.quiet:
            print(f"note: {scaled.describe()}", file=sys.stderr)
    from .api import default_run_folder, run_headless
    from .simulation import watchdog
    from .simulation.progress import ProgressBar
    from .simulation.threads import use_numba_threads

    use_numba_threads(args.threads)
    out = Path(args.resume or args.out or default_run_folder(config))
    if resume is not None and not args.quiet:
        print(f"resuming {out}/ from step {resume.steps}, t = {resume.time:.4f} s",
              file=sys.stderr)
    progress = [] if args.quiet else [ProgressBar(config.run.duration)]
    result, summary, recording = run_headless(config, out, _overrides(args) if resume is None
                                              else {}, progress, resume=resume,
                                              fresh=args.fresh)
    kept = summary.get("relaxation", {}).get("kept_from")
    if kept:
        print(f"started at the release from the relaxed state kept in {kept} (--fresh relaxes "
              f"again)", file=sys.stderr)
    if result.status == watchdog.OUTPUT_FAILED:
        print(f"error: at t = {result.sim_time:.4f} s (step {result.steps}), {result.reason}; "
              f"{out}/ keeps every whole row and summary written before", file=sys.stderr)
        return EXIT_BAD_INPUT
    print(f"{result.status}: {result.steps} steps, t = {result.sim_time:.4f} s in "
          f"{result.wall_time_s:.1f} s wall, {result.particle_steps_per_s / 1e6:.2f} M "
          f"particle-steps/s" + (f" ({result.reason})" if result.reason else ""))
    for key, value in summary["scene_figures"].items():
        if isinstance(value, (int, float)):
            print(f"  {key} = {value:.4g}")
    print(f"outputs in {out}/ (summary.json, timeseries.csv)")
    if recording is not None:
        print(f"recording {recording} (surfview replay {recording})")
    if result.status == watchdog.INTERRUPTED:
        return EXIT_INTERRUPTED
    if result.status != watchdog.COMPLETED:
        return EXIT_DIVERGED
    return EXIT_OK


def _resumed(args):
    """``run --resume DIR``: the checkpoint's configuration (to --duration, if given) and the
    checkpoint; a scene or --set given with it must resolve to the same configuration."""
    from .api import resume_checkpoint

    if args.out is not None and Path(args.out) != Path(args.resume):
        raise _config_error(f"--out {args.out} with --resume {args.resume}: a resumed run goes "
                            f"on in its own folder; leave --out out")
    overrides = _overrides(args) if (args.scene is not None or args.overrides) else None
    return resume_checkpoint(args.resume, args.scene, overrides, args.duration)


def _config_error(message: str):
    from .errors import ConfigError

    return ConfigError(message)


def cmd_serve(args) -> int:
    import signal
    import threading

    _load(args)  # bad input is refused before the viewer (viser, numba) is imported
    from .viewer.app import PortInUse, ViewerApp, is_loopback  # OpenMP threads sleep idle

    done = threading.Event()
    signal.signal(signal.SIGTERM, lambda *_: done.set())
    from .files import check_output_folder
    from .viewer.origin import OriginGuard

    if not 0 <= args.port <= 65535:
        print(f"error: --port {args.port}: a port is a number from 0 to 65535 (0: any free "
              f"port)", file=sys.stderr)
        return EXIT_BAD_INPUT
    check_output_folder(Path(args.out), "--out")
    if not 0 <= args.recording_limit < 1e7:
        print(f"error: --recording-limit {args.recording_limit:g}: give a size in MB from 0 "
              f"(no limit) up", file=sys.stderr)
        return EXIT_BAD_INPUT
    for origin in args.allowed_origins:
        try:
            OriginGuard.normalise_origin(origin)
        except ValueError as err:
            print(f"error: --allow-origin {err}", file=sys.stderr)
            return EXIT_BAD_INPUT
    from .scene.loader import parse_overrides

    try:
        overrides = parse_overrides(args.overrides)
        if args.recordings:
            overrides["run.recordings"] = str(args.recordings)
        app = ViewerApp(args.scene, overrides, host=args.host, port=args.port,
                        record=not args.no_record, out_root=Path(args.out), preset=args.preset,
                        allowed_origins=args.allowed_origins,
                        recording_limit_mb=args.recording_limit, threads=args.threads,
                        fresh=args.fresh)
    except PortInUse as err:
        print(f"error: {err}", file=sys.stderr)
        return EXIT_BAD_INPUT
    if not is_loopback(args.host):
        print(f"warning: serving on {args.host}: anyone who can reach this address can watch "
              f"and steer the run", file=sys.stderr)
    print(f"surfview serving {args.scene} at {app.url} (Ctrl-C to stop)", flush=True)
    try:
        while not done.wait(0.5):
            pass
    except KeyboardInterrupt:
        pass
    finally:
        app.stop()
    print(f"stopped; the run's outputs are in {app.output_dir}/", flush=True)
    return EXIT_OK


def cmd_sweep(args) -> int:
    from .scene.loader import parse_overrides
    from .sweeps.report import build_report
    from .sweeps.sweep import OutputFailed, RunInProgress, SweepProgress, execute, load_sweep

    overrides = parse_overrides(args.overrides)
    if args.no_record:
        overrides["run.record"] = False
    sweep = load_sweep(args.file, overrides)
    out = Path(args.out) if args.out else Path("sweeps-out") / sweep.name
    from .files import check_output_folder

    check_output_folder(out, "--out")
    print(f"sweep {sweep.name}: {len(sweep.points)} runs of {sweep.scene} into {out}/",
          flush=True)
    try:
        summaries = execute(sweep, out, workers=args.workers, scheduler=args.scheduler,
                            record=not args.no_record, progress=SweepProgress(),
                            batch=args.batch)
    except KeyboardInterrupt:
        print(f"\ninterrupted: finished runs are kept in {out}/runs/; run the same command "
              f"again to do the rest", file=sys.stderr)
        build_report(out)
        return EXIT_INTERRUPTED
    except RunInProgress as err:
        print(f"error: {err}", file=sys.stderr)
        return EXIT_BAD_INPUT
    except OutputFailed as err:
        print(f"\nerror: {err}; the sweep stopped, finished runs are kept in {out}/runs/ "
              f"and the same command resumes it", file=sys.stderr)
        return EXIT_BAD_INPUT
    files = build_report(out)
    statuses = {}
    for summary in summaries:
        statuses[summary.get("status")] = statuses.get(summary.get("status"), 0) + 1
    print("runs: " + ", ".join(f"{n} {status}" for status, n in statuses.items()))
    print("report: " + ", ".join(str(f) for f in files))
    return EXIT_OK


def cmd_report(args) -> int:
    from .sweeps.report import build_report

    folder = Path(args.dir)
    if not (folder / "sweep.json").is_file() and (folder / "summary.json").is_file():
        return _report_one_run(folder)
    if args.baseline and not (Path(args.baseline) / "sweep.json").is_file():
        print(f"error: --baseline {args.baseline}: no sweep.json there; give the output folder "
              f"of a finished sweep", file=sys.stderr)
        return EXIT_BAD_INPUT
    try:
        files = build_report(Path(args.dir), Path(args.baseline) if args.baseline else None)
    except FileNotFoundError as err:
        print(f"error: {err}", file=sys.stderr)
        return EXIT_BAD_INPUT
    from .sweeps.report import load_runs

    statuses: dict = {}
    for r in load_runs(Path(args.dir))[1]:
        status = (r["summary"] or {}).get("status", "not run")
        statuses[status] = statuses.get(status, 0) + 1
    print("runs: " + ", ".join(f"{n} {status}" for status, n in statuses.items()))
    print("report: " + ", ".join(str(f) for f in files))
    return EXIT_OK


def _report_one_run(folder: Path) -> int:
    """The report of one run's folder: its comparison with an experiment, where it has one."""
    from .record.outputs import read_summary
    from .sweeps.spheric2_report import is_spheric2, write_spheric2

    summary = read_summary(folder / "summary.json")
    if not is_spheric2(summary):
        print(f"error: {folder}: a single run has a report only when its scene compares with an "
              f"experiment (observe.experiment: spheric2); give a sweep's output folder "
              f"otherwise", file=sys.stderr)
        return EXIT_BAD_INPUT
    files = write_spheric2(folder, [{"point": {}, "summary": summary, "dir": folder}])
    if not files:
        print(f"error: {folder}: no samples in timeseries.csv to compare", file=sys.stderr)
        return EXIT_BAD_INPUT
    print("report: " + ", ".join(str(f) for f in files))
    return EXIT_OK


def cmd_replay(args) -> int:
    """Open a recording in the rerun viewer (the binary ships in the rerun-sdk wheel)."""
    import os
    import subprocess

    path = Path(args.file)
    if not path.is_file():
        print(f"error: {path}: no such recording (surfview run writes them to recordings/)",
              file=sys.stderr)
        return EXIT_BAD_INPUT
    if path.suffix != ".rrd":
        print(f"error: {path}: not a rerun recording (.rrd)", file=sys.stderr)
        return EXIT_BAD_INPUT
    from .record.recorder import repair_recording, rerun_command

    try:
        note = repair_recording(path)  # a recording of a run killed outright has no footer
    except RuntimeError as err:  # a live run's file, too: it is left alone
        print(f"error: {err}", file=sys.stderr)
        return EXIT_BAD_INPUT
    except OSError as err:
        print(f"error: {path}: {err.strerror or err}", file=sys.stderr)
        return EXIT_BAD_INPUT
    if note:
        print(note, flush=True)
    if args.repair:
        if not note:
            print(f"{path} verifies; nothing to repair", flush=True)
        return EXIT_OK
    command = rerun_command()
    if args.web:
        return subprocess.call([*command, "--web-viewer", str(path)])
    headless = sys.platform.startswith("linux") and not (os.environ.get("DISPLAY")
                                                         or os.environ.get("WAYLAND_DISPLAY"))
    if headless:
        print(f"error: no display here (DISPLAY and WAYLAND_DISPLAY are unset), so the rerun "
              f"viewer cannot open a window; serve it to a browser instead:\n"
              f"  surfview replay --web {path}", file=sys.stderr)
        return EXIT_BAD_INPUT
    return subprocess.call([*command, str(path)])


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="surfview", description=__doc__.splitlines()[0])
    parser.add_argument("-v", "--verbose", action="store_true", help="log debug messages")
    sub = parser.add_subparsers(dest="command", required=True)

    p = sub.add_parser("scenes", help="list the bundled scenes")
    p.set_defaults(func=cmd_scenes)

    p = sub.add_parser("config", help="print a scene's fully resolved configuration as YAML")
    _add_scene_args(p)
    _add_preset_arg(p)
    p.add_argument("--describe", action="store_true",
                   help="add unit, range and meaning of each key")
    p.set_defaults(func=cmd_config)

    p = sub.add_parser("check", help="particle counts and time-step limits; exit 2 if not runnable")
    _add_scene_args(p)
    _add_preset_arg(p)
    p.set_defaults(func=cmd_check)

    p = sub.add_parser("run", help="run a scene headless and write its outputs")
    _add_scene_args(p, optional=True)
    _add_preset_arg(p)
    p.add_argument("--resume", metavar="DIR",
                   help="go on with the run in DIR from its checkpoint to its duration "
                   "(--duration: to another); a scene and --set, if given, must be its own")
    p.add_argument("--duration", type=float, metavar="SECONDS",
                   help="simulated time (run.duration)")
    p.add_argument("--out", metavar="DIR", help="output folder (default runs/<scene>-<UTC time>)")
    p.add_argument("--no-record", action="store_true", help="do not write a rerun recording")
    p.add_argument("--recordings", metavar="DIR",
                   help="folder of the recording (run.recordings, default recordings/)")
    p.add_argument("--allow-unstable", action="store_true",
                   help="run a fixed time step even above its stability limit")
    p.add_argument("--threads", type=int, metavar="N", help="numba threads (default: all cores)")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    _add_backend_arg(p, fresh=True)
    p.set_defaults(func=cmd_run)

    p = sub.add_parser("serve", help="the live viewer in the browser (default scene: surf)")
    p.add_argument("scene", nargs="?", default="surf",
                   help="a bundled scene name or a YAML file (default: surf)")
    p.add_argument("--set", dest="overrides", action="append", default=[], metavar="KEY=VALUE",
                   help="override a dotted key (repeatable)")
    p.add_argument("--host", default="127.0.0.1",
                   help="address to bind (default 127.0.0.1: this machine only)")
    p.add_argument("--port", type=int, default=8080, help="port (default 8080); taken: exit 2")
    _add_preset_arg(p)
    p.add_argument("--out", default="runs", metavar="DIR",
                   help="folder for the runs' outputs (default runs/)")
    p.add_argument("--no-record", action="store_true", help="do not write rerun recordings")
    p.add_argument("--recordings", metavar="DIR",
                   help="folder of the recordings (run.recordings, default recordings/)")
    p.add_argument("--threads", type=int, metavar="N", help="numba threads (default: all cores)")
    p.add_argument("--recording-limit", type=float, default=500.0, metavar="MB",
                   help="past this size a run's recording stops taking fluid frames and keeps "
                   "the metrics (default 500; 0: no limit; a scene's run.recording_limit_mb "
                   "wins)")
    p.add_argument("--allow-origin", dest="allowed_origins", action="append", default=[],
                   metavar="URL", help="another web origin (scheme://host[:port]) whose pages "
                   "may connect, for a page that embeds the viewer (repeatable; by default "
                   "only the viewer's own page may)")
    _add_backend_arg(p, fresh=True)
    p.set_defaults(func=cmd_serve)

    p = sub.add_parser("sweep", help="many headless runs over a grid of keys (resumable)")
    p.add_argument("file", help="a sweep file, e.g. sweeps/table1.yaml")
    p.add_argument("--set", dest="overrides", action="append", default=[], metavar="KEY=VALUE",
                   help="an override for every run, e.g. --set run.duration=0.5 (repeatable)")
    p.add_argument("--out", metavar="DIR", help="output folder (default sweeps-out/<name>)")
    p.add_argument("--workers", type=int, default=1,
                   help="worker processes (default 1; each gets cores/workers numba threads)")
    p.add_argument("--scheduler", metavar="ADDRESS",
                   help="a Dask scheduler, tcp://HOST:PORT, to run on instead of locally")
    p.add_argument("--no-record", action="store_true", help="no rerun recordings")
    p.add_argument("--batch", type=int, metavar="N",
                   help="on the cuda backend, runs stepped together on the GPU, N at most per "
                   "batch (default: every run that shares the scene's physics and domain, up "
                   "to 64; 1: one run after another)")
    _add_backend_arg(p)
    p.set_defaults(func=cmd_sweep)

    p = sub.add_parser("report", help="rebuild a sweep's report from its finished runs, or "
                       "compare one spheric2 run with the experiment")
    p.add_argument("dir", help="the sweep's output folder, or one run's (spheric2)")
    p.add_argument("--baseline", metavar="DIR",
                   help="another sweep's output folder whose best setting comparison.md shows "
                   "(default: the sweep file's baseline)")
    p.set_defaults(func=cmd_report)

    p = sub.add_parser("replay", help="open a recording (.rrd) in the rerun viewer")
    p.add_argument("file", help="a recording, e.g. recordings/surf-...rrd")
    p.add_argument("--web", action="store_true",
                   help="serve rerun's web viewer instead of opening a window")
    p.add_argument("--repair", action="store_true",
                   help="only make a recording cut off by a kill readable (replay does it "
                   "first anyway) and exit")
    p.set_defaults(func=cmd_replay)
    return parser


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    if getattr(args, "backend", None):  # the same key a scene or --set would name
        args.overrides.append(f"physics.backend={args.backend}")
    logging.basicConfig(level=logging.DEBUG if args.verbose else logging.WARNING,
                        format="%(levelname)s %(name)s: %(message)s")
    from .errors import ConfigError
    from .interrupts import sigterm_as_interrupt
    from .simulation.timestep import UnstableTimeStep

    sigterm_as_interrupt()  # (serve sets its own: it stops the viewer's run from its loop)
    try:
        return args.func(args)
    except (ConfigError, UnstableTimeStep) as err:
        print(f"error: {err}", file=sys.stderr)
        return EXIT_BAD_INPUT
    except KeyboardInterrupt:
        print("interrupted", file=sys.stderr)
        return EXIT_INTERRUPTED
    except BrokenPipeError:  # `surfview check surf | head`: the reader left, nothing is wrong
        import os

        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return EXIT_OK
    except OSError as err:  # an output that cannot be written before any step was taken
        if err.errno not in _OUTPUT_ERRNOS:
            raise
        from .simulation.watchdog import output_failure

        print(f"error: {output_failure(err).reason}", file=sys.stderr)
        return EXIT_BAD_INPUT


# a file system that refuses a write: full, over quota, read-only, not ours, past ulimit -f
_OUTPUT_ERRNOS = {errno.ENOSPC, errno.EDQUOT, errno.EROFS, errno.EACCES, errno.EPERM,
                  errno.EFBIG}


if __name__ == "__main__":
    sys.exit(main())
