"""The live viewer's cost: frames delivered to a browser, and stepping speed beside headless.

    python benchmarks/viewer.py [--scene surf] [--preset live] [--seconds 20]
                                [--set KEY=VALUE ...] [--threads N]
                                [--chromium /usr/bin/chromium] [--json FILE]

Three measurements on the same scene, one after the other, each over ``--seconds`` of wall
time after the first steps (JIT compile excluded):

1. headless: the run loop alone (what ``surfview run`` does: several steps to a compiled
   call), particle-steps per second;
2. viewer, no client: the viewer's publisher running, nobody connected;
3. viewer, one client: a headless Chromium (Debian's, driven by Playwright) on the page.
   Frames delivered are the point-cloud updates the page received over its websocket, per
   second; the stepping speed is the stepper's own over the same window.

Each case runs in a process of its own: numba's OpenMP thread pool belongs to the thread that
first ran a parallel kernel, and a second pool in the same process (headless stepping in the main
thread, then the viewer's stepper thread) slows both by about a quarter on two cores. `surfview
serve` steps only in its stepper thread.

Chromium renders in software here (no GPU) on the same two cores as the stepper, so case 3
measures the worst case of a browser on the simulating machine. ``--threads N`` steps every
case on N numba threads; without it the viewer chooses (a core left to a browser on this
machine while one is connected, ``surfview.viewer.app.threads_for_clients``), and each case
reports the threads it stepped with.
"""

from __future__ import annotations

import argparse
import base64
import contextlib
import json
import socket
import subprocess
import sys
import time

from surfview.scene.loader import load_scene
from surfview.scene.presets import with_preset
from surfview.simulation import loop
from surfview.simulation.loop import run
from surfview.simulation.simulation import Simulation
from surfview.simulation.threads import use_numba_threads


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


class Timer:
    """A run control that lets the loop step until a wall-clock window has passed."""

    def __init__(self, warmup_steps: int, seconds: float):
        self.warmup_steps, self.seconds = warmup_steps, seconds
        self.start = None

    def steps_until_due(self, sim: Simulation) -> int:
        # compiled calls as long as a headless run's (`surfview run` has no control)
        return loop.MAX_STEPS_PER_CALL

    def between_steps(self, sim: Simulation) -> bool:
        if self.start is None and sim.steps >= self.warmup_steps:
            self.start = (time.perf_counter(), sim.particle_steps, sim.time)
        if self.start is not None and time.perf_counter() - self.start[0] >= self.seconds:
            self.end = (time.perf_counter(), sim.particle_steps, sim.time)
            return False
        return True

    def rates(self) -> tuple[float, float]:
        (w0, p0, t0), (w1, p1, t1) = self.start, self.end
        return (p1 - p0) / (w1 - w0), (t1 - t0) / (w1 - w0)


def headless(scene: str, overrides: list[str], seconds: float, threads: int | None,
             preset: str = "scene") -> dict:
    use_numba_threads(threads)
    sim = Simulation(load_scene(scene, with_preset(preset, overrides)))
    timer = Timer(20, seconds)
    run(sim, float("inf"), [], control=timer)
    rate, rtf = timer.rates()
    return {"particle_steps_per_s": rate, "real_time_factor": rtf, "particles": sim.state.n}


def windowed(live, seconds: float) -> tuple[float, float]:
    """The live run's particle-steps/s and real-time factor over ``seconds`` from now."""
    w0, p0, t0 = time.perf_counter(), live.sim.particle_steps, live.sim.time
    time.sleep(seconds)
    w1, p1, t1 = time.perf_counter(), live.sim.particle_steps, live.sim.time
    return (p1 - p0) / (w1 - w0), (t1 - t0) / (w1 - w0)


ZSTD_MAGIC = b"\x28\xb5\x2f\xfd"  # viser sends its messages zstd-compressed


def updates_the_fluid_cloud(payload: bytes) -> bool:
    """Whether a websocket message from viser updates the fluid's point cloud: its
    decompressed body names the ``/fluid`` node and its ``points``."""
    import zstandard

    start = payload.find(ZSTD_MAGIC)
    if start < 0:
        return False
    try:
        body = zstandard.ZstdDecompressor().decompressobj().decompress(payload[start:])
    except zstandard.ZstdError:
        return False
    return b"/fluid" in body and b"points" in body


def count_websocket_frames(page) -> list[float]:
    """Arrival times of the websocket messages that update the fluid's point cloud
    (:func:`updates_the_fluid_cloud`). Telling them by size alone does not work: the live
    preview's cloud (about 700 points) is smaller than other messages, and at the scene's h
    other messages are as large. viser's client keeps its websocket in a web worker, out of
    Playwright's sight, so the worker is attached through the DevTools protocol and its
    Network events are read."""
    arrivals: list[float] = []
    cdp = page.context.new_cdp_session(page)

    def attached(event):
        for i, method in enumerate(("Network.enable", "Runtime.runIfWaitingForDebugger")):
            cdp.send("Target.sendMessageToTarget", {
                "sessionId": event["sessionId"],
                "message": json.dumps({"id": i + 1, "method": method})})

    def received(event):
        message = json.loads(event["message"])
        if message.get("method") == "Network.webSocketFrameReceived":
            payload = message["params"]["response"]["payloadData"]  # base64 for binary
            if updates_the_fluid_cloud(base64.b64decode(payload)):
                arrivals.append(time.perf_counter())

    cdp.on("Target.attachedToTarget", attached)
    cdp.on("Target.receivedMessageFromTarget", received)
    cdp.send("Target.setAutoAttach", {"autoAttach": True, "waitForDebuggerOnStart": True,
                                      "flatten": False})
    return arrivals


