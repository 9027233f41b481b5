"""Self-contained offline HTML of the runs: 3D scene, plots with the time cursor, HUD and readouts.

viser's scene serializer records a private, short-lived server (live viewers are not disturbed):
the scene (ground, paths, vehicles and their poses at ``fps``), the overlay's code and data, and its
clock frame (so the plots, the HUD and the readouts follow the recording's own playback bar).  The
file plays the flight at real time without a network.
"""

from __future__ import annotations

import socket
import uuid
from collections.abc import Mapping
from pathlib import Path

import numpy as np
import viser

from tailsitter_fmu.files import atomic_open
from tailsitter_fmu.parameters import default_parameters

from . import overlay
from .loading import Envelope, Trajectory
from .runs import RunSet
from .runview import RunView, ViewOptions, WorldView
from .scene import configure_world, overview_camera, to_scene
from .vehicle import VehicleGeometry

MAX_FRAMES = 6000
ROOT = "/export"


def free_port(host: str = "127.0.0.1") -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.bind((host, 0))
        return int(s.getsockname()[1])


def display_scale(extent: float, size: float) -> float:
    """Aircraft enlargement for an overview of a track of ``extent`` m (1 = true size)."""
    return float(min(50.0, max(1.0, round(extent / (20.0 * size)))))


def build_html(runs: RunSet | Trajectory, geom: VehicleGeometry, fps: float = 30.0, dark_mode: bool = False,
               envelope: Envelope | None = None, params: Mapping[str, float] | None = None) -> str:
    """The offline HTML document playing the runs at real time."""
    params = dict(params) if params is not None else default_parameters()
    if isinstance(runs, Trajectory):
        runs = RunSet([runs], float(params.get("ground_d", 0.0)))
    duration = runs.duration
    n_frames = int(min(MAX_FRAMES, max(1, round(duration * fps)) + 1))
    dt = duration / (n_frames - 1) if n_frames > 1 else 0.0
    server = viser.ViserServer(host="127.0.0.1", port=free_port(), verbose=False)
    try:
        configure_world(server)
        scene = server.scene
        pos = runs.positions()
        cam, look = overview_camera(pos, geom.size)
        server.initial_camera.position = tuple(to_scene(cam))
        server.initial_camera.look_at = tuple(to_scene(look))
        WorldView(scene, ROOT, runs)
        # the file opens on an overview of the whole track: enlarge the aircraft so it stays visible there
        extent = float(np.linalg.norm(pos.max(axis=0) - pos.min(axis=0)))
        opt = ViewOptions(display_scale=display_scale(extent, geom.size))
        views = [RunView(scene, ROOT, r, geom) for r in runs]
        for v in views:
            v.apply(opt)
        clock = scene.add_frame(overlay.CLOCK, show_axes=False)
        cfg = overlay.OverlayConfig(bridge=None, mode="export")
        overlay.send_to_recording(server, overlay.load_source(
            overlay.payload(runs, envelope, params, cfg, uuid.uuid4().hex)))
        t0 = runs.t0
        for v in views:
            v.update(t0)
        clock.position = overlay.clock_position(t0, -1, True, False, 3)
        rec = server.get_scene_serializer()
        for k in range(n_frames):
            t = t0 + k * dt
            with server.atomic():
                for v in views:
                    v.update(t)
                clock.position = overlay.clock_position(t, -1, True, False, 3)
            if k + 1 < n_frames:
                rec.insert_sleep(dt)
        return rec.as_html(dark_mode=dark_mode)
    finally:
        server.stop()


def export_html(runs: RunSet | Trajectory, geom: VehicleGeometry, out: str | Path, fps: float = 30.0,
                envelope: Envelope | None = None, params: Mapping[str, float] | None = None) -> Path:
    """Write the offline HTML atomically; returns the path."""
    html = build_html(runs, geom, fps=fps, envelope=envelope, params=params)
    p = Path(out)
    with atomic_open(p, "w", encoding="utf-8") as f:
        f.write(html)
    return p
