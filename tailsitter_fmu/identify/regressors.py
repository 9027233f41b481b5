"""The model's wrench as a linear function of lifted coefficients, given the flow.

With the thin-airfoil Phi of Eqs. 62-68 (``Phi_fv = diag(phi11, phi22, phi33)``, ``phi11 = Cd0``,
``phi22 = Cy0``, ``phi33 = Cla + Cd0``; ``Phi_mv = B^-1 [r x] Phi_fv``, ``r = (ac_offset, 0, 0)``;
``Phi_fw = Phi_mv^T``; ``Phi_mw = diag(phi_mw_p, phi_mw_q, phi_mw_r)``), the elevon of Eq. 95 and its
moment twin (``R_f = I - delta [xi_f x]``, ``R_m = I - delta [xi_m x]``, docs/model.md decision 4),
the propwash of Eq. 79 and the propellers of Eqs. 88, 93-94, the wrench of Eqs. 97-98 is, sample by
sample,

    tau = eta X_q beta + X_p beta + g0,     eta = sqrt(|v_a|^2 + phi |B w|^2)   (Eq. 17)

where ``beta`` (``COEFFICIENTS``) are products of the physical parameters (``phi33 xi_f``,
``kf ac_offset phi33 xi_m``, ...), ``X_q`` the freestream part per unit eta and ``X_p`` the part that
does not depend on eta (propwash, thrust, reaction torque), both fixed by the flow, the inputs and
the geometry; ``g0`` holds the terms without an unknown (the gyroscopic torque of Eq. 88 and the
propellers' spin-up torque).  Every physical parameter enters ``beta`` with degree at most one per
monomial (the wrench is affine in each of them), except ``phi``, which enters through ``eta``.

``wrench`` evaluates the same sums as fmu_src/vehicle_eqs.h; it reproduces the FMU's ``F_x .. M_z``
to round-off (tests/test_identify_regressors.py), and it accepts complex parameters (complex-step
derivatives in ``lsq``).
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np

# The lifted coefficients: names, and the physical parameters each is a product of.
COEFFICIENTS: tuple[str, ...] = (
    "phi11", "phi11*xi_f", "kf*phi11", "phi22", "ac*phi22", "ac*phi22*xi_f", "phi33", "phi33*xi_f",
    "ac*phi33", "kf*phi33*xi_f", "kf", "phi_mw_p", "phi_mw_p*xi_m", "ac*phi33*xi_m", "phi_mw_q", "phi_mw_r",
    "phi_mw_r*xi_m", "kf*ac*phi33*xi_m", "km")
NB = len(COEFFICIENTS)
_I = {name: k for k, name in enumerate(COEFFICIENTS)}
# The physical parameters behind each factor (phi11 = Cd0, phi22 = Cy0, phi33 = Cla + Cd0, ac = ac_offset).
FACTORS: dict[str, tuple[str, ...]] = {"phi11": ("Cd0",), "phi22": ("Cy0",), "phi33": ("Cla", "Cd0"),
                                       "ac": ("ac_offset",)}


def depends_on(coefficient: str) -> set[str]:
    """The physical parameters a lifted coefficient depends on."""
    out: set[str] = set()
    for f in coefficient.split("*"):
        out.update(FACTORS.get(f, (f,)))
    return out


def coefficients(p: Mapping[str, complex]) -> np.ndarray:
    """``beta`` of the physical parameters (real or complex values), in the order of COEFFICIENTS."""
    f1, f2, f3 = p["Cd0"], p["Cy0"], p["Cla"] + p["Cd0"]   # Eqs. 62, 64, 65
    xf, xm, ac, kf = p["xi_f"], p["xi_m"], p["ac_offset"], p["kf"]
    pp, pq, pr = p["phi_mw_p"], p["phi_mw_q"], p["phi_mw_r"]   # Eq. 60
    vals = (f1, f1 * xf, kf * f1, f2, ac * f2, ac * f2 * xf, f3, f3 * xf, ac * f3, kf * f3 * xf, kf, pp, pp * xm,
            ac * f3 * xm, pq, pr, pr * xm, kf * ac * f3 * xm, p["km"])
    return np.array(vals, dtype=complex if any(isinstance(v, complex) or np.iscomplexobj(v) for v in vals) else float)


@dataclass(frozen=True)
class Flow:
    """What the wrench depends on besides the parameters, one row per sample (body axes, SI units).

    ``va``: air-relative velocity v_b - D wind (N, 3); ``omega``: body rates (N, 3) (Eq. 18: the
    freestream angular velocity of a uniform wind); ``prop``: propeller speeds omega1, omega2 (N, 2);
    ``delta``: elevon deflections delta1, delta2 (N, 2); ``prop_rate``: d(omega_i)/dt (N, 2) when the
    propeller speeds are states (the spin-up torque -Jpx d(omega_i)/dt b1), else None (the paper's
    model, Eq. 88)."""

    va: np.ndarray
    omega: np.ndarray
    prop: np.ndarray
    delta: np.ndarray
    prop_rate: np.ndarray | None = None

    def __post_init__(self) -> None:
        n = self.va.shape[0]
        for name, shape in (("va", (n, 3)), ("omega", (n, 3)), ("prop", (n, 2)), ("delta", (n, 2))):
            if getattr(self, name).shape != shape:
                raise ValueError(f"Flow.{name} has shape {getattr(self, name).shape}, expected {shape}")
        if self.prop_rate is not None and self.prop_rate.shape != (n, 2):
            raise ValueError(f"Flow.prop_rate has shape {self.prop_rate.shape}, expected {(n, 2)}")

    @property
    def n(self) -> int:
        return int(self.va.shape[0])


def _cross(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """a x b for a (3,) constant and b (..., 3)."""
    return np.stack([a[1] * b[..., 2] - a[2] * b[..., 1], a[2] * b[..., 0] - a[0] * b[..., 2],
                     a[0] * b[..., 1] - a[1] * b[..., 0]], axis=-1)


@dataclass(frozen=True)
class Regressors:
    """The wrench ``eta X_q beta + X_p beta + g0`` of one flow (module doc); rows F_x..M_z."""

    Xq: np.ndarray   # (N, 6, NB): freestream part per unit eta
    Xp: np.ndarray   # (N, 6, NB): propwash, thrust and reaction-torque part
    g0: np.ndarray   # (N, 6): gyroscopic and spin-up torques (no unknown)
    va2: np.ndarray  # (N,): |v_a|^2
    bw2: np.ndarray  # (N,): |B w|^2

    def eta(self, phi: complex) -> np.ndarray:
        """The phi norm of Eq. 17 (with |B w|: docs/model.md decision 5)."""
        return np.sqrt(self.va2 + phi * self.bw2)

    def wrench(self, beta: np.ndarray, phi: complex) -> np.ndarray:
        """(N, 6): F_x, F_y, F_z, M_x, M_y, M_z for the lifted coefficients ``beta``."""
        return self.eta(phi)[:, None] * (self.Xq @ beta) + self.Xp @ beta + self.g0

    def columns(self, phi: float) -> np.ndarray:
        """(N, 6, NB): d(wrench)/d(beta) at a given phi (the regressor matrix proper)."""
        return self.eta(phi)[:, None, None] * self.Xq + self.Xp


def regressors(flow: Flow, p: Mapping[str, float]) -> Regressors:
    """The regressors of ``flow`` with the geometry of ``p`` (rho, wing_area, dry_area, prop_radius,
    chord, span, the propeller positions p*_*, the half-wing arms a*_*, Jpx, Jpn)."""
    n = flow.n
    b, c = p["span"], p["chord"]
    Bd = np.array([b, c, b])
    qn = -0.5 * p["rho"] * 0.5 * p["wing_area"]                    # -1/2 rho (S/2): Eq. 14 on a half wing
    Sp = math.pi * p["prop_radius"] ** 2
    wash = 0.5 * (p["wing_area"] - p["dry_area"]) / (2.0 * Sp)     # Eq. 79 on the wet half wing
    va, om = flow.va, flow.omega
    Bw = om * Bd                                                   # B w (Eq. 19)
    ux, uy, uz = va[:, 0], va[:, 1], va[:, 2]
    W1, W2, W3 = Bw[:, 0], Bw[:, 1], Bw[:, 2]
    zero = np.zeros(n)
    Xq = np.zeros((n, 6, NB))
    Xp = np.zeros((n, 6, NB))
    g0 = np.zeros((n, 6))
    jp_diff = p["Jpx"] - p["Jpn"]
    for i in range(2):
        d = flow.delta[:, i]
        w = flow.prop[:, i]
        T1 = w * w                                                 # T_i / kf (Eq. 93)
        arm = np.array([p[f"a{i + 1}_x"], p[f"a{i + 1}_y"], p[f"a{i + 1}_z"]])
        pos = np.array([p[f"p{i + 1}_x"], p[f"p{i + 1}_y"], p[f"p{i + 1}_z"]])
        # half-wing force (Eqs. 14, 20, 65, 67, 79, 95): freestream per unit eta, then propwash
        fq = {"phi11": (ux, zero, zero), "phi11*xi_f": (-d * uz, zero, zero), "phi22": (zero, uy, zero),
              "ac*phi22": (zero, W3 / b, zero), "ac*phi22*xi_f": (zero, d * W1 / b, zero),
              "phi33": (zero, zero, uz), "phi33*xi_f": (zero, zero, d * ux), "ac*phi33": (zero, zero, -W2 / c)}
        fp = {"kf*phi11": (-wash * T1, zero, zero), "kf*phi33*xi_f": (zero, zero, -wash * T1 * d)}
        # half-wing moment B(Phi_mv R_m v + Phi_mw R_m B w) (Eqs. 60, 68, 98, moment twin of Eq. 95)
        mq = {"phi_mw_p": (b * W1, zero, zero), "phi_mw_p*xi_m": (-b * d * W3, zero, zero),
              "ac*phi33": (zero, -uz, zero), "ac*phi33*xi_m": (zero, -d * ux, zero), "phi_mw_q": (zero, c * W2, zero),
              "ac*phi22": (zero, zero, uy), "phi_mw_r": (zero, zero, b * W3), "phi_mw_r*xi_m": (zero, zero, b * d * W1)}
        mp = {"kf*ac*phi33*xi_m": (zero, wash * T1 * d, zero)}
        for X, forces, moments, scale in ((Xq, fq, mq, qn), (Xp, fp, mp, 1.0)):
            for name, col in forces.items():
                F = scale * np.stack(col, axis=-1)
                X[:, 0:3, _I[name]] += F
                X[:, 3:6, _I[name]] += _cross(arm, F)              # [a_i x] A_i (Eqs. 89, 98)
            for name, col in moments.items():
                X[:, 3:6, _I[name]] += scale * np.stack(col, axis=-1)
        thrust = np.stack([T1, zero, zero], axis=-1)
        Xp[:, 0:3, _I["kf"]] += thrust                             # T_i (Eq. 93)
        Xp[:, 3:6, _I["kf"]] += _cross(pos, thrust)                # [p_i x] T_i (Eq. 89)
        Xp[:, 3, _I["km"]] += -w * np.abs(w)                       # N_i = -sign(w) km w^2 (Eq. 94)
        gy = -(om[:, 0] + w) * jp_diff                             # Eq. 88
        g0[:, 4] += gy * om[:, 2]
        g0[:, 5] -= gy * om[:, 1]
        if flow.prop_rate is not None:
            g0[:, 3] -= p["Jpx"] * flow.prop_rate[:, i]            # spin-up (docs/model.md, actuator dynamics)
    return Regressors(Xq, Xp, g0, np.einsum("ij,ij->i", va, va), np.einsum("ij,ij->i", Bw, Bw))


def wrench(flow: Flow, p: Mapping[str, float]) -> np.ndarray:
    """(N, 6) F_x..M_z of the model with parameters ``p`` (the FMU's outputs of the same names)."""
    return regressors(flow, p).wrench(coefficients(p), p["phi"])
