"""Gain-scheduled LQR over the whole envelope, hover to cruise, built on linearisations of the FMU.

* ``TrimTable``: phi-trim (Theorem VII.1) on a dense pitch grid, inverted to a function of the
  airspeed ``V`` (monotone on the MAVion's single branch from hover to the fastest point within
  the actuator limits).  The trim inputs are the feedforward.
* ``GainSchedule``: at each scheduling airspeed, ``linearize.linearize`` measures ``A, B`` through
  the FMU; the 12-state error model is augmented with the integral of the position error (3) and
  ``scipy.linalg.solve_continuous_are`` gives ``K`` (4 x 15).  Linearisations are cached in memory
  and on disk (user cache dir, keyed by the parameters and the FMU's bytes).
* ``Controller``: per communication step, the heading is the plan's or, in hover and slow flight,
  the heading law's (``heading.Weathervane``: belly into the wind); the scheduling airspeed is the
  reference ground velocity minus the measured wind along that heading; trim and gains are
  interpolated at it; the error state (position in heading axes, air-relative body velocity,
  attitude error quaternion about the reference attitude, rates) gives ``u = u_trim - K z``,
  saturated at the actuator limits, with conditional integration (no integration while an actuator
  is saturated).

See docs/control.md for the design and the figures.
"""

from __future__ import annotations

import hashlib
import math
import os
import sys
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import scipy.linalg

from ..linearize import (NU, NX, Linearization, OperatingPoint, linearize, paper_model, quat_conj, quat_log,
                        quat_mul, quat_to_dcm)
from ..parameters import Params
from ..simulation import Unpacked
from ..trim import trim
from ..variables import PARAMETERS
from .heading import HeadingLaw, Weathervane

CACHE_VERSION = "lin-v1"
NZ = NX + 3  # error state + integral of the position error

# Scheduling airspeeds (m/s): dense where the trim pitch changes fast (near hover).
BASE_GRID: tuple[float, ...] = (0.0, 0.5, 1.0, 1.5, 2.0, 2.5, 3.0, 3.5, 4.0, 4.5, 5.0, 5.5, 6.0, 6.5, 7.0, 8.0,
                                9.0, 10.0, 11.0, 12.0, 13.0, 14.0, 15.0, 16.0, 18.0, 20.0, 22.0, 24.0, 26.0,
                                28.0, 30.0, 32.0)


class ControlDesignError(RuntimeError):
    """No stabilising gain at a scheduling point, or no trim where one is needed."""


# --- trim as a function of airspeed -----------------------------------------------------------------

