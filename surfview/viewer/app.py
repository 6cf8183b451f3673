"""The browser viewer: a viser server that shows a :class:`~surfview.viewer.session.LiveRun` and
steers it.

Two threads besides viser's own: the run's stepping thread, and a publisher that asks the run
for a frame, draws it (all of a frame's updates in one ``server.atomic()`` block) and sleeps to
the next 1/30 s. The publisher never holds up the stepper: it only sets a flag that the stepper
answers with a copy between two steps. All browser tabs share one scene and one set of widgets,
so every tab sees the same run and the same slider values.

The sliders are built from the schema's live parameters (:mod:`surfview.scene.live`): their
labels, ranges and steps are the ones the YAML loader checks, and every change goes through the
same check before the run applies it between two steps, so a value outside the range is refused
even if a browser sends one.
"""

from __future__ import annotations

import errno
import ipaddress
import logging
import math
import socket
import threading
import time
from pathlib import Path

import numpy as np

from ..colors import SPEED_SCALE_MAX, speed_colors, speed_scale_html
from ..errors import ConfigError
from ..record.observers import observers_for
from ..scene.live import LiveParameter, live_parameters
from ..scene.loader import as_overrides, bundled_scenes, resolve_scene
from ..scene.presets import PRESETS, expected_at, with_preset
from ..scene.schema import SceneConfig, Stepping
from ..simulation import relaxed_start
from .plots import LivePlots
from .session import KEEP_EVERY_S, Frame, LiveRun, default_output
from .walls import wall_mesh

log = logging.getLogger(__name__)

FRAME_RATE = 30.0
# A browser on this machine renders the scene on the cores the stepper uses: while one is
# connected, the stepper leaves it this many (``threads_for_clients``)
CORES_LEFT_TO_A_LOCAL_BROWSER = 1
SERVE_RECORDING_LIMIT_MB = 500.0  # a serve's recording stops taking fluid frames past this
WALL_OPACITY = 0.18  # side walls: the water shows through them
RAMP_OPACITY = 0.55  # the bed: seen, and the sheet on it stands out
RESOLUTIONS = ("scene", "live preview")


def step_text(config: SceneConfig, scaled) -> str:
    """The panel's time-step row: the fixed dt and where it comes from, or adaptive."""
    if config.time.stepping != Stepping.FIXED:
        return f"adaptive (time.cfl = {config.time.cfl:g})"
    if scaled is not None:
        return (f"{scaled.dt:g} s: the scene's {scaled.scene_dt:g} s at h = {scaled.scene_h:g} m, "
                f"scaled with h")
    return f"{config.time.dt:g} s (time.dt)"


class PortInUse(RuntimeError):
    pass


def check_port_free(host: str, port: int) -> None:
    """Raise PortInUse if ``host:port`` cannot be bound (viser would silently take the next)."""
    family = socket.AF_INET6 if ":" in host else socket.AF_INET
    with socket.socket(family, socket.SOCK_STREAM) as probe:
        try:
            probe.bind((host, port))
        except socket.gaierror:
            raise PortInUse(f"--host {host}: no such address on this machine (the name does "
                            f"not resolve); give an address such as 127.0.0.1") from None
        except OverflowError:
            raise PortInUse(f"--port {port}: a port is a number from 0 to 65535") from None
        except OSError as err:
            if err.errno in (errno.EADDRINUSE, errno.EACCES):
                raise PortInUse(f"--port {port}: {host}:{port} is already in use; stop what "
                                f"uses it or choose another port with --port") from None
            raise


def is_loopback(host: str) -> bool:
    if host == "localhost":
        return True
    try:
        return ipaddress.ip_address(host).is_loopback
    except ValueError:
        return False


def threads_for_clients(cores: int, clients: int, local: bool, asked: int | None) -> int:
    """The stepper's numba threads: ``asked`` if the user named a count, else every core but
    :data:`CORES_LEFT_TO_A_LOCAL_BROWSER` while a browser is connected to a server bound to
    this machine's loopback (so the browser runs here too), else every core. A browser that
    renders in software takes about a core whatever the frame rate, and a parallel loop whose
    threads it preempts waits at every barrier: on two cores with one such tab the live preview
    steps faster on one thread than on two (``benchmarks/viewer.py --threads``)."""
    if asked:
        return asked
    if clients and local:
        return max(1, cores - CORES_LEFT_TO_A_LOCAL_BROWSER)
    return cores


