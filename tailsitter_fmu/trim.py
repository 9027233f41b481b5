"""phi-trim: the cruise (level-flight) equilibria of the longitudinal tail sitter (Sec. VII).

For a pitch angle theta (level flight, no wind, so alpha = theta) the equilibrium conditions of
Eq. 101 (b1 and b3 force, b2 moment) are linear in ``xi = (V^2, delta V^2, delta T, T)`` (Eq. 102):
``M(theta) xi = b(theta)``.  Where ``M'(theta)`` (its first three columns, Eq. 106) is regular the
solutions form the line ``xi = beta + eps nu`` (Eqs. 108-109, ``eps = T``), and the coupling
``(xi_2, xi_3) = delta (xi_1, xi_4)`` (Eq. 104) leaves the thrust characteristic polynomial
(Eq. 111)::

    (nu2 - nu1 nu3) eps^2 + (beta2 - beta1 nu3 - beta3 nu1) eps - beta1 beta3 = 0.

Theorem VII.1: a real root ``eps`` is a cruise point iff ``eps > 0`` and ``xi_1(eps) >= 0``; then
``V = sqrt(xi_1)``, ``omega = sqrt(eps / kf)``, ``delta = xi_3 / eps``.  At most two per theta
(Corollary VII.2).  No initial guess, no iteration, every theta in one numpy pass.

Model (exactly what fmu_src implements, Eqs. 14, 79, 93-98, zero rates, symmetric inputs
``omega1 = -omega``, ``omega2 = +omega``, ``delta1 = delta2 = delta``), per half wing i::

    F_i = -1/2 rho S/2 |v| Phi_fv R_f v - (S_wet/2)/(2 Sp) Phi_fv R_f T b1
    M_i = -1/2 rho S/2 |v| B Phi_mv R_m v - (S_wet/2)/(2 Sp) B Phi_mv R_m T b1 + a_i x F_i
    R_f = I - delta [xi_f x],  R_m = I - delta [xi_m x]

plus thrust ``T b1`` at ``p_i`` (moment ``p_i x T b1``), reaction torques (they cancel) and gravity.
M is built from these 3-vectors for the Phi matrices of ``parameters.phi_model`` (nothing is
assumed zero), so the arms ``a_i``, ``p_i`` enter too; with the MAVion defaults it reduces to the
paper's Eq. 103 (with ``S_wet`` for the propwash terms).

Numerical tolerances (``RTOL``): a relative 1e-10 is used for the decisions that rounding can
blur -- a singular ``M'`` (normalised determinant), a vanishing leading coefficient, a vanishing
discriminant (double root), and a tiny negative ``xi_1`` (accepted as ``V = 0``).  The solve of a
regular 3x3 system loses at most a few digits, so values rounding can produce stay well below it,
and accepting ``|xi_1| <= 1e-10 * scale`` as ``V = 0`` changes the force balance by at most ~1e-10
of its terms, below the 1e-9 residual the tests demand of every point.
"""

from __future__ import annotations

import csv
import functools
import io
import math
from collections.abc import Iterator, Mapping
from dataclasses import dataclass
from enum import IntEnum
from pathlib import Path

import numpy as np

from .files import atomic_open, check_writable
from .parameters import ParameterError, check, default_parameters, phi_model, skew, with_overrides
from .variables import PARAMETERS

RTOL = 1e-10
MAX_SAMPLES = 10_000_000


class TrimInputError(ValueError):
    """Bad pitch angles or range (NaN, empty, reversed, n < 1); the message says which."""


class Status(IntEnum):
    """Per-theta outcome of phi-trim."""

    OK = 0  # at least one cruise point
    NO_REAL_ROOT = 1  # p_t(eps) has no real root (Theorem VII.1: no cruise point)
    NO_VALID_ROOT = 2  # real roots, but none with eps > 0 and xi_1 >= 0
    DELTA_INEFFICIENT = 3  # theta in I(Phi) (Definition VII.3): M'(theta) singular, Lemma VII.1 void
    ELEVON_DEGENERATE = 4  # xi_f = 0 or xi_f = xi_m: M'(theta) singular for every theta
    UNDETERMINED = 5  # p_t vanishes identically: a continuum of thrusts, no isolated point

    @property
    def label(self) -> str:
        return self.name.lower().replace("_", "-")


