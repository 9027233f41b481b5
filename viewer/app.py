"""The viewer application: scene, playback, readouts, plots, envelope, file loading and export."""

from __future__ import annotations

import math
import threading
import time
from pathlib import Path

import numpy as np
import viser

from .decimate import uniform_indices
from .envelope_view import EnvelopeView
from .export import build_html
from .loading import Envelope, LoadError, Trajectory, parse_envelope, parse_trajectory
from .playback import SPEEDS, Playback, TrajectorySampler
from .plots import CursorPlot, series_config
from .scene import (WORLD, VehicleGeometry, VehicleModel, add_flight_path, add_ground, chase_offset, configure_client_camera,
                    configure_world, overview_camera, to_scene)

DEG = 180.0 / math.pi
RPM = 60.0 / (2.0 * math.pi)
PLOT_POINTS = 600
PLOT_CURSOR_PERIOD = 0.2  # s of wall time between plot cursor updates while playing
# s of wall time between time-slider and readout updates while playing: every GUI update re-renders
# the control panel in the page, on the same CPU cores as the (software) WebGL rendering; at 30 Hz the
# slider and the readouts cost about 4 of ~30 frames per second in headless chromium (bench).
GUI_PERIOD = 0.1

# (title, [(column, label, scale)])
PLOT_SPECS: tuple[tuple[str, tuple[tuple[str, str, float], ...]], ...] = (
    ("Airspeed (m/s) and altitude (m)", (("airspeed", "airspeed", 1.0), ("-pos_d", "altitude", 1.0))),
    ("Pitch and angle of attack (deg)", (("pitch", "pitch", DEG), ("alpha", "alpha", DEG))),
    ("Elevons (deg)", (("delta1", "delta1 (left)", DEG), ("delta2", "delta2 (right)", DEG))),
    ("Propellers (rpm)", (("omega1", "omega1 (left)", RPM), ("omega2", "omega2 (right)", RPM))),
)


def _speed_label(s: float) -> str:
    return f"x{s:g}"


