"""The world the flights are drawn in: scene scale, lights, ground grid, paths, markers, camera limits.

The scene is drawn in scene units, SCENE_SCALE per metre: line and arrow nodes carry ``scale``, the
vehicle is scaled part by part (viser's node scale does not apply to children), cameras are placed
in scene units.  Why: viser's client draws a full-screen background-image plane every frame (its
fragment shader discards when no background image is set) 1 scene unit in front of the camera.  In
software WebGL (SwiftShader) that pass alone costs about as much as the whole scene; a near plane
beyond 1 unit clips it before rasterisation.  With 10 units per metre the near plane sits at
0.105 m instead of 1.05 m, so the aircraft can still be looked at closely.

The ground is at NED down = ``ground_d`` (viewer z = -ground_d); sky and ground colours are drawn
by the browser overlay (web/sky.js) behind the transparent WebGL canvas, the grid here.
"""

from __future__ import annotations

import math

import numpy as np
import numpy.typing as npt
import viser

from . import meshes

FloatArray = npt.NDArray[np.float64]

SCENE_SCALE = 10.0
CAMERA_NEAR = 1.05  # scene units (> 1: clips viser's background plane)
CAMERA_FAR = 1.0e5  # scene units (10 km); the depth buffer is reversed, precision is not an issue
MAX_ORBIT_DISTANCE = 1.0e5  # scene units
GRID_SPACINGS = (1.0, 2.0, 5.0, 10.0, 20.0, 50.0, 100.0, 200.0, 500.0, 1000.0)
GRID_MINOR = (186, 184, 160)
GRID_MAJOR = (222, 220, 196)
TRACK_COLOR = (70, 66, 48)
DROP_COLOR = (40, 40, 40)
SHADOW_COLOR = (35, 35, 30)
NORTH_COLOR = (190, 30, 30)


def to_scene(p: npt.ArrayLike) -> FloatArray:
    """A point in viewer metres -> scene units (for cameras)."""
    return np.asarray(p, dtype=np.float64) * SCENE_SCALE


def from_scene(p: npt.ArrayLike) -> FloatArray:
    """A point in scene units (a client's camera) -> viewer metres."""
    return np.asarray(p, dtype=np.float64) / SCENE_SCALE


def configure_world(server: viser.ViserServer) -> None:
    """Environment, lights and camera clipping shared by every tab.

    Measured in headless chromium / SwiftShader (bench/viewer_bench.py): the environment map costs
    seconds at start; viser's default lights (two directional, one cascaded) cost frame time on every
    lit pixel and are replaced by one hemisphere and one directional light, without shadows.
    """
    scene = server.scene
    scene.configure_environment_map(None)
    scene.configure_default_lights(False, cast_shadow=False)
    add_lights(scene)
    server.initial_camera.near = CAMERA_NEAR
    server.initial_camera.far = CAMERA_FAR


def configure_client_camera(client: viser.ClientHandle) -> None:
    """Per-client camera limits in scene units (near plane beyond viser's background plane)."""
    client.camera.near = CAMERA_NEAR
    client.camera.far = CAMERA_FAR
    client.camera.max_orbit_distance = MAX_ORBIT_DISTANCE


def add_lights(scene: viser.SceneApi) -> None:
    """Lights for the standard materials (the environment map is off for a fast start)."""
    scene.add_light_hemisphere("/lights/sky", sky_color=(255, 255, 255), ground_color=(120, 110, 100), intensity=2.0)
    scene.add_light_directional("/lights/sun", color=(255, 255, 255), intensity=1.5,
                                position=(10.0, -20.0, 30.0), cast_shadow=False)


# --- paths ----------------------------------------------------------------------------------------

def path_segments(pos_view: FloatArray, max_points: int = 600, tolerance: float = 0.01,
                  colors: tuple[tuple[float, float, float], tuple[float, float, float]] | None = None,
                  ) -> tuple[npt.NDArray[np.float32], npt.NDArray[np.uint8]]:
    """Decimated flight path as (N-1, 2, 3) segments coloured from ``colors[0]`` (start) to ``colors[1]``.

    The polyline keeps every point that deviates more than ``tolerance`` m from it, up to
    ``max_points`` (each screen-space segment costs frame time in software WebGL: 3000 segments
    took the page from about 20 to 8 fps, 300 cost almost nothing).
    """
    from .decimate import decimate_indices

    idx = decimate_indices(pos_view, max_points, tolerance)
    p = pos_view[idx]
    if p.shape[0] < 2:
        p = np.concatenate([p, p])
        idx = np.concatenate([idx, idx])
    seg = np.stack([p[:-1], p[1:]], axis=1).astype(np.float32)
    s = idx / max(1, int(pos_view.shape[0]) - 1)
    c0, c1 = (np.array(c, dtype=float) for c in (colors or ((40.0, 110.0, 230.0), (245.0, 140.0, 30.0))))
    col = (c0[None] + s[:, None] * (c1 - c0)[None]).astype(np.uint8)
    return seg, np.stack([col[:-1], col[1:]], axis=1)


