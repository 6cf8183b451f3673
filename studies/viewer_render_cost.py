"""What a browser without a GPU pays to draw the viewer's scene, and what that does to its inputs.

    python studies/viewer_render_cost.py [--scene surf] [--tabs 1] [--fills 6]
                                         [--chromium /usr/bin/chromium]

The viewer runs in this process; a headless Chromium (Debian's, rendering in software on the
cores the stepper uses) opens ``--tabs`` pages of it. For each way of drawing the scene, with
the run stepping, the newest page's frames per second (``requestAnimationFrame`` callbacks over
3 s) and how long Playwright's ``fill`` of the sigma box takes, ``--fills`` times:

- ``shadows, environment map, round points``: viser's default lights (they cast shadows), its
  default environment map, the fluid drawn as circles (the viewer's drawing before);
- ``no shadows, no environment map``: the lights without shadows, no environment map (what
  the viewer draws);
- ``square points``: that, with the fluid drawn as squares;
- ``no wall surfaces``: the walls' and ramp's translucent surfaces hidden, round or square
  points;
- ``run paused``: as the viewer draws (no shadows or environment map, round points, the walls
  shown: :class:`surfview.viewer.app.ViewerApp`), with no scene updates.

Every scene update keeps viser's page drawing for 250 ms, so while the run steps the page
draws continuously and each input waits for frames: what a frame costs is what an input waits.
"""

from __future__ import annotations

import argparse
import socket
import statistics
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent.parent / "benchmarks"))

from soak_viewer import FRAMES_PER_SECOND, SIGMA_BOX  # noqa: E402

# name: (shadows and environment map, round fluid points, wall surfaces shown, run stepping)
VARIANTS = {
    "shadows, environment map, round points": (True, True, True, True),
    "no shadows, no environment map (the viewer)": (False, True, True, True),
    "square points": (False, False, True, True),
    "no wall surfaces, round points": (False, True, False, True),
    "no wall surfaces, square points": (False, False, False, True),
    "the viewer, run paused": (False, True, True, False),
}


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def draw_as(app, variant: str) -> None:
    """Set the scene's lights, environment map, point shape and wall surfaces for a variant."""
    lit, round_points, walls, stepping = VARIANTS[variant]
    scene = app.server.scene
    scene.configure_default_lights(enabled=True, cast_shadow=lit)
    scene.configure_environment_map("warehouse" if lit else None)
    app.fluid_cloud.point_shape = "circle" if round_points else "square"
    for name, handle in list(scene._handle_from_node_name.items()):
        if name.startswith("/walls"):
            handle.visible = walls
    if stepping:
        app.live.resume()
    else:
        app.live.pause()


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--scene", default="surf")
    parser.add_argument("--tabs", type=int, default=1)
    parser.add_argument("--fills", type=int, default=6)
    parser.add_argument("--chromium", default="/usr/bin/chromium")
    args = parser.parse_args()

    from playwright.sync_api import sync_playwright

    from surfview.viewer.app import ViewerApp

    app = ViewerApp(args.scene, [], port=free_port(), record=False,
                    out_root=Path("/tmp/surfview-render-cost-runs"))
    try:
        while app.live.sim is None or app.live.steps < 20:
            time.sleep(0.1)
        with sync_playwright() as p:
            browser = p.chromium.launch(executable_path=args.chromium)
            pages = []
            for _ in range(args.tabs):
                page = browser.new_page(viewport={"width": 1024, "height": 700})
                page.goto(app.url)
                page.get_by_text("Connected").first.wait_for(timeout=60_000)
                pages.append(page)
            page = pages[-1]
            box = page.locator(SIGMA_BOX).first
            print(f"{args.scene}, {args.tabs} tab(s) of 1024 x 700, stepper on "
                  f"{app.live.numba_threads} thread(s)")
            print(f"{'drawing':44s} {'frames/s':>8s} {'fill s, median':>15s} {'max':>6s}")
            for variant in VARIANTS:
                draw_as(app, variant)
                page.wait_for_timeout(3000)  # the change drawn, the page settled
                frames = page.evaluate(FRAMES_PER_SECOND)
                fills = []
                for k in range(args.fills):
                    began = time.perf_counter()
                    box.fill(f"{9 + 0.1 * k:.2f}", timeout=60_000)
                    box.press("Enter")
                    fills.append(time.perf_counter() - began)
                    page.wait_for_timeout(1500)
                print(f"{variant:44s} {frames:>8.1f} {statistics.median(fills):>15.2f} "
                      f"{max(fills):>6.2f}")
            browser.close()
    finally:
        app.stop()


if __name__ == "__main__":
    main()
