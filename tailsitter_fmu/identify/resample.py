"""A flight's columns on one uniform time grid, as the fit's filter needs them (flight_data.py).

The Savitzky-Golay filter of the flight fit, and the identity its moment equation rests on (``D``
is exactly a weighted mean over the sample intervals), hold for evenly spaced samples.  A log's time
base is its IMU's own, with jitter (ArduPilot SITL: 3.332 ms steps and now and then 4.165 ms, a
physics frame more), and its other sources come at their own rates.  :func:`resample` puts every
column on ``t0 + k / rate``:

* continuous columns: linear interpolation (the fit takes a log's inputs as continuous samples);
* the IMU columns the autopilot low-passed before logging them (``delays``: column -> s) are read at
  ``t + delay``: a second-order Butterworth filter of cutoff ``fc`` delays what it passes by
  ``sqrt(2) / (2 pi fc)`` at low frequency (11.3 ms at ArduPilot's default 20 Hz), the same for the
  gyro and the accelerometer, while the attitude, the velocity and the actuators come unfiltered;
  :func:`lowpass_delay`;
* the attitude quaternion: each sample's sign aligned with its predecessor, linear interpolation,
  then renormalised (``q`` and ``-q`` are one attitude); the Euler angles are recomputed from it;
* discrete columns (``phase``, ``mode``, ``armed``, ``ap_mode``, ``ap_mission_seq``) hold their last
  value.

No extrapolation: the grid starts at the first sample and ends where every column, delayed or not,
still has samples.  The grid's rate is stated (``rate``), by default the median rate of the samples.
A gap in the samples longer than GAP_STEPS median steps (messages an autopilot dropped when its log
could not keep up) is not interpolated over: the column ``log_gap`` is 1 on the grid points inside it
(and within the delays of its ends), and the flight fit leaves them out (flight_data.py).
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Mapping

import numpy as np

from ..logs.common import interp_quaternions, quat_to_euler
from . import bounds
from .catalog import IdentificationError

QUATERNION = ("quat_w", "quat_x", "quat_y", "quat_z")
EULER = ("roll", "pitch", "yaw")
DISCRETE = ("phase", "mode", "armed", "ap_mode", "ap_mission_seq")
EVEN_TOLERANCE = 1e-6          # relative spread of the steps that still counts as evenly spaced
GAP_STEPS = 3.0                # a step this many times the median one is a gap in the log


class FlightColumns(dict):
    """A flight's columns (name -> array, all of the time's length) and notes on how they were made,
    which the fit's report repeats."""

    def __init__(self, cols: Mapping[str, np.ndarray], notes: Iterable[str] = ()) -> None:
        super().__init__(cols)
        self.notes: tuple[str, ...] = tuple(notes)


def evenly_spaced(t: np.ndarray) -> bool:
    dt = np.diff(np.asarray(t, dtype=float))
    h = float(np.median(dt)) if dt.size else 0.0
    return h > 0.0 and bool(np.max(np.abs(dt - h)) <= EVEN_TOLERANCE * h)


def median_rate(t: np.ndarray) -> float:
    """1 / the median step of increasing times (Hz)."""
    return 1.0 / float(np.median(np.diff(np.asarray(t, dtype=float))))


def lowpass_delay(cutoff_hz: float) -> float:
    """The low-frequency group delay (s) of a second-order Butterworth low-pass filter,
    H(s) = 1 / (s^2/wc^2 + sqrt(2) s/wc + 1): -d(phase)/d(omega) at 0 = sqrt(2) / wc."""
    return math.sqrt(2.0) / (2.0 * math.pi * cutoff_hz)


def resample(cols: Mapping[str, np.ndarray], rate: float | None = None, delays: Mapping[str, float] | None = None,
             source: str = "the flight") -> FlightColumns:
    """The columns on ``t0 + k / rate`` (module doc); ``rate`` None: the median rate of the samples."""
    if "time" not in cols:
        raise IdentificationError(f"{source}: no time column")
    t = np.asarray(cols["time"], dtype=float)
    if t.size < 2 or not np.all(np.isfinite(t)) or np.any(np.diff(t) <= 0.0):
        k = 1 + int(np.argmin(np.diff(t))) if t.size >= 2 else 0
        raise IdentificationError(f"{source}: time must be finite and increase strictly to be resampled "
                                  f"(it does not at sample {k})")
    bounds.check_flight(cols, t, source)      # before a corrupt sample is spread over its neighbours
    if rate is None:
        rate = median_rate(t)
    if not (math.isfinite(rate) and rate > 0.0):
        raise IdentificationError(f"the resampling rate {rate:g} Hz must be a positive number")
    delays = {k: float(v) for k, v in (delays or {}).items() if k in cols}
    bad = [k for k, v in delays.items() if not (math.isfinite(v) and 0.0 <= v < 0.5 * (t[-1] - t[0]))]
    if bad:
        raise IdentificationError(f"{source}: the delay {delays[bad[0]]:g} s of column {bad[0]} is not in "
                                  f"[0, half the flight's {t[-1] - t[0]:g} s)")
    end = t[-1] - max(delays.values(), default=0.0)
    n = int(math.floor((end - t[0]) * rate * (1.0 + 1e-12))) + 1
    grid = t[0] + np.arange(n) / rate
    out: dict[str, np.ndarray] = {"time": grid}
    if all(c in cols for c in QUATERNION):
        q = interp_quaternions(grid, t, np.stack([np.asarray(cols[c], dtype=float) for c in QUATERNION], axis=-1))
        out.update({c: q[:, i] for i, c in enumerate(QUATERNION)})
        if any(c in cols for c in EULER):
            out.update(zip(EULER, quat_to_euler(q)))
    for name, x in cols.items():
        if name in out or name in EULER and "quat_w" in out:
            continue
        x = np.asarray(x)
        if x.shape != t.shape or x.dtype.kind not in "fiub":
            continue                    # not a column of samples: left out
        x = x.astype(float)
        if name in DISCRETE:
            i = np.searchsorted(t, grid, side="right") - 1
            out[name] = x[np.clip(i, 0, t.size - 1)]
        else:
            out[name] = np.interp(grid + delays.get(name, 0.0), t, x)
    dt = np.diff(t)
    gaps = np.flatnonzero(dt > GAP_STEPS * np.median(dt))
    if gaps.size:
        late = max(delays.values(), default=0.0)
        gap = np.zeros(n, dtype=bool)
        for i in gaps:
            gap |= (grid > t[i] - late) & (grid < t[i + 1])
        out["log_gap"] = np.maximum(out.get("log_gap", 0.0), gap.astype(float))
    held = ", ".join(c for c in DISCRETE if c in out) or "no discrete column"
    notes = [f"resampled from {t.size} samples (steps {dt.min() * 1e3:.4g} to {dt.max() * 1e3:.4g} ms) onto {n} "
             f"at {rate:.6g} Hz: linear, the quaternion renormalised, {held} held"]
    if gaps.size:
        notes.append(f"{gaps.size} gaps in the samples (longer than {GAP_STEPS:g} steps; {dt[gaps].sum():.3g} s in "
                     "all): marked log_gap, not fitted")
    by_delay: dict[float, list[str]] = {}
    for k, v in delays.items():
        if v > 0.0:
            by_delay.setdefault(v, []).append(k)
    for v, names in sorted(by_delay.items()):
        notes.append(f"{', '.join(names)} read {v * 1e3:.3g} ms later: the delay of the autopilot's low-pass "
                     "filter before it logged them")
    return FlightColumns(out, notes)