@dataclass(frozen=True)
class TrimTable:
    """Level-flight trim (heading 0) as a function of the airspeed, from phi-trim."""

    V: np.ndarray  # increasing, V[0] = 0 (hover)
    theta: np.ndarray
    omega: np.ndarray
    delta: np.ndarray
    within_limits: np.ndarray  # omega <= omega_max and |delta| <= delta_max at that point
    v_max: float  # fastest trim point within omega_max and delta_max
    omega_max: float = math.inf  # the limits within_limits was computed against (rad/s, rad)
    delta_max: float = math.inf

    @staticmethod
    def build(params: Mapping[str, float], n: int = 4000) -> "TrimTable":
        """The table of a vehicle (memoised per process by the parameter values: a sweep's nominal
        design builds it once)."""
        key = (tuple(float(params[k]) for k in PARAMETERS), int(n))
        table = _TRIM_TABLES.get(key)
        if table is None:
            if len(_TRIM_TABLES) >= 64:
                _TRIM_TABLES.pop(next(iter(_TRIM_TABLES)))
            table = _TRIM_TABLES[key] = TrimTable._build(params, n)
        return table

    @staticmethod
    def _build(params: Mapping[str, float], n: int) -> "TrimTable":
        theta = np.radians(np.linspace(90.0, 0.5, n))
        r = trim(theta, params)
        # the branch connected to hover: walk down from 90 deg while V grows
        if not len(r) or abs(r.point_theta[0] - math.pi / 2) > 1e-12 or not r.within_limits[0]:
            need = float(r.omega[0]) if len(r) else float("nan")
            raise ControlDesignError(f"this vehicle cannot hover within its actuator limits: phi-trim at pitch 90 deg "
                                     f"needs omega = {need:.1f} rad/s, omega_max = {params['omega_max']:g} rad/s")
        # the first point of each theta (the second branch at the same theta is skipped), while V grows
        # and omega stays below 2 omega_max
        first = np.flatnonzero(np.concatenate([[True], r.point_theta[1:] != r.point_theta[:-1]]))
        stop = (r.airspeed[first[1:]] <= r.airspeed[first[:-1]]) | (r.omega[first[1:]] > 2.0 * params["omega_max"])
        n_ok = int(np.argmax(stop)) if stop.any() else stop.size
        ia = first[:n_ok + 1]
        ok = r.within_limits[ia]
        return TrimTable(V=r.airspeed[ia], theta=r.point_theta[ia], omega=r.omega[ia], delta=r.delta[ia],
                         within_limits=ok, v_max=float(r.airspeed[ia][ok].max()),
                         omega_max=float(params["omega_max"]), delta_max=float(params["delta_max"]))

    def at(self, V: float) -> OperatingPoint:
        V = min(max(float(V), 0.0), float(self.V[-1]))
        return OperatingPoint(theta=float(np.interp(V, self.V, self.theta)), V=V,
                              omega=float(np.interp(V, self.V, self.omega)),
                              delta=float(np.interp(V, self.V, self.delta)))

    def gap(self, v_top: float) -> str | None:
        """Why level flight cannot be trimmed within the actuator limits somewhere between hover and
        ``v_top`` (the first such stretch of airspeeds, the actuator that runs out and by how much), or
        None if it can everywhere: a controller that flies through level-flight trims (the built-in
        LQR, Sec. VII's phi-trim as its feedforward) cannot fly such a vehicle through that stretch."""
        g = self._gap(v_top)
        if g is None:
            return None
        i0, i1 = g
        seg = slice(i0, i1 + 1)
        lo, hi = float(self.V[i0]), float(self.V[i1])
        end = (f"up to {hi:.2f} m/s (trimmable again above it)" if i1 + 1 < self.V.size
               else f"to the end of the phi-trim branch at {hi:.2f} m/s")
        parts = []
        d = np.abs(self.delta[seg])
        if d.max() > self.delta_max:
            j = int(np.argmax(d))
            parts.append(f"|delta| up to {d[j]:.3f} rad at {self.V[seg][j]:.2f} m/s, beyond delta_max = "
                         f"{self.delta_max:g} rad (more elevon authority, xi_f / xi_m, or a larger delta_max closes it)")
        w = self.omega[seg]
        if w.max() > self.omega_max:
            j = int(np.argmax(w))
            parts.append(f"omega up to {w[j]:.1f} rad/s at {self.V[seg][j]:.2f} m/s, beyond omega_max = "
                         f"{self.omega_max:g} rad/s")
        return (f"this vehicle has no level-flight trim within its actuator limits from {lo:.2f} m/s {end}: "
                + "; ".join(parts or ["outside the limits"])
                + " (`tailsitter-fmu trim --set ...` plots the envelope)")

    def gap_start(self, v_top: float) -> float | None:
        """The slowest airspeed up to ``v_top`` without a trim within the limits (None: there is none)."""
        g = self._gap(v_top)
        return None if g is None else float(self.V[g[0]])

    def _gap(self, v_top: float) -> tuple[int, int] | None:
        bad = np.flatnonzero((self.V <= v_top) & ~self.within_limits)
        if not bad.size:
            return None
        i0 = i1 = int(bad[0])
        while i1 + 1 < self.V.size and not self.within_limits[i1 + 1]:
            i1 += 1
        return i0, i1

    def feasible(self, V: float) -> bool:
        """Is the level-flight trim at ``V`` within the actuator limits?"""
        if not 0.0 <= V <= self.V[-1]:
            return False
        j = int(np.searchsorted(self.V, V))
        lo, hi = max(j - 1, 0), min(j, self.V.size - 1)
        return bool(self.within_limits[lo] and self.within_limits[hi])


