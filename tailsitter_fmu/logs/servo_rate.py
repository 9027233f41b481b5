"""The servo outputs at the main loop's rate, between the samples of a log that holds them slower.

ArduPlane 4.5 logs its servo outputs (``RCOU``) at 25 Hz whatever its settings (Plane::update_logging25),
while its main loop changes them at SCHED_LOOP_RATE (300 Hz on a tail sitter).  It does log, at the
loop rate, the outputs of the rate controllers that its mixer turns into the servo outputs: ``RATE``
(ROut, POut, YOut, AOut: the VTOL controller's roll, pitch, yaw and throttle, whenever the VTOL motors
run, by default) and, with LOG_BITMASK bit 20 (ATTITUDE_FULLRATE), ``PIDR``/``PIDP`` (the fixed-wing
roll and pitch rate controllers: P + I + D + FF + DFF) and ``TSIT`` (the tail sitter's gain scaling Ss)
every loop (docs/logs.md).  Over a few RCOU samples each servo output is an affine function of them
(the mixer's gains change slowly: the speed scaling, the thrust curve's slope), so between two RCOU
samples at t_k and t_k+1:

    u(t) = u_lin(t) + (c(t) - c_lin(t)) b

``u_lin``, ``c_lin``: the linear interpolations of the servo output and of the controller outputs c
between their values at t_k and t_k+1 (so u stays exactly the logged value at every RCOU sample), b the
gains of the affine fit ``u = a + c b`` over the 2 WINDOW + 2 RCOU samples around the interval.  Of the
sets of controller outputs (VTOL: RATE with POut, YOut times Ss; fixed wing: PIDR, PIDP), the one whose
fit leaves the least residual is taken, and only for a servo output it fits to within FIT_US or
FIT_SHARE of the output's spread there; elsewhere (a set not logged in the window, a mode change, a
fit that does not hold) the output stays linear between its samples.  A controller output sampled no
faster than RCOU has no deviation from its own interpolation: the result is then the linear one.

``Reconstruction.alternative`` is another history of the outputs that the log allows, as different from
the reconstruction as what the log does not say: where an interval was reconstructed, the linear
interpolation (the controllers' deviation left out); elsewhere the nearest sample held (a step at the
interval's middle instead of the ramp: no delay, the other shape a signal between two samples can have).
The identification's estimate with it instead shows how much the estimates depend on what the actuators
did between their samples (flight.py).

:func:`check` says how well it does on the log itself: each RCOU sample predicted from its two
neighbours (the interval k-1 .. k+1 reconstructed as above without sample k), against the linear
interpolation's prediction.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

WINDOW = 8          # RCOU samples each side of an interval in the affine fit
FIT_US = 1.0        # us: a fit this close (rms) to the samples is taken whatever the output's spread
FIT_SHARE = 0.1     # or within this share of the output's standard deviation over the window
HOLD_LOOPS = 1.5    # a controller sample is valid this many loop periods after its time stamp
BRIDGE_LOOPS = 4.5  # a controller output missing (a dropped message) for up to this many loops is interpolated


@dataclass(frozen=True)
class ControllerSet:
    """One set of loop-rate controller outputs: ``values`` (n, q) at times ``t`` (n,)."""

    name: str
    t: np.ndarray
    values: np.ndarray


@dataclass(frozen=True)
class Reconstruction:
    t: np.ndarray                 # (m,) the loop times inside the RCOU span, with the RCOU times
    pwm: np.ndarray               # (m, k)
    share: float                  # of the RCOU intervals, those with a controller set taken for some output
    used: dict[str, int]          # intervals per controller set
    alternative: np.ndarray | None = None   # (m, k) another reconstruction the samples allow: see alternative()


def held(tq: np.ndarray, ts: np.ndarray, x: np.ndarray, loop: float) -> np.ndarray:
    """x (n, q) at its last sample at or before each tq, held within HOLD_LOOPS loops; across a gap of up
    to BRIDGE_LOOPS loops (messages the log dropped) interpolated between the samples either side; NaN
    where the gap is longer (the controller set was not logged there)."""
    i = np.searchsorted(ts, tq + 1e-7, side="right") - 1
    ic = np.clip(i, 0, ts.size - 1)
    nxt = np.clip(i + 1, 0, ts.size - 1)
    out = x[ic].astype(float)
    fresh = (i >= 0) & (tq - ts[ic] <= HOLD_LOOPS * loop)
    bridged = (i >= 0) & ~fresh & (i + 1 < ts.size) & (ts[nxt] - ts[ic] <= BRIDGE_LOOPS * loop)
    if bridged.any():
        f = ((tq - ts[ic]) / np.maximum(ts[nxt] - ts[ic], 1e-12))[bridged, None]
        out[bridged] = x[ic][bridged] * (1.0 - f) + x[nxt][bridged] * f
    out[~(fresh | bridged)] = np.nan
    return out


def _gains(P: np.ndarray, X: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(gains b (q, k), residual rms (k,)) of the affine least-squares fit P = a + X b."""
    A = np.hstack([np.ones((X.shape[0], 1)), X])
    scale = np.sqrt(np.sum(A * A, axis=0))
    scale[scale == 0.0] = 1.0
    coef, *_ = np.linalg.lstsq(A / scale, P, rcond=None)
    coef = coef / scale[:, None]
    e = P - A @ coef
    return coef[1:], np.sqrt(np.mean(e * e, axis=0))