def hex_rgb(h: str) -> tuple[int, int, int]:
    n = int(h.lstrip("#"), 16)
    return (n >> 16) & 255, (n >> 8) & 255, n & 255


def run_path_colors(index: int, color: str) -> tuple[tuple[float, float, float], tuple[float, float, float]]:
    """Run 0: blue -> orange along time; other runs: their colour, darker -> lighter."""
    if index == 0:
        return (40.0, 110.0, 230.0), (245.0, 140.0, 30.0)
    c = np.array(hex_rgb(color), dtype=float)
    return tuple(0.6 * c), tuple(c + 0.5 * (255 - c))  # type: ignore[return-value]


def add_flight_path(scene: viser.SceneApi, name: str, pos_view: FloatArray, max_points: int = 600,
                    tolerance: float = 0.01, colors=None) -> viser.SceneNodeHandle:  # type: ignore[no-untyped-def]
    seg, cols = path_segments(pos_view, max_points, tolerance, colors)
    return scene.add_line_segments(name, seg, cols, thickness=2.0, thickness_units="screen", scale=SCENE_SCALE)


def track_segments(pos_view: FloatArray, ground_z: float,
                   max_points: int = 300) -> tuple[npt.NDArray[np.float32], npt.NDArray[np.uint8]]:
    flat = np.array(pos_view, dtype=np.float64)
    flat[:, 2] = ground_z
    seg, _ = path_segments(flat, max_points, 0.05)
    return seg, np.broadcast_to(np.array(TRACK_COLOR, dtype=np.uint8), seg.shape).copy()


def add_ground_track(scene: viser.SceneApi, name: str, pos_view: FloatArray, ground_z: float,
                     max_points: int = 300) -> viser.SceneNodeHandle:
    """The path's shadow on the ground: where the vehicle went, in plan view."""
    seg, cols = track_segments(pos_view, ground_z, max_points)
    return scene.add_line_segments(name, seg, cols, thickness=1.5, thickness_units="screen", scale=SCENE_SCALE)


# --- ground ---------------------------------------------------------------------------------------

def ground_extent(pos_view: FloatArray, margin: float | None = None) -> tuple[float, float, float, float]:
    """(center_x, center_y, width, height) of a grid covering the horizontal track, 10 m multiples.

    The margin (default: 40 % of the track's size, at least 20 m) keeps the grid under the
    vehicle and around it when the camera looks at it from a distance.
    """
    lo = pos_view[:, :2].min(axis=0)
    hi = pos_view[:, :2].max(axis=0)
    if margin is None:
        margin = max(20.0, 0.4 * float(np.max(hi - lo)))
    lo = lo - margin
    hi = hi + margin
    c = np.round(0.5 * (lo + hi))
    w = max(40.0, math.ceil((hi[0] - lo[0]) / 10.0) * 10.0)
    h = max(40.0, math.ceil((hi[1] - lo[1]) / 10.0) * 10.0)
    return float(c[0]), float(c[1]), w, h


def grid_segments(cx: float, cy: float, w: float, h: float, max_lines: int = 20,
                  z: float = 0.0) -> tuple[npt.NDArray[np.float32], npt.NDArray[np.uint8], float]:
    """Line segments of a ground grid on the plane z covering the rectangle; returns (segments, colours, spacing).

    The spacing is the smallest of GRID_SPACINGS that needs at most ``max_lines`` lines along the
    longer side; every 5th line (a multiple of 5 spacings from the origin) is brighter.  Each line's
    pixels cost frame time in software WebGL (a 400 m track, ground only: 65 lines 42 fps, 33 lines 56;
    long thin lines towards the horizon cost most, SwiftShader sets up every scanline they cross).
    """
    big = max(w, h)
    sp = next((d for d in GRID_SPACINGS if big / d <= max_lines), GRID_SPACINGS[-1])
    x0, x1 = cx - w / 2, cx + w / 2
    y0, y1 = cy - h / 2, cy + h / 2
    xs = np.arange(math.ceil(x0 / sp), math.floor(x1 / sp) + 1) * sp
    ys = np.arange(math.ceil(y0 / sp), math.floor(y1 / sp) + 1) * sp
    segs = [((x, y0, z), (x, y1, z)) for x in xs] + [((x0, y, z), (x1, y, z)) for y in ys]
    major = [round(v / sp) % 5 == 0 for v in np.concatenate([xs, ys])]
    col = np.array([GRID_MAJOR if m else GRID_MINOR for m in major], dtype=np.uint8)
    return np.array(segs, dtype=np.float32).reshape(-1, 2, 3), np.repeat(col[:, None, :], 2, axis=1), float(sp)


