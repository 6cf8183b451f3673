"""The live viewer's cost: frames delivered to a browser, and stepping speed beside headless.

    python benchmarks/viewer.py [--scene surf] [--seconds 20] [--set KEY=VALUE ...]
                                [--chromium /usr/bin/chromium] [--json FILE]

Three measurements on the same scene, one after the other, each over ``--seconds`` of wall
time after the first steps (JIT compile excluded):

1. headless: the run loop alone (what ``surfview run`` does), particle-steps per second;
2. viewer, no client: the viewer's publisher running, nobody connected;
3. viewer, one client: a headless Chromium (Debian's, driven by Playwright) on the page.
   Frames delivered are the point-cloud updates the page received over its websocket, per
   second; the stepping speed is the stepper's own over the same window.

Chromium renders in software here (no GPU) on the same two cores as the stepper, so case 3
measures the worst case of a browser on the simulating machine.
"""

from __future__ import annotations

import argparse
import json
import socket
import threading
import time

from surfview.run.loop import Simulation, run
from surfview.scene.loader import load_scene


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


class Timer:
    """A run control that lets the loop step until a wall-clock window has passed."""

    def __init__(self, warmup_steps: int, seconds: float):
        self.warmup_steps, self.seconds = warmup_steps, seconds
        self.start = None

    def between_steps(self, sim: Simulation) -> bool:
        if sim.steps == self.warmup_steps:
            self.start = (time.perf_counter(), sim.particle_steps, sim.time)
        if self.start is not None and time.perf_counter() - self.start[0] >= self.seconds:
            self.end = (time.perf_counter(), sim.particle_steps, sim.time)
            return False
        return True

    def rates(self) -> tuple[float, float]:
        (w0, p0, t0), (w1, p1, t1) = self.start, self.end
        return (p1 - p0) / (w1 - w0), (t1 - t0) / (w1 - w0)


def headless(scene: str, overrides: list[str], seconds: float) -> dict:
    sim = Simulation(load_scene(scene, overrides))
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


def viewer(scene: str, overrides: list[str], seconds: float, chromium: str | None) -> dict:
    from surfview.viewer.app import ViewerApp

    app = ViewerApp(scene, overrides, port=free_port(), record=False,
                    out_root=__import__("pathlib").Path("/tmp/surfview-bench-runs"))
    try:
        while app.live.sim is None or app.live.steps < 20:
            time.sleep(0.05)
        sent0 = app.frames_sent
        rate, rtf = windowed(app.live, seconds)
        out = {"no_client": {"particle_steps_per_s": rate, "real_time_factor": rtf,
                             "frames_published_per_s": (app.frames_sent - sent0) / seconds}}
        if chromium:
            from playwright.sync_api import sync_playwright

            received = []
            lock = threading.Lock()
            with sync_playwright() as p:
                browser = p.chromium.launch(executable_path=chromium,
                                            args=["--use-gl=swiftshader",
                                                  "--enable-unsafe-swiftshader"])
                page = browser.new_page(viewport={"width": 1280, "height": 720})

                def on_ws(ws):
                    def on_frame(payload):
                        # the fluid cloud's update is by far the largest message of a frame
                        if isinstance(payload, (bytes, bytearray)) and len(payload) > 20_000:
                            with lock:
                                received.append(time.perf_counter())
                    ws.on("framereceived", on_frame)

                page.on("websocket", on_ws)
                page.goto(app.url)
                page.get_by_text("Connected").first.wait_for(timeout=60_000)
                time.sleep(3.0)  # the page's first scene build
                w0 = time.perf_counter()
                rate, rtf = windowed(app.live, seconds)
                with lock:
                    frames = sum(1 for t in received if t >= w0)
                page.close()
                browser.close()
            out["one_client"] = {"particle_steps_per_s": rate, "real_time_factor": rtf,
                                 "frames_delivered_per_s": frames / seconds}
        return out
    finally:
        app.stop()


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--scene", default="surf")
    parser.add_argument("--seconds", type=float, default=20.0)
    parser.add_argument("--set", dest="overrides", action="append", default=[])
    parser.add_argument("--chromium", default="/usr/bin/chromium",
                        help="browser for the one-client case ('' to skip it)")
    parser.add_argument("--json", metavar="FILE")
    args = parser.parse_args()
    result = {"scene": args.scene, "overrides": args.overrides,
              "headless": headless(args.scene, args.overrides, args.seconds)}
    result.update(viewer(args.scene, args.overrides, args.seconds, args.chromium or None))
    base = result["headless"]["particle_steps_per_s"]
    print(f"scene {args.scene} {' '.join(args.overrides)}, {result['headless']['particles']} "
          f"particles, {args.seconds:g} s windows")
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
              f"{fps:.1f} frames/s {what}")
    if args.json:
        with open(args.json, "w") as f:
            json.dump(result, f, indent=2)


if __name__ == "__main__":
    main()
