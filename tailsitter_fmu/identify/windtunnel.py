"""The wind-tunnel fit: Cd0, Cy0, Cla, ac_offset, xi_f, xi_m, kf, km from a static campaign.

A static tunnel has no body rates: the rate columns of Phi (Phi_fw, Phi_mw, so the damping
phi_mw_*), the phi norm weight (eta = |v_a| exactly) and the gyroscopic torque (Jpx, Jpn) do not
enter its wrench, and the inertias and the mass do not enter any wrench.  Those are kept at their
given values, and so is the geometry (rho, chord, span, wing_area, dry_area, prop_radius, the
propeller positions and half-wing arms), which sets the scale of the dimensionless coefficients.
Phi is kept positive definite with the given damping: its pitch and yaw Schur pivots
(constraints.py) bound ac_offset by phi_mw_q and phi_mw_r.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from . import catalog
from .campaign import WRENCH, Campaign
from .constraints import DEFAULT_MARGIN, bound_constraints, phi_constraints, relevant
from .lsq import Fit, Problem, fit
from .noise import KINDS

WEIGHTS = ("mixed",)     # the noise model of the weights (a pre-test choice of a simpler one narrows the intervals
                         # when it picks one too simple: docs/identification.md)
from .regressors import coefficients, regressors

NOT_STATIC = {
    "phi_mw_p": "damping: needs body rates", "phi_mw_q": "damping: needs body rates",
    "phi_mw_r": "damping: needs body rates", "phi": "enters eta only with body rates (Eq. 17)",
    "Jxx": "inertia: no acceleration in a static balance", "Jyy": "inertia", "Jzz": "inertia", "Jxy": "inertia",
    "Jxz": "inertia", "Jyz": "inertia", "mass": "no acceleration in a static balance",
    "Jpx": "gyroscopic torque (Eq. 88) needs body rates", "Jpn": "gyroscopic torque (Eq. 88) needs body rates",
}
GEOMETRY = ("rho", "chord", "span", "wing_area", "dry_area", "prop_radius", "p1_x", "p1_y", "p1_z", "p2_x", "p2_y",
            "p2_z", "a1_x", "a1_y", "a1_z", "a2_x", "a2_y", "a2_z")


@dataclass
class TunnelResult:
    campaign: Campaign
    fit: Fit
    params: dict[str, float]       # every parameter: the given ones with the estimates
    fixed: tuple[str, ...]         # of the tunnel's parameters, those kept at their given values (--fix)
    margin: float
    notes: list[str]


def identify(camp: Campaign, params: Mapping[str, float], fix: list[str] | None = None,
             margin: float = DEFAULT_MARGIN, noise: tuple[str, ...] | list[str] | None = None) -> TunnelResult:
    """Fit the campaign; ``params`` are the given values (starting point of the estimated ones, the
    kept values of the others); ``noise``: the noise models the weights of each channel are chosen from
    (noise.py, least BIC; default the mixed one, which contains the others: docs/identification.md)."""
    bad = [k for k in (noise or ()) if k not in KINDS]
    if bad or (noise is not None and not noise):
        raise catalog.IdentificationError(f"noise model {bad[0] if bad else '(none)'!r}: one of {', '.join(KINDS)}")
    fix = list(fix or [])
    names = catalog.free_set(catalog.WINDTUNNEL, (), fix, [])
    if not margin > 0.0:
        raise catalog.IdentificationError(f"the positive-definiteness margin {margin:g} must be > 0")
    reg = regressors(camp.flow(), params)
    phi = params["phi"]

    def model(p: Mapping[str, complex]) -> np.ndarray:
        return reg.wrench(coefficients(p), phi)

    cons = relevant(phi_constraints(params, margin) + bound_constraints(params), names)
    pr = Problem(names, dict(params), model, camp.wrench, WRENCH, cons, what=f"the campaign {camp.source}",
                 groups=(0, 0, 0, 1, 1, 1), noise=tuple(noise) if noise else WEIGHTS, noise_report=KINDS, hc3=True)
    f = fit(pr)
    return TunnelResult(camp, f, f.params, tuple(fix), margin, _notes(camp, f.params))


def _notes(camp: Campaign, p: Mapping[str, float]) -> list[str]:
    out = []
    w = np.abs(camp.conditions[:, 3:5]).max()
    d = np.abs(camp.conditions[:, 5:7]).max()
    if w > p["omega_max"]:
        out.append(f"the campaign's |omega| reaches {w:g} rad/s > omega_max = {p['omega_max']:g}: the FMU saturates "
                   "its inputs there; raise omega_max in the parameter file if the vehicle spins that fast")
    if d > p["delta_max"]:
        out.append(f"the campaign's |delta| reaches {d:g} rad > delta_max = {p['delta_max']:g}: the FMU saturates "
                   "its inputs there; raise delta_max in the parameter file if the elevons move that far")
    return out


def report(res: TunnelResult, given: str) -> str:
    """The text report of a wind-tunnel fit (``given``: where the given values came from)."""
    from . import report as rp

    c = res.campaign
    V = c.column("airspeed")
    lines = ["tailsitter-fmu identify windtunnel: the phi parameters from a static wind-tunnel campaign",
             f"campaign: {c.source}: {c.n} measurements ({int(np.count_nonzero(V == 0.0))} at zero airspeed), "
             f"airspeed {V.min():g} to {V.max():g} m/s, alpha {c.column('alpha_deg').min():g} to "
             f"{c.column('alpha_deg').max():g} deg, beta {c.column('beta_deg').min():g} to "
             f"{c.column('beta_deg').max():g} deg",
             f"given values (start of the estimated parameters, value of the others): {given}",
             "method: weighted least squares on the model's own wrench F_x..M_z (Eqs. 14-21, 62-68, 79, 93-98; "
             "docs/identification.md), each value weighted by its noise as the residuals show it (a constant and a "
             "load-proportional part per channel, by maximum likelihood with the parameters), Phi kept positive "
             "definite",
             ""]
    lines += rp.common(res.fit, res.params, res.margin) + [""]
    lines += rp.kept(res.fit, res.params, {k: v for k, v in NOT_STATIC.items()}, res.fixed, GEOMETRY)
    if res.notes:
        lines += ["", "Notes:"] + [f"  {n}" for n in res.notes]
    return "\n".join(lines) + "\n"


def figure(res: TunnelResult, path: str | Path) -> dict[str, tuple[int, int, int, int]]:
    """Measured against fitted F_x..M_z over alpha, with the residuals (plots.write_fit_png)."""
    from .plots import write_fit_png

    c = res.campaign
    return write_fit_png(path, c.column("alpha_deg"), "alpha (deg)", WRENCH, c.wrench, res.fit.fitted,
                         f"wind tunnel: {c.source} ({c.n} measurements): measured and fitted wrench")
