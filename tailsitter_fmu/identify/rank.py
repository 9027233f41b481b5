"""Refusing a design that cannot determine a parameter: which parameter, and why.

Two checks on the (weighted) Jacobian of the fitted values with respect to the free parameters:

1. a parameter whose column is negligible (below ``ZERO`` of the largest column; the caller weights
   the components so that their sizes compare: each group of one unit to unit rms) is not excited at
   all by the data (no elevon deflection: xi_f, xi_m; counter-rotating propellers at equal speeds:
   km; no rates: phi_mw_*; a longitudinal flight's lateral motion at round-off);
2. otherwise the columns, each scaled to unit length, are tested by their singular values: a
   relative singular value below ``RCOND`` means a combination of parameters that changes no
   fitted value; the parameters that carry that combination are named.
"""

from __future__ import annotations

import numpy as np

from .catalog import NEEDS, IdentificationError

RCOND = 1e-8     # smallest singular value / largest of the unit-column Jacobian before a design is refused
ZERO = 1e-12     # a column this small (relative to the largest) is "not excited"


def needs(names: list[str]) -> str:
    return "; ".join(f"{n} needs {NEEDS[n]}" for n in names if n in NEEDS)


def check(J: np.ndarray, names: tuple[str, ...], what: str = "the data") -> float:
    """Raise IdentificationError if ``J`` (N samples, C components, p = len(names) parameters: the
    Jacobian of the fitted values, weighted as the module doc says) cannot determine every parameter;
    return the condition number of the unit-column Jacobian."""
    J = np.asarray(J, dtype=float).reshape(-1, len(names))
    overflow = [n for n, ok in zip(names, np.all(np.isfinite(J), axis=0)) if not ok]
    if overflow:
        raise IdentificationError(
            f"{what}: the fitted values' derivatives with respect to {', '.join(overflow)} are not finite (the model "
            "overflows at these parameter values): check the data and the given values")
    norms = np.sqrt(np.einsum("ij,ij->j", J, J))
    zero = [n for n, v in zip(names, norms) if not v > ZERO * norms.max()]
    if zero:
        raise IdentificationError(
            f"{what} cannot determine {', '.join(zero)}: no sample excites {'it' if len(zero) == 1 else 'them'} "
            f"(the fitted values do not depend on {'it' if len(zero) == 1 else 'them'}); {needs(zero)}. "
            f"Add such measurements, or keep the given value{'s' if len(zero) > 1 else ''} with "
            + " ".join(f"--fix {n}" for n in zero))
    U = J / norms
    lam = np.linalg.eigvalsh(U.T @ U)            # sigma^2: cheap, and exact enough far from singular
    if lam[0] > 1e-12 * lam[-1]:
        return float(np.sqrt(lam[-1] / lam[0]))
    s, vt = np.linalg.svd(U, full_matrices=False)[1:]   # near-singular: the singular values themselves
    rel = s / s[0]
    bad = np.nonzero(rel < RCOND)[0]
    if bad.size:
        carry: list[str] = []
        for b in bad[::-1]:
            v = vt[b] / norms
            v = v / np.abs(v).max()
            carry += [names[k] for k in np.argsort(-np.abs(v)) if abs(v[k]) > 0.05 and names[k] not in carry]
        v = vt[bad[-1]] / norms
        v = v / np.abs(v).max()
        combo = ", ".join(f"{v[k]:+.3g} {names[k]}" for k in np.argsort(-np.abs(v)) if abs(v[k]) > 0.05)
        raise IdentificationError(
            f"{what} cannot tell {', '.join(carry)} apart: the relative changes {combo} together (or any multiple "
            f"of them) leave every fitted value unchanged (relative singular value {rel[bad[-1]]:.2g} < {RCOND:g}"
            f"{f'; {bad.size} such combinations' if bad.size > 1 else ''}); {needs(carry)}. "
            "Add measurements that separate them, or keep one at its given value with --fix NAME")
    return float(s[0] / s[-1])
