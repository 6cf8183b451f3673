"""The live viewer as a person meets it: a real headless Chromium on the served page.

The browser is Debian's ``chromium`` driven by Playwright; without it the tests skip with the
reason on a user's machine, and fail under CI (``CI=true``), where ``.ci/run`` installs it. The
viewer runs in this process, so that the tests can assert on the simulation's own state (the
values the running controller uses), not on what a widget displays.
"""

from __future__ import annotations

import json
import math
import os
import signal
import socket
import subprocess
import sys
import time
from contextlib import contextmanager
from io import BytesIO
from pathlib import Path

import numpy as np
import pytest
from helpers import REPO, restore_sigint, rrd_verify, running_under_ci
from PIL import Image

from surfview.control.weight_shift import PidShift
from surfview.errors import ConfigError

CHROMIUM = os.environ.get("SURFVIEW_CHROMIUM", "/usr/bin/chromium")


def _require_browser():
    missing = []
    if not Path(CHROMIUM).exists():
        missing.append(f"no Chromium at {CHROMIUM} (apt-get install chromium)")
    try:
        import playwright.sync_api  # noqa: F401
    except ImportError:
        missing.append("Playwright's Python package is not installed (pip install -e '.[test]')")
    if missing:
        reason = "; ".join(missing)
        if running_under_ci():
            pytest.fail(f"browser tests cannot run under CI: {reason}")
        pytest.skip(reason)


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def port_is_free(port: int) -> bool:
    with socket.socket() as s:
        try:
            s.bind(("127.0.0.1", port))
            return True
        except OSError:
            return False


def wait_for(predicate, timeout: float = 60.0, what: str = "condition"):
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        value = predicate()
        if value:
            return value
        time.sleep(0.05)
    raise AssertionError(f"timed out after {timeout} s waiting for {what}")


def wait_until_serving(server: subprocess.Popen, timeout: float = 120.0) -> str:
    """Read a `surfview serve` child's output up to its "surfview serving URL" line."""
    line = ""
    end = time.monotonic() + timeout
    while time.monotonic() < end and "surfview serving" not in line:
        line = server.stdout.readline()
        assert line or server.poll() is None, "serve exited early"
    return line


@pytest.fixture(scope="module")
def browser():
    _require_browser()
    from playwright.sync_api import sync_playwright

    with sync_playwright() as p:
        b = p.chromium.launch(executable_path=CHROMIUM,
                              args=["--use-gl=swiftshader", "--enable-unsafe-swiftshader"])
        yield b
        b.close()


# The viewers in this process step on one numba thread (``surfview serve --threads 1``), so
# that the browser drawing them has the other core.
THREADS = 1


@pytest.fixture(scope="module")
def app(browser, tmp_path_factory):
    from surfview.viewer.app import ViewerApp

    viewer = ViewerApp("surf", [], port=free_port(), out_root=tmp_path_factory.mktemp("runs"),
                       record=False, threads=THREADS)
    wait_for(lambda: viewer.live.sim is not None and viewer.live.steps > 5, 120,
             "the first steps of the run")
    assert viewer.live.numba_threads == THREADS  # the stepping thread's own count
    # between the tests the run waits paused (a paused run still serves the frames and the
    # changes it is asked for); a test that needs it stepping says so (``stepping``)
    viewer.live.pause()
    yield viewer
    viewer.stop()


@contextmanager
def stepping(app):
    """The module's run stepping for the body of the ``with``, paused again after it."""
    app.live.resume()
    try:
        yield app.live
    finally:
        app.live.pause()


# Headless Chromium draws the scene in software (SwiftShader) on the cores the stepper uses:
# with the paper's surf stepping, a frame of a 1280 x 800 page took 1.2 s, 0.74 s at 800 x 500,
# and 0.13 s and 0.017 s with the run paused (measured). The pages are 800 x 500 (the panel
# keeps its desktop layout), and what needs no stepping is done with the run paused.
VIEWPORT = {"width": 800, "height": 500}


def new_page(browser):
    return browser.new_page(viewport=VIEWPORT)