def resolve_parameters(params: Mapping[str, object] | None) -> dict[str, float]:
    """Defaults with ``params`` (full or partial) applied, checked as the FMU checks them."""
    p = with_overrides(default_parameters(), params or {})
    check(p)
    return p


# --- the model's forces and moments (independent of the linear algebra below) -------------------

@dataclass(frozen=True)
class _Geometry:
    rho: float
    S: float
    S_wet: float
    Sp: float
    m: float
    g: float
    kf: float
    km: float
    Phi_fv: np.ndarray
    BPhi_mv: np.ndarray  # B Phi_mv
    Xf: np.ndarray  # [xi_f x]
    Xm: np.ndarray  # [xi_m x]
    a: np.ndarray  # (2, 3) half-wing arms
    p: np.ndarray  # (2, 3) propeller positions
    Sa: np.ndarray  # [a_1 x] + [a_2 x]
    Sp_arm: np.ndarray  # [p_1 x] + [p_2 x]


def _geometry(p: Mapping[str, float]) -> _Geometry:
    return _geometry_of(tuple(float(p[k]) for k in PARAMETERS))


@functools.lru_cache(maxsize=64)
def _geometry_of(values: tuple[float, ...]) -> _Geometry:
    p = dict(zip(PARAMETERS, values))
    phi = phi_model(p)
    a = np.array([[p[f"a{i}_{c}"] for c in "xyz"] for i in (1, 2)])
    pp = np.array([[p[f"p{i}_{c}"] for c in "xyz"] for i in (1, 2)])
    return _Geometry(
        rho=p["rho"], S=p["wing_area"], S_wet=p["wing_area"] - p["dry_area"],
        Sp=math.pi * p["prop_radius"] ** 2, m=p["mass"], g=p["g"], kf=p["kf"], km=p["km"],
        Phi_fv=phi.Phi_fv, BPhi_mv=phi.B @ phi.Phi_mv,
        Xf=skew(np.array([0.0, p["xi_f"], 0.0])), Xm=skew(np.array([0.0, p["xi_m"], 0.0])),
        a=a, p=pp, Sa=skew(a[0]) + skew(a[1]), Sp_arm=skew(pp[0]) + skew(pp[1]))


def _mv(A: np.ndarray, x: np.ndarray) -> np.ndarray:
    """A @ x for a (3, 3) matrix and a stack of 3-vectors (n, 3)."""
    return x @ A.T


def equilibrium_forces(theta: np.ndarray, V: np.ndarray, omega: np.ndarray, delta: np.ndarray,
                       params: Mapping[str, float]) -> tuple[np.ndarray, np.ndarray]:
    """Total force (gravity included) and moment in body axes, (n, 3) each, of the full model.

    Level flight at airspeed ``V`` and pitch ``theta`` (no wind, zero rates), inputs
    ``omega1 = -omega``, ``omega2 = +omega``, ``delta1 = delta2 = delta``.  Written directly from
    the per-half-wing expressions (not from M), so it checks the trim algebra independently.
    ``params`` must be a complete, checked set (see ``resolve_parameters``).
    """
    th, V, w, d = np.broadcast_arrays(*(np.asarray(x, dtype=float) for x in (theta, V, omega, delta)))
    th, V, w, d = (x.ravel() for x in (th, V, w, d))
    G = _geometry(params)
    n = th.size
    c, s = np.cos(th), np.sin(th)
    z = np.zeros(n)
    v = V[:, None] * np.stack([c, z, s], axis=1)
    speed = np.abs(V)[:, None]  # |v| = |V|
    T = G.kf * w**2
    Tb1 = np.stack([T, z, z], axis=1)
    dd = d[:, None]
    k_v = 0.5 * G.rho * (G.S / 2.0) * speed
    k_T = (G.S_wet / 2.0) / (2.0 * G.Sp)
    Rf = k_v * (v - dd * _mv(G.Xf, v)) + k_T * (Tb1 - dd * _mv(G.Xf, Tb1))  # R_f applied, then scaled
    Rm = k_v * (v - dd * _mv(G.Xm, v)) + k_T * (Tb1 - dd * _mv(G.Xm, Tb1))
    F_half = -_mv(G.Phi_fv, Rf)  # the same for both half wings (symmetric inputs)
    M_half = -_mv(G.BPhi_mv, Rm)
    grav = G.m * G.g * np.stack([-s, z, c], axis=1)
    F = 2.0 * F_half + 2.0 * Tb1 + grav
    # sum_i a_i x F_half + sum_i p_i x T b1 + N_1 + N_2 (Eq. 94, omega1 = -omega, omega2 = +omega)
    N = -(np.sign(-w) + np.sign(w)) * G.km * w**2
    M = 2.0 * M_half + _mv(G.Sa, F_half) + _mv(G.Sp_arm, Tb1) + np.stack([N, z, z], axis=1)
    return F, M


