"""Triangle meshes of the MAVion-like vehicle, in body axes (b1 nose, b2 right wing, b3 belly), metres.

Pure numpy (vertices (N, 3) float, faces (M, 3) int32, counter-clockwise seen from outside).  The
wing is an extruded airfoil of the MH45's thickness (9.85 %) with a slightly reflexed mean line,
the shape a flying wing like the MAVion flies with; it is only a picture (the FMU's aerodynamics
are phi theory, not this section).  Sizes come from the geometry parameters (chord, span,
prop_radius, p1, p2) through :class:`viewer.vehicle.VehicleGeometry`.
"""

from __future__ import annotations

import math

import numpy as np
import numpy.typing as npt

FloatArray = npt.NDArray[np.float64]
IntArray = npt.NDArray[np.int32]
Mesh = tuple[FloatArray, IntArray]

THICKNESS = 0.0985  # MH45 maximum thickness, fraction of chord
CAMBER = 0.012  # small camber with a reflexed trailing part (flying-wing section)


def airfoil(n: int = 20, thickness: float = THICKNESS, camber: float = CAMBER) -> tuple[FloatArray, FloatArray, FloatArray]:
    """(x, z_upper, z_lower) in chord fractions, x from the leading edge (0) to the trailing edge (1).

    NACA four-digit thickness distribution (closed trailing edge) on a reflexed mean line
    zc = k x (1 - x) (1 - x / 0.7): positive ahead of 70 % chord, negative behind.  z is up (-b3).
    Points are clustered at the leading edge (cosine spacing).
    """
    x = 0.5 * (1.0 - np.cos(np.linspace(0.0, math.pi, n)))
    yt = 5 * thickness * (0.2969 * np.sqrt(x) - 0.1260 * x - 0.3516 * x ** 2 + 0.2843 * x ** 3 - 0.1036 * x ** 4)
    k = camber / 0.08  # peak of x (1 - x) (1 - x / 0.7) is about 0.08
    zc = k * x * (1 - x) * (1 - x / 0.7)
    return x, zc + yt, zc - yt


def section_at(f: float) -> tuple[float, float]:
    """(z_upper, z_lower) in chord fractions at chord fraction f (interpolated)."""
    x, zu, zl = airfoil(64)
    return float(np.interp(f, x, zu)), float(np.interp(f, x, zl))


def _chord_points(f0: float, f1: float, n: int) -> tuple[FloatArray, FloatArray, FloatArray]:
    x, zu, zl = airfoil(96)
    s = 0.5 * (1.0 - np.cos(np.linspace(0.0, math.pi, n))) if f0 == 0.0 else np.linspace(0.0, 1.0, n)
    xf = f0 + (f1 - f0) * s
    return xf, np.interp(xf, x, zu), np.interp(xf, x, zl)


def wing_panel(chord: float, x_le: float, y0: float, y1: float, f0: float = 0.0, f1: float = 1.0,
               n: int = 16, origin: tuple[float, float, float] = (0.0, 0.0, 0.0)) -> tuple[Mesh, Mesh]:
    """(upper skin, lower skin) of the wing between chord fractions f0..f1 and span stations y0 < y1.

    The leading edge is at body x = ``x_le`` (the chord runs towards -b1); ``origin`` is subtracted
    from every vertex (an elevon's hinge).  The upper mesh also closes the span ends and, when
    f0 > 0 or f1 < 1, the cut faces of the section.
    """
    xf, zu, zl = _chord_points(f0, f1, n)
    bx = x_le - xf * chord
    ox, oy, oz = origin

    def skin(z: FloatArray, up: bool) -> Mesh:
        v = np.concatenate([np.stack([bx - ox, np.full(n, y - oy), -z * chord - oz], axis=1) for y in (y0, y1)])
        f = []
        for i in range(n - 1):
            a, b, c, d = i, i + 1, n + i, n + i + 1
            # counter-clockwise seen from outside: from above (-b3) for the upper skin, from below for the lower
            f += [[a, b, c], [b, d, c]] if up else [[a, c, b], [b, c, d]]
        return v, np.array(f, dtype=np.int32)

    up_v, up_f = skin(zu, True)
    lo_v, lo_f = skin(zl, False)
    # span-end caps and cut faces, with the upper skin
    extra_v: list[FloatArray] = []
    extra_f: list[list[int]] = []
    base = up_v.shape[0]
    for y, flip in ((y0, True), (y1, False)):
        ring = np.concatenate([np.stack([bx - ox, np.full(n, y - oy), -zu * chord - oz], axis=1),
                               np.stack([bx[::-1] - ox, np.full(n, y - oy), -zl[::-1] * chord - oz], axis=1)])
        k0 = base + sum(len(e) for e in extra_v)
        extra_v.append(ring)
        m = ring.shape[0]
        for i in range(1, m - 1):
            tri = [k0, k0 + i, k0 + i + 1]
            extra_f.append(tri[::-1] if flip else tri)
    for fr, idx in ((f0, 0), (f1, n - 1)):
        if (idx == 0 and fr > 0.0) or (idx == n - 1 and fr < 1.0):
            k0 = base + sum(len(e) for e in extra_v)
            quad = np.array([[bx[idx] - ox, y0 - oy, -zu[idx] * chord - oz], [bx[idx] - ox, y1 - oy, -zu[idx] * chord - oz],
                             [bx[idx] - ox, y1 - oy, -zl[idx] * chord - oz], [bx[idx] - ox, y0 - oy, -zl[idx] * chord - oz]])
            extra_v.append(quad)
            tris = [[k0, k0 + 1, k0 + 2], [k0, k0 + 2, k0 + 3]]
            extra_f += [t[::-1] for t in tris] if idx == n - 1 else tris
    v = np.concatenate([up_v] + extra_v)
    f = np.concatenate([up_f, np.array(extra_f, dtype=np.int32)])
    return (v, f.astype(np.int32)), (lo_v, lo_f)


