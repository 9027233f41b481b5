"""Envelope view: trim curves against pitch (or angle of attack) and the aircraft at a chosen trim point.

A trim point at pitch theta and airspeed V: attitude roll 0, pitch theta, yaw 0, flying north at V
(relative wind from the north), propellers at omega1 = -omega, omega2 = +omega, elevons at delta.
"""

from __future__ import annotations

import math
import threading
import time
from collections.abc import Callable

import numpy as np
import numpy.typing as npt
import viser

from .frames import attitude_to_view, ned_to_view, quat_from_euler_zyx
from .loading import Envelope
from .plots import CursorPlot, series_config
from .scene import WORLD, VehicleGeometry, VehicleModel, VehicleState

FloatArray = npt.NDArray[np.float64]
X_AXES = {"pitch theta (deg)": "theta_deg", "angle of attack alpha (deg)": "alpha_deg"}


def trim_state(env: Envelope, i: int, position: FloatArray, spin_time: float = 0.0) -> VehicleState:
    """The vehicle state of trim point ``i`` placed at ``position`` (viewer)."""
    theta = math.radians(float(env["theta_deg"][i]))
    V = float(env["airspeed"][i])
    omega = float(env["omega"][i])
    delta = math.radians(float(env["delta_deg"][i]))
    q = attitude_to_view(quat_from_euler_zyx(0.0, theta, 0.0))
    rel = ned_to_view(np.array([-V, 0.0, 0.0]))  # flying north at V in still air
    return VehicleState(position=position, wxyz=q, delta1=delta, delta2=delta,
                        prop_angle1=math.fmod(-omega * spin_time, 2 * math.pi),
                        prop_angle2=math.fmod(omega * spin_time, 2 * math.pi),
                        omega1=-omega, omega2=omega, rel_wind=rel, wind=None)