def equilibrium_residual(theta: np.ndarray, V: np.ndarray, omega: np.ndarray, delta: np.ndarray,
                         params: Mapping[str, object] | None = None) -> np.ndarray:
    """The three longitudinal equilibrium equations (b1 force, b3 force in N; b2 moment in N m), (n, 3).

    Zero at a cruise point.  Vectorised; this is also the baseline's function for a root finder.
    """
    p = resolve_parameters(params) if params is None or not _is_complete(params) else dict(params)
    F, M = equilibrium_forces(theta, V, omega, delta, p)
    return np.stack([F[:, 0], F[:, 2], M[:, 1]], axis=1)


def _is_complete(params: Mapping[str, object]) -> bool:
    return all(k in params for k in PARAMETERS)


# --- the linear system of Eq. 102 ----------------------------------------------------------------

def linear_system(theta: np.ndarray, params: Mapping[str, float]) -> tuple[np.ndarray, np.ndarray]:
    """``M(theta)`` (n, 3, 4) and ``b(theta)`` (n, 3) of Eq. 102 for ``xi = (V^2, dV^2, dT, T)``.

    Rows: b1 force, b3 force, b2 moment.  Column j is the force/moment per unit xi_j, built from
    the same 3-vector expressions as ``equilibrium_forces`` (both half wings summed).
    """
    G = _geometry(params)
    th = np.asarray(theta, dtype=float).ravel()
    n = th.size
    e = np.stack([np.cos(th), np.zeros(n), np.sin(th)], axis=1)  # v / |v|
    b1 = np.broadcast_to(np.array([1.0, 0.0, 0.0]), (n, 3))
    k_v = 0.5 * G.rho * G.S
    k_T = G.S_wet / (2.0 * G.Sp)
    A = G.a.sum(axis=0)  # sum_i a_i x F_half = (a1 + a2) x F / 2
    P = G.p.sum(axis=0)
    aero_F = [-k_v * _mv(G.Phi_fv, e),
              k_v * _mv(G.Phi_fv, _mv(G.Xf, e)),
              k_T * _mv(G.Phi_fv, _mv(G.Xf, b1)),
              -k_T * _mv(G.Phi_fv, b1)]
    aero_M = [-k_v * _mv(G.BPhi_mv, e),
              k_v * _mv(G.BPhi_mv, _mv(G.Xm, e)),
              k_T * _mv(G.BPhi_mv, _mv(G.Xm, b1)),
              -k_T * _mv(G.BPhi_mv, b1)]
    cols_F = [f.copy() for f in aero_F]
    cols_F[3] = cols_F[3] + 2.0 * b1
    cols_M = [mm + 0.5 * np.cross(A, f) for mm, f in zip(aero_M, aero_F)]
    cols_M[3] = cols_M[3] + np.cross(P, b1)
    M = np.empty((n, 3, 4))
    for j in range(4):
        M[:, 0, j] = cols_F[j][:, 0]
        M[:, 1, j] = cols_F[j][:, 2]
        M[:, 2, j] = cols_M[j][:, 1]
    b = G.m * G.g * np.stack([np.sin(th), -np.cos(th), np.zeros(n)], axis=1)
    return M, b