def _interval_gains(t_rc: np.ndarray, pwm: np.ndarray, at_rc: dict[str, np.ndarray], k: int, skip: int | None = None
                    ) -> tuple[str, np.ndarray, np.ndarray] | None:
    """(set, gains (q, k) with zero columns for the outputs it does not fit, which outputs it fits) for
    the interval k .. k+1 (sample ``skip`` left out of the fit), or None."""
    n = t_rc.size
    lo, hi = max(0, k - WINDOW), min(n, k + WINDOW + 2)
    rows = np.arange(lo, hi)
    if skip is not None:
        rows = rows[rows != skip]
    best = None
    for name, X in at_rc.items():
        Xw = X[rows]
        if not np.all(np.isfinite(Xw)) or rows.size < Xw.shape[1] + 3:
            continue
        b, rms = _gains(pwm[rows], Xw)
        spread = np.std(pwm[rows], axis=0)
        fits = rms <= np.maximum(FIT_US, FIT_SHARE * spread)
        score = float(np.sum(rms / np.maximum(spread, FIT_US)))
        if fits.any() and (best is None or score < best[0]):
            best = (score, name, b * fits[None, :], fits)
    return None if best is None else best[1:]


def reconstruct(t_rc: np.ndarray, pwm: np.ndarray, sets: list[ControllerSet], loop_times: np.ndarray,
                loop: float) -> Reconstruction:
    """The servo outputs at ``loop_times`` (module doc); ``loop``: the loop period (s)."""
    pwm = np.asarray(pwm, dtype=float)
    n = t_rc.size
    grid = loop_times[(loop_times > t_rc[0]) & (loop_times < t_rc[-1])]
    grid = np.union1d(grid, t_rc)
    k_of = np.clip(np.searchsorted(t_rc, grid, side="right") - 1, 0, n - 2)
    frac = (grid - t_rc[k_of]) / (t_rc[k_of + 1] - t_rc[k_of])
    out = pwm[k_of] * (1.0 - frac)[:, None] + pwm[k_of + 1] * frac[:, None]
    linear = out.copy()
    nearest = pwm[np.where(frac < 0.5, k_of, k_of + 1)]
    if n < 2 * WINDOW or not sets:
        return Reconstruction(grid, out, 0.0, {}, nearest)
    at_rc = {s.name: held(t_rc, s.t, s.values, loop) for s in sets}
    at_grid = {s.name: held(grid, s.t, s.values, loop) for s in sets}
    used: dict[str, int] = {}
    done = np.zeros(grid.size, dtype=bool)
    starts = np.searchsorted(k_of, np.arange(n - 1), side="left")
    ends = np.searchsorted(k_of, np.arange(n - 1), side="right")
    for k in range(n - 1):
        g = np.arange(starts[k], ends[k])
        if g.size == 0:
            continue
        chosen = _interval_gains(t_rc, pwm, at_rc, k)
        if chosen is None:
            continue
        name, b, _ = chosen
        c = at_grid[name][g]
        if not np.all(np.isfinite(c)):
            continue
        c_lin = at_rc[name][k] * (1.0 - frac[g])[:, None] + at_rc[name][k + 1] * frac[g][:, None]
        out[g] += (c - c_lin) @ b
        done[g] = True
        used[name] = used.get(name, 0) + 1
    return Reconstruction(grid, out, sum(used.values()) / (n - 1), used, np.where(done[:, None], linear, nearest))


def check(t_rc: np.ndarray, pwm: np.ndarray, sets: list[ControllerSet], loop: float) -> tuple[float, float]:
    """(rms over the outputs and samples of the reconstruction's prediction of each RCOU sample from
    its neighbours, the linear interpolation's), in us: the interval k-1 .. k+1 reconstructed with the
    controller outputs at t_k, sample k left out of the gains' fit."""
    pwm = np.asarray(pwm, dtype=float)
    n = t_rc.size
    if n < 2 * WINDOW + 3:
        return float("nan"), float("nan")
    at_rc = {s.name: held(t_rc, s.t, s.values, loop) for s in sets}
    err_rec, err_lin = [], []
    for k in range(1, n - 1):
        s = (t_rc[k] - t_rc[k - 1]) / (t_rc[k + 1] - t_rc[k - 1])
        lin = pwm[k - 1] * (1.0 - s) + pwm[k + 1] * s
        pred = lin.copy()
        chosen = _interval_gains(t_rc, pwm, at_rc, k - 1, skip=k)
        if chosen is not None:
            name, b, _ = chosen
            X = at_rc[name]
            c_lin = X[k - 1] * (1.0 - s) + X[k + 1] * s
            if np.all(np.isfinite(X[k])) and np.all(np.isfinite(c_lin)):
                pred = lin + (X[k] - c_lin) @ b
        err_rec.append(pwm[k] - pred)
        err_lin.append(pwm[k] - lin)
    return float(np.sqrt(np.mean(np.square(err_rec)))), float(np.sqrt(np.mean(np.square(err_lin))))