# --- LQR weights and gains ---------------------------------------------------------------------------

@dataclass(frozen=True)
class Weights:
    """Bryson's rule: the largest acceptable value of each state and input (Q = diag(1/max^2))."""

    position: tuple[float, float, float] = (0.4, 0.4, 0.3)  # m, heading axes (along, right, down)
    velocity: tuple[float, float, float] = (1.0, 1.0, 1.0)  # m/s, body
    attitude: tuple[float, float, float] = (0.3, 0.3, 0.3)  # rad, body
    rates: tuple[float, float, float] = (2.0, 2.0, 2.0)  # rad/s
    integral: tuple[float, float, float] = (0.6, 0.6, 0.4)  # m s
    omega: float = 100.0  # rad/s
    delta: float = 0.2  # rad

    def Q(self) -> np.ndarray:
        m = np.array([*self.position, *self.velocity, *self.attitude, *self.rates, *self.integral])
        return np.diag(1.0 / m**2)

    def R(self) -> np.ndarray:
        return np.diag(1.0 / np.array([self.omega, self.omega, self.delta, self.delta]) ** 2)


def augmented(lin: Linearization) -> tuple[np.ndarray, np.ndarray]:
    """A, B of the error state augmented with the integral of the position error."""
    A = np.zeros((NZ, NZ))
    A[:NX, :NX] = lin.A
    A[NX:, 0:3] = np.eye(3)
    B = np.zeros((NZ, NU))
    B[:NX] = lin.B
    return A, B


_TRIM_TABLES: dict[tuple, "TrimTable"] = {}
_GAINS: dict[bytes, np.ndarray] = {}


def lqr(lin: Linearization, weights: Weights) -> np.ndarray:
    """K of the LQR at ``lin`` (memoised per process by A, B and the weights)."""
    key = hashlib.sha256(lin.A.tobytes() + lin.B.tobytes() + repr(weights).encode()).digest()
    K = _GAINS.get(key)
    if K is None:
        if len(_GAINS) >= 4096:
            _GAINS.pop(next(iter(_GAINS)))
        K = _GAINS[key] = _lqr(lin, weights)
    return K.copy()


def _lqr(lin: Linearization, weights: Weights) -> np.ndarray:
    A, B = augmented(lin)
    Q, R = weights.Q(), weights.R()
    try:
        P = scipy.linalg.solve_continuous_are(A, B, Q, R)
    except (np.linalg.LinAlgError, ValueError) as e:
        raise ControlDesignError(f"no LQR solution at V = {lin.op.V:.2f} m/s: {e}") from None
    K = np.linalg.solve(R, B.T @ P)
    ev = np.linalg.eigvals(A - B @ K)
    if not np.all(ev.real < 0):
        raise ControlDesignError(f"LQR closed loop unstable at V = {lin.op.V:.2f} m/s (max Re {ev.real.max():.3g})")
    return K


# --- caching --------------------------------------------------------------------------------------

def _cache_dir() -> Path:
    """The user's cache folder: $XDG_CACHE_HOME, else %LOCALAPPDATA% on Windows, ~/Library/Caches on
    macOS, ~/.cache elsewhere."""
    base = os.environ.get("XDG_CACHE_HOME")
    if not base and sys.platform == "win32":
        base = os.environ.get("LOCALAPPDATA")
    if not base:
        home = Path.home()
        base = str(home / "Library" / "Caches") if sys.platform == "darwin" else str(home / ".cache")
    return Path(base) / "tailsitter_fmu"


def _fmu_digest(fmu: Unpacked) -> str:
    h = hashlib.sha256()
    try:
        h.update(Path(fmu.path).read_bytes())
    except OSError:
        h.update(fmu.guid.encode())
    return h.hexdigest()[:16]


