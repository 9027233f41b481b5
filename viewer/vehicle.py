"""The tail-sitter vehicle drawn from its geometry parameters, its arrows, and its pose updates.

Everything under a vehicle's root node is written in body axes (b1 nose / thrust axis, b2 right
wing, b3 belly); the root node carries the pose (viewer position and body->viewer quaternion, see
frames.py).  A MAVion-like flying wing (meshes.py): wing of ``chord`` x ``span`` with an airfoil
section, light upper skin and dark belly, the CG 0.15 c behind the leading edge, elevons on the aft
33 % of the chord hinged at 67 % (left = elevon 1 red, right = elevon 2 green, trailing edge down =
positive delta), motor pods and two-bladed propellers of radius ``prop_radius`` at p1 / p2 (turned by
the integrated omega, a translucent disc above 60 rad/s), an orange nose marker.

Arrows (one node, viewer metres): relative wind (blue, pointing at the vehicle), wind (cyan, above
it), inertial velocity (green), thrust of each propeller along b1 (orange), total aerodynamic +
propulsive force F (magenta).
"""

from __future__ import annotations

import math
import time
from collections.abc import Mapping
from dataclasses import dataclass, field

import numpy as np
import numpy.typing as npt
import viser

from . import meshes
from .frames import quat_from_axis_angle, quat_to_matrix

FloatArray = npt.NDArray[np.float64]

CG_FROM_LE = 0.15  # chord fractions
HINGE_FROM_LE = 0.67
SPIN_DISC_OMEGA = 60.0  # rad/s above which the spinning disc is shown
LEFT_COLOR = (215, 55, 55)  # navigation-light convention: left red, right green
RIGHT_COLOR = (45, 165, 70)
WING_COLOR = (232, 232, 224)
BELLY_COLOR = (62, 72, 88)
POD_COLOR = (55, 58, 64)
PROP_COLOR = (40, 40, 44)

NO_SHADOW: dict = {"cast_shadow": False, "receive_shadow": False}  # shadows cost a lot in software WebGL

GEOMETRY_PARAMETERS = ("chord", "span", "prop_radius", "p1_x", "p1_y", "p1_z", "p2_x", "p2_y", "p2_z", "ac_offset")

# arrow kinds: (colour, metres of arrow per unit of the quantity)
ARROWS: dict[str, tuple[tuple[int, int, int], float]] = {
    "air": ((30, 120, 255), 0.06),  # per m/s
    "wind": ((0, 190, 190), 0.06),  # per m/s
    "velocity": ((30, 170, 60), 0.06),  # per m/s
    "thrust": ((255, 130, 0), 0.12),  # per N
    "force": ((200, 40, 200), 0.08),  # per N
}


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

    def prop_plane_x(self, p: tuple[float, float, float]) -> float:
        """Body x of a propeller's plane: a little ahead of the leading edge so it does not cut the wing."""
        return max(p[0], self.leading_edge_x + 0.12 * self.chord)


@dataclass
class VehicleState:
    """What one frame of the vehicle needs, in viewer coordinates (m, m/s, N)."""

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
    velocity: FloatArray | None = None  # (3,) viewer, inertial
    thrust: tuple[float, float] | None = None  # N, propellers 1 and 2 (along b1)
    force: FloatArray | None = None  # (3,) viewer, total aerodynamic + propulsive force


@dataclass
class VehicleStyle:
    wing: tuple[int, int, int] = WING_COLOR
    opacity: float | None = None  # None: opaque


@dataclass
class ArrowToggles:
    air: bool = True
    wind: bool = True
    velocity: bool = True
    thrust: bool = True
    force: bool = False
    shown: dict[str, bool] = field(default_factory=dict)

    def on(self, kind: str) -> bool:
        return bool(getattr(self, kind))


def _q(v: FloatArray) -> FloatArray:
    return np.asarray(v, dtype=np.float64)


