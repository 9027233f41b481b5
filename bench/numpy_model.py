"""The alternative a user would write: the same equations of motion in numpy, for scipy's solve_ivp.

Written for the benchmark only (bench/scipy_bench.py); tests/test_bench_models.py checks that it
agrees with the FMU (wrench to round-off, trajectories to 1e-6 at tolerance 1e-10), so that the
speed comparison compares the same model.  The equations follow fmu_src/model.c and docs/model.md:
per-half-wing phi-theory wrench (Eq. 14 with Phi of Eq. 20 on half the area), propwash of the wet
area (Eq. 79), elevons as variable camber (Eq. 95 and its moment twin), thrust, reaction and
gyroscopic torques (Eqs. 88, 93, 94), body dynamics (Eq. 99), NED position (Eq. 92) and the
quaternion kinematics (Eq. 90).  Written as a user would: small numpy arrays and `@`, with a plain
3-vector cross product (np.cross is general and slow on 3-vectors: one profile shows it).

State x (13): pos NED, body velocity (u, v, w), body rates (p, q, r), quaternion (w, x, y, z).
Inputs u (4): omega1, omega2, delta1, delta2 (saturated as the FMU does); wind NED (3).
"""

from __future__ import annotations

import math
import re
from collections.abc import Mapping
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent


def quat_restore_rate() -> float:
    """The FMU's restoring term of Eq. 90 (lambda (1 - |q|^2) q), if its sources define one."""
    h = ROOT / "fmu_src" / "model.h"
    try:
        m = re.search(r"#define\s+QUAT_RESTORE_RATE\s+([0-9.eE+-]+)", h.read_text())
    except OSError:
        m = None
    return float(m.group(1)) if m else 0.0


def _skew(v) -> np.ndarray:
    return np.array([[0.0, -v[2], v[1]], [v[2], 0.0, -v[0]], [-v[1], v[0], 0.0]])


def _cross(a, b) -> np.ndarray:
    # np.cross is general (axes, broadcasting) and costs ~30 us on 3-vectors; a user who profiles once
    # writes this instead, so the baseline uses it (the benchmark should not flatter the FMU)
    return np.array([a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]])


def initial_state(p: Mapping[str, float]) -> np.ndarray:
    """The FMU's initial state from the *0 parameters (ZYX Euler -> quaternion body -> NED)."""
    cr, sr = math.cos(0.5 * p["roll0"]), math.sin(0.5 * p["roll0"])
    cp, sp = math.cos(0.5 * p["pitch0"]), math.sin(0.5 * p["pitch0"])
    cy, sy = math.cos(0.5 * p["yaw0"]), math.sin(0.5 * p["yaw0"])
    q = np.array([cr * cp * cy + sr * sp * sy, sr * cp * cy - cr * sp * sy,
                  cr * sp * cy + sr * cp * sy, cr * cp * sy - sr * sp * cy])
    q /= np.linalg.norm(q)
    return np.concatenate([[p["pos_n0"], p["pos_e0"], p["pos_d0"]], [p["u0"], p["v0"], p["w0"]],
                           [p["p0"], p["q0"], p["r0"]], q])


