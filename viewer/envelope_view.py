"""Envelope view: the trim point chosen in the GUI, shown as an aircraft in that attitude.

A trim point at pitch theta and airspeed V: attitude roll 0, pitch theta, yaw 0, flying north at V
(relative wind from the north), propellers at omega1 = -omega, omega2 = +omega, elevons at delta.
The trim curves themselves (paper Fig. 11, with the limits and the flight's operating point) are
drawn by the browser overlay (web/envelope.js); the chosen point is sent to it with the clock.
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
from .vehicle import VehicleGeometry, VehicleModel, VehicleState

FloatArray = npt.NDArray[np.float64]
RPM = 60.0 / (2.0 * math.pi)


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
    """GUI folder 'Envelope' of one tab and that tab's trim-point vehicle."""

    def __init__(self, server: viser.ViserServer, scene: viser.SceneApi, gui: viser.GuiApi, root: str,
                 geom: VehicleGeometry, folder: viser.GuiFolderHandle, position: FloatArray,
                 on_toggle: Callable[[bool], None], on_upload: Callable[[viser.GuiEvent], None],
                 on_point: Callable[[], None]) -> None:
        self.server = server
        self.geom = geom
        self.env: Envelope | None = None
        self._on_toggle = on_toggle
        self._on_point = on_point
        self.position = np.asarray(position, dtype=np.float64)
        self.vehicle = VehicleModel(scene, f"{root}/trim", geom)
        self.vehicle.set_visible(False)
        self._stop = threading.Event()
        self.active = False
        self.updates = 0
        with folder:
            self.info = gui.add_markdown("No envelope loaded (start with `--envelope FILE` or upload one).")
            self.upload = gui.add_upload_button("Load envelope CSV", icon=viser.Icon.UPLOAD, mime_type="text/csv")
            self.upload.on_upload(on_upload)
            self.show = gui.add_checkbox("Show trim point", False, disabled=True,
                                         hint="Shows the aircraft in the chosen trim attitude (pauses the flight)")
            self.point = gui.add_slider("Trim point", 0, 1, 1, 0, disabled=True,
                                        hint="Also: click a trim curve in the plots' Envelope tab")
            self.readout = gui.add_markdown("")
        self.show.on_update(lambda _: self._toggle())
        self.point.on_update(lambda _: self.refresh())
        self._thread = threading.Thread(target=self._spin, name="viewer-trim-spin", daemon=True)
        self._thread.start()

    def set_envelope(self, env: Envelope | None) -> None:
        self.env = env
        if env is None:
            return
        self.info.content = (f"**{env.name}**: {env.n} trim points, branch(es) {', '.join(env.branches())}. "
                             "Curves: *Envelope* tab of the plots.")
        self.point.max = max(1, env.n - 1)
        self.point.value = min(int(self.point.value), env.n - 1)
        self.point.disabled = env.n < 2
        self.show.disabled = False
        self.refresh()

    def selected(self) -> int:
        return int(self.point.value) if self.env is not None else -1

    def refresh(self) -> None:
        env = self.env
        if env is None:
            return
        i = min(self.selected(), env.n - 1)
        rows = [("pitch theta", f"{env['theta_deg'][i]:.2f} deg")]
        if env.has("alpha_deg"):
            rows.append(("angle of attack", f"{env['alpha_deg'][i]:.2f} deg"))
        rows += [("airspeed", f"{env['airspeed'][i]:.2f} m/s"), ("elevons delta", f"{env['delta_deg'][i]:.2f} deg"),
                 ("propellers omega", f"{abs(env['omega'][i]) * RPM:.0f} rpm ({env['omega'][i]:.1f} rad/s)")]
        if env.has("thrust"):
            rows.append(("thrust", f"{env['thrust'][i]:.3f} N per propeller"))
        rows.append(("branch", env.branch[i]))
        if env.has("within_limits"):
            rows.append(("within omega/delta limits", "yes" if env["within_limits"][i] else "**no**"))
        self.readout.content = "| | |\n|---|---|\n" + "\n".join(f"| {a} | {b} |" for a, b in rows)
        self._on_point()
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