def _key(fmu_digest: str, params: Mapping[str, float], V: float, method: str) -> str:
    from ..linearize import EPS_U, EPS_X, H_DEFAULT, TOL_DEFAULT

    params = paper_model(params)   # what is linearised (linearize.py)
    text = (CACHE_VERSION + fmu_digest + repr(tuple(float(params[k]) for k in PARAMETERS)) + repr(float(V))
            + repr((EPS_X.tolist(), EPS_U.tolist(), H_DEFAULT, TOL_DEFAULT)) + method)
    return hashlib.sha256(text.encode()).hexdigest()[:24]


_MEMORY: dict[str, Linearization] = {}


def cached_linearization(fmu: Unpacked, params: Mapping[str, float], op: OperatingPoint, digest: str,
                         disk: bool = True) -> Linearization:
    method = "directional" if fmu.provides_directional_derivative else "finite-differences"
    key = _key(digest, params, op.V, method)
    if key in _MEMORY:
        return _MEMORY[key]
    path = _cache_dir() / f"{key}.npz"
    lin = None
    if disk and path.is_file():
        try:
            with np.load(path) as d:
                lin = Linearization(op=op, A=d["A"], B=d["B"], h=float(d["h"]), drift=d["drift"])
            if lin.A.shape != (NX, NX) or lin.B.shape != (NX, NU):
                lin = None
        except Exception:  # a corrupt cache file is recomputed
            lin = None
    if lin is None:
        lin = linearize(fmu, params, op)
        if disk:
            try:
                path.parent.mkdir(parents=True, exist_ok=True)
                tmp = path.with_suffix(f".{os.getpid()}.tmp.npz")
                np.savez(tmp, A=lin.A, B=lin.B, h=lin.h, drift=lin.drift)
                os.replace(tmp, path)
            except OSError:
                pass  # the cache is an optimisation only
    _MEMORY[key] = lin
    return lin


# --- the schedule --------------------------------------------------------------------------------

@dataclass(frozen=True)
class GainSchedule:
    V: np.ndarray  # scheduling airspeeds
    K: np.ndarray  # (n, NU, NZ)
    linearizations: tuple[Linearization, ...]
    trim: TrimTable
    weights: Weights

    def gains(self, V: float) -> np.ndarray:
        V = min(max(V, float(self.V[0])), float(self.V[-1]))
        j = int(np.searchsorted(self.V, V, side="right")) - 1
        j = min(max(j, 0), len(self.V) - 2) if len(self.V) > 1 else 0
        if len(self.V) == 1:
            return self.K[0]
        s = (V - self.V[j]) / (self.V[j + 1] - self.V[j])
        return (1.0 - s) * self.K[j] + s * self.K[j + 1]

    def closed_loop_eigenvalues(self) -> list[np.ndarray]:
        out = []
        for lin, K in zip(self.linearizations, self.K):
            A, B = augmented(lin)
            out.append(np.linalg.eigvals(A - B @ K))
        return out


def schedule_grid(v_needed: float, table: TrimTable) -> np.ndarray:
    """The scheduling airspeeds: BASE_GRID up to the first point beyond ``v_needed`` (within the envelope)."""
    top = min(float(table.V[-1]), max(v_needed, 0.0))
    grid = [v for v in BASE_GRID if v < top]
    grid.append(top if not grid or top > grid[-1] else grid[-1])
    nxt = [v for v in BASE_GRID if v > top and v <= table.V[-1]]
    if nxt:
        grid.append(nxt[0])
    return np.array(sorted(set(grid)))


