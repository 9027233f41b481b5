"""The identification's text report: estimates with standard errors and confidence intervals, their
correlation, the residuals per component, the positive-definiteness of Phi, what was kept and why."""

from __future__ import annotations

import math
from collections.abc import Mapping

import numpy as np

from ..variables import VEHICLE_PARAMETERS
from . import catalog
from . import noise as noise_models
from .constraints import phi_min_eigenvalue
from .lsq import CONFIDENCE, Fit

DETERMINED = 0.05   # a 95 % interval within this share of the estimate either side: "determined"
WIDE = 0.50         # within this: "wide"; beyond it: "not determined by these data"
HC3_FLAG = 1.25     # the sandwich's standard error this many times the noise model's (or 1 / it): flagged

UNITS = {"F_x": "N", "F_y": "N", "F_z": "N", "M_x": "N.m", "M_y": "N.m", "M_z": "N.m", "accel_x": "m/s2",
         "accel_y": "m/s2", "accel_z": "m/s2", "angacc_x": "rad/s2", "angacc_y": "rad/s2", "angacc_z": "rad/s2"}


def precision(fit: Fit, k: int) -> str:
    """'determined', 'wide' or 'not determined' (DETERMINED, WIDE) for parameter k, or 'held'."""
    n = fit.names[k]
    if n in fit.held:
        return "held"
    e = abs(fit.estimate[k])
    half = 0.5 * (fit.ci[k, 1] - fit.ci[k, 0])
    if not (e > 0.0 and np.isfinite(half)):
        return "not determined"
    return "determined" if half <= DETERMINED * e else "wide" if half <= WIDE * e else "not determined"


def estimates(fit: Fit) -> list[str]:
    pct = int(round(100 * CONFIDENCE))
    t = fit.t_each if fit.t_each is not None else np.full(len(fit.names), fit.t_quantile)
    how = (f"+-{fit.t_quantile:.4g} standard errors, Student's t with {fit.dof} degrees of freedom"
           if np.allclose(t, fit.t_quantile) else
           f"+-{fit.t_quantile:.4g} standard errors, or +-{float(np.max(t)):.4g} for the jackknife's (its blocks - 1 "
           "degrees of freedom)")
    out = [f"Estimates ({pct} % confidence intervals: {how}):",
           f"  {'parameter':<10} {'given':>13} {'estimate':>13} {'std. error':>11} {'rel.':>8}  "
           f"{f'{pct} % interval':<40} {'unit':<8} precision"]
    for k, n in enumerate(fit.names):
        e, s = fit.estimate[k], fit.se[k]
        if n in fit.held:
            out.append(f"  {n:<10} {fit.given[k]:13.6g} {e:13.7g} {'held':>11} {'-':>8}  "
                       f"{'at its bound: not estimated (below)':<40} {catalog.unit(n)}")
            continue
        rel = f"{s / abs(e):8.1e}" if e != 0.0 else f"{'-':>8}"
        # enough digits that the interval's ends differ (two beyond the standard error's)
        digits = min(12, max(4, int(math.ceil(math.log10(max(abs(e), 1e-300) / s))) + 2)) if s > 0.0 else 12
        interval = f"[{fit.ci[k, 0]:.{digits}g}, {fit.ci[k, 1]:.{digits}g}]"
        half = 0.5 * (fit.ci[k, 1] - fit.ci[k, 0]) / abs(e) if e != 0.0 else math.inf
        tag = {"determined": "", "wide": f"WIDE: +-{100 * half:.2g} %",
               "not determined": f"NOT DETERMINED: +-{100 * half:.2g} %"}[precision(fit, k)]
        out.append(f"  {n:<10} {fit.given[k]:13.6g} {e:13.7g} {s:11.3g} {rel}  {interval:<40} {catalog.unit(n):<8} "
                   f"{tag}".rstrip())
    groups: dict[str, list[str]] = {}
    for k, n in enumerate(fit.names):
        groups.setdefault(precision(fit, k), []).append(n)
    d, w = int(round(100 * DETERMINED)), int(round(100 * WIDE))
    out.append(f"Determined (the {pct} % interval within +-{d} % of the estimate): "
               + (", ".join(groups.get("determined", [])) or "none"))
    if groups.get("wide"):
        out.append(f"Wide (+-{d} to {w} %: the data determine them only roughly): " + ", ".join(groups["wide"]))
    if groups.get("not determined"):
        out.append(f"Not determined by these data (wider than +-{w} %; keep a value measured otherwise with --fix "
                   "NAME, or add data that excite them): " + ", ".join(groups["not determined"]))
    return out


