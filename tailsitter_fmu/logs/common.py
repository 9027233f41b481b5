"""What every log reader shares: the error, the columns, the common time base and its resampling.

A reader gathers each source (attitude, position, rates, ...) as samples at the autopilot's own
times, then :func:`resample` puts them on one time base: the primary IMU's sample times cut to the
span that every source covers (no extrapolation), continuous signals interpolated linearly, the
attitude quaternion by normalised linear interpolation after the sign of each sample is aligned with
its predecessor, and discrete ones (flight mode, phase, armed) held from their last change.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field

import numpy as np
import numpy.typing as npt

FloatArray = npt.NDArray[np.float64]

# The columns of a log, in the order a result CSV of this project has them (tailsitter_fmu/variables.py,
# flight/phases.py); `mode` and `armed` are the log's own.
STATE_COLUMNS = ("pos_n", "pos_e", "pos_d", "vel_n", "vel_e", "vel_d", "p", "q", "r", "quat_w", "quat_x", "quat_y",
                 "quat_z", "roll", "pitch", "yaw")
SENSOR_COLUMNS = ("accel_x", "accel_y", "accel_z", "airspeed")
INPUT_COLUMNS = ("omega1", "omega2", "delta1", "delta2")
EXTRA_COLUMNS = ("phase", "mode", "armed")
COLUMNS = ("time", *STATE_COLUMNS, *SENSOR_COLUMNS, *INPUT_COLUMNS, *EXTRA_COLUMNS)
# present when the log has them: 1 inside a gap of its samples (dropped messages); the actuators another way
# the log allows between its actuator samples (logs/servo_rate.py)
OPTIONAL_COLUMNS = ("log_gap", "omega1_alt", "omega2_alt", "delta1_alt", "delta2_alt")


class LogError(ValueError):
    """A flight log that cannot be read as a flight: the message names the file and what is missing or
    corrupt."""


@dataclass(frozen=True)
class LogInfo:
    """What a log says about how its columns were measured (beside the columns themselves)."""

    kind: str                               # "bin" (ArduPilot DataFlash) or "ulg" (PX4 ULog)
    parameters: Mapping[str, float]         # the autopilot's parameters as the log holds them
    lowpass_hz: Mapping[str, float]         # column -> cutoff (Hz) of the second-order low-pass filter the
                                            # autopilot applied to it before logging (absent: none known)
    actuator_hz: float = float("nan")       # how often the log holds the actuator outputs (median rate, Hz)
    actuator_loop_share: float = 0.0        # of the actuator log's intervals, those reconstructed at the loop
                                            # rate from the controllers' outputs (logs/servo_rate.py)
    actuator_sources: tuple[str, ...] = ()  # the controller outputs it used
    actuator_check_us: tuple[float, float] = (float("nan"), float("nan"))   # servo_rate.check: (reconstructed,
                                            # linear) rms of each actuator sample predicted from its neighbours
    loop_hz: float = float("nan")           # the autopilot's loop rate (its IMU samples' median rate)


def median_rate(t: FloatArray) -> float:
    """The median sample rate of increasing times (Hz; nan for fewer than two)."""
    d = np.diff(np.asarray(t, dtype=float))
    return float(1.0 / np.median(d)) if d.size and np.median(d) > 0 else float("nan")


@dataclass
class Series:
    """Samples of one or more signals at increasing times (s on the autopilot's clock)."""

    name: str                          # what the samples are, for messages ("XKQ (EKF3 core 0)")
    t: FloatArray
    values: dict[str, FloatArray] = field(default_factory=dict)

    def __post_init__(self) -> None:
        self.t = np.asarray(self.t, dtype=float)
        order = np.argsort(self.t, kind="stable")
        if np.any(np.diff(self.t) < 0):
            self.t = self.t[order]
            self.values = {k: np.asarray(v)[order] for k, v in self.values.items()}
        # repeated time stamps: keep the last sample of each (np.interp needs increasing abscissae)
        keep = np.ones(self.t.size, dtype=bool)
        keep[:-1] = np.diff(self.t) > 0
        if not keep.all():
            self.t = self.t[keep]
            self.values = {k: np.asarray(v)[keep] for k, v in self.values.items()}


def quat_to_euler(q: FloatArray) -> tuple[FloatArray, FloatArray, FloatArray]:
    """ZYX Euler angles (roll, pitch, yaw) of body->NED quaternions (n, 4), as the FMU computes its
    display outputs (fmu_src/model_eqs.h: asin argument clamped)."""
    w, x, y, z = (q[:, i] for i in range(4))
    sp = np.clip(2.0 * (w * y - z * x), -1.0, 1.0)
    return (np.arctan2(2.0 * (w * x + y * z), 1.0 - 2.0 * (x * x + y * y)), np.arcsin(sp),
            np.arctan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z)))