class NumpyModel:
    """The tail sitter's right-hand side f(x, u, wind) in numpy."""

    def __init__(self, p: Mapping[str, float], restore_rate: float | None = None) -> None:
        self.m, self.rho, self.g = p["mass"], p["rho"], p["g"]
        self.J = np.array([[p["Jxx"], p["Jxy"], p["Jxz"]], [p["Jxy"], p["Jyy"], p["Jyz"]],
                           [p["Jxz"], p["Jyz"], p["Jzz"]]])
        self.Jinv = np.linalg.inv(self.J)
        self.Jp_diff = p["Jpx"] - p["Jpn"]
        self.kf, self.km = p["kf"], p["km"]
        self.Bd = np.array([p["span"], p["chord"], p["span"]])
        self.half_area = 0.5 * p["wing_area"]
        Sp = math.pi * p["prop_radius"] ** 2
        self.wash = 0.5 * (p["wing_area"] - p["dry_area"]) / (2.0 * Sp)     # Eq. 79 on the wet half
        self.Phi_fv = np.diag([p["Cd0"], p["Cy0"], p["Cla"] + p["Cd0"]])     # Eqs. 62-65
        self.Phi_mv = (_skew([p["ac_offset"], 0.0, 0.0]) @ self.Phi_fv) / self.Bd[:, None]   # Eq. 67
        self.Phi_fw = self.Phi_mv.T                                          # Sec. IV.C
        self.Phi_mw = np.diag([p["phi_mw_p"], p["phi_mw_q"], p["phi_mw_r"]])  # Eq. 60
        self.Xf = _skew([0.0, p["xi_f"], 0.0])
        self.Xm = _skew([0.0, p["xi_m"], 0.0])
        self.prop_pos = np.array([[p["p1_x"], p["p1_y"], p["p1_z"]], [p["p2_x"], p["p2_y"], p["p2_z"]]])
        self.arm = np.array([[p["a1_x"], p["a1_y"], p["a1_z"]], [p["a2_x"], p["a2_y"], p["a2_z"]]])
        self.phi = p["phi"]
        self.omega_max, self.delta_max = p["omega_max"], p["delta_max"]
        self.gl = np.array([0.0, 0.0, self.g])
        self.restore = quat_restore_rate() if restore_rate is None else restore_rate

    def saturate(self, u) -> np.ndarray:
        u = np.asarray(u, dtype=float)
        return np.concatenate([np.clip(u[:2], -self.omega_max, self.omega_max),
                               np.clip(u[2:4], -self.delta_max, self.delta_max)])

    @staticmethod
    def dcm(q: np.ndarray) -> np.ndarray:
        w, a, b, c = q
        s = 2.0 / (w * w + a * a + b * b + c * c)
        return np.array([[1 - s * (b * b + c * c), s * (a * b - w * c), s * (a * c + w * b)],
                         [s * (a * b + w * c), 1 - s * (a * a + c * c), s * (b * c - w * a)],
                         [s * (a * c - w * b), s * (b * c + w * a), 1 - s * (a * a + b * b)]])

    def wrench(self, x: np.ndarray, u: np.ndarray, wind: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Force and moment (body axes, no gravity) and the rotation matrix; u already saturated."""
        R = self.dcm(x[9:13])
        vb, om = x[3:6], x[6:9]
        va = vb - R.T @ wind
        Bw = self.Bd * om
        eta = math.sqrt(va @ va + self.phi * (Bw @ Bw))                     # Eq. 17
        qf = -0.5 * self.rho * self.half_area * eta
        F = np.zeros(3)
        M = np.zeros(3)
        I3 = np.eye(3)
        for i in range(2):
            w, d = u[i], u[2 + i]
            T = self.kf * w * w                                              # Eq. 93
            Tv = np.array([T, 0.0, 0.0])
            Rf = I3 - d * self.Xf                                            # Eq. 95
            Rm = I3 - d * self.Xm
            Fi = qf * (self.Phi_fv @ (Rf @ va) + self.Phi_fw @ (Rf @ Bw)) - self.wash * (self.Phi_fv @ (Rf @ Tv))
            Mi = self.Bd * (qf * (self.Phi_mv @ (Rm @ va) + self.Phi_mw @ (Rm @ Bw))
                            - self.wash * (self.Phi_mv @ (Rm @ Tv)))
            N = -self.km * w * abs(w)                                        # Eq. 94
            gy = -(om[0] + w) * self.Jp_diff                                 # Eq. 88
            F += Tv + Fi
            M += Mi + _cross(self.arm[i], Fi) + _cross(self.prop_pos[i], Tv) + \
                np.array([N, gy * om[2], -gy * om[1]])
        return F, M, R

    def rhs(self, t: float, x: np.ndarray, u: np.ndarray, wind: np.ndarray) -> np.ndarray:
        F, M, R = self.wrench(x, u, wind)
        vb, om, q = x[3:6], x[6:9], x[9:13]
        dv = F / self.m + R.T @ self.gl - _cross(om, vb)                   # Eq. 99
        dw = self.Jinv @ (M - _cross(om, self.J @ om))
        dp = R @ vb                                                          # Eq. 92
        qw, qx, qy, qz = q
        p_, q_, r_ = om
        dq = 0.5 * np.array([-qx * p_ - qy * q_ - qz * r_, qw * p_ + qy * r_ - qz * q_,
                             qw * q_ + qz * p_ - qx * r_, qw * r_ + qx * q_ - qy * p_])   # Eq. 90
        if self.restore:
            dq += self.restore * (1.0 - q @ q) * q
        return np.concatenate([dp, dv, dw, dq])


def simulate(model: NumpyModel, x0: np.ndarray, u, t_end: float, tol: float, wind=(0.0, 0.0, 0.0),
             max_step: float = np.inf, t_eval=None):
    """One solve_ivp (RK45) call with constant inputs; returns scipy's OdeResult."""
    from scipy.integrate import solve_ivp

    us = model.saturate(u)
    wv = np.asarray(wind, dtype=float)
    return solve_ivp(model.rhs, (0.0, t_end), x0, method="RK45", rtol=tol, atol=tol, max_step=max_step,
                     t_eval=t_eval, args=(us, wv))
