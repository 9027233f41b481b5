"""The scene nodes of the runs in one scene (a browser tab, or the recording of an export).

WorldView: the ground grid at the ground height (under every run's track, with a margin) and the
north marker.  RunView: one run's vehicle (ghost-coloured for runs after the first), its flight
path, its ground track, its drop line and shadow; ``update(t)`` puts them at timeline time t.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import viser

from .runs import Run, RunSet
from .scene import (HeightMarker, add_flight_path, add_ground, add_ground_track, add_north, ground_extent,
                    path_segments, run_path_colors, track_segments)
from .vehicle import VehicleGeometry, VehicleModel, VehicleState, VehicleStyle


@dataclass
class ViewOptions:
    """What a tab shows in the 3D view (the View folder)."""

    path: bool = True
    track: bool = False  # the path, the drop line and the Top camera show it; lines cost software renderers most
    heights: bool = True
    north: bool = True
    grid: bool = True
    axes: bool = False
    air: bool = True
    wind: bool = True
    velocity: bool = True
    thrust: bool = True
    force: bool = False
    display_scale: float = 1.0


class WorldView:
    def __init__(self, scene: viser.SceneApi, root: str, runs: RunSet, margin: float | None = None) -> None:
        self.ground_z = -runs.ground_d
        pos = runs.positions()
        self.extent = ground_extent(pos, margin)
        self.grid = add_ground(scene, f"{root}/ground", pos, self.ground_z, margin)
        self.north = add_north(scene, f"{root}/north", pos, self.ground_z)

    def covers(self, runs: RunSet) -> bool:
        """True while every run's track stays 5 m inside the grid (a live flight may leave it)."""
        cx, cy, w, h = self.extent
        p = runs.positions()[:, :2]
        return bool(np.all(np.abs(p[:, 0] - cx) <= w / 2 - 5.0) and np.all(np.abs(p[:, 1] - cy) <= h / 2 - 5.0))

    def set_north_visible(self, on: bool) -> None:
        for h in self.north:
            h.visible = on

    def apply(self, opt: ViewOptions) -> None:
        self.set_north_visible(opt.north)
        self.grid.visible = opt.grid

    def remove(self) -> None:
        self.grid.remove()
        for h in self.north:
            h.remove()


class RunView:
    def __init__(self, scene: viser.SceneApi, root: str, run: Run, geom: VehicleGeometry) -> None:
        self.run = run
        name = f"{root}/run{run.index}"
        _, _, wing, opacity = run.style
        self.vehicle = VehicleModel(scene, f"{name}/vehicle", geom, animate_controls=run.sampler.has_inputs,
                                    style=VehicleStyle(wing=wing, opacity=None if opacity >= 1.0 else opacity))
        pos = run.sampler.pos_view
        self.path = add_flight_path(scene, f"{name}/path", pos, colors=run_path_colors(run.index, run.color))
        self.track = add_ground_track(scene, f"{name}/track", pos, -run.ground_d)
        self.marker = HeightMarker(scene, f"{name}/height", -run.ground_d, 0.35 * geom.span)
        self.geom = geom
        self.last: VehicleState | None = None

    def apply(self, opt: ViewOptions, hidden: bool = False) -> None:
        """Visibility and display scale from the tab's options (``hidden``: the trim view is open)."""
        self.path.visible = opt.path and not hidden
        self.track.visible = opt.track and not hidden
        self.marker.set_visible(opt.heights and not hidden)
        self.vehicle.set_visible(not hidden)
        self.vehicle.set_axes_visible(opt.axes)
        t = self.vehicle.toggles
        t.air, t.wind, t.velocity, t.thrust, t.force = opt.air, opt.wind, opt.velocity, opt.thrust, opt.force
        if self.vehicle.display_scale != opt.display_scale:
            self.vehicle.set_display_scale(opt.display_scale)
            self.marker.set_radius(0.35 * self.geom.span * opt.display_scale)

    def refresh_path(self) -> None:
        """The run grew (live): redraw its path and ground track."""
        pos = self.run.sampler.pos_view
        seg, cols = path_segments(pos, colors=run_path_colors(self.run.index, self.run.color))
        self.path.points, self.path.colors = seg, cols
        seg, cols = track_segments(pos, -self.run.ground_d)
        self.track.points, self.track.colors = seg, cols

    def state(self, t: float) -> VehicleState:
        return self.run.sampler.state(t)

    def update(self, t: float) -> VehicleState:
        """Put the run at timeline time t (clamped to its record); call inside an atomic block."""
        s = self.state(t)
        if self.vehicle.frame.visible:
            self.vehicle.update(s)
            self.marker.update(s.position)
        self.last = s
        return s

    def remove(self) -> None:
        for h in [self.path, self.track, self.marker.frame, self.marker.shadow, self.vehicle.at, self.vehicle.frame]:
            h.remove()
