"""NED <-> viewer frame conversion, written once.

The viewer (viser / three.js) is shown with +Z up.  We use the ENU convention for the viewer
world: x_view = east, y_view = north, z_view = up.  The fixed rotation

    C = [[0, 1, 0],      x_view = C x_ned
         [1, 0, 0],
         [0, 0, -1]]

is a proper rotation (det = +1, 180 deg about (1, 1, 0)/sqrt 2).  A body attitude R(q) (body->NED)
becomes C R(q) (body->view), so the vehicle meshes are written in body axes (b1 nose, b2 right wing,
b3 belly) and placed with the quaternion q_view = q_C (x) q.
"""

from __future__ import annotations

import math

import numpy as np
import numpy.typing as npt

FloatArray = npt.NDArray[np.float64]

NED_TO_VIEW: FloatArray = np.array([[0.0, 1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, -1.0]])
_S = 1.0 / math.sqrt(2.0)
Q_NED_TO_VIEW: FloatArray = np.array([0.0, _S, _S, 0.0])  # wxyz of NED_TO_VIEW


def ned_to_view(v: npt.ArrayLike) -> FloatArray:
    """Convert NED vectors (shape (3,) or (N, 3)) to viewer coordinates."""
    a = np.asarray(v, dtype=np.float64)
    return a @ NED_TO_VIEW.T


def quat_mul(a: npt.ArrayLike, b: npt.ArrayLike) -> FloatArray:
    """Hamilton product a (x) b of wxyz quaternions (broadcasts over leading axes)."""
    a = np.asarray(a, dtype=np.float64)
    b = np.asarray(b, dtype=np.float64)
    aw, ax, ay, az = np.moveaxis(a, -1, 0)
    bw, bx, by, bz = np.moveaxis(b, -1, 0)
    return np.stack([
        aw * bw - ax * bx - ay * by - az * bz,
        aw * bx + ax * bw + ay * bz - az * by,
        aw * by - ax * bz + ay * bw + az * bx,
        aw * bz + ax * by - ay * bx + az * bw,
    ], axis=-1)


def quat_normalize(q: npt.ArrayLike) -> FloatArray:
    q = np.asarray(q, dtype=np.float64)
    n = np.linalg.norm(q, axis=-1, keepdims=True)
    return q / np.where(n > 0.0, n, 1.0)


def quat_to_matrix(q: npt.ArrayLike) -> FloatArray:
    """Rotation matrix of a unit wxyz quaternion (x_parent = R x_child), shape (..., 3, 3)."""
    w, x, y, z = np.moveaxis(quat_normalize(q), -1, 0)
    return np.stack([
        np.stack([1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)], axis=-1),
        np.stack([2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)], axis=-1),
        np.stack([2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)], axis=-1),
    ], axis=-2)


def quat_from_axis_angle(axis: npt.ArrayLike, angle: npt.ArrayLike) -> FloatArray:
    """wxyz quaternion(s) of a rotation by ``angle`` (rad) about the unit ``axis``."""
    ax = np.asarray(axis, dtype=np.float64)
    ax = ax / np.linalg.norm(ax)
    h = 0.5 * np.asarray(angle, dtype=np.float64)
    s = np.sin(h)
    return np.stack([np.cos(h), ax[0] * s, ax[1] * s, ax[2] * s], axis=-1)


def quat_from_euler_zyx(roll: npt.ArrayLike, pitch: npt.ArrayLike, yaw: npt.ArrayLike) -> FloatArray:
    """Body->NED quaternion of ZYX Euler angles (yaw about down, then pitch, then roll)."""
    qz = quat_from_axis_angle((0.0, 0.0, 1.0), yaw)
    qy = quat_from_axis_angle((0.0, 1.0, 0.0), pitch)
    qx = quat_from_axis_angle((1.0, 0.0, 0.0), roll)
    return quat_mul(quat_mul(qz, qy), qx)


def attitude_to_view(q_body_to_ned: npt.ArrayLike) -> FloatArray:
    """Viewer wxyz of the body frame given the body->NED quaternion(s); w >= 0 for continuity-free use."""
    q = quat_mul(Q_NED_TO_VIEW, quat_normalize(q_body_to_ned))
    return q


def slerp(q0: npt.ArrayLike, q1: npt.ArrayLike, s: float) -> FloatArray:
    """Spherical interpolation between two unit wxyz quaternions (shortest arc), 0 <= s <= 1."""
    a = quat_normalize(q0)
    b = quat_normalize(q1)
    d = float(np.dot(a, b))
    if d < 0.0:
        b, d = -b, -d
    if d > 0.9995:
        return quat_normalize(a + s * (b - a))
    th = math.acos(min(d, 1.0))
    return (math.sin((1 - s) * th) * a + math.sin(s * th) * b) / math.sin(th)