def add_ground(scene: viser.SceneApi, name: str, pos_view: FloatArray, ground_z: float = 0.0,
               margin: float | None = None) -> viser.SceneNodeHandle:
    """A ground grid under the track at height ``ground_z``, drawn as a few line segments.

    Not viser's ``add_grid``: that is a shader plane whose fragment shader runs on every ground pixel
    (in software WebGL, ground alone: about 10 fps against 18 without it); thin lines cost only
    their own pixels.
    """
    seg, col, _ = grid_segments(*ground_extent(pos_view, margin), z=ground_z)
    return scene.add_line_segments(name, seg, col, thickness=1.0, thickness_units="screen", scale=SCENE_SCALE)


def north_marker(pos_view: FloatArray, ground_z: float) -> tuple[FloatArray, FloatArray, float]:
    """(arrow start, arrow end, length) of the north arrow: on the ground, west of the track's start."""
    cx, cy, w, h = ground_extent(pos_view)
    length = max(5.0, round(min(w, h) / 8.0))
    start = np.array([cx - w / 2 + 0.1 * w, cy - h / 2 + 0.1 * h, ground_z])
    return start, start + np.array([0.0, length, 0.0]), length


def add_north(scene: viser.SceneApi, name: str, pos_view: FloatArray, ground_z: float) -> list[viser.SceneNodeHandle]:
    a, b, length = north_marker(pos_view, ground_z)
    arrow = scene.add_arrows(f"{name}/arrow", np.array([[a, b]], dtype=np.float32), NORTH_COLOR,
                             shaft_radius=0.02 * length, head_radius=0.08 * length, head_length=0.25 * length,
                             scale=SCENE_SCALE)
    label = scene.add_label(f"{name}/label", "N (north)", position=tuple(to_scene(b + np.array([0.0, 0.08 * length, 0.0]))),
                            anchor="bottom-center", font_screen_scale=1.3)
    return [arrow, label]


class HeightMarker:
    """A vertical drop line from the vehicle to the ground and a dark disc (its shadow) under it.

    Per frame only poses move (the line's frame and the shadow); the line's length is sent when it
    changed by more than 1 % (and 2 cm): prop updates re-render a node in the page, poses do not.
    """

    def __init__(self, scene: viser.SceneApi, name: str, ground_z: float, radius: float,
                 color: tuple[int, int, int] = DROP_COLOR) -> None:
        self.ground_z = ground_z
        self.frame = scene.add_frame(name, show_axes=False)
        self.line = scene.add_line_segments(f"{name}/drop", np.zeros((1, 2, 3), dtype=np.float32), color,
                                            thickness=1.5, thickness_units="screen", scale=SCENE_SCALE)
        v, f = meshes.ground_disc(radius)
        self.shadow = scene.add_mesh_simple(f"{name}_shadow", v.astype(np.float32), f, color=SHADOW_COLOR, opacity=0.45,
                                            side="double", cast_shadow=False, receive_shadow=False,
                                            scale=SCENE_SCALE, position=(0.0, 0.0, ground_z * SCENE_SCALE))
        self.visible = True
        self._length = -1.0

    def set_radius(self, radius: float) -> None:
        v, _ = meshes.ground_disc(radius)
        self.shadow.vertices = v.astype(np.float32)

    def set_visible(self, on: bool) -> None:
        self.visible = on
        self.frame.visible = on
        self.shadow.visible = on

    def update(self, position: FloatArray) -> None:
        if not self.visible:
            return
        h = float(position[2]) - self.ground_z - 0.01
        self.frame.position = tuple(to_scene(position))
        if abs(h - self._length) > max(0.02, 0.01 * abs(h)):
            self.line.points = np.array([[[0.0, 0.0, 0.0], [0.0, 0.0, -h]]], dtype=np.float32)
            self._length = h
        self.shadow.position = tuple(to_scene((position[0], position[1], self.ground_z + 0.01)))


def overview_camera(pos_view: FloatArray, size: float) -> tuple[FloatArray, FloatArray]:
    """(camera position, look-at) showing the whole track from the south-east, above."""
    lo = pos_view.min(axis=0)
    hi = pos_view.max(axis=0)
    centre = 0.5 * (lo + hi)
    extent = max(float(np.linalg.norm(hi - lo)), 6.0 * size)
    offset = np.array([0.55, -0.75, 0.45])
    offset = offset / np.linalg.norm(offset) * (0.9 * extent + 3.0 * size)
    return centre + offset, centre
