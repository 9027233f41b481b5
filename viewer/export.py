"""Self-contained offline HTML of a trajectory (viser's scene serializer, ``as_html()``).

The recording is made on a private, short-lived viser server so that live viewers are not
disturbed; the file plays the flight at real time, scene only (no GUI), without a network.
"""

from __future__ import annotations

import socket
from pathlib import Path

import numpy as np
import viser

from tailsitter_fmu.files import atomic_open

from .loading import Trajectory
from .playback import TrajectorySampler
from .scene import WORLD, VehicleGeometry, VehicleModel, add_flight_path, add_ground, configure_world, overview_camera, to_scene

MAX_FRAMES = 6000


def free_port(host: str = "127.0.0.1") -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.bind((host, 0))
        return int(s.getsockname()[1])


def display_scale(extent: float, size: float) -> float:
    """Aircraft enlargement for an overview of a track of ``extent`` m (1 = true size)."""
    return float(min(50.0, max(1.0, round(extent / (40.0 * size)))))


def build_html(traj: Trajectory, geom: VehicleGeometry, fps: float = 30.0, dark_mode: bool = False) -> str:
    """The offline HTML document playing ``traj`` at real time."""
    sampler = TrajectorySampler(traj)
    duration = traj.duration
    n_frames = int(min(MAX_FRAMES, max(1, round(duration * fps)) + 1))
    dt = duration / (n_frames - 1) if n_frames > 1 else 0.0
    server = viser.ViserServer(host="127.0.0.1", port=free_port(), verbose=False)
    try:
        configure_world(server)
        pos = sampler.pos_view
        cam, look = overview_camera(pos, geom.size)
        server.initial_camera.position = tuple(to_scene(cam))
        server.initial_camera.look_at = tuple(to_scene(look))
        add_ground(server.scene, f"{WORLD}/ground", pos)
        add_flight_path(server.scene, f"{WORLD}/path", pos)
        vehicle = VehicleModel(server.scene, f"{WORLD}/vehicle", geom, animate_controls=sampler.has_inputs)
        # the file opens on an overview of the whole track: enlarge the aircraft so it stays visible there
        extent = float(np.linalg.norm(pos.max(axis=0) - pos.min(axis=0)))
        k = display_scale(extent, geom.size)
        vehicle.set_display_scale(k)
        vehicle.arrow_scale *= k
        vehicle.update(sampler.state(traj.t0))
        rec = server.get_scene_serializer()
        for k in range(n_frames):
            vehicle.update(sampler.state(traj.t0 + k * dt))
            if k + 1 < n_frames:
                rec.insert_sleep(dt)
        return rec.as_html(dark_mode=dark_mode)
    finally:
        server.stop()


def export_html(traj: Trajectory, geom: VehicleGeometry, out: str | Path, fps: float = 30.0) -> Path:
    """Write the offline HTML atomically; returns the path."""
    html = build_html(traj, geom, fps=fps)
    p = Path(out)
    with atomic_open(p, "w", encoding="utf-8") as f:
        f.write(html)
    return p