def nacelle(x0: float, x1: float, radius: float, sides: int = 10) -> Mesh:
    """A motor pod along b1 from x0 (rear) to x1 (front), tapered at both ends, centred on the b1 axis."""
    stations = np.array([0.0, 0.12, 0.7, 0.92, 1.0])
    radii = radius * np.array([0.35, 1.0, 1.0, 0.75, 0.45])
    xs = x0 + (x1 - x0) * stations
    a = np.linspace(0.0, 2 * math.pi, sides, endpoint=False)
    rings = [np.stack([np.full(sides, x), r * np.cos(a), r * np.sin(a)], axis=1) for x, r in zip(xs, radii)]
    v = np.concatenate(rings + [np.array([[xs[0], 0.0, 0.0], [xs[-1], 0.0, 0.0]])])
    f = []
    for j in range(len(rings) - 1):
        for i in range(sides):
            a0, a1 = j * sides + i, j * sides + (i + 1) % sides
            b0, b1 = a0 + sides, a1 + sides
            f += [[a0, a1, b0], [a1, b1, b0]]  # counter-clockwise seen from outside
    rear, front = len(v) - 2, len(v) - 1
    last = (len(rings) - 1) * sides
    for i in range(sides):
        f.append([rear, (i + 1) % sides, i])
        f.append([front, last + i, last + (i + 1) % sides])
    return v, np.array(f, dtype=np.int32)


def propeller(radius: float, hand: float = 1.0, stations: int = 7) -> Mesh:
    """Two tapered, twisted blades in the b2-b3 plane (spin axis b1), double-sided.

    ``hand`` = +1 or -1 mirrors the twist (the two propellers turn opposite ways).
    """
    r = np.linspace(0.14, 1.0, stations) * radius
    chord = radius * (0.17 - 0.10 * (r / radius))
    twist = np.radians(35.0 - 22.0 * (r / radius)) * hand
    verts: list[FloatArray] = []
    faces: list[list[int]] = []
    for blade in (1.0, -1.0):
        k0 = sum(len(v) for v in verts)
        lead = np.stack([0.5 * chord * np.sin(twist), blade * r, 0.5 * chord * np.cos(twist) * blade], axis=1)
        trail = np.stack([-0.5 * chord * np.sin(twist), blade * r, -0.5 * chord * np.cos(twist) * blade], axis=1)
        verts.append(np.concatenate([lead, trail]))
        for i in range(stations - 1):
            faces += [[k0 + i, k0 + stations + i, k0 + i + 1], [k0 + i + 1, k0 + stations + i, k0 + stations + i + 1]]
    return np.concatenate(verts), np.array(faces, dtype=np.int32)


def spinner(radius: float, length: float, sides: int = 10) -> Mesh:
    """A cone along +b1 from x = 0 (base, radius) to x = length (tip)."""
    a = np.linspace(0.0, 2 * math.pi, sides, endpoint=False)
    v = np.concatenate([np.stack([np.zeros(sides), radius * np.cos(a), radius * np.sin(a)], axis=1),
                        [[length, 0.0, 0.0], [0.0, 0.0, 0.0]]])
    tip, centre = sides, sides + 1
    f = []
    for i in range(sides):
        j = (i + 1) % sides
        f += [[i, j, tip], [j, i, centre]]
    return v, np.array(f, dtype=np.int32)


def disc(radius: float, n: int = 40) -> Mesh:
    """A flat disc in the b2-b3 plane (normal b1)."""
    a = np.linspace(0.0, 2 * math.pi, n, endpoint=False)
    v = np.zeros((n + 1, 3))
    v[1:, 1] = radius * np.cos(a)
    v[1:, 2] = radius * np.sin(a)
    f = np.array([[0, 1 + i, 1 + (i + 1) % n] for i in range(n)], dtype=np.int32)
    return v, f


def ground_disc(radius: float, n: int = 28) -> Mesh:
    """A flat disc in the horizontal plane of the viewer (normal +z), for the vehicle's shadow."""
    a = np.linspace(0.0, 2 * math.pi, n, endpoint=False)
    v = np.zeros((n + 1, 3))
    v[1:, 0] = radius * np.cos(a)
    v[1:, 1] = radius * np.sin(a)
    f = np.array([[0, 1 + i, 1 + (i + 1) % n] for i in range(n)], dtype=np.int32)
    return v, f
