"""One browser tab: its own playback (time, play state, speed), camera, scene nodes, GUI and overlay.

Every tab that connects gets a Session: tabs do not disturb each other (one may play while another
is paused at another time).  The runs, the envelope and the vehicle are the application's
(shared, see app.py); a Session draws them in its tab's scene (``client.scene``) and updates them
inside ``client.atomic()``.
"""

from __future__ import annotations

import math
import threading
import time
import uuid
from pathlib import Path

import numpy as np
import viser

from . import cameras, overlay
from .envelope_view import EnvelopeView
from .panels import OPTION_BOXES, Panels
from .playback import SPEEDS, Playback
from .runview import RunView, ViewOptions, WorldView
from .scene import configure_client_camera, from_scene, overview_camera, to_scene
from .shared import Shared

ROOT = "/tab"
# s of wall time between time-slider updates while playing: every GUI update re-renders the control
# panel, on the same CPU cores as the (software) WebGL rendering.  The overlay follows every frame.
GUI_PERIOD = 0.1
PATH_PERIOD = 0.5  # s of wall time between redraws of a live run's path


class Session:
    def __init__(self, app: Shared, client: viser.ClientHandle) -> None:
        self.app = app
        self.client = client
        self.scene = client.scene
        self.gui = client.gui
        self._lock = threading.RLock()
        self._syncing = False
        self._last_gui = 0.0
        self._cam_heading: float | None = None
        self._cam_wall = 0.0
        self._cam_distance: float | None = None
        self._last_path = 0.0
        self.pose_updates = 0
        self.commands = 0
        self.camera_mode = "Chase"
        self.live_follow = True
        self.overlay_options = {"hud": True, "plots": True, "sky": True}
        self.options = ViewOptions()
        self.load_id = ""
        self.closed = False
        configure_client_camera(client)
        self.clock = self.scene.add_frame(overlay.CLOCK, show_axes=False)
        self.panels = Panels(self.gui, self.options, live=app.live is not None, envelope_open=app.envelope is not None,
                             export_default=app.source.with_suffix(".html") if app.source else Path("flight.html"))
        self._wire_panels()
        self.envelope = EnvelopeView(app.server, self.scene, self.gui, ROOT, app.geom, self.panels.env_folder,
                                     np.zeros(3), self._on_envelope_toggle, app.on_envelope_upload, self._on_trim_point)
        self.world: WorldView | None = None
        self.views: list[RunView] = []
        runs = app.runs
        self.playback = Playback(runs.t0, runs.t1, self._on_frame)
        self.install_runs()
        if app.envelope is not None:
            self.set_envelope(app.envelope)

    def _wire_panels(self) -> None:
        p, app = self.panels, self.app
        p.time_slider.on_update(self.on_slider)
        p.play_button.on_click(lambda _: self.toggle_play())
        p.speed.on_update(lambda _: self.set_speed(float(str(p.speed.value).lstrip("x"))))
        p.loop.on_update(lambda _: setattr(self.playback, "loop", bool(p.loop.value)))
        p.camera.on_update(lambda _: self.set_camera(str(p.camera.value)))
        p.reset_view.on_click(lambda _: self.reset_camera())
        p.live.on_update(lambda _: self.set_live_follow(bool(p.live.value)))
        p.upload.on_upload(lambda e: app.on_upload(e, replace=True))
        p.add_upload.on_upload(lambda e: app.on_upload(e, replace=False))
        p.remove_last.on_click(lambda e: app.remove_last_run(e.client))
        p.hud.on_update(lambda _: self.set_overlay_option("hud", bool(p.hud.value)))
        p.plots.on_update(lambda _: self.set_overlay_option("plots", bool(p.plots.value)))
        p.sky.on_update(lambda _: self.set_overlay_option("sky", bool(p.sky.value)))
        for name in OPTION_BOXES:
            box = getattr(p, name)
            box.on_update(lambda _, n=name, b=box: self.set_option(n, bool(b.value)))
        p.scale.on_update(lambda _: self.set_option("display_scale", float(p.scale.value)))
        p.export_button.on_click(self.on_export)
        p.bridge.on_update(lambda _: self.on_command(str(p.bridge.value)))

    # --- the runs ---------------------------------------------------------------------------
    @property
    def runs(self):  # type: ignore[no-untyped-def]
        return self.app.runs

    def install_runs(self, keep_time: bool = False) -> None:
        """(Re)build the scene and the overlay for the application's runs."""
        with self._lock:
            runs = self.app.runs
            t_keep = self.playback.time
            self.playback.pause()
            with self.client.atomic():
                if self.world is not None:
                    self.world.remove()
                for v in self.views:
                    v.remove()
                self.world = WorldView(self.scene, ROOT, runs, self._grid_margin())
                self.world.apply(self.options)
                self.views = [RunView(self.scene, ROOT, r, self.app.geom) for r in runs]
                for v in self.views:
                    v.apply(self.options, hidden=self.envelope.active)
            start = runs.primary.sampler.pos_view[0]
            self.envelope.position = start + np.array([0.0, 0.0, 2.0 * self.app.geom.size])
            self.set_time_range(keep_time)
            self.panels.set_playing(False)
            self.panels.show_runs(self.app.runs_markdown(), len(runs))
            self.send_overlay()
            t = min(max(t_keep, runs.t0), runs.t1) if keep_time else runs.t0
            self.playback.seek(t)
            self._set_slider(t)
            self._cam_heading = None
            self.reset_camera()
            self.show_time(t)

    def set_time_range(self, keep_time: bool = False) -> None:
        runs = self.app.runs
        step = runs.step()
        self._syncing = True
        try:
            sl = self.panels.time_slider
            sl.min = runs.t0
            sl.max = runs.t1 if runs.t1 > runs.t0 else runs.t0 + step
            sl.step = step
        finally:
            self._syncing = False
        self.playback.set_range(runs.t0, runs.t1)

    def send_overlay(self) -> None:
        self.load_id = uuid.uuid4().hex
        cfg = overlay.OverlayConfig(bridge=self.panels.bridge._impl.uuid, mode="live")
        p = overlay.payload(self.app.runs, self.app.envelope, self.app.params, cfg, self.load_id)
        overlay.send_to_client(self.client, overlay.load_source(p))
        for k, v in self.overlay_options.items():
            if not v:
                overlay.send_to_client(self.client, overlay.option_source(k, v))

    def set_envelope(self, env) -> None:  # type: ignore[no-untyped-def]
        self.envelope.set_envelope(env)
        self.panels.env_folder.expand_by_default = True
        self.send_overlay()
        self.show_time(self.playback.time, force=True)

    # --- live -------------------------------------------------------------------------------
    def live_rows(self, run_index: int, start: int, stop: int) -> None:
        """Rows start:stop were appended to a (live) run: extend the timeline, the overlay, the view."""
        with self._lock:
            if self.closed:
                return
            run = self.app.runs[run_index]
            view = self.views[run_index]
            view.run = run
            overlay.send_to_client(self.client, overlay.append_source(self.load_id, run, start, stop))
            self.set_time_range()
            now = time.perf_counter()
            if now - self._last_path >= PATH_PERIOD:
                self._refresh_paths(run_index)
            if self.live_follow and not self.playback.playing:
                t = self.app.runs.t1
                self.playback.seek(t)
                self._frame(t, gui=now - self._last_gui >= GUI_PERIOD)

    def _refresh_paths(self, run_index: int) -> None:
        self._last_path = time.perf_counter()
        with self.client.atomic():
            self.views[run_index].refresh_path()
            if self.world is not None and not self.world.covers(self.app.runs):
                self.world.remove()
                self.world = WorldView(self.scene, ROOT, self.app.runs, self._grid_margin())
                self.world.apply(self.options)
            self.panels.show_runs(self.app.runs_markdown(), len(self.app.runs))

    def _grid_margin(self) -> float | None:
        """A live flight is still going somewhere: give its grid room (80 m) to grow into."""
        return 80.0 if self.app.live is not None and not self.app.live.done else None

    def live_done(self) -> None:
        """The live flight is complete: final path, the clock's live flag off."""
        with self._lock:
            if self.closed:
                return
            self._refresh_paths(len(self.views) - 1)
            self.panels.live.visible = False
            if self.live_follow and not self.playback.playing:
                self.playback.seek(self.app.runs.t1)
            self._set_slider(self.playback.time)
            self.show_time(self.playback.time, force=True)

    def set_live_follow(self, on: bool) -> None:
        self.live_follow = on
        if on:
            self.playback.pause()
            self.panels.set_playing(False)
            t = self.app.runs.t1
            self.playback.seek(t)
            self.show_time(t, force=True)

    # --- time ---------------------------------------------------------------------------------
    def on_slider(self, _: viser.GuiEvent) -> None:
        if self._syncing:
            return
        self.seek(float(self.panels.time_slider.value), from_slider=True)

    def seek(self, t: float, from_slider: bool = False) -> None:
        with self._lock:
            if self.app.live is not None and not self.app.live.done and t < self.app.runs.t1 - 1e-9:
                self.live_follow = False
                self.panels.live.value = False
            self.playback.seek(t)
            t = self.playback.time
            if not from_slider:
                self._set_slider(t)
            self._cam_heading = None
            self.show_time(t, force=True)

    def _on_frame(self, t: float) -> None:
        """Playback thread: one frame at time t (the slider at most every GUI_PERIOD)."""
        with self._lock:
            now = time.perf_counter()
            playing = self.playback.playing
            gui = not playing or now - self._last_gui >= GUI_PERIOD
            self._frame(t, gui)
            if not playing:
                self.panels.set_playing(False)

    def _frame(self, t: float, gui: bool) -> None:
        if gui:
            self._last_gui = time.perf_counter()
            self._set_slider(t)
        self.show_time(t)

    def _set_slider(self, t: float) -> None:
        self._syncing = True
        try:
            self.panels.time_slider.value = t
        finally:
            self._syncing = False

    def show_time(self, t: float, force: bool = False) -> None:
        """Put every run, the camera and the overlay's clock at time t (one atomic update)."""
        with self._lock:
            if self.closed:
                return
            with self.client.atomic():
                states = [v.update(t) for v in self.views] if not self.envelope.active else []
                self.clock.position = overlay.clock_position(t, self.envelope.selected(), self.playback.playing,
                                                             self._is_live(), self._speed_index())
                if states:
                    self._camera_frame(states[0])
            self.pose_updates += 1

    def _is_live(self) -> bool:
        return self.app.live is not None and not self.app.live.done and self.live_follow

    def _speed_index(self) -> int:
        sp = self.playback.speed
        return min(range(len(SPEEDS)), key=lambda i: abs(SPEEDS[i] - sp))

    def toggle_play(self) -> None:
        with self._lock:
            if self.playback.playing:
                self.playback.pause()
                self.panels.set_playing(False)
                t = self.playback.time  # the slider may lag the pose by up to GUI_PERIOD
                self._set_slider(t)
                self.show_time(t, force=True)
            else:
                if self.envelope.active:
                    self.envelope.show.value = False
                if self.app.live is not None and not self.app.live.done:
                    self.live_follow = False
                    self.panels.live.value = False
                self.playback.play()
                self.panels.set_playing(True)

    def set_speed(self, speed: float) -> None:
        self.playback.speed = speed
        self.show_time(self.playback.time)

    def step(self, n: int) -> None:
        """Move n samples of the primary run from the current time (pauses)."""
        if self.playback.playing:
            self.toggle_play()
        ts = self.app.runs.sample_times()
        t = self.playback.time
        eps = 1e-9 * max(1.0, abs(t))
        if n > 0:  # the n-th sample after t
            j = int(np.searchsorted(ts, t + eps, side="right")) + n - 1
        else:  # the |n|-th sample before t
            j = int(np.searchsorted(ts, t - eps, side="left")) + n
        self.seek(float(ts[int(np.clip(j, 0, ts.size - 1))]))

    # --- commands from the overlay --------------------------------------------------------------
    def on_command(self, text: str) -> None:
        cmd = overlay.parse_command(text)
        if cmd is None:
            return
        self.commands += 1
        n, a = cmd.name, cmd.args
        if n == "seek":
            if self.playback.playing:
                self.playback.pause()
                self.panels.set_playing(False)
            self.seek(float(a[0]))
        elif n == "toggle":
            self.toggle_play()
        elif n == "play" and not self.playback.playing or n == "pause" and self.playback.playing:
            self.toggle_play()
        elif n == "step":
            self.step(int(a[0]))
        elif n == "stepsec":
            self.seek(self.playback.time + float(a[0]))
        elif n == "speed":
            i = int(np.clip(self._speed_index() + int(a[0]), 0, len(SPEEDS) - 1))
            self.panels.speed.value = f"x{SPEEDS[i]:g}"
            self.set_speed(SPEEDS[i])
        elif n == "camera":
            i = (cameras.MODES.index(self.camera_mode) + 1) % len(cameras.MODES)
            self.panels.camera.value = cameras.MODES[i]
            self.set_camera(cameras.MODES[i])
        elif n == "trim" and self.envelope.env is not None:
            self.envelope.point.value = int(np.clip(int(a[0]), 0, self.envelope.env.n - 1))
            self.envelope.refresh()
        elif n == "live":
            self.panels.live.value = True
            self.set_live_follow(True)

    # --- options -----------------------------------------------------------------------------
    def set_option(self, name: str, value: object) -> None:
        with self._lock:
            setattr(self.options, name, value)
            with self.client.atomic():
                for v in self.views:
                    v.apply(self.options, hidden=self.envelope.active)
                if self.world is not None:
                    self.world.apply(self.options)
                if self.envelope.active:
                    self.envelope.vehicle.set_axes_visible(self.options.axes)
            self.show_time(self.playback.time, force=True)

    def set_overlay_option(self, name: str, value: bool) -> None:
        self.overlay_options[name] = value
        overlay.send_to_client(self.client, overlay.option_source(name, value))

    # --- camera -------------------------------------------------------------------------------
    def set_camera(self, mode: str) -> None:
        self.camera_mode = mode
        self._cam_heading = None
        if mode in ("Chase", "Side", "Top"):
            self._cam_distance = None
        self.reset_camera()

    def _distance(self) -> float:
        cam = self.client.camera
        try:
            d = float(np.linalg.norm(from_scene(cam.position) - from_scene(cam.look_at)))
        except (AssertionError, ValueError):
            d = 0.0
        if self._cam_distance is None or not math.isfinite(d) or d <= 0:
            return cameras.default_distance(self.app.geom.size, self.options.display_scale)
        return d

    def _camera_frame(self, s) -> None:  # type: ignore[no-untyped-def]
        mode = self.camera_mode
        if mode == "Free":
            return
        cam = self.client.camera
        if mode == "Follow":
            try:
                c, look = cameras.follow(from_scene(cam.position), from_scene(cam.look_at), s.position)
            except (AssertionError, ValueError):
                return  # the client has not reported its camera yet
        else:
            now = time.perf_counter()
            h = cameras.heading_angle_of(s.wxyz)
            dt = now - self._cam_wall if self.playback.playing else 0.0
            self._cam_heading = cameras.smooth_angle(self._cam_heading, h, dt)
            self._cam_wall = now
            d = self._distance()
            self._cam_distance = d
            c, look = cameras.pose(mode, s.position, self._cam_heading, d)  # type: ignore[misc]
        cam.position = to_scene(c)
        cam.look_at = to_scene(look)

    def home_camera(self) -> tuple[np.ndarray, np.ndarray]:
        if self.envelope.active:
            look = self.envelope.position
            return look + np.array([3.2, -1.2, 0.6]) * self.app.geom.size, look  # from the east: pitch visible
        s = self.views[0].state(self.playback.time) if self.views else None
        if self.camera_mode == "Free" or s is None:
            return overview_camera(self.app.runs.positions(), self.app.geom.size)
        h = cameras.heading_angle_of(s.wxyz)
        d = cameras.default_distance(self.app.geom.size, self.options.display_scale)
        pose = cameras.pose(self.camera_mode if self.camera_mode != "Follow" else "Chase", s.position, h, d)
        assert pose is not None
        return pose

    def reset_camera(self) -> None:
        cam, look = self.home_camera()
        self._cam_distance = None
        c = self.client.camera
        c.up_direction = (0.0, 0.0, 1.0)
        c.position = to_scene(cam)
        c.look_at = to_scene(look)

    # --- envelope -----------------------------------------------------------------------------
    def _on_envelope_toggle(self, on: bool) -> None:
        if on:
            self.playback.pause()
            self.panels.set_playing(False)
            self._set_slider(self.playback.time)
        with self.client.atomic():
            for v in self.views:
                v.apply(self.options, hidden=on)
            self.envelope.vehicle.set_axes_visible(self.options.axes)
        self.reset_camera()
        self.show_time(self.playback.time, force=True)

    def _on_trim_point(self) -> None:
        self.show_time(self.playback.time, force=True)

    # --- export --------------------------------------------------------------------------------
    def on_export(self, event: viser.GuiEvent) -> None:
        from tailsitter_fmu.files import OutputPathError, atomic_open

        from .export import build_html

        p = self.panels
        out = Path(str(p.export_path.value).strip() or "flight.html")
        p.export_button.disabled = True
        p.export_status.content = "Exporting..."
        try:
            html = build_html(self.app.runs, self.app.geom, envelope=self.app.envelope, params=self.app.params)
            with atomic_open(out, "w", encoding="utf-8") as fh:
                fh.write(html)
        except (OutputPathError, OSError) as e:
            p.export_status.content = f"**Export failed:** {e}"
            self.app.error(event.client, "Export failed", str(e))
            return
        finally:
            p.export_button.disabled = False
        size = out.stat().st_size / 1e6
        p.export_status.content = f"Wrote **{out}** ({size:.1f} MB); it plays offline in any browser."
        self.last_export = out
        if event.client is not None:
            event.client.send_file_download(out.name, html.encode("utf-8"))

    def close(self) -> None:
        self.closed = True
        self.playback.stop()
        self.envelope.close()