def quat_mul(a: FloatArray, b: FloatArray) -> FloatArray:
    """Hamilton products a b of (n, 4) or (4,) quaternions (w, x, y, z)."""
    a, b = np.broadcast_arrays(np.asarray(a, dtype=float), np.asarray(b, dtype=float))
    aw, ax, ay, az = np.moveaxis(a, -1, 0)
    bw, bx, by, bz = np.moveaxis(b, -1, 0)
    return np.stack([aw * bw - ax * bx - ay * by - az * bz, aw * bx + ax * bw + ay * bz - az * by,
                     aw * by - ax * bz + ay * bw + az * bx, aw * bz + ax * by - ay * bx + az * bw], axis=-1)


def interp_quaternions(t: FloatArray, tq: FloatArray, q: FloatArray) -> FloatArray:
    """Unit quaternions (n, 4) sampled at tq, at the times t (inside [tq[0], tq[-1]]): each sample's sign
    aligned with its predecessor (q and -q are one attitude), then linear interpolation and normalisation."""
    q = np.array(q, dtype=float)
    if q.shape[0] > 1:
        dots = np.einsum("ij,ij->i", q[1:], q[:-1])
        q *= np.concatenate([[1.0], np.cumprod(np.where(dots < 0.0, -1.0, 1.0))])[:, None]
    out = np.stack([np.interp(t, tq, q[:, i]) for i in range(4)], axis=-1)
    return out / np.linalg.norm(out, axis=1, keepdims=True)


def hold(t: FloatArray, ts: FloatArray, v: FloatArray) -> FloatArray:
    """The value of a piecewise-constant signal (changes at ts, value v from then on) at the times t;
    times before the first change take the first value."""
    i = np.searchsorted(ts, t, side="right") - 1
    return np.asarray(v)[np.clip(i, 0, len(ts) - 1)]


def common_span(path: str, continuous: Sequence[Series], discrete: Sequence[Series] = ()) -> tuple[float, float]:
    """[t0, t1]: the span every continuous source covers, starting no earlier than the first sample of
    every discrete one (a discrete signal holds its last value to the end); LogError naming a source
    without samples or the sources that do not overlap."""
    for s in continuous:
        if s.t.size < 2:
            raise LogError(f"{path}: {s.name} has {s.t.size} sample(s): a flight needs at least two")
    for s in discrete:
        if s.t.size < 1:
            raise LogError(f"{path}: {s.name} has no sample")
    late = max((*continuous, *discrete), key=lambda s: s.t[0])
    early = min(continuous, key=lambda s: s.t[-1])
    t0, t1 = float(late.t[0]), float(early.t[-1])
    if not t1 > t0:
        raise LogError(f"{path}: {late.name} starts at {t0:.3f} s, after {early.name} ends at {t1:.3f} s: "
                       "no common time span")
    return t0, t1


def check_finite(path: str, cols: Mapping[str, FloatArray]) -> None:
    for k, v in cols.items():
        bad = np.flatnonzero(~np.isfinite(v))
        if bad.size:
            t = cols["time"][bad[0]]
            raise LogError(f"{path}: column {k} is not finite at {bad.size} sample(s), first at t = {t:.3f} s")


def assemble(path: str, base_t: FloatArray, attitude: Series, continuous: Mapping[str, Series],
             discrete: Mapping[str, Series]) -> dict[str, FloatArray]:
    """The columns on the common time base: ``base_t`` cut to the span every source covers, the
    quaternion of ``attitude`` (values quat_w..quat_z) and the Euler angles from it, each continuous
    source's values interpolated, each discrete source's held.  Every value must be finite."""
    t0, t1 = common_span(path, [Series("the IMU", base_t), attitude, *continuous.values()], list(discrete.values()))
    t = base_t[(base_t >= t0) & (base_t <= t1)]
    if t.size < 2:
        raise LogError(f"{path}: fewer than two IMU samples in the common span {t0:.3f}..{t1:.3f} s")
    cols: dict[str, FloatArray] = {"time": t}
    qa = np.stack([attitude.values[f"quat_{c}"] for c in "wxyz"], axis=-1)
    norm = np.linalg.norm(qa, axis=1)
    if np.any(~(norm > 0.5)) or np.any(~np.isfinite(norm)):
        k = int(np.flatnonzero(~(norm > 0.5) | ~np.isfinite(norm))[0])
        raise LogError(f"{path}: {attitude.name} holds no attitude at t = {attitude.t[k]:.3f} s (|q| = {norm[k]:g})")
    q = interp_quaternions(t, attitude.t, qa / norm[:, None])
    for i, c in enumerate("wxyz"):
        cols[f"quat_{c}"] = q[:, i]
    cols["roll"], cols["pitch"], cols["yaw"] = quat_to_euler(q)
    for s in continuous.values():
        for k, v in s.values.items():
            cols[k] = np.interp(t, s.t, np.asarray(v, dtype=float))
    for s in discrete.values():
        for k, v in s.values.items():
            cols[k] = hold(t, s.t, np.asarray(v, dtype=float)).astype(float)
    check_finite(path, cols)
    return {k: cols[k] for k in COLUMNS if k in cols} | {k: v for k, v in cols.items() if k not in COLUMNS}
