"""What the plots show of the attitude and the air data: angles that stay continuous through hover,
and the angle of attack and sideslip only where they are defined.

The FMU's ``roll, pitch, yaw`` are ZYX Euler angles (display outputs, docs/interface.md "Conventions"): they
are singular at pitch +-90 deg, which is where a tail sitter hovers, so in hover roll and yaw jump
between -180 and +180 deg (16 and 14 times in the built-in ``transition``) and the pitch folds back
at 90 deg.  The plots use instead the Z-X-Y sequence of the same body frame (b1 nose, b2 right wing,
b3 belly): body -> NED = Rz(yaw) Rx(roll) Ry(pitch), i.e.

    roll  = asin(b2 . down)                     the wing's bank (right wing down > 0)
    pitch = atan2(b1 . up, b3 . down)           about the wing: 0 level, +90 deg hover, > 90 past it
    yaw   = atan2(-b2 . north, b2 . east)       the azimuth of the nose of the wings-level frame

whose only singularity is the wing vertical (roll +-90 deg: a knife edge, which no built-in flight
flies).  In hover the yaw is the belly's azimuth and in wings-level flight the nose's: the HUD's
heading in both (hud.js); with the wings level it is the same angle all through a transition.  The
yaw is unwrapped (continuous, not folded to +-180 deg); a setpoint's yaw is put on the branch of the
flight's yaw (within 180 deg of it).  The columns are named ``roll_zxy``, ``pitch_zxy``, ``yaw_zxy``
(and ``ref_*_zxy`` from the setpoints' ZYX angles), so that the legend names the sequence.

The angle of attack atan2(w_a, u_a) and the sideslip are undefined at zero airspeed (the FMU outputs
0 there, and at a few cm/s of air their direction is noise: alpha flips by 180 deg at the start of
the transition).  The viewer shows them only where the airspeed is above AIR_DATA_MIN_SPEED (1 m/s):
below, the signal is NaN, which the plots draw as a gap and the HUD as "n/a".  Flying tail first
(descending upright, as the ``mission`` does at 1 m/s) alpha is near +-180 deg: it is unwrapped within
each stretch where it is shown (each starting within +-180 deg).  Above 1 m/s the ``transition``'s
alpha changes by at most 0.6 deg per 10 ms sample.
"""

from __future__ import annotations

import numpy as np
import numpy.typing as npt

from .frames import quat_from_euler_zyx

FloatArray = npt.NDArray[np.float64]

AIR_DATA_MIN_SPEED = 1.0  # m/s: alpha and beta are shown above it
ZXY = ("roll_zxy", "pitch_zxy", "yaw_zxy")
DESCRIPTIONS = {
    "roll_zxy": "Bank of the wing, asin(b2 . down): roll of the Z-X-Y Euler angles (yaw, roll, pitch), continuous "
                "through hover; singular only with the wing vertical (derived by the viewer)",
    "pitch_zxy": "Pitch about the wing, atan2(b1 . up, b3 . down): Z-X-Y Euler angles (yaw, roll, pitch), +90 deg in "
                 "hover, beyond 90 past the vertical, continuous through hover (derived by the viewer)",
    "yaw_zxy": "Azimuth of the wings-level nose (the belly's in hover): yaw of the Z-X-Y Euler angles (yaw, roll, "
               "pitch), unwrapped: continuous, not folded to +-180 deg (derived by the viewer)",
}


def zxy_angles(qw: FloatArray, qx: FloatArray, qy: FloatArray, qz: FloatArray) -> dict[str, FloatArray]:
    """roll_zxy, pitch_zxy, yaw_zxy (rad, yaw unwrapped) of body->NED quaternions (any norm)."""
    n = np.sqrt(qw * qw + qx * qx + qy * qy + qz * qz)
    n = np.where(n > 0.0, n, 1.0)
    w, x, y, z = qw / n, qx / n, qy / n, qz / n
    b1_d = 2.0 * (x * z - w * y)
    b2_n, b2_e, b2_d = 2.0 * (x * y - w * z), 1.0 - 2.0 * (x * x + z * z), 2.0 * (y * z + w * x)
    b3_d = 1.0 - 2.0 * (x * x + y * y)
    return {"roll_zxy": np.arcsin(np.clip(b2_d, -1.0, 1.0)), "pitch_zxy": np.arctan2(-b1_d, b3_d),
            "yaw_zxy": unwrap(np.arctan2(-b2_n, b2_e))}