def noise(fit: Fit) -> list[str]:
    """The noise model of each component (noise.py): the fit's, and the one BIC prefers."""
    if not fit.candidates or all(len(c) < 2 for c in fit.candidates):
        return []
    out = ["Noise of each component as the residuals show it (maximum likelihood, sigma^2 = a^2 + (b load)^2; the "
           "weights use it; BIC = -2 log L + k ln n among constant, load-proportional and mixed):"]
    for c, m, cands in zip(fit.components, fit.noise, fit.candidates):
        unit = UNITS.get(c, "")
        pref = noise_models.best(cands)
        def part(x: float, se: float, scale: float, u: str) -> str:
            return f"{scale * x:.3g} +- {scale * se:.2g}{u}" if x > 0.0 and np.isfinite(se) else f"0{u} (at its bound)"

        sd = (f"the weights' fit: a = {part(m.a, m.se_a, 1.0, ' ' + unit)}, b = {part(m.b, m.se_b, 100.0, ' %')}"
              if m.kind == "mixed" else "")
        out.append(f"  {c:<10} noise model found: {noise_models.describe(pref, unit)}" + (f"  [{sd}]" if sd else ""))
    return out


def hc3_check(fit: Fit) -> list[str]:
    """The sandwich (HC3) standard errors against the noise model's."""
    if fit.se_hc3 is None:
        return []
    r = fit.se_hc3 / fit.se
    ok = np.isfinite(r)
    if not ok.any():
        return []
    out = [f"Sandwich check (HC3: right whatever the size of each value's noise): its standard errors are "
           f"{np.min(r[ok]):.3g} to {np.max(r[ok]):.3g} times the noise model's."]
    off = [(n, x) for n, x in zip(fit.names, r) if np.isfinite(x) and not 1.0 / HC3_FLAG <= x <= HC3_FLAG]
    if off:
        out.append("  CHECK: " + ", ".join(f"{n} ({x:.2f} x)" for n, x in off) + ": the noise model does not describe "
                   "the residuals these parameters depend on (an outlier, a noise of another form, a model error); "
                   "their HC3 intervals are the safer ones")
    return out


def correlation(fit: Fit) -> list[str]:
    c = fit.corr
    names = fit.names
    w = max(8, max(len(n) for n in names) + 1)
    out = ["Correlation of the estimates:", " " * (w + 2) + "".join(f"{n:>{w}}" for n in names)]
    for i, n in enumerate(names):
        out.append(f"  {n:<{w}}" + "".join(f"{c[i, j]:>{w}.3f}" for j in range(len(names))))
    strong = [(names[i], names[j], c[i, j]) for i in range(len(names)) for j in range(i) if abs(c[i, j]) > 0.95]
    for a, b, v in strong:
        out.append(f"  {a} and {b} are strongly correlated ({v:+.3f}): the data determine a combination of them "
                   "better than either")
    return out


def residuals(fit: Fit) -> list[str]:
    out = ["Residuals per component (measured - fitted; each value weighted by 1 / its noise's variance):",
           f"  {'component':<10} {'rms residual':>13} {'rms measured':>13} {'max |residual|':>15} {'R^2':>12}"]
    for k, c in enumerate(fit.components):
        r = fit.residuals[:, k]
        y = fit.fitted[:, k] + r
        ss = float(np.sum((y - y.mean()) ** 2))
        r2 = 1.0 - float(np.sum(r * r)) / ss if ss > 0.0 else float("nan")
        out.append(f"  {c:<10} {math.sqrt(np.mean(r * r)):13.4g} {math.sqrt(np.mean(y * y)):13.4g} "
                   f"{np.max(np.abs(r)):15.4g} {r2:12.8f}  {UNITS.get(c, '')}")
    return out