def normalised_det(Mp: np.ndarray) -> np.ndarray:
    """|det M'| after scaling rows, then columns, to unit norm: 1 = orthogonal, 0 = singular."""
    rn = np.linalg.norm(Mp, axis=2, keepdims=True)
    Mr = Mp / np.where(rn > 0.0, rn, 1.0)
    cn = np.linalg.norm(Mr, axis=1, keepdims=True)
    Mc = Mr / np.where(cn > 0.0, cn, 1.0)
    d = np.abs(np.linalg.det(Mc))
    return np.where((rn.min(axis=(1, 2)) > 0.0) & (cn.min(axis=(1, 2)) > 0.0), d, 0.0)


def det_eq107(theta: np.ndarray, params: Mapping[str, float]) -> np.ndarray:
    """det M'(theta) in the closed form of the paper's Eq. 107 (with S^3 -> S^2 S_wet).

    (1/8) rho^2 c S^2 S_wet / Sp (xi_f - xi_m) xi_f det(Phi_fv on b1, b3) sin(th) Phi_mv,2 (cos th, sin th).
    Valid for a Phi_fv without b1-b3 coupling (the thin-airfoil class of phi_model).
    """
    G = _geometry(params)
    th = np.asarray(theta, dtype=float)
    P2 = G.Phi_fv[np.ix_([0, 2], [0, 2])]
    Pmv = G.BPhi_mv[1, [0, 2]] / params["chord"]
    return (0.125 * G.rho**2 * params["chord"] * G.S**2 * G.S_wet / G.Sp * (params["xi_f"] - params["xi_m"])
            * params["xi_f"] * np.linalg.det(P2) * np.sin(th) * (Pmv[0] * np.cos(th) + Pmv[1] * np.sin(th)))


def elevon_degenerate(params: Mapping[str, float]) -> bool:
    """xi_f = 0 or xi_f = xi_m: Lemma VII.1's hypothesis fails and M' is singular for every theta."""
    xf, xm = params["xi_f"], params["xi_m"]
    return xf == 0.0 or abs(xf - xm) <= RTOL * max(abs(xf), abs(xm))


# --- the result ----------------------------------------------------------------------------------

@dataclass(frozen=True)
class TrimResult:
    """phi-trim over a set of pitch angles.

    Per theta (length n): ``theta``, ``status`` (``Status`` codes), ``n_points`` (0, 1 or 2).
    Per cruise point (length k, sorted by theta then branch): ``index`` (into ``theta``),
    ``point_theta``, ``airspeed`` (m/s), ``omega`` (rad/s, magnitude: FMU inputs are
    ``omega1 = -omega``, ``omega2 = +omega``), ``delta`` (rad, both elevons, positive trailing
    edge down), ``thrust`` (N per propeller), ``branch`` (0 = the smaller root eps of p_t, 1 = the
    larger), ``within_limits`` (omega <= omega_max and |delta| <= delta_max: the FMU saturates
    beyond).  No NaN anywhere: a theta without a point simply has none, and its status says why.
    """

    theta: np.ndarray
    status: np.ndarray
    n_points: np.ndarray
    index: np.ndarray
    point_theta: np.ndarray
    airspeed: np.ndarray
    omega: np.ndarray
    delta: np.ndarray
    thrust: np.ndarray
    branch: np.ndarray
    within_limits: np.ndarray
    omega_max: float
    delta_max: float

    @property
    def omega1(self) -> np.ndarray:
        return -self.omega

    @property
    def omega2(self) -> np.ndarray:
        return self.omega

    def __len__(self) -> int:
        return int(self.airspeed.size)

    def status_counts(self) -> dict[str, int]:
        """How many thetas ended with each status (only those that occur)."""
        vals, counts = np.unique(self.status, return_counts=True)
        return {Status(int(v)).label: int(c) for v, c in zip(vals, counts)}

    def rows(self) -> Iterator[dict[str, float | int]]:
        """One dict per cruise point with the CSV columns."""
        for j in range(len(self)):
            th = float(np.degrees(self.point_theta[j]))
            yield {"theta_deg": th, "alpha_deg": th, "airspeed": float(self.airspeed[j]),
                   "omega": float(self.omega[j]), "omega1": float(-self.omega[j]),
                   "omega2": float(self.omega[j]), "delta_deg": float(np.degrees(self.delta[j])),
                   "delta": float(self.delta[j]), "thrust": float(self.thrust[j]),
                   "branch": int(self.branch[j]), "within_limits": int(bool(self.within_limits[j]))}

    def to_csv_text(self) -> str:
        buf = io.StringIO()
        w = csv.DictWriter(buf, fieldnames=CSV_COLUMNS, lineterminator="\n")
        w.writeheader()
        for row in self.rows():
            w.writerow({k: (repr(v) if isinstance(v, float) else v) for k, v in row.items()})
        return buf.getvalue()

    def write_csv(self, path: str | Path) -> None:
        """Write the points as CSV atomically (no partial file on any failure)."""
        check_writable(path)
        text = self.to_csv_text()
        with atomic_open(path, "w", encoding="utf-8", newline="") as f:
            f.write(text)