def viewer(scene: str, overrides: list[str], seconds: float, chromium: str | None,
           threads: int | None, preset: str = "scene") -> dict:
    from surfview.viewer.app import ViewerApp

    app = ViewerApp(scene, overrides, port=free_port(), record=False, threads=threads,
                    preset=preset,
                    out_root=__import__("pathlib").Path("/tmp/surfview-bench-runs"))
    try:
        while app.live.sim is None or app.live.steps < 20:
            time.sleep(0.05)
        sent0 = app.frames_sent  # nobody connected: the publisher idles
        rate, rtf = windowed(app.live, seconds)
        out = {"no_client": {"particle_steps_per_s": rate, "real_time_factor": rtf,
                             "threads": app.live.numba_threads,
                             "frames_published_per_s": (app.frames_sent - sent0) / seconds}}
        if chromium:
            from playwright.sync_api import sync_playwright

            with sync_playwright() as p:
                browser = p.chromium.launch(executable_path=chromium,
                                            args=["--use-gl=swiftshader",
                                                  "--enable-unsafe-swiftshader"])
                page = browser.new_page(viewport={"width": 1280, "height": 720})
                received = count_websocket_frames(page)
                page.goto(app.url)
                page.get_by_text("Connected").first.wait_for(timeout=60_000)
                page.wait_for_timeout(3000)  # the page's first scene build
                w0, p0, t0 = time.perf_counter(), app.live.sim.particle_steps, app.live.sim.time
                page.wait_for_timeout(seconds * 1000)  # Playwright delivers events meanwhile
                w1, p1, t1 = time.perf_counter(), app.live.sim.particle_steps, app.live.sim.time
                threads = app.live.numba_threads  # (with the page still connected)
                frames = sum(1 for t in received if w0 <= t <= w1)
                page.close()
                browser.close()
            out["one_client"] = {"particle_steps_per_s": (p1 - p0) / (w1 - w0),
                                 "real_time_factor": (t1 - t0) / (w1 - w0),
                                 "frames_delivered_per_s": frames / (w1 - w0),
                                 "threads": threads}
        return out
    finally:
        app.stop()


def in_subprocess(case: str, args) -> dict:
    command = [sys.executable, __file__, "--case", case, "--scene", args.scene,
               "--seconds", str(args.seconds), "--chromium", args.chromium,
               "--preset", args.preset]
    if args.threads:
        command += ["--threads", str(args.threads)]
    for item in args.overrides:
        command += ["--set", item]
    out = subprocess.run(command, capture_output=True, text=True, check=True)
    return json.loads(out.stdout.strip().splitlines()[-1])


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--scene", default="surf")
    parser.add_argument("--preset", default="scene",
                        help="as surfview serve --preset (live: the viewer's preview)")
    parser.add_argument("--seconds", type=float, default=20.0)
    parser.add_argument("--set", dest="overrides", action="append", default=[])
    parser.add_argument("--chromium", default="/usr/bin/chromium",
                        help="browser for the one-client case ('' to skip it)")
    parser.add_argument("--threads", type=int,
                        help="numba threads of the stepper in every case (default: all cores)")
    parser.add_argument("--json", metavar="FILE")
    parser.add_argument("--case", choices=("headless", "viewer"), help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.case == "headless":
        print(json.dumps(headless(args.scene, args.overrides, args.seconds, args.threads,
                                  args.preset)))
        return
    if args.case == "viewer":
        with contextlib.redirect_stdout(sys.stderr):  # viser's banner
            out = viewer(args.scene, args.overrides, args.seconds, args.chromium or None,
                         args.threads, args.preset)
        print(json.dumps(out))
        return
    result = {"scene": args.scene, "preset": args.preset, "overrides": args.overrides,
              "headless": in_subprocess("headless", args)}
    result.update(in_subprocess("viewer", args))
    base = result["headless"]["particle_steps_per_s"]
    print(f"scene {args.scene} --preset {args.preset} {' '.join(args.overrides)}, "
          f"{result['headless']['particles']} "
          f"particles, {args.seconds:g} s windows, {args.threads or 'all'} threads")
    print(f"  headless            {base / 1e6:6.2f} M particle-steps/s, real-time factor "
          f"{result['headless']['real_time_factor']:.3f}")
    for case in ("no_client", "one_client"):
        if case not in result:
            continue
        r = result[case]
        fps = r.get("frames_delivered_per_s", r.get("frames_published_per_s"))
        what = "delivered" if "frames_delivered_per_s" in r else "published"
        print(f"  viewer, {case.replace('_', ' '):10s} {r['particle_steps_per_s'] / 1e6:6.2f} M "
              f"particle-steps/s ({100 * r['particle_steps_per_s'] / base:.0f} % of headless), "
              f"real-time factor {r['real_time_factor']:.3f}, {fps:.1f} frames/s {what}, "
              f"{r['threads']} threads")
    if args.json:
        with open(args.json, "w") as f:
            json.dump(result, f, indent=2)


if __name__ == "__main__":
    main()