def phi_definiteness(fit: Fit, params: Mapping[str, float], margin: float) -> list[str]:
    """What Theorem III.1's Phi > 0 did to the estimate."""
    lo = phi_min_eigenvalue(params)
    out = [f"Phi (Eq. 20) of the estimate: smallest eigenvalue {lo:.6g} (symmetric positive definite, as Theorem "
           "III.1 requires)."]
    if not fit.violated:
        out.append(f"  The unconstrained estimate keeps Phi positive definite (every Schur pivot >= {margin:g}): "
                   "no constraint was needed.")
        return out
    out.append("  CONSTRAINED: the unconstrained least-squares estimate broke " + "; ".join(fit.violated) + ".")
    out.append("  The estimate is the least-squares fit under every constraint (active at the estimate: "
               + ("; ".join(fit.active) or "none") + f", held at the margin {margin:g}).")
    un = dict(params)
    un.update(zip(fit.names, fit.unconstrained))
    out.append("  Unconstrained estimate: " + ", ".join(f"{n} = {v:.6g}" for n, v in zip(fit.names, fit.unconstrained)))
    c, b = params["chord"], params["span"]
    need_q = un["ac_offset"] ** 2 * (un["Cla"] + un["Cd0"]) / c ** 2
    need_r = un["ac_offset"] ** 2 * un["Cy0"] / b ** 2
    if "phi_mw_q" not in fit.names and need_q >= params["phi_mw_q"]:
        out.append(f"  With that estimate Phi needs phi_mw_q > {need_q:.4g} (given {params['phi_mw_q']:g}): the pitch "
                   "damping, which these data cannot measure, is probably larger than given (identify it from a "
                   "flight).")
    if "phi_mw_r" not in fit.names and need_r >= params["phi_mw_r"]:
        out.append(f"  With that estimate Phi needs phi_mw_r > {need_r:.4g} (given {params['phi_mw_r']:g}).")
    if fit.held:
        out.append("  Held at the margin, not estimated: " + ", ".join(
            f"{n} (the data alone put it at {u:.4g})" for n, u in zip(fit.names, fit.unconstrained) if n in fit.held)
                   + ". The data do not determine them within their bounds (too few or too noisy, or a model that "
                   "does not fit them): add data, or keep given values with " + " ".join(f"--fix {n}" for n in fit.held)
                   + ".")
    out.append("  The standard errors are those of the estimate restricted to the active constraints (a boundary "
               "estimate: its interval is not a normal-theory interval).")
    return out


def kept(fit: Fit, params: Mapping[str, float], reasons: Mapping[str, str], fixed: tuple[str, ...],
         geometry: tuple[str, ...]) -> list[str]:
    out = []
    if fixed:
        out.append("Kept at their given values on request (--fix): "
                   + ", ".join(f"{n} = {params[n]:.6g}" for n in fixed))
    if reasons:
        out.append("Not determined by this kind of data (kept at their given values):")
        out += [f"  {n} = {params[n]:.6g}: {why}" for n, why in reasons.items()]
    if geometry:
        out.append("Taken as given (measure them; they set the scale of the coefficients): "
                   + ", ".join(f"{n} = {params[n]:.6g}" for n in geometry))
    rest = [n for n in VEHICLE_PARAMETERS if n not in fit.names and n not in fixed and n not in reasons
            and n not in geometry]
    if rest:
        out.append("Other vehicle parameters, as given: " + ", ".join(f"{n} = {params[n]:.6g}" for n in rest))
    return out


def common(fit: Fit, params: Mapping[str, float], margin: float) -> list[str]:
    extra = noise(fit) + hc3_check(fit)
    return (estimates(fit) + [""] + correlation(fit) + [""] + residuals(fit) + [""] + (extra + [""] if extra else [])
            + phi_definiteness(fit, params, margin)
            + [f"Condition number of the design (unit columns): {fit.cond:.4g}; weight passes: {fit.passes}"])


def ratios(fit: Fit) -> list[str]:
    """The inertias' ratios with their standard errors (first-order propagation)."""
    js = [n for n in ("Jxx", "Jyy", "Jzz") if n in fit.names]
    if len(js) < 2:
        return []
    out = ["Inertia ratios (first-order standard errors):"]
    base = js[0]
    i = fit.names.index(base)
    for n in js[1:]:
        j = fit.names.index(n)
        a, b = fit.estimate[j], fit.estimate[i]
        g = np.zeros(len(fit.names))
        g[j], g[i] = 1.0 / b, -a / b ** 2
        out.append(f"  {n}/{base} = {a / b:.6g} +- {math.sqrt(max(g @ fit.cov @ g, 0.0)):.3g}")
    return out