def build_schedule(fmu: Unpacked, params: Params, v_needed: float, weights: Weights | None = None,
                   disk_cache: bool = True, table: TrimTable | None = None,
                   v_required: float | None = None) -> GainSchedule:
    """The gain schedule covering hover to ``v_needed`` (m/s) for the vehicle ``params``.

    ``v_required`` (at most ``v_needed``): the speed the flight reaches, the rest being margin.  Where
    level flight cannot be trimmed within the actuator limits (``TrimTable.gap``) above
    ``v_required``, the schedule stops below that stretch; where it cannot below it, no schedule can
    be built and ``ControlDesignError`` says why (a saturated actuator has no stabilising gain)."""
    weights = weights or Weights()
    table = table or TrimTable.build(params)
    if v_needed > table.V[-1]:
        raise ControlDesignError(f"{v_needed:.2f} m/s is beyond the trim envelope ({table.V[-1]:.2f} m/s)")
    digest = _fmu_digest(fmu)
    V = schedule_grid(v_needed, table)
    start = table.gap_start(float(V[-1]))
    required = v_needed if v_required is None else min(v_required, v_needed)
    if start is not None and start > required:   # the gap is in the margin only: schedule below it
        V = V[V < start]
        if V[-1] < required:
            V = np.append(V, required)
    why = table.gap(float(V[-1]))
    if why is not None:
        raise ControlDesignError(f"{why}; this flight needs level-flight trims from hover to {required:.2f} m/s")
    lins = tuple(cached_linearization(fmu, params, table.at(v), digest, disk=disk_cache) for v in V)
    K = np.stack([lqr(lin, weights) for lin in lins])
    return GainSchedule(V=V, K=K, linearizations=lins, trim=table, weights=weights)


# --- the control law ------------------------------------------------------------------------------

def rot_z(psi: float) -> np.ndarray:
    c, s = math.cos(psi), math.sin(psi)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def quat_axis(axis: int, angle: float) -> np.ndarray:
    q = np.zeros(4)
    q[0] = math.cos(0.5 * angle)
    q[1 + axis] = math.sin(0.5 * angle)
    return q


@dataclass
class Reference:
    """What the vehicle should do at one instant (NED, ground frame)."""

    pos: np.ndarray  # m
    vel: np.ndarray  # m/s
    acc: np.ndarray = field(default_factory=lambda: np.zeros(3))  # m/s2
    yaw: float = 0.0  # rad, heading of the flight direction
    yaw_rate: float = 0.0  # rad/s
    vane_offset: float = 0.0  # rad: the heading law's target is the air direction + this (heading.py)


# Indices into the controller's observation vector (OBSERVED below).
OBSERVED: tuple[str, ...] = ("pos_n", "pos_e", "pos_d", "vel_n", "vel_e", "vel_d", "u", "v", "w", "p", "q", "r",
                             "quat_w", "quat_x", "quat_y", "quat_z", "airspeed", "alpha", "beta")