CSV_COLUMNS = ("theta_deg", "alpha_deg", "airspeed", "omega", "omega1", "omega2", "delta_deg", "delta",
               "thrust", "branch", "within_limits")


# --- phi-trim ------------------------------------------------------------------------------------

def _as_theta(theta: object) -> np.ndarray:
    try:
        th = np.atleast_1d(np.asarray(theta, dtype=float)).ravel()
    except (TypeError, ValueError):
        raise TrimInputError(f"pitch angle(s) {theta!r} are not numbers") from None
    if th.size == 0:
        raise TrimInputError("no pitch angle given (empty array)")
    bad = ~np.isfinite(th)
    if bad.any():
        raise TrimInputError(f"pitch angle {th[bad][0]!r} (index {int(np.argmax(bad))}) is not finite")
    return th


def _roots(beta: np.ndarray, nu: np.ndarray, eps_s: float) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Real roots of p_t (Eq. 111) in a fixed 2-slot layout.

    Returns ``eps`` (m, 2) ascending, ``has`` (m, 2) bool, ``no_real`` (m,), ``undetermined`` (m,).
    Works on x = eps / eps_s so the three coefficients are commensurable.
    """
    b1, b2, b3 = beta.T
    v1, v2, v3 = nu.T
    A = (v2 - v1 * v3) * eps_s**2
    B = (b2 - b1 * v3 - b3 * v1) * eps_s
    C = -b1 * b3
    scale = ((np.abs(v2) + np.abs(v1 * v3)) * eps_s**2 + (np.abs(b2) + np.abs(b1 * v3) + np.abs(b3 * v1)) * eps_s
             + np.abs(C))
    tiny = RTOL * scale
    undetermined = (np.abs(A) <= tiny) & (np.abs(B) <= tiny) & (np.abs(C) <= tiny)
    linear = (np.abs(A) <= tiny) & ~undetermined
    m = A.size
    x = np.zeros((m, 2))
    has = np.zeros((m, 2), dtype=bool)
    with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
        # linear case: B x + C = 0
        lin_ok = linear & (np.abs(B) > tiny)
        x[:, 0] = np.where(lin_ok, -C / np.where(lin_ok, B, 1.0), 0.0)
        has[:, 0] |= lin_ok
        quad = ~linear & ~undetermined
        D = B * B - 4.0 * A * C
        sigma = B * B + 4.0 * np.abs(A * C)
        double = quad & (np.abs(D) <= RTOL * sigma)
        two = quad & (D > RTOL * sigma)
        Ad = np.where(quad, A, 1.0)
        x[:, 0] = np.where(double, -B / (2.0 * Ad), x[:, 0])
        has[:, 0] |= double
        sq = np.sqrt(np.where(two, D, 0.0))
        q = -0.5 * (B + np.where(B >= 0.0, sq, -sq))  # stable: no cancellation
        qd = np.where(two & (q != 0.0), q, 1.0)
        r1 = np.where(two, q / Ad, 0.0)
        r2 = np.where(two, C / qd, 0.0)
        lo, hi = np.minimum(r1, r2), np.maximum(r1, r2)
        x[:, 0] = np.where(two, lo, x[:, 0])
        x[:, 1] = np.where(two, hi, 0.0)
        has[:, 0] |= two
        has[:, 1] |= two
    no_real = ~undetermined & ~has.any(axis=1)
    return x * eps_s, has, no_real, undetermined


def _bilinear_residual(M: np.ndarray, b: np.ndarray, V2: np.ndarray, delta: np.ndarray, T: np.ndarray) -> np.ndarray:
    xi = np.stack([V2, delta * V2, delta * T, T], axis=1)
    return np.einsum("kij,kj->ki", M, xi) - b


def _refine(M: np.ndarray, b: np.ndarray, V2: np.ndarray, delta: np.ndarray, T: np.ndarray,
            steps: int = 2) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Newton refinement of Eq. 102 in the unknowns (V^2, delta, T), a fixed number of batched steps.

    The closed form is exact in exact arithmetic, but near I(Phi) ``M'`` is ill-conditioned and the
    line of Eq. 109 carries an error along its near-null vector that the coupling of Eq. 104 turns
    into a residual of order cond(M') * 1e-16.  One Newton step from the closed-form point restores
    a residual at rounding level of the terms; a step is kept only where it lowers the residual and
    keeps V^2 >= 0 and T > 0 (so it can never degrade a point or move it to another root).
    """
    if V2.size == 0:
        return V2, delta, T
    res = _bilinear_residual(M, b, V2, delta, T)
    norm = np.abs(res).max(axis=1)
    for _ in range(steps):
        c1, c2, c3, c4 = (M[:, :, j] for j in range(4))
        J = np.stack([c1 + delta[:, None] * c2, V2[:, None] * c2 + T[:, None] * c3, delta[:, None] * c3 + c4], axis=2)
        ok = np.abs(np.linalg.det(J)) > 0.0
        step = np.zeros_like(res)
        if ok.any():
            step[ok] = np.linalg.solve(J[ok], res[ok][:, :, None])[:, :, 0]
        nV2, nd, nT = V2 - step[:, 0], delta - step[:, 1], T - step[:, 2]
        nV2 = np.where((nV2 < 0.0) & (nV2 >= -RTOL * (V2 + np.abs(step[:, 0]))), 0.0, nV2)
        nres = _bilinear_residual(M, b, nV2, nd, nT)
        nnorm = np.abs(nres).max(axis=1)
        take = ok & (nnorm < norm) & (nV2 >= 0.0) & (nT > 0.0) & np.isfinite(nnorm)
        V2, delta, T = np.where(take, nV2, V2), np.where(take, nd, delta), np.where(take, nT, T)
        res, norm = np.where(take[:, None], nres, res), np.where(take, nnorm, norm)
    return V2, delta, T