class ViewerApp:
    """One viser server showing one trajectory (replaceable by upload) and optionally an envelope."""

    def __init__(self, server: viser.ViserServer, traj: Trajectory, geom: VehicleGeometry,
                 envelope: Envelope | None = None, source: Path | None = None) -> None:
        self.server = server
        self.geom = geom
        self.source = source
        self._lock = threading.RLock()
        self._syncing = False
        self._last_cursor = 0.0
        self._last_gui = 0.0
        self.pose_updates = 0
        self.follow = True
        self.world = configure_world(server)
        self.vehicle = VehicleModel(server.scene, f"{WORLD}/vehicle", geom)
        self.path: viser.SceneNodeHandle | None = None
        self.ground: viser.SceneNodeHandle | None = None
        self.traj = traj
        self.sampler = TrajectorySampler(traj)
        self.playback = Playback(traj.t0, traj.t1, self._on_frame)
        self._build_gui(envelope is not None)
        self._install(traj)
        if envelope is not None:
            self.envelope.set_envelope(envelope)
        server.on_client_connect(self._on_connect)

    # --- GUI ----------------------------------------------------------------------------------------
    def _build_gui(self, has_env: bool) -> None:
        gui = self.server.gui
        gui.configure_theme(control_width="large")
        with gui.add_folder("Playback"):
            self.time_slider = gui.add_slider("Time (s)", 0.0, 1.0, 0.01, 0.0)
            self.play_button = gui.add_button("Play", icon=viser.Icon.PLAYER_PLAY)
            self.speed = gui.add_dropdown("Speed", tuple(_speed_label(s) for s in SPEEDS), initial_value="x1")
            self.loop = gui.add_checkbox("Loop", True)
            self.follow_box = gui.add_checkbox("Follow camera", True, hint="Keep the aircraft in the centre of the view")
            self.reset_view = gui.add_button("Reset view", icon=viser.Icon.CAMERA)
        with gui.add_folder("View", expand_by_default=False):
            self.axes_box = gui.add_checkbox("Body axes (b1 red, b2 green, b3 blue)", False)
            self.relwind_box = gui.add_checkbox("Relative wind arrow", True)
            self.wind_box = gui.add_checkbox("Wind arrow", True)
            self.path_box = gui.add_checkbox("Flight path", True)
            self.scale_slider = gui.add_slider("Aircraft display scale", 1.0, 50.0, 1.0, 1.0,
                                               hint="Enlarge the aircraft to see it on a long flight path")
        with gui.add_folder("Readouts"):
            self.readout = gui.add_markdown("")
        self.plots_folder = gui.add_folder("Plots", expand_by_default=False)
        self.plots: list[viser.GuiUplotHandle] = []
        self.plot_models: list[CursorPlot] = []
        env_folder = gui.add_folder("Envelope", expand_by_default=has_env)
        self.envelope = EnvelopeView(self.server, self.geom, env_folder, self._on_envelope_toggle, self._on_envelope_upload)
        with gui.add_folder("File"):
            self.file_info = gui.add_markdown("")
            self.upload = gui.add_upload_button("Load trajectory (CSV or .npy)", icon=viser.Icon.UPLOAD)
            self.file_status = gui.add_markdown("")
        with gui.add_folder("Export", expand_by_default=False):
            default = (self.source.with_suffix(".html") if self.source else Path("trajectory.html"))
            self.export_path = gui.add_text("Output file", str(default))
            self.export_button = gui.add_button("Export offline HTML", icon=viser.Icon.DOWNLOAD)
            self.export_status = gui.add_markdown("")

        self.time_slider.on_update(self._on_slider)
        self.play_button.on_click(lambda _: self.toggle_play())
        self.speed.on_update(lambda _: self._set_speed())
        self.loop.on_update(lambda _: setattr(self.playback, "loop", bool(self.loop.value)))
        self.follow_box.on_update(lambda _: self._set_follow(bool(self.follow_box.value)))
        self.reset_view.on_click(lambda e: self._reset_camera(e.client))
        self.axes_box.on_update(lambda _: (self.vehicle.set_axes_visible(self.axes_box.value),
                                           self.envelope.vehicle.set_axes_visible(self.axes_box.value)))
        self.relwind_box.on_update(lambda _: self._arrows())
        self.wind_box.on_update(lambda _: self._arrows())
        self.path_box.on_update(lambda _: self._path_visible())
        self.scale_slider.on_update(lambda _: self._set_scale(float(self.scale_slider.value)))
        self.upload.on_upload(self._on_upload)
        self.export_button.on_click(self._on_export)

    def _set_speed(self) -> None:
        self.playback.speed = float(str(self.speed.value).lstrip("x"))

    def _arrows(self) -> None:
        for v in (self.vehicle, self.envelope.vehicle):
            v.show_rel_wind = bool(self.relwind_box.value)
            v.show_wind = bool(self.wind_box.value)
        self.show_time(self.playback.time)

    def _set_scale(self, k: float) -> None:
        self.vehicle.set_display_scale(k)
        self.vehicle.arrow_scale = 0.06 * k
        self.show_time(self.playback.time)

    def _path_visible(self) -> None:
        if self.path is not None:
            self.path.visible = bool(self.path_box.value) and not self.envelope.active

    # --- trajectory -----------------------------------------------------------------------------------
    def _install(self, traj: Trajectory) -> None:
        """Show ``traj`` (first time or after an upload)."""
        with self._lock:
            self.playback.pause()
            self.traj = traj
            self.sampler = TrajectorySampler(traj)
            pos = self.sampler.pos_view
            with self.server.atomic():
                if self.path is not None:
                    self.path.remove()
                if self.ground is not None:
                    self.ground.remove()
                self.ground = add_ground(self.server.scene, f"{WORLD}/ground", pos)
                self.path = add_flight_path(self.server.scene, f"{WORLD}/path", pos)
            self._path_visible()
            dts = np.diff(traj.time)
            dts = dts[dts > 0]
            step = float(np.median(dts)) if dts.size else 0.01
            step = max(step, traj.duration / 20000.0, 1e-4)
            self._syncing = True
            try:
                self.time_slider.min = traj.t0
                self.time_slider.max = traj.t1 if traj.t1 > traj.t0 else traj.t0 + step
                self.time_slider.step = step
                self.time_slider.value = traj.t0
            finally:
                self._syncing = False
            self.playback.set_range(traj.t0, traj.t1)
            self.playback.seek(traj.t0)
            self.play_button.label = "Play"
            self.play_button.icon = viser.Icon.PLAYER_PLAY
            missing = [c for c in ("omega1", "omega2", "delta1", "delta2") if not traj.has(c)]
            note = (f" No {', '.join(missing)} recorded: controls not animated." if missing else "")
            self.file_info.content = (f"**{traj.name}**: {traj.n} samples, t = {traj.t0:.3f} .. {traj.t1:.3f} s "
                                      f"({traj.duration:.2f} s), {len(traj.columns)} columns.{note}")
            self._build_plots()
            cam, look = self._home_camera()
            self.server.initial_camera.position = tuple(to_scene(cam))
            self.server.initial_camera.look_at = tuple(to_scene(look))
            for c in self.server.get_clients().values():
                self._reset_camera(c)
            self.show_time(traj.t0)

    def _build_plots(self) -> None:
        for p in self.plots:
            p.remove()
        self.plots, self.plot_models = [], []
        traj = self.traj
        idx = uniform_indices(traj.n, PLOT_POINTS)
        x = traj.time[idx]
        with self.plots_folder:
            for title, spec in PLOT_SPECS:
                cols = [(c, lab, k) for c, lab, k in spec if traj.has(c.lstrip("-"))]
                if not cols:
                    continue
                ys = [(-traj[c[1:]] if c.startswith("-") else traj[c])[idx] * k for c, _, k in cols]
                model = CursorPlot.make(x, ys)
                ser = series_config("time (s)", [lab for _, lab, _ in cols])
                h = self.server.gui.add_uplot(model.data(traj.t0), ser, title=title, aspect=2.0, scales={"x": {"time": False}})  # type: ignore[arg-type]
                self.plots.append(h)
                self.plot_models.append(model)

    # --- time ------------------------------------------------------------------------------------------
    def _on_slider(self, _: viser.GuiEvent) -> None:
        if self._syncing:
            return
        t = float(self.time_slider.value)
        self.playback.seek(t)
        self.show_time(t, force_plots=True)

    def _on_frame(self, t: float) -> None:
        """Playback thread: one frame at time t (slider and readouts at most every GUI_PERIOD)."""
        with self._lock:
            playing = self.playback.playing
            now = time.perf_counter()
            gui = not playing or now - self._last_gui >= GUI_PERIOD
            if gui:
                self._last_gui = now
                self._set_slider(t)
            self.show_time(t, readouts=gui)
            if not playing:
                self._set_play_label(False)

    def _set_slider(self, t: float) -> None:
        self._syncing = True
        try:
            self.time_slider.value = t
        finally:
            self._syncing = False

    def show_time(self, t: float, force_plots: bool = False, readouts: bool = True) -> None:
        """Put the scene, readouts and plot cursors at time t."""
        with self._lock:
            s = self.sampler.state(t)
            with self.server.atomic():
                if not self.envelope.active:
                    self.vehicle.update(s)
                if self.follow:
                    self._follow(s.position)
            self.pose_updates += 1
            if readouts:
                self._readouts(t)
            now = time.perf_counter()
            if force_plots or not self.playback.playing or now - self._last_cursor > PLOT_CURSOR_PERIOD:
                self._last_cursor = now
                for h, m in zip(self.plots, self.plot_models):
                    h.data = m.data(t)

    def _readouts(self, t: float) -> None:
        tr = self.traj

        def val(name: str, k: float = 1.0, fmt: str = "{:.2f}") -> str:
            v = tr.value_at(name, t)
            return "n/a" if not math.isfinite(v) else fmt.format(v * k)

        rows = [
            ("time", f"{t:.3f} s"),
            ("airspeed", val("airspeed") + " m/s"),
            ("angle of attack", val("alpha", DEG, "{:.1f}") + " deg"),
            ("pitch", val("pitch", DEG, "{:.1f}") + " deg"),
            ("altitude (-pos_d)", val("pos_d", -1.0) + " m"),
            ("omega1 / omega2", f"{val('omega1', RPM, '{:.0f}')} / {val('omega2', RPM, '{:.0f}')} rpm"),
            ("delta1 / delta2", f"{val('delta1', DEG, '{:.1f}')} / {val('delta2', DEG, '{:.1f}')} deg"),
        ]
        if tr.has("wind_n", "wind_e", "wind_d"):
            rows.append(("wind N/E/D", f"{val('wind_n')} / {val('wind_e')} / {val('wind_d')} m/s"))
        self.readout.content = "| | |\n|---|---|\n" + "\n".join(f"| {a} | {b} |" for a, b in rows)

    def toggle_play(self) -> None:
        if self.playback.playing:
            self.playback.pause()
            self._set_play_label(False)
            with self._lock:  # the slider and readouts may lag the pose by up to GUI_PERIOD
                t = self.playback.time
                self._set_slider(t)
                self.show_time(t, force_plots=True)
        else:
            if self.envelope.active:
                self.envelope.show.value = False
            self.playback.play()
            self._set_play_label(True)

    def _set_play_label(self, playing: bool) -> None:
        label = "Pause" if playing else "Play"
        if self.play_button.label != label:
            self.play_button.label = label
            self.play_button.icon = viser.Icon.PLAYER_PAUSE if playing else viser.Icon.PLAYER_PLAY

    # --- camera ------------------------------------------------------------------------------------------
    def _set_follow(self, on: bool) -> None:
        self.follow = on
        for c in self.server.get_clients().values():
            self._reset_camera(c)

    def _follow(self, pos: np.ndarray) -> None:
        for c in self.server.get_clients().values():
            try:
                c.camera.position = np.asarray(c.camera.position) + (to_scene(pos) - np.asarray(c.camera.look_at))
            except (AssertionError, ValueError):
                pass  # client has not reported its camera yet

    def _home_camera(self) -> tuple[np.ndarray, np.ndarray]:
        """Chase view of the aircraft (trim view: the trim aircraft; no follow: the whole track)."""
        if self.envelope.active:
            look = self.envelope.position
            return look + np.array([3.2, -1.2, 0.6]) * self.geom.size, look  # from the east: pitch visible
        if not self.follow:
            return overview_camera(self.sampler.pos_view, self.geom.size)
        look = self.sampler.state(self.playback.time).position
        return look + chase_offset(self.geom.size) * float(self.scale_slider.value), look

    def _reset_camera(self, client: viser.ClientHandle | None) -> None:
        if client is None:
            return
        cam, look = self._home_camera()
        client.camera.position = to_scene(cam)
        client.camera.look_at = to_scene(look)
        client.camera.up_direction = (0.0, 0.0, 1.0)

    def _on_connect(self, client: viser.ClientHandle) -> None:
        # the initial camera set on the server applies to new clients; limits in scene units
        configure_client_camera(client)

    # --- envelope ---------------------------------------------------------------------------------------
    def _on_envelope_toggle(self, on: bool) -> None:
        if on:
            self.playback.pause()
            self._set_play_label(False)
            self._set_slider(self.playback.time)
        self.vehicle.set_visible(not on)
        self._path_visible()
        for c in self.server.get_clients().values():
            self._reset_camera(c)
        if not on:
            self.show_time(self.playback.time)

    def _on_envelope_upload(self, event: viser.GuiEvent) -> None:
        f = event.target.value
        try:
            env = parse_envelope(f.content, f.name or "upload")
        except LoadError as e:
            self.envelope.info.content = f"**Not loaded:** {e}"
            self._error(event.client, "Envelope not loaded", str(e))
            return
        self.envelope.set_envelope(env)
        self._notify(event.client, "Envelope loaded", f"{env.name}: {env.n} trim points")

    # --- file ---------------------------------------------------------------------------------------------
    def _on_upload(self, event: viser.GuiEvent) -> None:
        f = event.target.value
        try:
            traj = parse_trajectory(f.content, f.name or "upload")
        except LoadError as e:
            self.file_status.content = f"**Not loaded:** {e}  \nStill showing **{self.traj.name}**."
            self._error(event.client, "Trajectory not loaded", f"{e} (still showing {self.traj.name})")
            return
        self._install(traj)
        self.source = None
        self.file_status.content = f"Loaded **{traj.name}** from the browser."
        self._notify(event.client, "Trajectory loaded", f"{traj.name}: {traj.n} samples")

    def _notify(self, client: viser.ClientHandle | None, title: str, body: str) -> None:
        if client is not None:
            client.add_notification(title, body, auto_close_seconds=5.0, color="green")

    def _error(self, client: viser.ClientHandle | None, title: str, body: str) -> None:
        if client is not None:
            client.add_notification(title, body, with_close_button=True, color="red")
        print(f"viewer: {title}: {body}")

    # --- export ---------------------------------------------------------------------------------------------
    def _on_export(self, event: viser.GuiEvent) -> None:
        from tailsitter_fmu.files import OutputPathError, atomic_open

        out = Path(str(self.export_path.value).strip() or "trajectory.html")
        self.export_button.disabled = True
        self.export_status.content = "Exporting..."
        try:
            html = build_html(self.traj, self.geom)
            with atomic_open(out, "w", encoding="utf-8") as fh:
                fh.write(html)
        except (OutputPathError, OSError) as e:
            self.export_status.content = f"**Export failed:** {e}"
            self._error(event.client, "Export failed", str(e))
            return
        finally:
            self.export_button.disabled = False
        size = out.stat().st_size / 1e6
        self.export_status.content = f"Wrote **{out}** ({size:.1f} MB); it plays offline in any browser."
        self.last_export = out
        if event.client is not None:
            event.client.send_file_download(out.name, html.encode("utf-8"))

    def close(self) -> None:
        self.playback.stop()
        self.envelope.close()