def unwrap(a: FloatArray) -> FloatArray:
    """np.unwrap over the finite samples (a NaN leaves a gap and does not reset the branch)."""
    out = np.array(a, dtype=np.float64)
    ok = np.isfinite(out)
    out[ok] = np.unwrap(out[ok])
    return out


def unwrap_segments(a: FloatArray) -> FloatArray:
    """np.unwrap of each run of finite samples on its own, each starting within +-180 deg: a jump
    across a gap is left as it is (the gap is drawn)."""
    out = np.array(a, dtype=np.float64)
    ok = np.isfinite(out)
    edges = np.flatnonzero(np.diff(np.concatenate([[False], ok, [False]]).astype(np.int8)))
    for start, stop in zip(edges[::2], edges[1::2]):
        out[start:stop] = np.unwrap(out[start:stop])
    return out


def on_branch_of(a: FloatArray, ref: FloatArray) -> FloatArray:
    """The angles ``a`` moved by whole turns to within 180 deg of ``ref`` where it is finite."""
    d = (a - ref + np.pi) % (2.0 * np.pi) - np.pi
    return np.where(np.isfinite(ref), ref + d, a)


def attitude_columns(cols: dict[str, FloatArray]) -> dict[str, FloatArray]:
    """The Z-X-Y angles of the flight (from quat_*) and of its setpoints (from ref_roll, ref_pitch,
    ref_yaw), when those columns are there."""
    out: dict[str, FloatArray] = {}
    if all(c in cols for c in ("quat_w", "quat_x", "quat_y", "quat_z")):
        out.update(zxy_angles(cols["quat_w"], cols["quat_x"], cols["quat_y"], cols["quat_z"]))
    if all(c in cols for c in ("ref_roll", "ref_pitch", "ref_yaw")):
        q = quat_from_euler_zyx(cols["ref_roll"], cols["ref_pitch"], cols["ref_yaw"])
        ref = zxy_angles(q[:, 0], q[:, 1], q[:, 2], q[:, 3])
        finite = np.isfinite(cols["ref_roll"]) & np.isfinite(cols["ref_pitch"]) & np.isfinite(cols["ref_yaw"])
        for k in ZXY:
            ref[k] = np.where(finite, ref[k], np.nan)   # no setpoint (e.g. after a dead-stick cut): a gap
        yaw = unwrap(ref["yaw_zxy"])
        ref["yaw_zxy"] = on_branch_of(yaw, out["yaw_zxy"]) if "yaw_zxy" in out else yaw
        out.update({"ref_" + k: v for k, v in ref.items()})
    return out


def air_data_columns(cols: dict[str, FloatArray]) -> dict[str, FloatArray]:
    """alpha and beta where the airspeed exceeds AIR_DATA_MIN_SPEED, NaN elsewhere; alpha unwrapped
    within each shown stretch (flying tail first, e.g. descending upright, it is near +-180 deg)."""
    if "airspeed" not in cols:
        return {}
    speed = cols["airspeed"]
    out: dict[str, FloatArray] = {}
    if "beta" in cols:
        out["beta"] = np.where(speed > AIR_DATA_MIN_SPEED, cols["beta"], np.nan)
    if "alpha" in cols:
        # the air's speed in the plane of symmetry, sqrt(u_a^2 + w_a^2) = V cos(beta)
        in_plane = speed * np.cos(cols["beta"]) if "beta" in cols else speed
        out["alpha"] = unwrap_segments(np.where(in_plane > AIR_DATA_MIN_SPEED, cols["alpha"], np.nan))
    return out
