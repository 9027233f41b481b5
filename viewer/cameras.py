"""Camera modes: where the camera goes for a vehicle at a position and attitude (viewer metres).

Chase   behind the vehicle along its heading (22 deg to its left), a little above (the heading: see
        :func:`heading_angle_of`, the nose's azimuth in wing-borne flight, the belly's in hover)
Follow  keeps the offset the user orbited to and moves with the vehicle
Side    from the vehicle's left, level with it (pitch and angle of attack read directly)
Top     from above, north up
Free    the camera is left alone

The user's zoom (distance to the vehicle) is kept in every mode.  The overlay (web/sky.js) shifts
the projection so that the look-at point sits in the middle of the part of the 3D view the plots
dock leaves free; nothing here needs to know about the page layout.
"""

from __future__ import annotations

import math

import numpy as np
import numpy.typing as npt

from .frames import quat_to_matrix

FloatArray = npt.NDArray[np.float64]
MODES = ("Chase", "Follow", "Side", "Top", "Free")
CHASE_ELEVATION = math.radians(18.0)
CHASE_SIDE = math.radians(22.0)  # from behind and a little to the left: the wing is seen in 3D, not edge-on
MIN_DISTANCE = 0.3  # m


def heading_angle_of(wxyz_view: npt.ArrayLike) -> float:
    """The vehicle's heading (rad from north towards east), defined at every attitude a tail sitter flies.

    Wing-borne (nose elevation |e| <= 60 deg): the azimuth of the nose b1 (the Euler yaw).  Hover
    (|e| >= 75 deg): the azimuth of the belly b3 (towards which the vehicle flies after a
    transition; the yaw of the hover frame b3, b2, -b1), of -b3 nose down.  In between: blended
    along the shorter arc.  Through a wings-level transition both are the same angle; in hover a
    turn about the vertical thrust axis is a heading change (the Euler roll there).
    """
    R = quat_to_matrix(wxyz_view)  # body -> viewer (x east, y north, z up)
    b1, b3 = R[:, 0], R[:, 2]
    elev = math.asin(max(-1.0, min(1.0, float(b1[2]))))
    w = min(1.0, max(0.0, (abs(elev) - math.radians(60.0)) / math.radians(15.0)))
    w = w * w * (3.0 - 2.0 * w)
    sgn = 1.0 if elev >= 0 else -1.0
    hover = math.atan2(sgn * float(b3[0]), sgn * float(b3[1]))
    if math.hypot(float(b1[0]), float(b1[1])) < 1e-9:
        return hover
    wing = math.atan2(float(b1[0]), float(b1[1]))
    d = math.atan2(math.sin(hover - wing), math.cos(hover - wing))
    return wing + w * d


def heading_vector(wxyz_view: npt.ArrayLike) -> FloatArray:
    """Unit horizontal vector (viewer frame) of :func:`heading_angle_of`."""
    return from_angle(heading_angle_of(wxyz_view))


def heading_angle(h: FloatArray) -> float:
    """Azimuth of a viewer-frame horizontal vector, radians from north (+y) towards east (+x)."""
    return math.atan2(float(h[0]), float(h[1]))


def from_angle(a: float) -> FloatArray:
    return np.array([math.sin(a), math.cos(a), 0.0])


def smooth_angle(previous: float | None, target: float, dt: float, tau: float = 0.6) -> float:
    """First-order filter of an angle (wraps through +-pi the short way); dt <= 0 or no previous: target."""
    if previous is None or dt <= 0:
        return target
    d = math.atan2(math.sin(target - previous), math.cos(target - previous))
    return previous + d * (1.0 - math.exp(-dt / tau))


def pose(mode: str, position: FloatArray, heading: float, distance: float) -> tuple[FloatArray, FloatArray] | None:
    """(camera, look_at) of a mode for a vehicle at ``position`` with heading angle ``heading``.

    None for Follow and Free (they depend on the user's camera and are handled by the caller).
    """
    d = max(MIN_DISTANCE, float(distance))
    p = np.asarray(position, dtype=np.float64)
    h = from_angle(heading)
    up = np.array([0.0, 0.0, 1.0])
    if mode == "Chase":
        back = from_angle(heading + math.pi + CHASE_SIDE)
        return p + back * d * math.cos(CHASE_ELEVATION) + up * d * math.sin(CHASE_ELEVATION), p
    if mode == "Side":
        left = np.array([-h[1], h[0], 0.0])
        return p + left * d * 0.99 + up * d * 0.12, p
    if mode == "Top":
        return p + np.array([0.0, -1e-3 * d, d]), p  # a hair south: north is up on the screen
    return None


def follow(camera: FloatArray, look_at: FloatArray, position: FloatArray) -> tuple[FloatArray, FloatArray]:
    """Follow: translate the user's camera so that it keeps looking at the vehicle from the same offset."""
    return np.asarray(camera) + (np.asarray(position) - np.asarray(look_at)), np.asarray(position)


def default_distance(size: float, display_scale: float) -> float:
    return 2.6 * size * display_scale