class Controller:
    """The scheduled LQR with its feedforward, integrator and wind estimate (state between calls)."""

    def __init__(self, schedule: GainSchedule, params: Mapping[str, float], omega_min: float = 0.0,
                 wind_tau: float = 0.0, position_clip: float = 3.0, integral_clip: float = 5.0,
                 heading: HeadingLaw | None = None):
        self.schedule = schedule
        self.heading = Weathervane(heading)
        self.omega_max = float(params["omega_max"])
        self.delta_max = float(params["delta_max"])
        self.omega_min = omega_min
        self.wind_tau = wind_tau
        self.position_clip = position_clip
        self.integral_clip = integral_clip
        self.ftrim = ForceTrim(params)
        self.m, self.g = self.ftrim.m, self.ftrim.g
        self.lo = np.array([-self.omega_max, self.omega_min, -self.delta_max, -self.delta_max])
        self.hi = np.array([-self.omega_min, self.omega_max, self.delta_max, self.delta_max])
        self.reset()

    def reset(self) -> None:
        self.integral = np.zeros(3)
        self.wind: np.ndarray | None = None
        self.x_ff: np.ndarray | None = None
        self._ff_key: tuple[float, ...] | None = None
        self._ff_res = 0.0
        self.last: dict[str, float] = {}
        self.q_ref = np.array([1.0, 0.0, 0.0, 0.0])
        self.heading.reset()
        self._offset = 0.0

    def feedforward(self, ref: Reference) -> tuple[np.ndarray, np.ndarray, float, np.ndarray, np.ndarray]:
        """(reference attitude quaternion, its DCM, scheduling airspeed, feedforward inputs, air velocity ref)."""
        wind = self.wind if self.wind is not None else np.zeros(3)
        Rpsi = rot_z(ref.yaw)
        v_air = Rpsi.T @ (ref.vel - wind)
        f = self.m * (Rpsi.T @ (ref.acc - np.array([0.0, 0.0, self.g])))
        bank = math.atan2(f[1], -f[2])
        cb, sb = math.cos(bank), math.sin(bank)
        fx, fz = f[0], -sb * f[1] + cb * f[2]
        vx, vz = v_air[0], -sb * v_air[1] + cb * v_air[2]
        V_s = math.hypot(vx, vz)
        if self.x_ff is None:
            op = self.schedule.trim.at(max(vx, 0.0))
            self.x_ff = np.array([op.theta, op.omega, op.delta])
        key = (round(vx, 7), round(vz, 7), round(fx, 7), round(fz, 7))
        if key == self._ff_key:  # constant segments (hover, cruise): the same solution
            x, res = self.x_ff.copy(), self._ff_res
        else:
            x, res = self.ftrim.solve(self.x_ff, vx, vz, fx, fz)
        if not (res < 1e-3 and np.all(np.isfinite(x))):
            op = self.schedule.trim.at(max(vx, 0.0))  # fall back to level trim
            x = np.array([op.theta, op.omega, op.delta])
        x[1] = min(max(x[1], self.omega_min), self.omega_max)
        x[2] = min(max(x[2], -self.delta_max), self.delta_max)
        self.x_ff = x
        self._ff_key, self._ff_res = key, res
        q_ref = quat_mul(quat_mul(quat_axis(2, ref.yaw), quat_axis(0, bank)), quat_axis(1, float(x[0])))
        u_ff = np.array([-x[1], x[1], x[2], x[2]])
        self.last = {"V_sched": V_s, "theta_ref": float(x[0]), "bank_ref": bank, "trim_residual": res}
        return q_ref, quat_to_dcm(q_ref), V_s, u_ff, Rpsi

    def __call__(self, y: np.ndarray, ref: Reference, dt: float) -> np.ndarray:
        """Inputs (omega1, omega2, delta1, delta2) from the observations ``y`` (OBSERVED order)."""
        pos, vb, w_b = y[0:3], y[6:9], y[9:12]
        q = y[12:16] / np.linalg.norm(y[12:16])
        Va, alpha, beta = y[16], y[17], y[18]
        R = quat_to_dcm(q)
        cb = math.cos(beta)
        va_b = Va * np.array([math.cos(alpha) * cb, math.sin(beta), math.sin(alpha) * cb])
        wind_now = R @ (vb - va_b)  # measured wind (GPS velocity minus air data), NED
        if self.wind is None:
            self.wind = wind_now.copy()
        else:
            self.wind += dt / (self.wind_tau + dt) * (wind_now - self.wind)

        yaw, yaw_rate = self.heading(ref.vel, ref.yaw, ref.yaw_rate, self.wind, dt, ref.vane_offset)
        if yaw != ref.yaw or yaw_rate != ref.yaw_rate:
            ref = Reference(ref.pos, ref.vel, ref.acc, yaw, yaw_rate)
        turned = self.heading.offset - self._offset
        if turned != 0.0:  # the position integral keeps its NED meaning while the heading law turns
            c, s = math.cos(turned), math.sin(turned)
            i0, i1 = self.integral[0], self.integral[1]
            self.integral[0], self.integral[1] = c * i0 + s * i1, -s * i0 + c * i1
            self._offset = self.heading.offset
        q_ref, R_ref, V_s, u_ff, Rpsi = self.feedforward(ref)
        self.q_ref = q_ref
        self.last["yaw_ref"], self.last["yaw_rate_ref"] = yaw, yaw_rate
        e_p = np.clip(Rpsi.T @ (pos - ref.pos), -self.position_clip, self.position_clip)
        e_v = va_b - R_ref.T @ (ref.vel - self.wind)
        e_a = quat_log(quat_mul(quat_conj(q_ref), q))
        e_w = w_b - R_ref.T @ np.array([0.0, 0.0, ref.yaw_rate])
        z = np.concatenate([e_p, e_v, e_a, e_w, self.integral])
        u = u_ff - self.schedule.gains(V_s) @ z
        sat = np.clip(u, self.lo, self.hi)
        if np.all(sat == u):
            self.integral = np.clip(self.integral + e_p * dt, -self.integral_clip, self.integral_clip)
        return sat