class VehicleModel:
    """The scene nodes of one vehicle and their per-frame update.

    Positions given to :meth:`update` are viewer metres; the nodes are placed in scene units
    (``unit`` per metre).  viser's node ``scale`` does not reach child nodes, so the model is scaled
    part by part (:meth:`set_display_scale`).
    """

    def __init__(self, scene: viser.SceneApi, root: str, geom: VehicleGeometry, animate_controls: bool = True,
                 unit: float | None = None, style: VehicleStyle | None = None) -> None:
        from .scene import SCENE_SCALE

        self.scene = scene
        self.root = root
        self.geom = geom
        self.animate_controls = animate_controls
        self.unit = SCENE_SCALE if unit is None else float(unit)
        self.style = style or VehicleStyle()
        self.display_scale = 1.0
        self._parts: list[tuple[viser.SceneNodeHandle, FloatArray]] = []
        k = self.unit
        c, b, R = geom.chord, geom.span, geom.prop_radius
        op = self.style.opacity
        mat = dict(NO_SHADOW, flat_shading=True, side="front", opacity=op)
        self.frame = scene.add_frame(root, show_axes=False)

        def part(handle, pos=(0.0, 0.0, 0.0)):  # type: ignore[no-untyped-def]
            self._parts.append((handle, np.asarray(pos, dtype=np.float64)))
            return handle

        def mesh(name: str, m: meshes.Mesh, color: tuple[int, int, int], pos=(0.0, 0.0, 0.0), **kw):  # type: ignore[no-untyped-def]
            v, f = m
            return part(scene.add_mesh_simple(name, v.astype(np.float32), f, color=color, scale=k,
                                              position=np.multiply(pos, k), **{**mat, **kw}), pos)

        x_le = geom.leading_edge_x
        upper, lower = meshes.wing_panel(c, x_le, -0.5 * b, 0.5 * b, 0.0, HINGE_FROM_LE, n=16)
        mesh(f"{root}/wing", upper, self.style.wing)
        mesh(f"{root}/belly", lower, BELLY_COLOR)
        v, f = nose_mesh(geom)
        mesh(f"{root}/nose", (v, f), (255, 165, 30))
        self.axes = part(scene.add_frame(f"{root}/axes", show_axes=True, axes_length=0.75 * b, axes_radius=0.012 * b,
                                         scale=k, visible=False))
        gap = 0.02 * b
        zu, zl = meshes.section_at(HINGE_FROM_LE)
        hinge_z = -0.5 * (zu + zl) * c
        self.elevons: list[viser.FrameHandle] = []
        for i, (side, col) in enumerate(((-1.0, LEFT_COLOR), (1.0, RIGHT_COLOR))):
            y0, y1 = sorted((side * gap / 2, side * 0.5 * b))
            hinge_pos = (geom.hinge_x, 0.0, hinge_z)
            hinge = part(scene.add_frame(f"{root}/elevon{i + 1}", show_axes=False, position=np.multiply(hinge_pos, k)),
                         hinge_pos)
            up, lo = meshes.wing_panel(c, x_le, y0, y1, HINGE_FROM_LE, 1.0, n=8, origin=hinge_pos)
            mesh(f"{root}/elevon{i + 1}/surface", up, col)
            mesh(f"{root}/elevon{i + 1}/under", lo, tuple(int(0.6 * x) for x in col))
            self.elevons.append(hinge)
        self.props: list[viser.FrameHandle] = []
        self.discs: list[viser.MeshHandle] = []
        dv, df = meshes.disc(R)
        for i, (p, col, hand) in enumerate(((geom.p1, LEFT_COLOR, -1.0), (geom.p2, RIGHT_COLOR, 1.0))):
            plane = geom.prop_plane_x(p)
            mount = f"{root}/prop{i + 1}_mount"
            mount_pos = (plane, p[1], p[2])
            part(scene.add_frame(mount, show_axes=False, position=np.multiply(mount_pos, k)), mount_pos)
            pod_len = plane - (x_le - 0.35 * c)
            mesh(f"{mount}/pod", meshes.nacelle(-pod_len, -0.02 * c, 0.06 * c), POD_COLOR)
            rotor = part(scene.add_frame(f"{mount}/rotor", show_axes=False))
            tv, tf = meshes.propeller(R, hand)
            tip = np.all((np.abs(tv[:, 1]) > 0.8 * R)[tf], axis=1)  # blade tips in the side's colour: the spin shows
            mesh(f"{mount}/rotor/blades", (tv, tf[~tip]), PROP_COLOR, side="double")
            mesh(f"{mount}/rotor/tips", (tv, tf[tip]), col, side="double")
            mesh(f"{mount}/spinner", meshes.spinner(0.05 * c, 0.09 * c), (200, 200, 200))
            disc = mesh(f"{mount}/disc", (dv, df), col, opacity=0.22, visible=False, side="double")
            self.props.append(rotor)
            self.discs.append(disc)
        sz = geom.size
        arrow_kw = dict(shaft_radius=0.012 * sz, head_radius=0.035 * sz, head_length=0.09 * sz, scale=k, visible=False)
        # world-axes arrows hang from a frame that only follows the position, body-axes arrows from the
        # vehicle frame: per frame the arrows cost pose updates only; their shapes are sent when they change
        self.at = scene.add_frame(f"{root}_at", show_axes=False)
        self.world_arrows = scene.add_arrows(f"{root}_at/arrows", np.zeros((1, 2, 3), dtype=np.float32), (0, 0, 0), **arrow_kw)
        self.body_arrows = scene.add_arrows(f"{root}/arrows_b", np.zeros((1, 2, 3), dtype=np.float32), (0, 0, 0), **arrow_kw)
        self._sent: dict[str, tuple[np.ndarray, tuple] | None] = {"world": None, "body": None}
        self._sent_time = {"world": 0.0, "body": 0.0}
        self.toggles = ArrowToggles()
        self.arrow_gain = 1.0  # multiplies every arrow (the display scale)
        self.last: VehicleState | None = None

    # --- settings ---------------------------------------------------------------------------
    def set_display_scale(self, k: float) -> None:
        """Enlarge the aircraft k times (1 = true size) around its CG; arrows grow with it."""
        self.display_scale = float(k)
        f = self.unit * self.display_scale
        for handle, pos in self._parts:
            handle.position = pos * f
            handle.scale = f
        sz = self.geom.size * self.display_scale
        for a in (self.world_arrows, self.body_arrows):
            a.shaft_radius = 0.012 * sz
            a.head_radius = 0.035 * sz
            a.head_length = 0.09 * sz
        self.arrow_gain = self.display_scale
        self._sent = {"world": None, "body": None}

    def set_axes_visible(self, on: bool) -> None:
        self.axes.visible = on

    def set_visible(self, on: bool) -> None:
        self.frame.visible = on
        self.at.visible = on

    # --- per frame ------------------------------------------------------------------------------
    def arrow_points(self, s: VehicleState) -> dict[str, list[tuple[str, FloatArray, FloatArray]]]:
        """(kind, start, end) of every arrow to draw for state s: ``world`` ones relative to the
        vehicle's position in viewer axes (metres), ``body`` ones in body axes (metres)."""
        out: dict[str, list[tuple[str, FloatArray, FloatArray]]] = {"world": [], "body": []}
        sz = self.geom.size * self.display_scale
        g = self.arrow_gain

        def add(frame: str, kind: str, start: FloatArray, vec: FloatArray | None) -> None:
            if vec is None or not self.toggles.on(kind) or not np.all(np.isfinite(vec)):
                return
            d = ARROWS[kind][1] * g * np.asarray(vec, dtype=np.float64)
            if np.linalg.norm(d) < 0.15 * sz:
                return
            out[frame].append((kind, np.asarray(start, dtype=np.float64), start + d))

        zero = np.zeros(3)
        if s.rel_wind is not None:
            n = float(np.linalg.norm(s.rel_wind))
            u = s.rel_wind / n if n > 0 else s.rel_wind
            add("world", "air", zero - u * 0.8 * sz - ARROWS["air"][1] * g * s.rel_wind, s.rel_wind)
        if s.wind is not None:
            add("world", "wind", np.array([0.0, 0.0, 1.2 * sz]), s.wind)
        add("world", "velocity", zero, s.velocity)
        if s.thrust is not None:
            for pp, thrust in zip((self.geom.p1, self.geom.p2), s.thrust):
                hub = np.array([self.geom.prop_plane_x(pp), pp[1], pp[2]]) * self.display_scale
                add("body", "thrust", hub, np.array([thrust, 0.0, 0.0]))
        if s.force is not None:
            R = quat_to_matrix(s.wxyz)
            add("body", "force", zero, R.T @ s.force)
        return out

    def _send_arrows(self, frame: str, node: viser.SceneNodeHandle, arrows: list, now: float) -> None:
        """Send an arrow node's shapes only when they changed visibly (3 % of the longest or 2 deg)."""
        if not arrows:
            if node.visible:
                node.visible = False
            self._sent[frame] = None
            return
        pts = np.array([[a, b] for _, a, b in arrows], dtype=np.float32)
        cols = tuple(ARROWS[k][0] for k, _, _ in arrows)
        last = self._sent[frame]
        if last is not None and last[1] == cols and last[0].shape == pts.shape:
            scale = float(np.max(np.linalg.norm(last[0][:, 1] - last[0][:, 0], axis=1)))
            if float(np.max(np.abs(pts - last[0]))) < 0.03 * max(scale, 1e-6) and node.visible:
                return
            if now - self._sent_time[frame] < 1.0 / 15.0:
                return  # at most 15 shape updates per second
        if last is None or last[1] != cols:
            node.colors = np.array(cols, dtype=np.uint8)
        node.points = pts
        if not node.visible:
            node.visible = True
        self._sent[frame] = (pts, cols)
        self._sent_time[frame] = now

    def update(self, s: VehicleState) -> None:
        """Apply one frame; call inside an atomic block."""
        self.frame.position = s.position * self.unit
        self.frame.wxyz = s.wxyz
        self.at.position = s.position * self.unit
        if self.animate_controls:
            for hinge, d in zip(self.elevons, (s.delta1, s.delta2)):
                # rotation about +b2 by delta moves the trailing edge (at -b1) towards +b3: down
                hinge.wxyz = quat_from_axis_angle((0.0, 1.0, 0.0), d if math.isfinite(d) else 0.0)
            for rotor, disc, a, w in zip(self.props, self.discs, (s.prop_angle1, s.prop_angle2), (s.omega1, s.omega2)):
                rotor.wxyz = quat_from_axis_angle((1.0, 0.0, 0.0), a if math.isfinite(a) else 0.0)
                spinning = math.isfinite(w) and abs(w) > SPIN_DISC_OMEGA
                if disc.visible != spinning:
                    disc.visible = spinning
        if self.frame.visible:
            now = time.perf_counter()
            arrows = self.arrow_points(s)
            self._send_arrows("world", self.world_arrows, arrows["world"], now)
            self._send_arrows("body", self.body_arrows, arrows["body"], now)
        self.last = s


def nose_mesh(geom: VehicleGeometry) -> tuple[FloatArray, npt.NDArray[np.int32]]:
    """A small pyramid on the leading edge at mid-span pointing along b1 (nose marker)."""
    c = geom.chord
    x0 = geom.leading_edge_x
    h = 0.05 * c
    v = np.array([[x0 + 0.16 * c, 0, 0], [x0 - 0.02 * c, -h, -h], [x0 - 0.02 * c, h, -h], [x0 - 0.02 * c, h, h],
                  [x0 - 0.02 * c, -h, h]])
    f = np.array([[0, 1, 2], [0, 2, 3], [0, 3, 4], [0, 4, 1], [1, 3, 2], [1, 4, 3]], dtype=np.int32)
    return v, f
