"""The estimate's physical constraints: Phi symmetric positive definite (Theorem III.1), kf > 0,
km >= 0, J positive definite, phi > 0.

For the thin-airfoil Phi of Eqs. 62-68 (``Phi_fv = diag(phi11, phi22, phi33)``, ``Phi_mv = B^-1
[r x] Phi_fv``, ``Phi_fw = Phi_mv^T``, ``Phi_mw = diag(pp, pq, pr)``), Phi is positive definite if and
only if ``Phi_fv`` is and the Schur complement ``Phi_mw - Phi_mv Phi_fv^-1 Phi_mv^T`` is, and that
complement is diagonal: ``diag(pp, pq - ac^2 phi33 / c^2, pr - ac^2 phi22 / b^2)``.  So Phi > 0 is
exactly six smooth scalar inequalities (``phi_constraints``); ``lsq`` keeps each above a margin.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from dataclasses import dataclass

import numpy as np

from ..parameters import phi_model

DEFAULT_MARGIN = 1e-4   # every Schur pivot of Phi (dimensionless) at least this: Phi comfortably > 0


@dataclass(frozen=True)
class Constraint:
    """``fun(p) >= margin`` is required (``p``: the full parameter mapping, values real or complex)."""

    name: str
    text: str
    fun: Callable[[Mapping[str, complex]], complex]
    uses: tuple[str, ...]
    margin: float


def phi_constraints(p: Mapping[str, float], margin: float = DEFAULT_MARGIN) -> list[Constraint]:
    c, b = p["chord"], p["span"]
    return [
        Constraint("Cd0 > 0", "phi11 = Cd0", lambda q: q["Cd0"], ("Cd0",), margin),
        Constraint("Cy0 > 0", "phi22 = Cy0", lambda q: q["Cy0"], ("Cy0",), margin),
        Constraint("Cla + Cd0 > 0", "phi33 = Cla + Cd0", lambda q: q["Cla"] + q["Cd0"], ("Cla", "Cd0"), margin),
        Constraint("phi_mw_p > 0", "phi_mw_p", lambda q: q["phi_mw_p"], ("phi_mw_p",), margin),
        Constraint("phi_mw_q > ac_offset^2 (Cla + Cd0) / chord^2",
                   "phi_mw_q - ac_offset^2 (Cla + Cd0) / chord^2 (the pitch pivot of the Schur complement)",
                   lambda q: q["phi_mw_q"] - q["ac_offset"] ** 2 * (q["Cla"] + q["Cd0"]) / c ** 2,
                   ("phi_mw_q", "ac_offset", "Cla", "Cd0"), margin),
        Constraint("phi_mw_r > ac_offset^2 Cy0 / span^2",
                   "phi_mw_r - ac_offset^2 Cy0 / span^2 (the yaw pivot of the Schur complement)",
                   lambda q: q["phi_mw_r"] - q["ac_offset"] ** 2 * q["Cy0"] / b ** 2,
                   ("phi_mw_r", "ac_offset", "Cy0"), margin),
    ]


def bound_constraints(p: Mapping[str, float]) -> list[Constraint]:
    """kf > 0, km >= 0 (Eqs. 93-94), phi > 0 (Eq. 17), J > 0 (its leading minors), each margin relative
    to the given values' scale."""
    from .catalog import scale_of

    def minor2(q):
        return q["Jxx"] * q["Jyy"] - q["Jxy"] ** 2

    def det3(q):
        J = [[q["Jxx"], q["Jxy"], q["Jxz"]], [q["Jxy"], q["Jyy"], q["Jyz"]], [q["Jxz"], q["Jyz"], q["Jzz"]]]
        return (J[0][0] * (J[1][1] * J[2][2] - J[1][2] * J[2][1]) - J[0][1] * (J[1][0] * J[2][2] - J[1][2] * J[2][0])
                + J[0][2] * (J[1][0] * J[2][1] - J[1][1] * J[2][0]))

    sj = max(scale_of(n, p[n]) for n in ("Jxx", "Jyy", "Jzz"))
    return [
        Constraint("kf > 0", "kf", lambda q: q["kf"], ("kf",), 1e-6 * scale_of("kf", p["kf"])),
        Constraint("km >= 0", "km", lambda q: q["km"], ("km",), 0.0),
        Constraint("phi > 0", "phi", lambda q: q["phi"], ("phi",), 1e-6 * scale_of("phi", p["phi"])),
        Constraint("Jxx > 0", "Jxx", lambda q: q["Jxx"], ("Jxx",), 1e-6 * sj),
        Constraint("J positive definite (2x2 minor)", "Jxx Jyy - Jxy^2", minor2, ("Jxx", "Jyy", "Jxy"),
                   1e-6 * sj ** 2),
        Constraint("J positive definite (det J)", "det J", det3, ("Jxx", "Jyy", "Jzz", "Jxy", "Jxz", "Jyz"),
                   1e-6 * sj ** 3),
    ]


def relevant(constraints: list[Constraint], free: tuple[str, ...]) -> list[Constraint]:
    """The constraints an estimate of the ``free`` parameters can move."""
    return [c for c in constraints if set(c.uses) & set(free)]


def phi_min_eigenvalue(p: Mapping[str, float]) -> float:
    """The smallest eigenvalue of the 6x6 Phi (Eq. 20) of the parameters."""
    Phi = phi_model(p).Phi
    return float(np.linalg.eigvalsh(0.5 * (Phi + Phi.T))[0])
