"""The control panel of one browser tab (viser GUI, docked right): its folders and their handlers.

Playback (time, play, speed, loop, camera), Runs (files shown, upload to replace or to compare),
View (what the 3D view and the overlay show), Envelope (the trim-point view), Export (offline
HTML).  The plots, the timeline, the HUD and the readouts are drawn by the browser overlay.
"""

from __future__ import annotations

from pathlib import Path

import viser

from .cameras import MODES
from .playback import SPEEDS
from .runview import ViewOptions


def speed_label(s: float) -> str:
    return f"x{s:g}"


SHORTCUTS = ("Keys (3D view or plots focused): Space play/pause, \u2190/\u2192 step one sample (Shift: 1 s), "
             "+/\u2212 speed, Home/End, C camera, H HUD, P plots. Click or drag a chart or the timeline to seek.")


# the View folder's checkboxes of scene options (ViewOptions fields), in order
OPTION_BOXES = ("path", "track", "heights", "north", "grid", "air", "wind", "velocity", "thrust", "force", "axes")


class Panels:
    """The GUI elements of one tab; the tab (session.py) wires their handlers."""

    def __init__(self, gui: viser.GuiApi, options: ViewOptions, live: bool, envelope_open: bool,
                 export_default: Path) -> None:
        gui.configure_theme(control_width="medium", show_share_button=False)
        gui.main_panel.dock_right()
        with gui.add_folder("Playback"):
            self.time_slider = gui.add_slider("Time (s)", 0.0, 1.0, 0.01, 0.0)
            self.play_button = gui.add_button("Play", icon=viser.Icon.PLAYER_PLAY)
            self.speed = gui.add_dropdown("Speed", tuple(speed_label(v) for v in SPEEDS), initial_value="x1")
            self.loop = gui.add_checkbox("Loop", True)
            self.camera = gui.add_dropdown("Camera", MODES, initial_value="Chase",
                                           hint="Chase: behind along the heading; Follow: keeps your orbit; "
                                                "Side: from the left wing; Top: north up; Free: yours")
            self.reset_view = gui.add_button("Reset view", icon=viser.Icon.CAMERA)
            self.live = gui.add_checkbox("Follow the live flight", True, visible=live,
                                         hint="Show the newest simulated sample as it is computed")
            gui.add_markdown(f"<small>{SHORTCUTS}</small>")
        with gui.add_folder("Runs"):
            self.runs_info = gui.add_markdown("")
            self.upload = gui.add_upload_button("Load flight (replaces all)", icon=viser.Icon.UPLOAD)
            self.add_upload = gui.add_upload_button("Add flight to compare", icon=viser.Icon.PLUS)
            self.remove_last = gui.add_button("Remove the last run", icon=viser.Icon.TRASH, disabled=True)
            self.file_status = gui.add_markdown("")
        with gui.add_folder("View", expand_by_default=False):
            o = options
            self.hud = gui.add_checkbox("HUD and readouts", True)
            self.plots = gui.add_checkbox("Plots panel", True)
            self.sky = gui.add_checkbox("Sky and ground", True)
            self.path = gui.add_checkbox("Flight path", o.path)
            self.track = gui.add_checkbox("Ground track", o.track)
            self.heights = gui.add_checkbox("Height line and shadow", o.heights)
            self.north = gui.add_checkbox("North marker", o.north)
            self.grid = gui.add_checkbox("Ground grid", o.grid)
            self.air = gui.add_checkbox("Relative wind arrow (blue)", o.air)
            self.wind = gui.add_checkbox("Wind arrow (cyan)", o.wind)
            self.velocity = gui.add_checkbox("Velocity arrow (green)", o.velocity)
            self.thrust = gui.add_checkbox("Thrust arrows (orange)", o.thrust)
            self.force = gui.add_checkbox("Force F arrow (magenta)", o.force)
            self.axes = gui.add_checkbox("Body axes (b1 red, b2 green, b3 blue)", o.axes)
            self.scale = gui.add_slider("Aircraft display scale", 1.0, 50.0, 1.0, o.display_scale,
                                        hint="Enlarge the aircraft to see it on a long flight path")
        self.env_folder = gui.add_folder("Envelope", expand_by_default=envelope_open)
        with gui.add_folder("Export", expand_by_default=False):
            self.export_path = gui.add_text("Output file", str(export_default))
            self.export_button = gui.add_button("Export offline HTML", icon=viser.Icon.DOWNLOAD)
            self.export_status = gui.add_markdown("")
        # the overlay's commands come back through this hidden field (overlay.parse_command)
        self.bridge = gui.add_text("tsv-bridge", "", visible=False)
    def show_runs(self, runs_text: str, n_runs: int) -> None:
        self.runs_info.content = runs_text
        self.remove_last.disabled = n_runs < 2

    def set_playing(self, playing: bool) -> None:
        label = "Pause" if playing else "Play"
        if self.play_button.label != label:
            self.play_button.label = label
            self.play_button.icon = viser.Icon.PLAYER_PAUSE if playing else viser.Icon.PLAYER_PLAY