def trim(theta: float | np.ndarray, params: Mapping[str, object] | None = None) -> TrimResult:
    """All cruise points at the pitch angle(s) ``theta`` (rad), by Theorem VII.1.

    ``theta``: scalar or array (any shape, flattened).  ``params``: full or partial parameter
    set (defaults for the rest); raises ParameterError for a set the FMU rejects and
    TrimInputError for a non-finite or empty theta.
    """
    th = _as_theta(theta)
    p = resolve_parameters(params)
    n = th.size
    M, b = linear_system(th, p)
    Mp, col4 = M[:, :, :3], M[:, :, 3]
    status = np.full(n, Status.OK, dtype=np.int8)
    if elevon_degenerate(p):
        status[:] = Status.ELEVON_DEGENERATE
        regular = np.zeros(n, dtype=bool)
    else:
        regular = normalised_det(Mp) > RTOL
        status[~regular] = Status.DELTA_INEFFICIENT

    eps_s = p["mass"] * p["g"]
    idx = np.flatnonzero(regular)
    sol = np.linalg.solve(Mp[idx], np.stack([b[idx], -col4[idx]], axis=2)) if idx.size else np.zeros((0, 3, 2))
    beta, nu = sol[:, :, 0], sol[:, :, 1]  # xi_(1..3) = beta + eps nu  (Eq. 109)
    eps, has, no_real, undet = _roots(beta, nu, eps_s)

    xi1 = beta[:, [0]] + eps * nu[:, [0]]
    xi3 = beta[:, [2]] + eps * nu[:, [2]]
    xi1_tol = RTOL * (np.abs(beta[:, [0]]) + np.abs(eps * nu[:, [0]]))
    valid = has & (eps > RTOL * eps_s) & (xi1 >= -xi1_tol)
    # a double root found twice, or two roots that coincide to rounding, is one point
    same = valid[:, 0] & valid[:, 1] & (np.abs(eps[:, 1] - eps[:, 0]) <= RTOL * np.abs(eps).max(axis=1))
    valid[:, 1] &= ~same

    sub = np.full(idx.size, Status.OK, dtype=np.int8)
    sub[~valid.any(axis=1)] = Status.NO_VALID_ROOT
    sub[no_real] = Status.NO_REAL_ROOT
    sub[undet] = Status.UNDETERMINED
    status[idx] = sub
    n_points = np.zeros(n, dtype=np.int8)
    n_points[idx] = valid.sum(axis=1)

    r, s = np.nonzero(valid)  # row-major: by theta, then branch
    e = eps[r, s]
    with np.errstate(divide="ignore", invalid="ignore"):
        delta = xi3[r, s] / e
    V2, delta, e = _refine(M[idx[r]], b[idx[r]], np.maximum(xi1[r, s], 0.0), delta, e)
    omega = np.sqrt(e / p["kf"])
    within = (omega <= p["omega_max"] * (1.0 + RTOL)) & (np.abs(delta) <= p["delta_max"] * (1.0 + RTOL))
    return TrimResult(
        theta=th, status=status, n_points=n_points, index=idx[r], point_theta=th[idx[r]],
        airspeed=np.sqrt(V2), omega=omega, delta=delta, thrust=e,
        branch=s.astype(np.int8), within_limits=within,
        omega_max=float(p["omega_max"]), delta_max=float(p["delta_max"]))