class EnvelopeView:
    """GUI folder 'Envelope' and the trim-point vehicle ``/trim``."""

    def __init__(self, server: viser.ViserServer, geom: VehicleGeometry, folder: viser.GuiFolderHandle,
                 on_toggle: Callable[[bool], None], on_upload: Callable[[viser.GuiEvent], None]) -> None:
        self.server = server
        self.geom = geom
        self.env: Envelope | None = None
        self._on_toggle = on_toggle
        self.position = np.array([0.0, 0.0, 3.0 * geom.size])
        self.vehicle = VehicleModel(server.scene, f"{WORLD}/trim", geom)
        self.vehicle.set_visible(False)
        self._lock = threading.Lock()
        self._stop = threading.Event()
        self.active = False
        self.updates = 0
        gui = server.gui
        with folder:
            self.info = gui.add_markdown("No envelope loaded (start with `--envelope FILE` or upload one).")
            self.upload = gui.add_upload_button("Load envelope CSV", icon=viser.Icon.UPLOAD, mime_type="text/csv")
            self.upload.on_upload(on_upload)
            self.show = gui.add_checkbox("Show trim point", False, disabled=True,
                                         hint="Shows the aircraft in the chosen trim attitude (pauses the flight)")
            self.point = gui.add_slider("Trim point", 0, 1, 1, 0, disabled=True)
            self.xaxis = gui.add_dropdown("Plot against", tuple(X_AXES)[:1], initial_value=tuple(X_AXES)[0])
            self.readout = gui.add_markdown("")
            self.plots: list[viser.GuiUplotHandle] = []
            self._plot_models: list[CursorPlot] = []
            self._plot_folder = gui.add_folder("Trim curves", expand_by_default=True)
        self.show.on_update(lambda _: self._toggle())
        self.point.on_update(lambda _: self.refresh())
        self.xaxis.on_update(lambda _: self._rebuild_plots())
        self._thread = threading.Thread(target=self._spin, name="viewer-trim-spin", daemon=True)
        self._thread.start()

    # --- data -------------------------------------------------------------------------------------
    def set_envelope(self, env: Envelope) -> None:
        with self._lock:
            self.env = env
        self.info.content = (f"**{env.name}**: {env.n} trim points, branch(es) {', '.join(env.branches())}.")
        self.point.max = max(1, env.n - 1)
        self.point.value = min(int(self.point.value), env.n - 1)
        self.point.disabled = env.n < 2
        self.show.disabled = False
        opts = tuple(k for k, c in X_AXES.items() if env.has(c))
        self.xaxis.options = opts
        self.xaxis.value = opts[0]
        self._rebuild_plots()
        self.refresh()

    def _rebuild_plots(self) -> None:
        env = self.env
        if env is None:
            return
        for p in self.plots:
            p.remove()
        self.plots, self._plot_models = [], []
        xcol = X_AXES.get(self.xaxis.value, "theta_deg")
        order = np.argsort(env[xcol], kind="stable")
        x = env[xcol][order]
        branches = env.branches()
        br = np.array(env.branch)[order]
        specs = [("airspeed", "airspeed (m/s)", 1.0), ("delta_deg", "elevon delta (deg)", 1.0),
                 ("omega", "propeller omega (rad/s)", 1.0)]
        if env.has("thrust"):
            specs.append(("thrust", "thrust per propeller (N)", 1.0))
        xlabel = self.xaxis.value
        with self._plot_folder:
            for col, title, k in specs:
                y = env[col][order] * k
                ys = [np.where(br == b, y, np.nan) for b in branches]
                model = CursorPlot.make(x, ys)
                ser = list(series_config(xlabel, [f"branch {b}" for b in branches], "selected"))
                for s in ser[1:-1]:
                    s["points"] = {"show": True, "size": 4}
                handle = self.server.gui.add_uplot(model.data(None), tuple(ser), title=title, aspect=1.6, scales={"x": {"time": False}})  # type: ignore[arg-type]
                self.plots.append(handle)
                self._plot_models.append(model)
        self._update_cursor()

    def _update_cursor(self) -> None:
        env = self.env
        if env is None:
            return
        i = int(self.point.value)
        xcol = X_AXES.get(self.xaxis.value, "theta_deg")
        xc = float(env[xcol][i])
        for h, m in zip(self.plots, self._plot_models):
            h.data = m.data(xc)

    # --- selection and display --------------------------------------------------------------------
    def selected(self) -> int:
        return int(self.point.value)

    def refresh(self) -> None:
        env = self.env
        if env is None:
            return
        i = min(self.selected(), env.n - 1)
        rows = [("pitch theta", f"{env['theta_deg'][i]:.2f} deg")]
        if env.has("alpha_deg"):
            rows.append(("angle of attack", f"{env['alpha_deg'][i]:.2f} deg"))
        rows += [("airspeed", f"{env['airspeed'][i]:.2f} m/s"), ("elevons delta", f"{env['delta_deg'][i]:.2f} deg"),
                 ("propellers omega", f"{env['omega'][i]:.1f} rad/s ({env['omega'][i] * 60 / (2 * math.pi):.0f} rpm)")]
        if env.has("thrust"):
            rows.append(("thrust", f"{env['thrust'][i]:.3f} N per propeller"))
        rows.append(("branch", env.branch[i]))
        if env.has("within_limits"):
            rows.append(("within omega/delta limits", "yes" if env["within_limits"][i] else "**no**"))
        self.readout.content = "| | |\n|---|---|\n" + "\n".join(f"| {a} | {b} |" for a, b in rows)
        self._update_cursor()
        if self.active:
            self._draw()

    def _draw(self) -> None:
        env = self.env
        if env is None:
            return
        s = trim_state(env, min(self.selected(), env.n - 1), self.position, time.perf_counter())
        with self.server.atomic():
            self.vehicle.update(s)
        self.updates += 1

    def _toggle(self) -> None:
        on = bool(self.show.value) and self.env is not None
        self.active = on
        self.vehicle.set_visible(on)
        if on:
            self._draw()
        self._on_toggle(on)

    def _spin(self) -> None:
        """Keep the propellers turning while the trim view is shown (30 Hz)."""
        while not self._stop.wait(1.0 / 30.0):
            if self.active:
                try:
                    self._draw()
                except Exception as e:
                    print(f"viewer: trim view update failed: {e}")

    def close(self) -> None:
        self._stop.set()