def make_controller(schedule: GainSchedule, params: Mapping[str, float]) -> Controller:
    return Controller(schedule, params)


# --- generalised longitudinal trim: accelerated, climbing, banked flight ---------------------------

class ForceTrim:
    """Inputs and pitch that produce a required force in the flight plane, at a given air velocity.

    Unknowns ``x = (theta, omega, delta)`` (pitch in the banked heading frame, propeller speed
    magnitude, symmetric elevon); equations: the b1 and b3 aerodynamic + propulsive force equal the
    required specific force ``m (a - g)`` rotated into body axes, and the b2 moment vanishes.  Level,
    unaccelerated flight gives phi-trim back; climbs, accelerations and the load factor of a turn
    come out of the same three equations.  Solved by Newton from a warm start (the previous step).
    """

    def __init__(self, params: Mapping[str, float]):
        from ..trim import equilibrium_forces, resolve_parameters

        self._p = resolve_parameters(params)
        self._forces = equilibrium_forces
        self.m = float(self._p["mass"])
        self.g = float(self._p["g"])

    def residual(self, x: np.ndarray, vx: np.ndarray, vz: np.ndarray, fx: np.ndarray, fz: np.ndarray) -> np.ndarray:
        """Vectorised residual (n, 3) for states x (n, 3) at air velocities (vx, vz) (banked heading
        frame, z down) and required aero force (fx, fz) in N (same frame)."""
        th, w, d = x[:, 0], x[:, 1], x[:, 2]
        V = np.hypot(vx, vz)
        gam = np.arctan2(-vz, vx)
        alpha = th - gam
        F, M = self._forces(alpha, V, w, d, self._p)
        ca, sa = np.cos(alpha), np.sin(alpha)
        # equilibrium_forces adds level-flight gravity at pitch alpha: remove it
        Fb1 = F[:, 0] + self.m * self.g * sa
        Fb3 = F[:, 2] - self.m * self.g * ca
        c, s = np.cos(th), np.sin(th)
        # required force in body axes: R_y(theta)^T f
        rb1 = c * fx - s * fz
        rb3 = s * fx + c * fz
        return np.stack([(Fb1 - rb1) / (self.m * self.g), (Fb3 - rb3) / (self.m * self.g), M[:, 1] * 20.0], axis=1)

    def solve(self, x0: np.ndarray, vx: float, vz: float, fx: float, fz: float, iterations: int = 3,
              tol: float = 1e-9) -> tuple[np.ndarray, float]:
        x = np.array(x0, dtype=float)
        steps = np.array([1e-6, 1e-3, 1e-6])
        args = [np.full(4, v) for v in (vx, vz, fx, fz)]
        r0 = np.inf
        for _ in range(iterations):
            X = np.tile(x, (4, 1))
            X[1:] += np.diag(steps)
            R = self.residual(X, *args)
            r0 = float(np.abs(R[0]).max())
            if r0 < tol:
                break
            J = (R[1:] - R[0]).T / steps
            try:
                dx = np.linalg.solve(J, -R[0])
            except np.linalg.LinAlgError:
                break
            dx = np.clip(dx, [-0.2, -150.0, -0.2], [0.2, 150.0, 0.2])
            x = x + dx
            x[1] = abs(x[1])
        return x, r0
