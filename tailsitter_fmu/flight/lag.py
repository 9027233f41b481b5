"""The gain schedule against the actuator lags of the FMU (actuator_dynamics = 1): analysis only, no
change to the control law.

The LQR is designed on the paper's model, in which the propeller speeds and elevon deflections follow
the inputs at once (linearize.paper_model): with the lags on, the body dynamics no longer depend on the
inputs directly (B = 0), so the design model is the lag-free one and the lags are the part of the plant
the design leaves out.  Here they are put back into each scheduling point's linear closed loop,

    z' = A z + B u_a,   u_a' = (u_c - u_a) / tau   (tau_omega for the propellers, tau_delta for the
    elevons),   u_c = -K z delayed by the co-simulation's zero-order hold (h/2, first-order Pade),

and the loop is checked stable, with the factor on both time constants that would make it unstable
(the lag margin).  docs/control.md gives the figures.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .control import GainSchedule, augmented


def lagged_loop(A: np.ndarray, B: np.ndarray, K: np.ndarray, tau: np.ndarray, delay: float = 0.0) -> np.ndarray:
    """The closed-loop matrix of (A, B) with u = -K z through first-order lags ``tau`` (per input) and, if
    ``delay`` > 0, a first-order Pade delay of ``delay`` s in front of them."""
    n, m = A.shape[0], B.shape[1]
    T = np.diag(1.0 / np.asarray(tau, dtype=float))
    if delay <= 0.0:
        return np.block([[A, B], [-T @ K, -T]])
    a = 2.0 / delay   # Pade: y = 2 x_p - u_c, x_p' = a (u_c - x_p): (a - s) / (a + s)
    Z = np.zeros
    return np.block([[A, B, Z((n, m))],
                     [T @ K, -T, 2.0 * T],              # u_a' = (y - u_a) / tau, y = 2 x_p + K z
                     [-a * K, Z((m, m)), -a * np.eye(m)]])


@dataclass(frozen=True)
class LagCheck:
    V: np.ndarray             # scheduling airspeeds
    max_real: np.ndarray      # largest real part of the lagged closed loop (1/s), per point
    damping: np.ndarray       # smallest damping ratio, lagged
    damping_nominal: np.ndarray   # the same without the lags
    margin: np.ndarray        # factor on (tau_omega, tau_delta) at which the loop becomes unstable (>= 1: stable)


def _zeta(ev: np.ndarray) -> float:
    ev = ev[np.abs(ev) > 1e-9]
    return float((-ev.real / np.abs(ev)).min())


def check_lags(schedule: GainSchedule, tau_omega: float, tau_delta: float, delay: float = 0.0,
               max_factor: float = 50.0) -> LagCheck:
    """The schedule's closed loops with the actuator lags (and the hold's delay) put back."""
    tau = np.array([tau_omega, tau_omega, tau_delta, tau_delta])
    mr, zl, zn, mg = [], [], [], []
    for lin, K in zip(schedule.linearizations, schedule.K):
        A, B = augmented(lin)
        ev = np.linalg.eigvals(lagged_loop(A, B, K, tau, delay))
        mr.append(float(ev.real.max()))
        zl.append(_zeta(ev))
        zn.append(_zeta(np.linalg.eigvals(A - B @ K)))
        lo, hi = 1.0, max_factor     # bisection on the factor (stable at lo when the loop is stable)
        if np.linalg.eigvals(lagged_loop(A, B, K, tau * hi, delay)).real.max() < 0:
            mg.append(hi)
            continue
        if ev.real.max() >= 0:
            mg.append(0.0)
            continue
        for _ in range(40):
            mid = np.sqrt(lo * hi)
            if np.linalg.eigvals(lagged_loop(A, B, K, tau * mid, delay)).real.max() < 0:
                lo = mid
            else:
                hi = mid
        mg.append(lo)
    return LagCheck(V=schedule.V.copy(), max_real=np.array(mr), damping=np.array(zl), damping_nominal=np.array(zn),
                    margin=np.array(mg))
