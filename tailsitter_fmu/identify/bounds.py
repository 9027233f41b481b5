"""Bounds beyond physical reason on the measured values, checked before a fit (docs/identification.md).

A value beyond them is no measurement of a tail sitter: a corrupt sample, a unit mix-up or a
placeholder (1e200, 1e12).  Left in, one such value overflows the fit's sums or outweighs every
other sample, and the fit ends in a wrong estimate or a misleading refusal.  The bounds are generous
(far beyond what any sensor of the vehicle can report) so that they never refuse a real flight or
campaign; an outlier within them is the residuals' to show (the report and the PNG).

* speeds (airspeed, velocity, wind): 1000 m/s, the FMU's wind limit (Mach 3: the incompressible model
  means nothing far below it already);
* propeller speeds: 1e4 rad/s (95 000 rpm; a propeller tip beyond Mach 1 for any radius over 3.4 cm);
* elevon deflections: pi rad (half a turn);
* flow angles of a campaign: 360 deg;
* forces 1e6 N and moments 1e6 N.m (a wind-tunnel balance's: a hundred tonnes' weight);
* specific force 1e4 m/s2 (about 1000 g: beyond the range of any accelerometer an autopilot carries,
  16 to 400 g, which clips its samples there);
* body rates 1e3 rad/s (beyond any gyro's range, 2000 to 4000 deg/s = 35 to 70 rad/s);
* the attitude quaternion's norm: 1 within 0.1 (a logged or written quaternion is a unit one to its
  precision; far from it the four columns are no attitude: zeros, or other columns).
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np

from .catalog import IdentificationError


@dataclass(frozen=True)
class Bound:
    """|value| <= limit, in unit; ``why`` says where the limit comes from."""

    limit: float
    unit: str
    why: str


SPEED = Bound(1000.0, "m/s", "the FMU's wind limit")
OMEGA = Bound(1e4, "rad/s", "95 000 rpm: a propeller's tip beyond Mach 1")
DELTA = Bound(math.pi, "rad", "half a turn")
ANGLE = Bound(360.0, "deg", "a full turn")
FORCE = Bound(1e6, "N", "a hundred tonnes' weight")
MOMENT = Bound(1e6, "N.m", "a hundred tonnes' weight at 1 m")
ACCEL = Bound(1e4, "m/s2", "about 1000 g, beyond any accelerometer's range")
RATE = Bound(1e3, "rad/s", "beyond any gyro's range")
QUATERNION_NORM_TOLERANCE = 0.1

CAMPAIGN: dict[str, Bound] = {
    "alpha_deg": ANGLE, "beta_deg": ANGLE, "omega1": OMEGA, "omega2": OMEGA, "delta1": DELTA, "delta2": DELTA,
    "F_x": FORCE, "F_y": FORCE, "F_z": FORCE, "M_x": MOMENT, "M_y": MOMENT, "M_z": MOMENT,
}
FLIGHT: dict[str, Bound] = {
    **{c: OMEGA for c in ("omega1", "omega2", "omega1_act", "omega2_act")},
    **{c: DELTA for c in ("delta1", "delta2", "delta1_act", "delta2_act")},
    **{c: ACCEL for c in ("accel_x", "accel_y", "accel_z")},
    **{c: RATE for c in ("p", "q", "r")},
    **{c: SPEED for c in ("vel_n", "vel_e", "vel_d", "u", "v", "w", "wind_n", "wind_e", "wind_d", "airspeed")},
}
QUATERNION = ("quat_w", "quat_x", "quat_y", "quat_z")


def beyond(x: np.ndarray, b: Bound) -> np.ndarray:
    """Where |x| > the bound (a non-finite value is not beyond it: the finiteness checks name those)."""
    with np.errstate(invalid="ignore"):
        return np.abs(x) > b.limit


def describe(name: str, value: float, b: Bound) -> str:
    return (f"{name} = {value:g} {b.unit} is beyond physical reason: |{name}| must be at most {b.limit:g} {b.unit} "
            f"({b.why}); a corrupt value or a unit error (docs/identification.md)")


def _samples(cols: Mapping[str, np.ndarray], name: str, t: np.ndarray) -> np.ndarray | None:
    """The column as floats, or None if absent or not numbers of time's length (the callers' to name)."""
    if name not in cols:
        return None
    x = np.asarray(cols[name])
    return x.astype(float) if x.shape == t.shape and x.dtype.kind in "fiub" else None


def check_flight(cols: Mapping[str, np.ndarray], t: np.ndarray, source: str) -> None:
    """IdentificationError naming the column, time and value of the first sample of a flight's columns
    beyond its bound, or of an attitude quaternion far from unit norm (columns not of time's length are
    left to the callers' checks)."""
    for name, b in FLIGHT.items():
        x = _samples(cols, name, t)
        if x is None:
            continue
        bad = np.nonzero(beyond(x, b))[0]
        if bad.size:
            k = int(bad[0])
            more = f" ({bad.size} samples)" if bad.size > 1 else ""
            raise IdentificationError(f"{source}: at t = {t[k]:g} s, column {describe(name, float(x[k]), b)}{more}")
    parts = [_samples(cols, c, t) for c in QUATERNION]
    if all(x is not None for x in parts):
        q = np.stack([x for x in parts if x is not None], axis=-1)
        with np.errstate(over="ignore", invalid="ignore"):
            norm = np.sqrt(np.sum(q * q, axis=-1))
            bad = np.nonzero(np.all(np.isfinite(q), axis=-1) & ~(np.abs(norm - 1.0) <= QUATERNION_NORM_TOLERANCE))[0]
        if bad.size:
            k = int(bad[0])
            more = f" ({bad.size} samples)" if bad.size > 1 else ""
            raise IdentificationError(
                f"{source}: at t = {t[k]:g} s, the attitude quaternion (quat_w, quat_x, quat_y, quat_z) = "
                f"({', '.join(f'{v:g}' for v in q[k])}) has norm {norm[k]:g}, not 1 (accepted within "
                f"{QUATERNION_NORM_TOLERANCE:g} of it): it is no attitude{more}")
