"""What a log leaves out that the flight fit needs: the actuators acting on the airframe, and where the
vehicle stood on the ground (a result CSV of this project has both: ``*_act``, ``ground_force``).

**Actuators.** A log holds the autopilot's commands.  With the given ``actuator_dynamics = 1`` they
go through the FMU's own actuator model (fmu_src/model_eqs.h): the saturated command, then
first-order lags ``d(omega_i)/dt = (omega_cmd - omega_i) / tau_omega`` and ``d(delta_i)/dt =
(delta_cmd - delta_i) / tau_delta``, the elevons' rate limited to ``delta_rate_max``, from the first
command.  Between the samples the command is linear (the fit's view of a log); over such a step the
lag is integrated exactly, and around the steps where the rate limit binds, in 16 sub-steps (Heun).  With
``actuator_dynamics = 0`` (the paper's model) the commands act at once.

**Ground.** The model has no ground: a sample whose vehicle stands on it would be fitted as flight.
On the ground are the samples of the log's ``ground`` phase (disarmed, or not flying by the
autopilot), and those where the vehicle rests (|velocity| below ``REST_SPEED``) while its
propellers' thrust ``kf (omega1^2 + omega2^2)`` (the given kf) carries less than ``REST_THRUST`` of
its weight: in the air at rest the thrust carries it all; on the ground the ground carries the rest.
The autopilot's own flag is late at both ends (ArduPlane: ``isFlying`` 0.7 s before the lift-off, 4 s
after the touchdown in SITL), so both are widened by ``GROUND_MARGIN`` on each side.
"""

from __future__ import annotations

import math
from collections.abc import Mapping

import numpy as np

from ..flight.phases import CODES

REST_SPEED = 0.1        # m/s
REST_THRUST = 0.9       # of the weight
GROUND_MARGIN = 0.5     # s
SUBSTEPS = 16


def _lag(u: np.ndarray, h: float, tau: float, x0: np.ndarray) -> np.ndarray:
    """x' = (u - x) / tau with u linear over each step h, exactly, from x[0] = x0 (columns of u)."""
    from scipy.signal import lfilter

    if tau <= 0.0:
        return u.copy()
    a = math.exp(-h / tau)
    c = tau * (1.0 - a) / h
    b = np.array([1.0 - c, c - a])          # x[k] = a x[k-1] + (1 - c) u[k] + (c - a) u[k-1]
    zi = (x0 - b[0] * u[0])[None, :]        # the filter's state that starts it at x0
    x, _ = lfilter(b, [1.0, -a], u, axis=0, zi=zi)
    return x


def _rate_limited(u: np.ndarray, h: float, tau: float, rate_max: float) -> np.ndarray:
    """The lag of u with its rate |(u - x) / tau| clamped at rate_max: exact (:func:`_lag`) while the
    clamp does not act; from the step before it would, in SUBSTEPS sub-steps with the clamp (a
    non-linear recursion: a loop) until a whole step passes unclamped, then exact again."""
    x = _lag(u, h, tau, u[0])
    if tau <= 0.0:
        return x
    hs = h / SUBSTEPS
    df = 1.0 / SUBSTEPS
    frac = np.arange(SUBSTEPS) * df
    k = 0
    while True:
        over = np.flatnonzero((np.abs(u[k:] - x[k:]) > rate_max * tau * (1.0 + 1e-12)).any(axis=1))
        if not over.size:
            return x
        k = max(k + int(over[0]) - 1, 0)
        xk = x[k].copy()
        while k + 1 < u.shape[0]:
            clamped = False
            for f in frac:                      # Heun's method on each sub-step
                r1 = (u[k] + f * (u[k + 1] - u[k]) - xk) / tau
                r2 = (u[k] + (f + df) * (u[k + 1] - u[k]) - xk - hs * np.clip(r1, -rate_max, rate_max)) / tau
                clamped |= bool(np.any(np.abs(r1) > rate_max) or np.any(np.abs(r2) > rate_max))
                xk = xk + 0.5 * hs * (np.clip(r1, -rate_max, rate_max) + np.clip(r2, -rate_max, rate_max))
            k += 1
            x[k] = xk
            if not clamped:
                break
        if k + 1 >= u.shape[0]:
            return x
        x[k:] = _lag(u[k:], h, tau, xk)


def acting(cmd: np.ndarray, h: float, params: Mapping[str, float]) -> np.ndarray:
    """(n, 4) omega1 omega2 delta1 delta2 acting on the airframe from the commands (n, 4) at steps h."""
    lim = np.array([params["omega_max"]] * 2 + [params["delta_max"]] * 2)
    u = np.clip(cmd, -lim, lim)
    out = np.empty_like(u)
    out[:, :2] = _lag(u[:, :2], h, float(params["tau_omega"]), u[0, :2])
    out[:, 2:] = _rate_limited(u[:, 2:], h, float(params["tau_delta"]), float(params["delta_rate_max"]))
    return out


def on_ground(cols: Mapping[str, np.ndarray], omega: np.ndarray, vel: np.ndarray, h: float,
              params: Mapping[str, float]) -> np.ndarray:
    """(n,) bool: the samples on the ground, widened by GROUND_MARGIN (module doc); ``omega`` (n, 2)
    the propeller speeds acting, ``vel`` (n, 3) the velocity."""
    ground = np.zeros(vel.shape[0], dtype=bool)
    if "phase" in cols:
        ground |= np.asarray(cols["phase"]) == CODES["ground"]
    thrust = params["kf"] * np.sum(omega * omega, axis=1)
    ground |= (np.linalg.norm(vel, axis=1) < REST_SPEED) & (thrust < REST_THRUST * params["mass"] * params["g"])
    m = int(round(GROUND_MARGIN / h))
    if not ground.any() or m == 0:
        return ground
    return np.convolve(ground.astype(float), np.ones(2 * m + 1), mode="same") > 0.5
