"""The tail-sitter vehicle drawn from its geometry parameters, and its pose updates.

Everything under a vehicle's root node is written in body axes (b1 nose / thrust axis, b2 right
wing, b3 belly); the root node carries the pose (viewer position and body->viewer quaternion, see
frames.py).  Geometry (from the parameters): wing of ``chord`` x ``span`` with the CG 0.15 c behind
the leading edge, elevons on the aft 33 % of the chord hinged at 67 % chord (left = elevon 1,
right = elevon 2), propellers of radius ``prop_radius`` at p1 / p2.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt
import viser

from .frames import quat_from_axis_angle

FloatArray = npt.NDArray[np.float64]

CG_FROM_LE = 0.15  # chord fractions
HINGE_FROM_LE = 0.67
THICKNESS = 0.10  # display thickness of the wing, fraction of chord
SPIN_DISC_OMEGA = 60.0  # rad/s above which the spinning disc is shown
LEFT_COLOR = (220, 50, 50)  # navigation-light convention: left red, right green
RIGHT_COLOR = (40, 170, 60)
WING_COLOR = (225, 225, 215)
BELLY_COLOR = (70, 80, 95)

NO_SHADOW: dict = {"cast_shadow": False, "receive_shadow": False}  # shadows cost a lot in software WebGL

GEOMETRY_PARAMETERS = ("chord", "span", "prop_radius", "p1_x", "p1_y", "p1_z", "p2_x", "p2_y", "p2_z", "ac_offset")


class GeometryError(ValueError):
    """Parameters that cannot be drawn."""


@dataclass(frozen=True)
class VehicleGeometry:
    chord: float
    span: float
    prop_radius: float
    p1: tuple[float, float, float]
    p2: tuple[float, float, float]
    ac_offset: float

    @classmethod
    def from_parameters(cls, p: Mapping[str, float]) -> "VehicleGeometry":
        missing = [k for k in GEOMETRY_PARAMETERS if k not in p]
        if missing:
            raise GeometryError(f"geometry parameter(s) missing: {', '.join(missing)}")
        for k in ("chord", "span", "prop_radius"):
            if not (math.isfinite(p[k]) and p[k] > 0.0):
                raise GeometryError(f"parameter {k!r} = {p[k]!r} must be a positive number to draw the vehicle")
        return cls(float(p["chord"]), float(p["span"]), float(p["prop_radius"]),
                   (float(p["p1_x"]), float(p["p1_y"]), float(p["p1_z"])),
                   (float(p["p2_x"]), float(p["p2_y"]), float(p["p2_z"])), float(p["ac_offset"]))

    @property
    def leading_edge_x(self) -> float:
        return CG_FROM_LE * self.chord

    @property
    def hinge_x(self) -> float:
        return (CG_FROM_LE - HINGE_FROM_LE) * self.chord

    @property
    def trailing_edge_x(self) -> float:
        return (CG_FROM_LE - 1.0) * self.chord

    @property
    def size(self) -> float:
        """A characteristic size (for arrows, camera distances)."""
        return max(self.span, self.chord, 2 * self.prop_radius)


def disc_mesh(radius: float, n: int = 40) -> tuple[FloatArray, npt.NDArray[np.int32]]:
    """A flat disc in the b2-b3 plane (normal b1)."""
    a = np.linspace(0.0, 2 * math.pi, n, endpoint=False)
    v = np.zeros((n + 1, 3))
    v[1:, 1] = radius * np.cos(a)
    v[1:, 2] = radius * np.sin(a)
    f = np.array([[0, 1 + i, 1 + (i + 1) % n] for i in range(n)], dtype=np.int32)
    return v, f


def nose_mesh(geom: VehicleGeometry) -> tuple[FloatArray, npt.NDArray[np.int32]]:
    """A small pyramid on the leading edge at mid-span pointing along b1 (nose marker)."""
    c = geom.chord
    x0 = geom.leading_edge_x
    h = 0.06 * c
    v = np.array([[x0 + 0.18 * c, 0, 0], [x0, -h, -h], [x0, h, -h], [x0, h, h], [x0, -h, h]])
    f = np.array([[0, 1, 2], [0, 2, 3], [0, 3, 4], [0, 4, 1], [1, 3, 2], [1, 4, 3]], dtype=np.int32)
    return v, f


@dataclass
class VehicleState:
    """What one frame of the vehicle needs, in viewer coordinates."""

    position: FloatArray  # (3,) viewer
    wxyz: FloatArray  # (4,) body -> viewer
    delta1: float = 0.0
    delta2: float = 0.0
    prop_angle1: float = 0.0
    prop_angle2: float = 0.0
    omega1: float = 0.0
    omega2: float = 0.0
    rel_wind: FloatArray | None = None  # (3,) viewer, air velocity relative to the aircraft
    wind: FloatArray | None = None  # (3,) viewer


class VehicleModel:
    """The scene nodes of one vehicle and their per-frame update.

    Positions given to :meth:`update` are viewer metres; the nodes are placed in scene units
    (``unit`` per metre, see SCENE_SCALE).  A viser node's ``scale`` applies to its own geometry
    only, never to its children, so the whole vehicle is scaled part by part: every part keeps its
    body-axes position in metres and gets position and scale multiplied by ``unit x display scale``.
    """

    def __init__(self, scene: viser.SceneApi, root: str, geom: VehicleGeometry, *, animate_controls: bool = True,
                 unit: float | None = None) -> None:
        self.scene = scene
        self.root = root
        self.geom = geom
        self.animate_controls = animate_controls
        self.unit = SCENE_SCALE if unit is None else float(unit)
        self.display_scale = 1.0
        self._parts: list[tuple[viser.SceneNodeHandle, FloatArray]] = []
        k = self.unit
        c, b, R = geom.chord, geom.span, geom.prop_radius
        t = THICKNESS * c
        self.frame = scene.add_frame(root, show_axes=False)

        def part(handle, pos=(0.0, 0.0, 0.0)):  # type: ignore[no-untyped-def]
            self._parts.append((handle, np.asarray(pos, dtype=np.float64)))
            return handle

        main_len = HINGE_FROM_LE * c
        main_cx = geom.leading_edge_x - 0.5 * main_len
        wing_pos = (main_cx, 0.0, 0.0)
        part(scene.add_box(f"{root}/wing", color=WING_COLOR, **NO_SHADOW, dimensions=(main_len, b, t),
                           position=np.multiply(wing_pos, k), scale=k), wing_pos)
        # dark belly plate (+b3 side) so that back and belly can be told apart
        belly_pos = (main_cx, 0.0, 0.5 * t + 0.1 * t)
        part(scene.add_box(f"{root}/belly", color=BELLY_COLOR, **NO_SHADOW, dimensions=(main_len * 0.98, b * 0.98, 0.2 * t),
                           position=np.multiply(belly_pos, k), scale=k), belly_pos)
        v, f = nose_mesh(geom)
        part(scene.add_mesh_simple(f"{root}/nose", v, f, color=(255, 170, 30), flat_shading=True, scale=k, **NO_SHADOW))
        self.axes = part(scene.add_frame(f"{root}/axes", show_axes=True, axes_length=0.75 * b, axes_radius=0.012 * b,
                                         scale=k, visible=False))
        el_len = (1.0 - HINGE_FROM_LE) * c
        gap = 0.02 * b
        el_span = 0.5 * b - gap
        self.elevons: list[viser.FrameHandle] = []
        for i, (side, col) in enumerate(((-1.0, LEFT_COLOR), (1.0, RIGHT_COLOR))):
            hinge_pos = (geom.hinge_x, side * (gap / 2 + el_span / 2), 0.0)
            hinge = part(scene.add_frame(f"{root}/elevon{i + 1}", show_axes=False, position=np.multiply(hinge_pos, k)),
                         hinge_pos)
            surf_pos = (-0.5 * el_len, 0.0, 0.0)
            part(scene.add_box(f"{root}/elevon{i + 1}/surface", color=col, **NO_SHADOW, dimensions=(el_len, el_span, 0.7 * t),
                               position=np.multiply(surf_pos, k), scale=k), surf_pos)
            self.elevons.append(hinge)
        self.props: list[viser.FrameHandle] = []
        self.discs: list[viser.MeshHandle] = []
        dv, df = disc_mesh(R)
        for i, (p, col) in enumerate(((geom.p1, LEFT_COLOR), (geom.p2, RIGHT_COLOR))):
            # the propeller plane is drawn a little ahead of the leading edge so it does not cut the wing
            clear = max(0.0, geom.leading_edge_x + 0.12 * c - p[0])
            mount = f"{root}/prop{i + 1}_mount"
            part(scene.add_frame(mount, show_axes=False, position=np.multiply(p, k)), p)
            motor_pos = (clear / 2 - 0.1 * c, 0.0, 0.0)
            part(scene.add_box(f"{mount}/motor", color=(60, 60, 60), **NO_SHADOW,
                               dimensions=(clear + 0.25 * c, 0.12 * c, 0.12 * c), position=np.multiply(motor_pos, k), scale=k),
                 motor_pos)
            rotor_pos = (clear, 0.0, 0.0)
            rotor = part(scene.add_frame(f"{mount}/rotor", show_axes=False, position=np.multiply(rotor_pos, k)), rotor_pos)
            part(scene.add_box(f"{mount}/rotor/blades", color=col, **NO_SHADOW, dimensions=(0.01 * c, 2 * R, 0.14 * R), scale=k))
            tip_pos = (0.0, 0.9 * R, 0.0)
            part(scene.add_box(f"{mount}/rotor/tip", color=(250, 250, 250), **NO_SHADOW,
                               dimensions=(0.012 * c, 0.15 * R, 0.145 * R), position=np.multiply(tip_pos, k), scale=k), tip_pos)
            disc = part(scene.add_mesh_simple(f"{mount}/disc", dv, df, color=col, opacity=0.25, side="double",
                                              position=np.multiply(rotor_pos, k), scale=k, visible=False, **NO_SHADOW),
                        rotor_pos)
            self.props.append(rotor)
            self.discs.append(disc)
        sz = geom.size
        # arrows: points in viewer metres, the node scale takes them to scene units
        self.rel_wind_arrow = scene.add_arrows(f"{root}_relwind", np.zeros((1, 2, 3)), (30, 120, 255),
                                               shaft_radius=0.015 * sz, head_radius=0.04 * sz, head_length=0.1 * sz,
                                               scale=k, visible=False)
        self.wind_arrow = scene.add_arrows(f"{root}_wind", np.zeros((1, 2, 3)), (0, 190, 190),
                                           shaft_radius=0.015 * sz, head_radius=0.04 * sz, head_length=0.1 * sz,
                                           scale=k, visible=False)
        self.show_rel_wind = True
        self.show_wind = True
        self.arrow_scale = 0.06  # m of arrow per m/s
        self.last: VehicleState | None = None

    def set_display_scale(self, k: float) -> None:
        """Enlarge the aircraft k times (1 = true size) around its CG."""
        self.display_scale = float(k)
        f = self.unit * self.display_scale
        for handle, pos in self._parts:
            handle.position = pos * f
            handle.scale = f

    def set_axes_visible(self, on: bool) -> None:
        self.axes.visible = on

    def set_visible(self, on: bool) -> None:
        self.frame.visible = on
        if not on:
            self.rel_wind_arrow.visible = False
            self.wind_arrow.visible = False

    def _arrow(self, handle: viser.SceneNodeHandle, start: FloatArray, vec: FloatArray, show: bool) -> None:
        if not show or not np.all(np.isfinite(vec)) or np.linalg.norm(vec) < 0.05:
            handle.visible = False
            return
        pts = np.stack([start, start + self.arrow_scale * vec])[None].astype(np.float32)
        handle.points = pts  # type: ignore[attr-defined]
        handle.visible = True

    def update(self, s: VehicleState) -> None:
        """Apply one frame; call inside ``server.atomic()``."""
        self.frame.position = s.position * self.unit
        self.frame.wxyz = s.wxyz
        if self.animate_controls:
            for hinge, d in zip(self.elevons, (s.delta1, s.delta2)):
                # rotation about +b2 by delta moves the trailing edge (at -b1) towards +b3: down
                hinge.wxyz = quat_from_axis_angle((0.0, 1.0, 0.0), d if math.isfinite(d) else 0.0)
            for rotor, disc, a, w in zip(self.props, self.discs, (s.prop_angle1, s.prop_angle2), (s.omega1, s.omega2)):
                rotor.wxyz = quat_from_axis_angle((1.0, 0.0, 0.0), a if math.isfinite(a) else 0.0)
                spinning = math.isfinite(w) and abs(w) > SPIN_DISC_OMEGA
                if disc.visible != spinning:
                    disc.visible = spinning
        sz = self.geom.size * self.display_scale
        if s.rel_wind is not None:
            n = float(np.linalg.norm(s.rel_wind))
            u = s.rel_wind / n if n > 0 else s.rel_wind
            end_gap = 0.8 * sz
            start = s.position - u * end_gap - self.arrow_scale * s.rel_wind
            self._arrow(self.rel_wind_arrow, start, s.rel_wind, self.show_rel_wind)
        else:
            self.rel_wind_arrow.visible = False
        if s.wind is not None:
            self._arrow(self.wind_arrow, s.position + np.array([0.0, 0.0, 1.2 * sz]), s.wind, self.show_wind)
        else:
            self.wind_arrow.visible = False
        self.last = s


# --- the world: scene scale, lights, ground grid, flight path, camera framing ------------------------

# The scene is drawn in scene units, SCENE_SCALE per metre: line and arrow nodes carry ``scale``,
# the vehicle is scaled part by part (viser's node scale does not apply to children), cameras are
# placed in scene units.  Why: viser's client draws a full-screen background-image plane every frame
# (its fragment shader discards when no background image is set) 1 scene unit in front of the camera.
# In software WebGL (SwiftShader) that pass alone costs about as much as the whole scene; a near plane
# beyond 1 unit clips it before rasterisation.  With 10 units per metre the near plane sits at 0.105 m
# instead of 1.05 m, so the aircraft can still be looked at closely.
SCENE_SCALE = 10.0
WORLD = "/world"  # parent of every scene node of the viewer (an unscaled frame)
CAMERA_NEAR = 1.05  # scene units (> 1: clips viser's background plane)
CAMERA_FAR = 1.0e5  # scene units (10 km); the depth buffer is reversed, precision is not an issue
MAX_ORBIT_DISTANCE = 1.0e5  # scene units


def to_scene(p: npt.ArrayLike) -> FloatArray:
    """A point in viewer metres -> scene units (for cameras)."""
    return np.asarray(p, dtype=np.float64) * SCENE_SCALE


def from_scene(p: npt.ArrayLike) -> FloatArray:
    """A point in scene units (a client's camera) -> viewer metres."""
    return np.asarray(p, dtype=np.float64) / SCENE_SCALE


def configure_world(server: viser.ViserServer) -> viser.FrameHandle:
    """Environment, lights, camera clipping and the world node ``WORLD`` (all the viewer's nodes go below it).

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
    return scene.add_frame(WORLD, show_axes=False)


def configure_client_camera(client: viser.ClientHandle) -> None:
    """Per-client camera limits in scene units (near plane beyond viser's background plane)."""
    client.camera.near = CAMERA_NEAR
    client.camera.far = CAMERA_FAR
    client.camera.max_orbit_distance = MAX_ORBIT_DISTANCE


def path_segments(pos_view: FloatArray, max_points: int = 600,
                  tolerance: float = 0.01) -> tuple[npt.NDArray[np.float32], npt.NDArray[np.uint8]]:
    """Decimated flight path as (N-1, 2, 3) segments coloured from blue (start) to orange (end).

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
    c0 = np.array([40.0, 110.0, 230.0])
    c1 = np.array([245.0, 140.0, 30.0])
    col = (c0[None] + s[:, None] * (c1 - c0)[None]).astype(np.uint8)
    colors = np.stack([col[:-1], col[1:]], axis=1)
    return seg, colors


def add_lights(scene: viser.SceneApi) -> None:
    """Lights for the standard materials (the environment map is off for a fast start)."""
    scene.add_light_hemisphere("/lights/sky", sky_color=(255, 255, 255), ground_color=(120, 110, 100), intensity=2.0)
    scene.add_light_directional("/lights/sun", color=(255, 255, 255), intensity=1.5,
                                position=(10.0, -20.0, 30.0), cast_shadow=False)


def add_flight_path(scene: viser.SceneApi, name: str, pos_view: FloatArray, max_points: int = 600,
                    tolerance: float = 0.01) -> viser.SceneNodeHandle:
    seg, colors = path_segments(pos_view, max_points, tolerance)
    return scene.add_line_segments(name, seg, colors, thickness=2.0, thickness_units="screen", scale=SCENE_SCALE)


def ground_extent(pos_view: FloatArray, margin: float = 5.0) -> tuple[float, float, float, float]:
    """(center_x, center_y, width, height) of a grid covering the horizontal track, 10 m multiples."""
    lo = pos_view[:, :2].min(axis=0) - margin
    hi = pos_view[:, :2].max(axis=0) + margin
    c = np.round(0.5 * (lo + hi))
    w = max(20.0, math.ceil((hi[0] - lo[0]) / 10.0) * 10.0)
    h = max(20.0, math.ceil((hi[1] - lo[1]) / 10.0) * 10.0)
    return float(c[0]), float(c[1]), w, h


GRID_SPACINGS = (1.0, 2.0, 5.0, 10.0, 20.0, 50.0, 100.0, 200.0, 500.0, 1000.0)
GRID_MINOR = (200, 200, 200)
GRID_MAJOR = (150, 150, 150)


def grid_segments(cx: float, cy: float, w: float, h: float,
                  max_lines: int = 25) -> tuple[npt.NDArray[np.float32], npt.NDArray[np.uint8], float]:
    """Line segments of a ground grid on z = 0 covering the rectangle; returns (segments, colours, spacing).

    The spacing is the smallest of GRID_SPACINGS that needs at most ``max_lines`` lines along the
    longer side; every 5th line (a multiple of 5 spacings from the origin) is darker.  Each line's
    pixels cost frame time in software WebGL (a 400 m track, ground only: 65 lines 42 fps, 33 lines 56).
    """
    big = max(w, h)
    sp = next((d for d in GRID_SPACINGS if big / d <= max_lines), GRID_SPACINGS[-1])
    x0, x1 = cx - w / 2, cx + w / 2
    y0, y1 = cy - h / 2, cy + h / 2
    xs = np.arange(math.ceil(x0 / sp), math.floor(x1 / sp) + 1) * sp
    ys = np.arange(math.ceil(y0 / sp), math.floor(y1 / sp) + 1) * sp
    segs = [((x, y0, 0.0), (x, y1, 0.0)) for x in xs] + [((x0, y, 0.0), (x1, y, 0.0)) for y in ys]
    major = [round(v / sp) % 5 == 0 for v in np.concatenate([xs, ys])]
    col = np.array([GRID_MAJOR if m else GRID_MINOR for m in major], dtype=np.uint8)
    return np.array(segs, dtype=np.float32).reshape(-1, 2, 3), np.repeat(col[:, None, :], 2, axis=1), float(sp)


def add_ground(scene: viser.SceneApi, name: str, pos_view: FloatArray) -> viser.SceneNodeHandle:
    """A ground grid under the track drawn as a few line segments.

    Not viser's ``add_grid``: that is a shader plane whose fragment shader runs on every ground pixel
    (in software WebGL, ground alone: about 10 fps against 18 without it); thin lines cost only
    their own pixels.
    """
    seg, col, _ = grid_segments(*ground_extent(pos_view))
    return scene.add_line_segments(name, seg, col, thickness=1.0, thickness_units="screen", scale=SCENE_SCALE)


def overview_camera(pos_view: FloatArray, size: float) -> tuple[FloatArray, FloatArray]:
    """(camera position, look-at) showing the whole track from the south-east, above."""
    lo = pos_view.min(axis=0)
    hi = pos_view.max(axis=0)
    centre = 0.5 * (lo + hi)
    extent = max(float(np.linalg.norm(hi - lo)), 6.0 * size)
    offset = np.array([0.55, -0.75, 0.45])
    offset = offset / np.linalg.norm(offset) * (0.9 * extent + 3.0 * size)
    return centre + offset, centre


def chase_offset(size: float) -> FloatArray:
    """Default camera offset from the vehicle for the follow camera."""
    return np.array([1.6, -2.6, 1.1]) * size
