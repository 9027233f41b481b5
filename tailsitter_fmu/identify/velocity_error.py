"""The errors of a log's velocity, which an autopilot's EKF estimated, as inputs drawn again for the flight fit's
intervals (docs/identification.md, "The EKF's velocity"): errors in the variables that no estimate from within
one flight sees.

* **noise**: the EKF's velocity error as a first-order Gauss-Markov process per axis (north, east, down) of
  standard deviation ``sd`` (m/s) and correlation time ``tau`` (s), drawn ``n`` times with a fixed seed (so a
  fit is reproducible); the estimate's changes over the draws are a Monte Carlo of the error's effect;
* **sideslip**: an EKF that fuses a synthetic zero sideslip in forward flight (ArduPlane's EKF3; PX4's EKF2 with
  ``EKF2_FUSE_BETA``) pulls the logged lateral air velocity towards zero: the body-lateral air velocity scaled by
  ``1 + scale``, one standard uncertainty.

Each function returns new column mappings (the type of the given one, its notes kept); the given ones are not
changed.
"""

from __future__ import annotations

from collections.abc import Mapping

import numpy as np

from .flight_data import rotation

AXES = ("vel_n", "vel_e", "vel_d")


def _like(cols: Mapping[str, np.ndarray], out: dict[str, np.ndarray]) -> Mapping[str, np.ndarray]:
    notes = getattr(cols, "notes", None)
    return type(cols)(out, notes) if notes is not None else out  # type: ignore[call-arg]


def gauss_markov(t: np.ndarray, sd: float, tau: float, rng: np.random.Generator) -> np.ndarray:
    """One draw of a stationary first-order Gauss-Markov process of deviation ``sd`` and correlation time ``tau``
    at the (increasing) times ``t``: e_k = a_k e_(k-1) + sd sqrt(1 - a_k^2) w_k, a_k = exp(-(t_k - t_(k-1)) / tau)."""
    if not (sd >= 0.0 and tau > 0.0 and np.isfinite(sd) and np.isfinite(tau)):
        raise ValueError(f"a Gauss-Markov error needs sd >= 0 and tau > 0 (got {sd!r}, {tau!r})")
    a = np.exp(-np.diff(t) / tau)
    w = rng.standard_normal(t.size)
    e = np.empty(t.size)
    e[0] = sd * w[0]
    drive = sd * np.sqrt(1.0 - a * a) * w[1:]
    for k in range(1, t.size):   # (a recursion with a varying coefficient; 1e4-1e5 samples, once per draw)
        e[k] = a[k - 1] * e[k - 1] + drive[k - 1]
    return e


def noise_draws(cols: Mapping[str, np.ndarray], sd: float, tau: float, n: int,
                seed: int) -> list[Mapping[str, np.ndarray]]:
    """``n`` copies of ``cols`` with a Gauss-Markov error of ``sd``, ``tau`` added to each velocity axis."""
    t = np.asarray(cols["time"], dtype=float)
    rng = np.random.default_rng(seed)
    out = []
    for _ in range(n):
        d = dict(cols)
        for ax in AXES:
            d[ax] = np.asarray(cols[ax], dtype=float) + gauss_markov(t, sd, tau, rng)
        out.append(_like(cols, d))
    return out


def sideslip_scaled(cols: Mapping[str, np.ndarray], scale: float) -> Mapping[str, np.ndarray]:
    """``cols`` with the body-lateral (b2) component of the air velocity (velocity minus wind_n/e/d when the
    columns have a wind) multiplied by ``1 + scale``; the other components, the attitude and the wind unchanged."""
    R = rotation(np.stack([np.asarray(cols[k], dtype=float) for k in ("quat_w", "quat_x", "quat_y", "quat_z")], 1))
    v = np.stack([np.asarray(cols[k], dtype=float) for k in AXES], -1)
    wind = np.stack([np.asarray(cols[k], dtype=float) for k in ("wind_n", "wind_e", "wind_d")], -1) \
        if all(k in cols for k in ("wind_n", "wind_e", "wind_d")) else np.zeros_like(v)
    lateral = np.einsum("ni,ni->n", R[:, :, 1], v - wind)          # b2 . (v - wind), b2 in NED: R's 2nd column
    v2 = v + scale * lateral[:, None] * R[:, :, 1]
    d = dict(cols)
    for i, k in enumerate(AXES):
        d[k] = v2[:, i]
    return _like(cols, d)
