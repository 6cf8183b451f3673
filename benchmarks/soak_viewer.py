"""Soak test of the live viewer: tabs that come and go, sliders that move, for minutes.

    python benchmarks/soak_viewer.py [--minutes 10] [--scene surf] [--set KEY=VALUE ...]
                                     [--chromium /usr/bin/chromium] [--json FILE]

``surfview serve``'s app runs in this process (no recording). A headless Chromium keeps one to
three tabs on the page: every few seconds it opens a tab or closes the oldest, and moves the
sigma slider of one of them between 8 and 12 (the run stays on the wave). Measured: the run's
steps per second over the first and the last minute, this process's resident memory after the
first minute and at the end, its threads and open sockets before the first tab, after the
first minute and at the end (once the tabs are closed), whether the run kept stepping, how
many tabs were open on average in the first and the last minute (each tab renders on the same
cores as the stepper), how many slider moves the page did not take within 10 s, how long the
ones it took needed, and the frames a second the newest tab rendered before each move. Not a
test (it takes minutes); docs/performance.md quotes its figures.
"""

from __future__ import annotations

import argparse
import json
import pathlib
import random
import socket
import statistics
import sys
import time

# the number box of the sigma slider
SIGMA_BOX = ("xpath=//label[normalize-space(.)='σ (weight shift gain)']"
             "/ancestor::div[contains(@class,'mantine-Flex-root')][1]"
             "//input[contains(@class,'NumberInput-input')]")
# the frames a tab renders a second, counted over 2 s of requestAnimationFrame callbacks
FRAMES_PER_SECOND = """() => new Promise(done => {
    let frames = 0;
    const start = performance.now();
    function tick() {
        frames++;
        if (performance.now() - start < 2000) requestAnimationFrame(tick);
        else done(frames / ((performance.now() - start) / 1000));
    }
    requestAnimationFrame(tick);
})"""


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--minutes", type=float, default=10.0)
    parser.add_argument("--scene", default="surf")
    parser.add_argument("--set", dest="overrides", action="append", default=[])
    parser.add_argument("--chromium", default="/usr/bin/chromium")
    parser.add_argument("--json", metavar="FILE")
    args = parser.parse_args()

    import psutil
    from playwright.sync_api import sync_playwright

    from surfview.viewer.app import ViewerApp

    me = psutil.Process()
    app = ViewerApp(args.scene, args.overrides, port=free_port(), record=False,
                    out_root=pathlib.Path("/tmp/surfview-soak-runs"))
    rng = random.Random(1)
    marks: list[tuple[float, int, int]] = []  # (wall, steps, tabs open)
    figures: dict = {}
    try:
        while app.live.sim is None or app.live.steps < 20:
            time.sleep(0.1)
        figures["threads_before_any_tab"] = me.num_threads()
        figures["sockets_before_any_tab"] = len(me.net_connections())
        start = time.monotonic()
        end = start + 60.0 * args.minutes
        with sync_playwright() as p:
            browser = p.chromium.launch(executable_path=args.chromium)
            pages: list = []
            opened = closed = moved = refused = 0
            fills: list[float] = []  # seconds a slider move took the page to take
            frames: list[float] = []  # the newest tab's frames rendered a second, before a move
            figures["particles_at_start"] = app.live.sim.state.n
            while time.monotonic() < end:
                now = time.monotonic()
                marks.append((now, app.live.steps, len(pages)))
                if "rss_after_1_min_mb" not in figures and now - start >= 60:
                    figures["rss_after_1_min_mb"] = me.memory_info().rss / 1e6
                    figures["threads_after_1_min"] = me.num_threads()
                    figures["sockets_after_1_min"] = len(me.net_connections())
                if len(pages) < 1 or (len(pages) < 3 and rng.random() < 0.5):
                    page = browser.new_page(viewport={"width": 1024, "height": 700})
                    page.goto(app.url)
                    page.get_by_text("Connected").first.wait_for(timeout=60_000)
                    pages.append(page)
                    opened += 1
                else:
                    pages.pop(0).close()
                    closed += 1
                if pages:
                    box = pages[-1].locator(SIGMA_BOX).first
                    try:
                        frames.append(pages[-1].evaluate(FRAMES_PER_SECOND))
                        began = time.perf_counter()
                        box.fill(f"{rng.uniform(8, 12):.2f}", timeout=10_000)
                        box.press("Enter")
                        fills.append(time.perf_counter() - began)
                        moved += 1
                    except Exception as err:  # a slider that did not answer is a finding
                        refused += 1
                        print(f"slider: {err}", file=sys.stderr)
                pages[-1].wait_for_timeout(rng.uniform(2000, 5000)) if pages else time.sleep(3)
            for page in pages:
                page.close()
            browser.close()
        time.sleep(5)  # the server lets the closed connections go
        marks.append((time.monotonic(), app.live.steps, 0))
        first = [m for m in marks if m[0] - start <= 60]
        last = [m for m in marks if m[0] >= marks[-1][0] - 60]

        def rate(window):
            (w0, s0, _), (w1, s1, _) = window[0], window[-1]
            return (s1 - s0) / (w1 - w0) if w1 > w0 else float("nan")

        def tabs(window):  # the stepper shares the cores with every tab that renders
            return sum(m[2] for m in window) / len(window)

        figures.update(
            minutes=args.minutes, tabs_opened=opened, tabs_closed=closed, slider_moves=moved,
            slider_moves_not_taken=refused,
            slider_move_seconds_median=statistics.median(fills) if fills else None,
            slider_move_seconds_max=max(fills) if fills else None,
            page_frames_per_s_median=statistics.median(frames) if frames else None,
            steps_per_s_first_minute=rate(first), steps_per_s_last_minute=rate(last),
            tabs_open_first_minute=tabs(first), tabs_open_last_minute=tabs(last[:-1] or last),
            particles_at_end=app.live.sim.state.n if app.live.sim is not None else None,
            rss_end_mb=me.memory_info().rss / 1e6, threads_end=me.num_threads(),
            sockets_end=len(me.net_connections()), status=app.live.status,
            still_stepping=app.live.running and app.live.status in ("running", "relaxing"))
        if "rss_after_1_min_mb" in figures:
            figures["rss_growth_after_1_min_percent"] = 100 * (
                figures["rss_end_mb"] / figures["rss_after_1_min_mb"] - 1)
    finally:
        app.stop()
    print(json.dumps(figures, indent=2))
    if args.json:
        pathlib.Path(args.json).write_text(json.dumps(figures, indent=2))


if __name__ == "__main__":
    main()