def theta_grid(theta_min_deg: float, theta_max_deg: float, n: int) -> np.ndarray:
    """``n`` equally spaced pitch angles (rad) from ``theta_min_deg`` to ``theta_max_deg`` (deg), validated."""
    for name, val in (("theta-min", theta_min_deg), ("theta-max", theta_max_deg)):
        if not isinstance(val, (int, float, np.floating, np.integer)) or not math.isfinite(float(val)):
            raise TrimInputError(f"{name} = {val!r} is not a finite number of degrees")
    if isinstance(n, bool) or not isinstance(n, (int, np.integer)):
        raise TrimInputError(f"n = {n!r} must be an integer")
    if n < 1:
        raise TrimInputError(f"n = {n} must be at least 1")
    if n > MAX_SAMPLES:
        raise TrimInputError(f"n = {n} exceeds the limit of {MAX_SAMPLES} samples")
    if theta_min_deg > theta_max_deg:
        raise TrimInputError(f"reversed range: theta-min = {theta_min_deg} deg > theta-max = {theta_max_deg} deg")
    if theta_min_deg == theta_max_deg and n > 1:
        raise TrimInputError(f"empty range: theta-min = theta-max = {theta_min_deg} deg with n = {n} > 1")
    return np.radians(np.linspace(float(theta_min_deg), float(theta_max_deg), int(n)))


def envelope(theta_min_deg: float = 0.5, theta_max_deg: float = 90.0, n: int = 180,
             params: Mapping[str, object] | None = None) -> TrimResult:
    """phi-trim over ``n`` equally spaced pitch angles from ``theta_min_deg`` to ``theta_max_deg``."""
    return trim(theta_grid(theta_min_deg, theta_max_deg, n), params)


__all__ = ["RTOL", "Status", "TrimInputError", "TrimResult", "CSV_COLUMNS", "ParameterError", "trim",
           "envelope", "theta_grid", "equilibrium_residual", "equilibrium_forces", "linear_system",
           "normalised_det", "det_eq107", "elevon_degenerate", "resolve_parameters"]