def open_page(browser, app):
    """A tab on the viewer, loaded and connected while the run is paused; the run is left
    paused or stepping as it was."""
    stepping = not app.live.paused
    app.live.pause()
    try:
        page = new_page(browser)
        page.goto(app.url)
        page.get_by_text("Connected", exact=False).first.wait_for(timeout=30_000)
        page.get_by_text("Z̃ (target position) [m]").wait_for(timeout=30_000)
    finally:
        if stepping:
            app.live.resume()
    return page


def number_input(page, label: str):
    """The number box of the widget labelled ``label`` (sliders show one beside the track)."""
    quoted = f'"{label}"' if "'" in label else f"'{label}'"
    # normalize-space(.), not text(): viser breaks "θ_m" with a <wbr> element
    return page.locator(f"xpath=//label[normalize-space(.)={quoted}]"
                        "/ancestor::div[contains(@class,'mantine-Flex-root')][1]"
                        "//input[contains(@class,'NumberInput-input')]").first


def type_value(page, label: str, value: float) -> None:
    box = number_input(page, label)
    box.click()
    box.fill(str(value))
    box.press("Enter")
    box.blur()


def test_page_connects_and_shows_the_particle_cloud(browser, app):
    page = open_page(browser, app)
    try:
        # a paused run's time stands still: its frame is drawn once and none follows
        sent = app.frames_sent
        time.sleep(1.0)
        assert app.frames_sent <= max(sent, 1)
        with stepping(app):  # a frame for each 1/30 s of simulated time the run advances
            wait_for(lambda: app.frames_sent > sent + 3, 60, "frames published")

        def drawn():
            # the publisher may draw the next frame (the sheet gains and loses particles)
            # between two reads: the cloud must hold the last drawn frame's particles whenever
            # no draw falls between them
            frame = app.drawn_frame
            return frame if app.fluid_cloud.points.shape == frame.fluid_positions.shape else None

        frame = wait_for(drawn, 10, "the cloud to hold the particles of the frame drawn")
        assert len(frame.fluid_positions) > 1000
        assert app.fluid_cloud.points.dtype == np.float32
        page.get_by_text("surf", exact=True).first.wait_for()
        time.sleep(1.0)  # a few renders of the software rasteriser
        shot = page.locator("canvas").first.screenshot()
        pixels = np.asarray(Image.open(BytesIO(shot)).convert("RGB")).reshape(-1, 3)
        colours = {tuple(c) for c in pixels[:: max(1, len(pixels) // 20000)] // 16}
        assert len(colours) > 20, "the 3-D view is blank"
    finally:
        page.close()


def test_sliders_set_the_values_the_running_controller_uses(browser, app):
    page = open_page(browser, app)
    try:
        live = app.live
        controller = lambda: live.sim.board.controller  # noqa: E731
        with stepping(app):
            type_value(page, "σ (weight shift gain)", 25)
            wait_for(lambda: live.sim.parameter("controller.sigma") == 25.0, 20,
                     "sigma = 25 in the run")
        # The rest is typed with the run paused: a paused run applies a change between steps
        # through the same call, and headless Chromium draws the page in software, so with the
        # stepper on the other core a value takes 40 s to type instead of 12 (measured).
        type_value(page, "Z̃ (target position) [m]", -0.5)
        wait_for(lambda: controller().z_target == -0.5, 20, "Z~ = -0.5 in the controller")
        mu_before = controller().mu
        type_value(page, "μ (plant gain)", 20)
        wait_for(lambda: controller().mu == 20.0, 20, "mu = 20 in the controller")
        assert controller().a == pytest.approx(60.0 / 20.0)
        changes = [(key, value, source) for _, _, key, value, source in live.sim.parameter_log]
        assert ("controller.sigma", 25.0, "slider") in changes
        assert ("controller.z_target", -0.5, "slider") in changes
        assert ("controller.mu", 20.0, "slider") in changes
        # a value beyond the declared range never reaches the run
        type_value(page, "σ (weight shift gain)", 5000)
        time.sleep(1.0)
        assert live.sim.parameter("controller.sigma") <= 1000.0
        with pytest.raises(ConfigError, match="controller.sigma"):
            live.set_parameter("controller.sigma", 5000.0)
        with pytest.raises(ConfigError, match="not 0"):
            live.set_parameter("controller.mu", 0.0)
        # W, theta~ and theta_m reach the run the same way (the board is not disturbed for the
        # next tests while paused); a heavier surfer is heavier on the board too (the carried
        # mass follows W)
        now = live.sim.parameter  # the values in force (the configuration keeps the start's)
        mass_before = live.sim.board.body.mass
        weight_before = now("surfer.weight")
        assert weight_before == live.sim.config.surfer.weight
        type_value(page, "W (surfer's weight) [N]", weight_before + 4)
        wait_for(lambda: now("surfer.weight") == weight_before + 4, 20, "W in the run")
        assert live.sim.config.surfer.weight == weight_before  # as loaded
        assert live.sim.board.body.mass == pytest.approx(mass_before + 4 / 9.81)
        trim_before, cap_before = now("controller.theta_target"), now("controller.theta_max")
        type_value(page, "θ̃ (trim inclination) [rad]", 0.05)
        wait_for(lambda: controller().theta_target == 0.05, 20, "theta~ in the controller")
        type_value(page, "θ_m (largest target inclination) [rad]", 0.15)
        wait_for(lambda: now("controller.theta_max") == 0.15, 20, "theta_m in the weight shift")
        changes = [(key, value, source) for _, _, key, value, source in live.sim.parameter_log]
        assert ("surfer.weight", weight_before + 4, "slider") in changes
        assert ("controller.theta_target", 0.05, "slider") in changes
        assert ("controller.theta_max", 0.15, "slider") in changes
        # back to the scene's values, so that the run goes on for the next tests
        type_value(page, "σ (weight shift gain)", 10)
        type_value(page, "μ (plant gain)", mu_before)
        type_value(page, "W (surfer's weight) [N]", weight_before)
        type_value(page, "θ̃ (trim inclination) [rad]", trim_before)
        type_value(page, "θ_m (largest target inclination) [rad]", cap_before)
        wait_for(lambda: now("controller.sigma") == 10.0, 20, "sigma = 10 again")
        wait_for(lambda: controller().mu == mu_before, 20, "mu again")
        wait_for(lambda: now("controller.theta_max") == cap_before, 20, "theta_m again")
        wait_for(lambda: now("surfer.weight") == weight_before, 20, "W again")
    finally:
        page.close()


def test_two_pages_see_the_same_slider_value(browser, app):
    first, second = open_page(browser, app), open_page(browser, app)
    try:  # typed while paused, as in the test above
        type_value(first, "Z̃ (target position) [m]", -0.3)
        wait_for(lambda: app.live.sim.board.controller.z_target == -0.3, 20, "Z~ = -0.3")
        box = number_input(second, "Z̃ (target position) [m]")
        wait_for(lambda: box.input_value() == "-0.3", 20, "the second page to show -0.3")
        typed = number_input(first, "Z̃ (target position) [m]").input_value()
        assert typed == box.input_value() == "-0.3"
        assert app.live.sim.board.controller.z_target == -0.3
    finally:
        first.close()
    # a tab that closes harms nothing: the run goes on
    with stepping(app) as live:
        steps = live.steps
        wait_for(lambda: live.steps > steps + 10, 30, "the run to go on")
    assert live.status in ("relaxing", "running")  # stepping on, not ended
    second.close()


def test_pause_stops_sim_time_resume_continues_it_reset_starts_a_new_run(browser, app):
    page = open_page(browser, app)
    try:
        live = app.live
        live.resume()
        page.get_by_role("button", name="Pause").click()
        wait_for(lambda: live.paused, 10, "paused")
        time.sleep(0.3)
        t_paused = live.sim_time
        time.sleep(1.5)
        assert live.sim_time == t_paused
        page.get_by_text("paused").first.wait_for(timeout=10_000)
        page.get_by_role("button", name="Resume").click()
        wait_for(lambda: live.sim_time > t_paused, 20, "sim time to move again")
        old_output, old_steps = app.output_dir, live.steps
        page.get_by_role("button", name="Reset").click()
        wait_for(lambda: app.live is not live, 20, "a new run")
        assert not live.running and live.status == "stopped"
        assert app.output_dir != old_output
        assert (old_output / "summary.json").exists()  # the old run's outputs are complete
        wait_for(lambda: app.live.sim is not None, 60, "the new run to build")
        assert app.live.steps < old_steps
        # the new run keeps the values the sliders hold (applied before its first step)
        assert app.live.parameter("controller.z_target") == -0.3
        wait_for(lambda: app.live.sim.board.controller.z_target == -0.3, 20,
                 "Z~ = -0.3 in the new run's controller")
    finally:
        app.live.pause()  # the new run, as the module's run waits between the tests
        page.close()


def test_serve_as_a_user_starts_it_port_taken_and_freed(tmp_path):
    """`surfview serve` in a subprocess: prints the URL, refuses a taken port, frees its own."""
    port = free_port()
    env = {**os.environ, "PYTHONUNBUFFERED": "1"}
    recordings = tmp_path / "rec"
    cmd = [sys.executable, "-m", "surfview", "serve", "dambreak", "--port", str(port),
           "--out", str(tmp_path), "--recordings", str(recordings)]
    server = subprocess.Popen(cmd, cwd=REPO, stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
                              text=True, env=env, preexec_fn=restore_sigint)
    try:
        line = wait_until_serving(server)
        assert f"http://127.0.0.1:{port}" in line
        second = subprocess.run(cmd, cwd=REPO, capture_output=True, text=True, timeout=120)
        assert second.returncode == 2
        assert f"{port}" in second.stderr and "already in use" in second.stderr
        server.send_signal(signal.SIGINT)
        assert server.wait(60) == 0
        assert port_is_free(port)
        runs = list(tmp_path.glob("dambreak-*"))
        assert len(runs) == 1 and (runs[0] / "summary.json").exists()
        # serve records its run like `surfview run` does, and the file verifies
        made = list(recordings.glob("dambreak-*.rrd"))
        assert len(made) == 1
        verified = rrd_verify(made[0])
        assert verified.returncode == 0, verified.stdout + verified.stderr
    finally:
        if server.poll() is None:
            server.kill()


def cpu_seconds(pid: int) -> float:
    """User and system CPU time of a process so far (Linux /proc)."""
    fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")


def wait_while_working(server: subprocess.Popen, shown, what: str, idle_s: float = 60.0,
                       most_s: float = 900.0) -> None:
    """Wait for ``shown()`` for as long as the server is alive and working (its CPU time
    grows: building the scene, compiling, stepping), however long that takes on a loaded
    machine; fail once it exits, sits idle for ``idle_s`` or ``most_s`` have passed."""
    start = last_busy = time.monotonic()
    cpu = cpu_seconds(server.pid)
    while not shown():
        assert server.poll() is None, f"serve exited before {what}"
        now, used = time.monotonic(), cpu_seconds(server.pid)
        if used > cpu + 0.5:
            cpu, last_busy = used, now
        assert now - last_busy < idle_s, f"serve sat idle for {idle_s:.0f} s before {what}"
        assert now - start < most_s, f"no {what} after {most_s:.0f} s of work"


def test_serve_preset_live_steps_the_preview_resolution(browser, tmp_path):
    """`surfview serve --preset live`: the scene as `surfview config surf --preset live`
    resolves it, and the page says so: its h, and the error the study measured at it."""
    from playwright.sync_api import TimeoutError as PlaywrightTimeout

    from surfview.scene.loader import load_scene
    from surfview.scene.presets import with_preset

    live = load_scene("surf", with_preset("live", []))
    port = free_port()
    server = subprocess.Popen([sys.executable, "-m", "surfview", "serve", "surf", "--preset",
                               "live", "--port", str(port), "--out", str(tmp_path),
                               "--no-record"], cwd=REPO, stdout=subprocess.PIPE,
                              stderr=subprocess.STDOUT, text=True,
                              env={**os.environ, "PYTHONUNBUFFERED": "1"})
    try:
        wait_until_serving(server)
        page = new_page(browser)
        page.goto(f"http://127.0.0.1:{port}")
        # the panel is built with the first frame, after the scene is built and compiled: on a
        # loaded two-core machine that has taken more than a minute, so it is waited for as
        # long as the server works toward it
        h_shown = page.get_by_text(f"{live.physics.h:g} m", exact=True).first

        def shown() -> bool:
            try:
                h_shown.wait_for(timeout=2_000)
                return True
            except PlaywrightTimeout:
                return False

        wait_while_working(server, shown, f"the panel showed h = {live.physics.h:g} m")
        page.get_by_text("docs/resolution.md", exact=False).first.wait_for(timeout=10_000)
        # no --threads: with this page connected the stepper leaves a core to the browser
        import numba

        cores = numba.config.NUMBA_NUM_THREADS
        threads = (f"{cores - 1} of {cores} (a core left to the browser on this machine)"
                   if cores > 1 else "1 of 1")
        page.get_by_text(threads, exact=True).first.wait_for(timeout=30_000)
        page.close()
        server.send_signal(signal.SIGTERM)
        assert server.wait(60) == 0
        runs = list(tmp_path.glob("surf-*"))
        assert len(runs) == 1
        summary = json.loads((runs[0] / "summary.json").read_text())
        for key in ("h", "sound_speed", "smoothing_ratio", "viscosity_alpha"):
            assert summary["parameters"]["physics"][key] == getattr(live.physics, key)
        assert summary["parameters"]["time"]["dt"] == live.time.dt
    finally:
        if server.poll() is None:
            server.kill()


def test_the_stepper_leaves_a_core_to_a_browser_on_this_machine_unless_told_its_threads():
    from surfview.viewer.app import threads_for_clients

    assert threads_for_clients(cores=2, clients=0, local=True, asked=None) == 2
    assert threads_for_clients(cores=2, clients=1, local=True, asked=None) == 1
    assert threads_for_clients(cores=8, clients=3, local=True, asked=None) == 7
    assert threads_for_clients(cores=1, clients=1, local=True, asked=None) == 1
    # bound beyond this machine, the browsers may be elsewhere
    assert threads_for_clients(cores=2, clients=1, local=False, asked=None) == 2
    # --threads N is what the user asked for, browsers or not
    assert threads_for_clients(cores=2, clients=1, local=True, asked=2) == 2


def test_a_live_run_takes_a_new_thread_count_between_two_compiled_calls(tmp_path):
    from surfview.scene.loader import load_scene
    from surfview.viewer.session import LiveRun

    config = load_scene("dambreak", ["physics.h=0.04", "run.record=false"])
    live = LiveRun(config, threads=2).start()
    try:
        wait_for(lambda: live.steps > 5, 120, "the first steps of the run")
        assert live.numba_threads == min(2, __import__("numba").config.NUMBA_NUM_THREADS)
        live.use_threads(1)
        wait_for(lambda: live.numba_threads == 1, 30, "the stepper on one thread")
        steps = live.steps
        wait_for(lambda: live.steps > steps + 5, 60, "steps on one thread")
        # a count beyond the pool is clamped to it and asked again and again (as the viewer's
        # publisher does) it leaves the rate readout alone
        for _ in range(40):
            live.use_threads(1_000)
            time.sleep(0.05)
        assert live.numba_threads == __import__("numba").config.NUMBA_NUM_THREADS
        assert np.isfinite(live.rates()[0])
    finally:
        live.stop()


def test_serve_warns_when_bound_beyond_this_machine(tmp_path):
    port = free_port()
    proc = subprocess.Popen([sys.executable, "-m", "surfview", "serve", "still-tank", "--host",
                             "0.0.0.0", "--port", str(port), "--out", str(tmp_path),
                             "--no-record"], cwd=REPO,
                            stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
                            env={**os.environ, "PYTHONUNBUFFERED": "1"})
    try:
        seen = []
        end = time.monotonic() + 120
        while time.monotonic() < end and not any("surfview serving" in s for s in seen):
            seen.append(proc.stdout.readline())
        assert any("warning" in s and "anyone" in s for s in seen), seen
        proc.send_signal(signal.SIGTERM)
        assert proc.wait(60) == 0
    finally:
        if proc.poll() is None:
            proc.kill()


def test_bad_scene_is_a_one_line_error_before_any_port_is_taken(tmp_path):
    port = free_port()
    out = subprocess.run([sys.executable, "-m", "surfview", "serve", "surf", "--port", str(port),
                          "--set", "controller.sigmaa=3"], cwd=REPO, capture_output=True,
                         text=True, timeout=120)
    assert out.returncode == 2
    assert "controller.sigmaa" in out.stderr and "sigma" in out.stderr
    assert port_is_free(port)



def test_a_diverged_run_shows_its_status_and_stays_on_screen(browser, tmp_path):
    from surfview.viewer.app import ViewerApp

    viewer = ViewerApp("dambreak", ["time.dt=0.002", "time.allow_unstable=true"],
                       port=free_port(), out_root=tmp_path, record=False, threads=THREADS)
    try:
        wait_for(lambda: viewer.live.status == "diverged", 120, "the run to diverge")
        page = new_page(browser)
        page.goto(viewer.url)
        page.get_by_text("diverged").first.wait_for(timeout=30_000)
        assert viewer.drawn_frame is not None and len(viewer.drawn_frame.fluid_positions) > 0
        assert (viewer.output_dir / "summary.json").exists()
        first = viewer.live
        page.get_by_role("button", name="Reset").click()
        wait_for(lambda: viewer.live is not first, 20, "a new run after reset")
        page.close()
    finally:
        viewer.stop()


def test_the_pid_law_brings_its_gains_to_the_sliders(browser, tmp_path):
    from surfview.viewer.app import ViewerApp

    viewer = ViewerApp("surf", ["controller.law=pid", "physics.h=0.04"], port=free_port(),
                       out_root=tmp_path, record=False, threads=THREADS)
    try:
        wait_for(lambda: viewer.live.sim is not None and viewer.live.steps > 5, 120,
                 "the first steps of the run")
        page = new_page(browser)
        page.goto(viewer.url)
        page.get_by_text("K_i (integral gain) [1/(rad s)]").wait_for(timeout=30_000)
        page.get_by_text("K_d (derivative gain) [s/rad]").wait_for(timeout=30_000)
        assert {"controller.ki", "controller.kd"} <= set(viewer._sliders)
        assert isinstance(viewer.live.sim.board.weight_shift, PidShift)
        # a change goes through the same checked path as the σ, Z̃ and μ sliders above
        viewer.live.set_parameter("controller.ki", 20.0)
        wait_for(lambda: viewer.live.sim.parameter("controller.ki") == 20.0, 20,
                 "K_i = 20 in the run")
        page.close()
    finally:
        viewer.stop()


# -- only the viewer's own page may connect ------------------------------------------------------

def handshake(port: int, origin: str | None, host: str | None = None) -> int:
    """The HTTP status a websocket handshake to the viewer gets (101: accepted)."""
    import viser

    lines = ["GET / HTTP/1.1", f"Host: {host or f'127.0.0.1:{port}'}", "Upgrade: websocket",
             "Connection: Upgrade", "Sec-WebSocket-Key: dGhlIHNhbXBsZSBub25jZQ==",
             "Sec-WebSocket-Version: 13", f"Sec-WebSocket-Protocol: viser-v{viser.__version__}"]
    if origin is not None:
        lines.append(f"Origin: {origin}")
    with socket.create_connection(("127.0.0.1", port), timeout=10) as sock:
        sock.sendall(("\r\n".join(lines) + "\r\n\r\n").encode())
        status = sock.recv(4096).split(b"\r\n", 1)[0].decode()
    return int(status.split()[1])


def test_a_forged_origin_or_host_is_refused_and_the_pages_own_origin_connects(app, caplog):
    port = app.port
    assert handshake(port, f"http://127.0.0.1:{port}") == 101
    assert handshake(port, f"http://localhost:{port}", host=f"localhost:{port}") == 101
    assert handshake(port, f"http://localhost:{port}") == 101  # the same page by another name
    with caplog.at_level("WARNING", logger="surfview.viewer.origin"):
        assert handshake(port, "http://evil.example") == 403
        assert handshake(port, "http://evil.example") == 403
        assert handshake(port, "null") == 403
        assert handshake(port, None) == 403
        assert handshake(port, f"http://127.0.0.1:{port + 1}") == 403  # another local server
        # DNS rebinding: a foreign name for this address, with a matching origin
        assert handshake(port, f"http://evil.example:{port}", host=f"evil.example:{port}") == 403
    refusals = [r.getMessage() for r in caplog.records if "refused" in r.getMessage()]
    assert sum("evil.example'" in m for m in refusals) == 1  # logged once per origin
    # the page's own files by a foreign Host are refused as well
    with socket.create_connection(("127.0.0.1", port), timeout=10) as sock:
        sock.sendall(f"GET / HTTP/1.1\r\nHost: evil.example:{port}\r\n\r\n".encode())
        assert sock.recv(4096).startswith(b"HTTP/1.1 403")


def test_allowed_origins_and_hosts_by_bind_address():
    from surfview.viewer.origin import OriginGuard

    guard = OriginGuard("127.0.0.1", 8080, ["https://Lab.Example.org/"])
    ok = {"Host": "127.0.0.1:8080"}
    assert guard.refusal({**ok, "Origin": "https://lab.example.org"}, True) is None
    assert guard.refusal({**ok, "Origin": "https://lab.example.org:8443"}, True) is not None
    assert guard.refusal({"Host": "[::1]:8080", "Origin": "http://[::1]:8080"}, True) is None
    assert guard.refusal({"Host": "127.0.0.1:8081", "Origin": "http://127.0.0.1:8081"}, True)
    named = OriginGuard("192.168.1.5", 8080)
    assert named.refusal({"Host": "192.168.1.5:8080", "Origin": "http://192.168.1.5:8080"},
                         True) is None
    assert named.refusal({"Host": "localhost:8080", "Origin": "http://localhost:8080"}, True)
    anywhere = OriginGuard("0.0.0.0", 8080)
    assert anywhere.refusal({"Host": "box.lan:8080", "Origin": "http://box.lan:8080"}, True) is None
    assert anywhere.refusal({"Host": "box.lan:8080", "Origin": "http://evil.example"}, True)
    with pytest.raises(ValueError, match="not an origin"):
        OriginGuard.normalise_origin("lab.example.org/page")


def test_a_scene_with_probes_plots_them_live(browser, tmp_path):
    """The still tank's probes (four in the water, one on the floor, one on the wall, a height
    line): a Probes panel with a pressure plot and a height plot, fed by the run's samples."""
    from surfview.viewer.app import ViewerApp

    viewer = ViewerApp("still-tank", [], port=free_port(), out_root=tmp_path, record=False,
                       threads=THREADS)
    try:
        wait_for(lambda: len(viewer.live.history().get("p_floor", ())) > 3, 120,
                 "the first samples of the probes")
        page = new_page(browser)
        page.goto(viewer.url)
        page.get_by_text("pressure at the probes [kPa]").wait_for(timeout=30_000)
        page.get_by_text("water height at the probes [m]").wait_for(timeout=30_000)
        handle, names = viewer._plots["probe_pressure"]
        assert names == ["p_probe0", "p_probe1", "p_probe2", "p_probe3", "p_floor", "p_wall"]
        wait_for(lambda: len(handle.data[0]) > 3, 30, "the pressure plot to fill")
        floor = np.asarray(handle.data[names.index("p_floor") + 1])
        assert abs(np.nanmean(floor[-3:]) - 1000 * 9.81 * 0.3 / 1e3) < 0.3  # kPa
        heights, _ = viewer._plots["probe_height"]
        assert abs(np.asarray(heights.data[1])[-1] - 0.3) < 0.02
        page.close()
    finally:
        viewer.stop()


def test_walls_are_translucent_surfaces_and_their_particles_a_toggle(browser, app):
    """The ramp and the channel's side walls are drawn as surfaces (the sheet shows through
    them); their 8,500 particles only when the panel's toggle asks for them."""
    page = open_page(browser, app)
    try:
        page.get_by_text("Wall particles").first.wait_for(timeout=30_000)
        assert app.wall_cloud is not None and app.wall_cloud.visible is False
        app.wall_particles_box.value = True  # as a click in the panel sets it
        wait_for(lambda: app.wall_cloud.visible is True, 10, "the wall particles to show")
        app.wall_particles_box.value = False
        wait_for(lambda: app.wall_cloud.visible is False, 10, "the wall particles to hide")
    finally:
        page.close()


def test_each_wall_spec_becomes_its_wetted_surface():
    from surfview.scene.build import ramp_surface
    from surfview.scene.loader import load_scene
    from surfview.viewer.walls import wall_mesh

    ramp, side, _ = load_scene("surf").walls
    vertices, triangles = wall_mesh(ramp)
    assert np.allclose(vertices[:, 1], ramp_surface(ramp, vertices[:, 2]), atol=1e-6)
    assert {round(float(z), 6) for z in vertices[:, 2]} == {-1.2, -0.9, 0.05, 0.25}
    vertices, triangles = wall_mesh(side)  # a slab: six faces, 12 triangles
    assert triangles.shape == (12, 3)
    tank = load_scene("dambreak").walls[0]
    vertices, triangles = wall_mesh(tank)  # floor and four sides, no lid
    assert triangles.shape == (10, 3) and vertices[:, 1].max() == pytest.approx(0.6)
    assert not np.any(np.all(np.isclose(vertices[triangles][:, :, 1], 0.6), axis=1))


def test_the_viewer_bounds_its_openmp_threads_spin_before_the_engine_starts_them():
    """libgomp reads its environment once, when numba's threads start at a process's first
    parallel kernel: the viewer's short spin (GOMP_SPINCOUNT = 10,000, then sleep: its stepper
    at 94-107 % of its headless speed with nobody connected, 73-79 % sleeping at once, 4-9 %
    spinning on two threads beside a local browser) is set as the viewer is imported, before
    the engine (``surfview.physics``) is, so that no kernel of the engine can have run before
    it; a user's own OMP_WAIT_POLICY is left as it is, with no spin count added."""
    spy = ("import os, sys\n"
           "seen = {}\n"
           "class Spy:\n"
           "    def find_spec(self, name, path=None, target=None):\n"
           "        if name == 'surfview.physics':\n"
           "            seen['spin'] = os.environ.get('GOMP_SPINCOUNT', 'unset')\n"
           "            seen['policy'] = os.environ.get('OMP_WAIT_POLICY', 'unset')\n"
           "sys.meta_path.insert(0, Spy())\n"
           "import surfview.viewer.app\n"
           "print(seen.get('spin', 'engine not imported'), seen.get('policy'))\n")
    env = {k: v for k, v in os.environ.items() if k not in ("OMP_WAIT_POLICY", "GOMP_SPINCOUNT")}
    done = subprocess.run([sys.executable, "-c", spy], env=env, capture_output=True, text=True,
                          timeout=120)
    assert done.returncode == 0, done.stderr
    assert done.stdout.split() == ["10000", "unset"]
    mine = subprocess.run([sys.executable, "-c", spy], env={**env, "OMP_WAIT_POLICY": "active"},
                          capture_output=True, text=True, timeout=120)
    assert mine.stdout.split() == ["unset", "active"]


def test_a_frame_is_due_once_a_frame_s_worth_of_simulated_time_passed():
    """At FRAME_RATE = 30 a frame is due 1/30 s of simulated time after the last one drawn (not
    before), at once for a new run or after a reset that took the time back, and never while
    the time stands still (paused)."""
    from surfview.viewer.app import FRAME_RATE, frame_due

    last = 2.0
    assert not frame_due(False, last, last)  # paused
    assert not frame_due(False, last + 0.9 / FRAME_RATE, last)
    assert frame_due(False, last + 1.0 / FRAME_RATE, last)
    assert frame_due(False, last + 5.0 / FRAME_RATE, last)
    assert frame_due(True, last, last)  # a new run's first frame
    assert frame_due(False, -1.0, last)  # back in time: a reset
    assert frame_due(False, -1.0, -math.inf)