def frame_due(new_run: bool, sim_time: float, drawn_time: float) -> bool:
    """Whether a frame at ``sim_time`` is worth sending: a new run's first, or one a frame's
    worth of simulated time (1/FRAME_RATE s) past the last drawn, or before it (a reset). A run
    slower than real time sends fewer frames, leaving a local browser less to render and the
    stepper its cores; the publisher's period caps them at FRAME_RATE a second."""
    if new_run or sim_time < drawn_time:
        return True
    return sim_time - drawn_time >= (1.0 - 1e-9) / FRAME_RATE


class ViewerApp:
    """The viser server, its widgets and scene objects, and the live run they show."""

    def __init__(self, scene: str, overrides: list[str] = (), host: str = "127.0.0.1",
                 port: int = 8080, record: bool = True, out_root: Path = Path("runs"),
                 preset: str = "scene", allowed_origins=(),
                 recording_limit_mb: float = SERVE_RECORDING_LIMIT_MB, threads: int | None = None,
                 fresh: bool = False):
        import viser

        from .origin import OriginGuard, guarded_serve

        self.cli_scene = scene
        self.cli_overrides = as_overrides(overrides)
        self.threads = threads  # numba threads of every run's stepping thread (None: fitted)
        self.fresh = fresh  # relax the first run even when its relaxed state is kept
        self.recording_limit_mb = recording_limit_mb
        self.record = record
        self.out_root = Path(out_root)
        self.scene_name = scene
        self.resolution = "live preview" if preset == "live" else "scene"
        config = self._config(scene, self.resolution)  # bad input fails before the port is taken
        check_port_free(host, port)
        # every request must name this server in Host, a websocket must come from its own page
        self.origin_guard = OriginGuard(host, port, allowed_origins)
        with guarded_serve(self.origin_guard):
            self.server = viser.ViserServer(host=host, port=port, verbose=False)
        self.origin_guard.port = self.server.get_port()
        if self.server.get_port() != port:
            self.server.stop()
            raise PortInUse(f"--port {port}: {host}:{port} is already in use")
        self.host, self.port = host, port
        self.server.scene.set_up_direction("+y")
        # A browser without a GPU renders in software on the cores the stepper uses: on two
        # cores, viser's shadows and environment map leave it 2-3 frames a second and the page
        # 3.5-6 s late on an input; without them 4.5-7 and 1.6-2.5 s
        # (studies/viewer_render_cost.py)
        self.server.scene.configure_default_lights(enabled=True, cast_shadow=False)
        self.server.scene.configure_environment_map(None)
        self.server.gui.configure_theme(control_width="large")
        self._lock = threading.RLock()
        self._stopping = threading.Event()
        self._drawn_serial = -1
        self._drawn_time = -math.inf  # the simulated time of the frame drawn last
        self._scene_run: LiveRun | None = None  # the run whose static objects are drawn
        self._run_widgets: list = []
        self._sliders: dict[str, object] = {}
        self._plots: dict[str, object] = {}
        self._syncing = False
        self.wall_cloud = None  # the boundary particles, drawn only on request
        self.frames_sent = 0
        self.drawn_frame: Frame | None = None
        self.live: LiveRun | None = None
        self._build_static_gui()
        self.server.on_client_connect(self._aim_camera)
        self._start(config)
        self._publisher = threading.Thread(target=self._publish_loop, name="surfview-publisher",
                                           daemon=True)
        self._publisher.start()

    @property
    def url(self) -> str:
        host = f"[{self.host}]" if ":" in self.host else self.host
        return f"http://{host}:{self.port}"

    # -- runs ---------------------------------------------------------------------------------

    def _config(self, scene: str, resolution: str) -> SceneConfig:
        overrides = self.cli_overrides if scene == self.cli_scene else {}
        if resolution == "live preview":
            overrides = with_preset("live", overrides)
        if not self.record:
            overrides = {**overrides, "run.record": False}
        config, self.scaled_step = resolve_scene(scene, overrides)
        return config

    def _start(self, config: SceneConfig, initial_changes=(), release=None) -> None:
        """A new run of ``config``: from ``release`` (the state at t = 0 a run of the same
        configuration kept: a reset), else from the relaxed state kept in the cache (unless
        ``--fresh``), else relaxing and keeping its own there."""
        start = release
        if start is None and not self.fresh:
            start = relaxed_start.load(config)
        self.fresh = False  # (only the first run: a reset goes back to the release)
        keeper = relaxed_start.Keeper(config) if start is None else None
        out = default_output(config, self.out_root)
        overrides = self.cli_overrides if self.scene_name == self.cli_scene else {}
        # a viewer left running records without end: the scene's own limit, else serve's
        made = observers_for(config, out, overrides, {"mode": "serve"},
                             limit_mb=config.run.recording_limit_mb or self.recording_limit_mb)
        self.recording, self.recorder = made.recording, made.recorder
        self.live = LiveRun(config, made.observers, initial_changes, self._threads_now(),
                            start=start, on_release=keeper).start()
        self.output_dir = out

    def _threads_now(self) -> int:
        """The stepper's threads for the browsers connected now (:func:`threads_for_clients`)."""
        import numba

        return threads_for_clients(numba.config.NUMBA_NUM_THREADS, len(self.server.get_clients()),
                                   is_loopback(self.host), self.threads)

    def reset(self, scene: str | None = None, resolution: str | None = None) -> None:
        """End the current run (its outputs are closed) and start a new one. On the same scene
        the new run starts with the live values the sliders hold now, and at the same
        resolution from the release (t = 0) the current run kept, without relaxing again."""
        with self._lock:
            old = self.live
            same_scene = scene is None or scene == self.scene_name
            scene = scene or self.scene_name
            resolution = resolution or self.resolution
            try:
                config = self._config(scene, resolution)
            except ConfigError as err:
                self._notify("Cannot start that scene", str(err))
                return
            changes = []
            if same_scene and old is not None:
                for key, value in old.changed_values().items():
                    changes.append((key, value, "slider"))
            release = None
            if same_scene and resolution == self.resolution and old is not None:
                release = old.release
            if old is not None:
                old.stop()
            self.scene_name, self.resolution = scene, resolution
            self._start(config, changes, release)

    def branch(self, at: float) -> None:
        """Go back to the state kept nearest ``at`` and branch from it with the sliders as they
        are (:meth:`LiveRun.branch`)."""
        try:
            went = self.live.branch(float(at))
        except ValueError as err:
            self._notify("Nothing to go back to yet", str(err))
            return
        self.back_slider.value = went

    def stop(self) -> None:
        """Stop publishing, end the run (outputs closed) and free the port."""
        self._stopping.set()
        if self._publisher.is_alive():
            self._publisher.join(5.0)
        if self.live is not None:
            self.live.stop()
        self.server.stop()

    # -- widgets ------------------------------------------------------------------------------

    def _build_static_gui(self) -> None:
        gui = self.server.gui
        self.status_md = gui.add_markdown("**starting**")
        with gui.add_folder("Run"):
            self.wall_particles_box = gui.add_checkbox(
                "Wall particles", False,
                hint="show the walls' and the ramp's boundary particles instead of only their "
                "translucent surfaces")

            @self.wall_particles_box.on_update
            def _(_event) -> None:
                if self.wall_cloud is not None:
                    self.wall_cloud.visible = self.wall_particles_box.value

            self.pause_button = gui.add_button("Pause", hint="stop or continue the simulated time")
            self.reset_button = gui.add_button(
                "Reset", hint="start a new run (a new output folder) from the release (t = 0), "
                "without relaxing again")
            names = list(bundled_scenes())
            if self.scene_name not in names:
                names.insert(0, self.scene_name)
            self.scene_dropdown = gui.add_dropdown("Scene", names, initial_value=self.scene_name)
            self.resolution_dropdown = gui.add_dropdown(
                "Resolution", RESOLUTIONS, initial_value=self.resolution,
                hint=f"live preview (--preset live): {PRESETS['live'].summary}; 'scene' keeps "
                     f"the scene's h")
            self.back_slider = gui.add_slider(
                "Go back to t [s]", 0.0, KEEP_EVERY_S, KEEP_EVERY_S, 0.0, disabled=True,
                hint=f"a state kept every {KEEP_EVERY_S:g} s of simulated time since the "
                     f"release (t = 0)")
            self.branch_button = gui.add_button(
                "Branch here", disabled=True,
                hint="go back to that time and go on from there with the sliders as they are "
                     "now; the plots keep the earlier branch's Z and |Z - Z̃| as faded lines")
            self.readout_md = gui.add_markdown("")
        gui.add_html(speed_scale_html())
        self.pause_button.on_click(lambda _: self._toggle_pause())
        self.reset_button.on_click(lambda _: self.reset())
        self.branch_button.on_click(lambda _: self.branch(self.back_slider.value))

        @self.scene_dropdown.on_update
        def _(_event) -> None:
            if self.scene_dropdown.value != self.scene_name:
                self.reset(scene=self.scene_dropdown.value)

        @self.resolution_dropdown.on_update
        def _(_event) -> None:
            if self.resolution_dropdown.value != self.resolution:
                self.reset(resolution=self.resolution_dropdown.value)

    def _toggle_pause(self) -> None:
        live = self.live
        if live.paused:
            live.resume()
        else:
            live.pause()
        self.pause_button.label = "Resume" if live.paused else "Pause"

    def _notify(self, title: str, body: str) -> None:
        for client in self.server.get_clients().values():
            client.add_notification(title, body, auto_close_seconds=8.0, color="red")

    def _build_run_gui(self, live: LiveRun) -> None:
        """The widgets that depend on the scene: sliders and plots for what it has."""
        for folder in self._run_widgets:  # removing a folder removes what it holds
            folder.remove()
        self._run_widgets, self._sliders = [], {}
        gui = self.server.gui
        self.plots = LivePlots(gui)
        self._plots = self.plots.handles
        params = live_parameters(live.config)
        if params:
            folder = gui.add_folder("Controls")
            self._run_widgets.append(folder)
            with folder:
                for p in params:
                    self._add_slider(live, p)
        if live.config.controller is not None:
            folder = gui.add_folder("Plots")
            self._run_widgets.append(folder)
            with folder:
                self.plots.add_controller_plots()
        observables = live.sim.observables if live.sim is not None else None
        if observables is not None and (observables.pressure_names or observables.height_names):
            folder = gui.add_folder("Probes")
            self._run_widgets.append(folder)
            with folder:
                self.plots.add_probe_plots(observables.pressure_names,
                                           observables.height_names)

    def _add_slider(self, live: LiveRun, p: LiveParameter) -> None:
        gui = self.server.gui
        value = live.parameter(p.key)
        label = p.label + (f" [{p.unit}]" if p.unit else "")
        if p.log_scale:
            lo, hi = math.log10(p.minimum), math.log10(p.maximum)
            marks = tuple((float(e), f"{10.0**e:g}")
                          for e in range(math.ceil(lo), math.floor(hi) + 1))
            slider = gui.add_slider(f"log₁₀ {label}", lo, hi, 0.01,
                                    float(np.clip(math.log10(max(value, p.minimum)), lo, hi)),
                                    marks=marks, hint=p.doc)
            number = gui.add_number(label, value, min=p.minimum, max=p.maximum, step=p.step,
                                    hint=p.doc)
            self._sliders[p.key] = number

            @slider.on_update
            def _(_event, p=p, slider=slider, number=number) -> None:
                if not self._syncing:
                    self._apply(p, 10.0**slider.value, number, slider)

            @number.on_update
            def _(_event, p=p, slider=slider, number=number) -> None:
                if not self._syncing:
                    self._apply(p, number.value, number, slider)
        else:
            slider = gui.add_slider(label, p.minimum, p.maximum, p.step,
                                    float(np.clip(value, p.minimum, p.maximum)), hint=p.doc)
            self._sliders[p.key] = slider

            @slider.on_update
            def _(_event, p=p, slider=slider) -> None:
                if not self._syncing:
                    self._apply(p, slider.value, slider, None)

    def _apply(self, p: LiveParameter, value: float, main, log_slider) -> None:
        """A widget moved: hand the value to the run (checked there), then show what it took."""
        live = self.live
        try:
            value = live.set_parameter(p.key, float(value), "slider")
        except ConfigError as err:
            self._notify(f"{p.label}: not applied", str(err))
            value = live.parameter(p.key)
        self._syncing = True
        try:
            main.value = value
            if log_slider is not None:
                log_slider.value = float(np.clip(math.log10(max(value, p.minimum)),
                                                 log_slider.min, log_slider.max))
        finally:
            self._syncing = False

    # -- scene objects ------------------------------------------------------------------------

    def _build_run_scene(self, live: LiveRun, frame: Frame) -> None:
        scene = self.server.scene
        dx = live.config.physics.dx  # the particles drawn about as large as their spacing
        for k, wall in enumerate(live.config.walls):
            vertices, triangles = wall_mesh(wall)
            if len(triangles):
                scene.add_mesh_simple(f"/walls/surface{k}", vertices, triangles,
                                      color=(150, 150, 165), side="double", flat_shading=True,
                                      opacity=RAMP_OPACITY if wall.kind == "ramp"
                                      else WALL_OPACITY, cast_shadow=False)
        self.wall_cloud = scene.add_point_cloud(
            "/wall_particles", live.wall_points(), (150, 150, 160), point_size=0.7 * dx,
            point_shape="square", visible=self.wall_particles_box.value)
        self.fluid_cloud = scene.add_point_cloud(
            "/fluid", frame.fluid_positions, speed_colors(frame.fluid_speeds),
            point_size=0.9 * dx, point_shape="circle", precision="float32")
        board = frame.board
        if board is not None:
            self.board_box = scene.add_box("/board", (235, 130, 40), tuple(board.extent),
                                           position=board.position, wxyz=board.wxyz)
            self.contact_arrows = scene.add_arrows(
                "/contact_forces", self._arrow_points(board), (200, 30, 30),
                shaft_radius=0.004, head_radius=0.01, head_length=0.02)
        if live.config.controller is not None:
            c = live.config
            width = c.domain.max[0] - c.domain.min[0]
            self.target_marker = scene.add_box(
                "/target", (214, 39, 40), (width, 0.5, 0.004), opacity=0.3,
                position=(0.5 * (c.domain.min[0] + c.domain.max[0]), 0.25, c.controller.z_target))
        self._scene_run = live

    @staticmethod
    def _arrow_points(board) -> np.ndarray:
        """Arrows ending on the contact points, pointing down, 2 cm per newton."""
        down = np.array([0.0, -1.0, 0.0])
        out = []
        for point, share in ((board.nose, board.weight_ratio),
                             (board.tail, 1 - board.weight_ratio)):
            length = max(share * board.weight * 0.02, 1e-4)
            out.append([point - down * length, point])
        return np.asarray(out, dtype=np.float32)

    def _draw(self, live: LiveRun, frame: Frame) -> None:
        with self.server.atomic():
            if self._scene_run is not live:
                self.server.scene.reset()
                self._build_run_scene(live, frame)
                self._build_run_gui(live)
                for client in self.server.get_clients().values():
                    self._aim_camera(client, frame)
            else:
                self.fluid_cloud.points = frame.fluid_positions
                self.fluid_cloud.colors = speed_colors(frame.fluid_speeds)
                if frame.board is not None:
                    self.board_box.position = frame.board.position
                    self.board_box.wxyz = frame.board.wxyz
                    self.contact_arrows.points = self._arrow_points(frame.board)
                if live.config.controller is not None:
                    x, y, _ = self.target_marker.position
                    self.target_marker.position = (x, y, live.parameter("controller.z_target"))
        self.frames_sent += 1
        self.drawn_frame = frame

    def _aim_camera(self, client, frame: Frame | None = None) -> None:
        live = self.live
        frame = frame or (live.latest_frame() if live else None)
        if frame is None:
            return
        if frame.board is not None:
            target = frame.board.position
            # from above the side wall and behind the board, looking down into the channel
            client.camera.position = tuple(target + np.array([0.55, 0.75, -0.6]))
        else:
            c = live.config
            lo, hi = np.asarray(c.domain.min), np.asarray(c.domain.max)
            target = 0.5 * (lo + hi)
            span = float(np.max(hi - lo))
            client.camera.position = tuple(target + np.array([1.3 * span, 0.4 * span, 0.2 * span]))
        client.camera.look_at = tuple(target)

    # -- the publisher ------------------------------------------------------------------------

    def _publish_loop(self) -> None:
        period = 1.0 / FRAME_RATE
        last_text = last_plots = 0.0
        while not self._stopping.is_set():
            started = time.perf_counter()
            try:
                live = self.live
                live.use_threads(self._threads_now())
                if not self.server.get_clients():
                    # nobody watches: no frames to copy or send (a new tab gets the next one)
                    self._stopping.wait(period)
                    continue
                if frame_due(live is not self._scene_run, live.sim_time, self._drawn_time):
                    live.request_frame()
                frame = live.latest_frame()
                if frame is not None and (live is not self._scene_run or (
                        frame.serial != self._drawn_serial
                        and frame_due(False, frame.sim_time, self._drawn_time))):
                    self._draw(live, frame)
                    self._drawn_serial, self._drawn_time = frame.serial, frame.sim_time
                if started - last_text > 0.25:
                    self._update_text(live)
                    last_text = started
                if started - last_plots > 0.5 and self._plots and live is self._scene_run:
                    earlier = live.earlier_branches()
                    self.plots.update(live.history(), earlier[-1] if earlier else None)
                    last_plots = started
            except Exception:  # keep publishing; a bad frame must not end the viewer
                log.exception("publishing a frame failed")
            self._stopping.wait(max(0.0, period - (time.perf_counter() - started)))

    def _update_text(self, live: LiveRun) -> None:
        status = live.status
        if live.paused and status in ("relaxing", "running"):
            status = "paused"
        colour = {"running": "green", "relaxing": "orange", "paused": "gray",
                  "compiling": "gray", "starting": "gray"}.get(status, "red")
        detail = live.error or live.reason
        self.status_md.content = (f"**{live.config.scene.name}**: "
                                  f"<span style='color:{colour}'>**{status}**</span>"
                                  + (f" — {detail}" if detail else ""))
        rtf, rate = live.rates()
        frame = live.latest_frame()
        n = frame.particles if frame is not None else 0
        rows = [("sim time", f"{live.sim_time:.3f} s" if live.sim is not None else "—"),
                ("steps", f"{live.steps}"),
                ("real-time factor", "—" if not np.isfinite(rtf) else f"{rtf:.3f}"),
                ("particle-steps/s", "—" if not np.isfinite(rate) else f"{rate / 1e6:.2f} M"),
                ("particles", f"{n}"), ("h", f"{live.config.physics.h:g} m"),
                *self._expected_rows(live.config),
                ("h/dx", f"{live.config.physics.smoothing_ratio:g}"),
                ("threads", self._threads_text(live)),
                ("time step", step_text(live.config, self.scaled_step)),
                ("output", f"`{self.output_dir}`"),
                ("recording", f"`{self.recording}`" if self.recording else "off")]
        recorder = getattr(self, "recorder", None)
        if recorder is not None and recorder.limit_reached:
            rows.append(("recording limit", recorder.limit_reached))
        self.readout_md.content = "\n".join(["| | |", "|---|---|"]
                                            + [f"| {k} | {v} |" for k, v in rows])
        self.pause_button.label = "Resume" if live.paused else "Pause"
        self._update_timeline(live)

    def _update_timeline(self, live: LiveRun) -> None:
        """The go-back slider spans the states kept so far (none before the release)."""
        times = live.timeline()
        kept = bool(times)
        if kept and self.back_slider.max != max(times[-1], KEEP_EVERY_S):
            self.back_slider.max = max(times[-1], KEEP_EVERY_S)
        if self.back_slider.disabled == kept:
            self.back_slider.disabled = self.branch_button.disabled = not kept

    def _expected_rows(self, config: SceneConfig) -> list[tuple[str, str]]:
        """What the study of error against run time measured at this resolution, for the
        user to set beside what they see (docs/resolution.md); nothing where it did not."""
        line = expected_at(config)
        return [("expected", line.replace("|", "\\|"))] if line else []

    def _threads_text(self, live: LiveRun) -> str:
        import numba

        used, cores = live.numba_threads, numba.config.NUMBA_NUM_THREADS
        if used is None:
            return "—"
        if self.threads is None and used < cores:
            return f"{used} of {cores} (a core left to the browser on this machine)"
        return f"{used} of {cores}"


__all__ = ["ViewerApp", "PortInUse", "check_port_free", "is_loopback", "SPEED_SCALE_MAX"]
