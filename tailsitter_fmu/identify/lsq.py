"""Weighted least squares on the model's own outputs, with per-component variances, the physical
constraints, standard errors and correlations.

The fitted values ``g(theta)`` (N samples x C components) are compared with the measurements ``y``.
Components have their own units and noise (N, N.m, m/s2, rad/s2), so each sample is weighted by the
inverse of its variance, estimated from the fit itself and iterated to a fixed point (feasible
generalised least squares): per component a constant variance, or (``Problem.noise``) the model of
noise.py chosen per component by BIC, whose variance may grow with the load.  Each pass is a Levenberg-Marquardt (Gauss-Newton with a step control)
on the weighted residuals; the Jacobian comes from complex-step derivatives of ``g`` (exact to
round-off: the regressors are written for complex parameters), so an affine dependence, which is
every parameter's but phi's (regressors.py), converges in one Gauss-Newton step from any start.

If the unconstrained estimate violates a constraint (Phi not positive definite, ...), the cost is
minimised again under all the constraints (SLSQP) and the covariance is that of the estimate
restricted to the active constraints' tangent space: ``C - C A^T (A C A^T)^-1 A C``.

Standard errors: ``(J^T W J)^-1`` for independent residuals; with ``colored = L > 0`` (flight data,
whose residuals are correlated over the filter's window and beyond) Morelli and Klein's correction for
coloured residuals (colored.py) with the residuals' autocorrelation over L samples; with ``hc3`` also
the heteroscedasticity-consistent sandwich (HC3), a check of the noise model that does not depend on it.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from dataclasses import dataclass, field

import numpy as np

from . import noise as noise_models
from .catalog import IdentificationError, scale_of
from .colored import choose_lag, colored_covariance
from .constraints import Constraint
from .rank import check as rank_check
from .rank import needs as rank_needs

Model = Callable[[Mapping[str, complex]], np.ndarray]
CS_STEP = 1e-20      # complex step, relative to each parameter's scale
SIGMA_FLOOR = 1e-13  # a component's residual rms is floored at this fraction of its measurements' rms
CONFIDENCE = 0.95
FAR = 1e6            # an estimate this many times its given scale away: diverged, not estimated
HELD = 1e-12         # a variance below this fraction of its unconstrained value: held by a constraint, not estimated


@dataclass
class Problem:
    names: tuple[str, ...]              # the parameters to estimate
    params: Mapping[str, float]         # every parameter: the given values (start and kept values)
    model: Model                        # full parameter mapping (free ones maybe complex) -> (N, C)
    y: np.ndarray                       # (N, C) measurements
    components: tuple[str, ...]         # C names
    constraints: list[Constraint] = field(default_factory=list)
    colored: int = 0                    # > 0: standard errors for coloured residuals (colored.py), the lag chosen
                                        # from the residuals (colored.choose_lag), at least this many samples
    jackknife: int = 0                  # > 1: also the delete-a-block jackknife over this many blocks of samples
    alternatives: tuple[Model, ...] = ()   # the model with other inputs the data allow: each estimate's change
                                        # with one of them is a standard uncertainty of its own (Fit.se_between)
    input_errors: tuple[tuple[str, tuple[Model, ...]], ...] = ()   # (label, models): the model with its inputs
                                        # drawn again within an error they carry (a Monte Carlo of that error):
                                        # the mean of the estimate's change (delta delta^T) over the draws is a
                                        # covariance of its own (Fit.se_inputs[label])
    systematic: tuple[tuple[np.ndarray, float], ...] = ()   # (dy (N, C), sd): an error sd * dy of the measurements
                                        # common to the whole data (a sensor's scale factor): its effect on the
                                        # estimate, a standard uncertainty of its own (Fit.se_systematic)
    what: str = "the data"
    groups: tuple[int, ...] = ()        # components of one unit (forces, moments): one scale for the start
                                        # weights and the floor (a component that is all zeros, as the
                                        # lateral ones of a longitudinal flight, is not blown up)
    noise: tuple[str, ...] = ("constant",)   # the noise models the weights' is chosen from (least BIC; noise.KINDS)
    noise_report: tuple[str, ...] = ()  # also fitted, to say which the data support (Fit.candidates)
    hc3: bool = False                   # also the HC3 sandwich standard errors (Fit.se_hc3)

    def group_rms(self) -> np.ndarray:
        """(C,) rms of the measurements over each component's group."""
        groups = np.array(self.groups or range(self.y.shape[1]))
        ms = np.mean(self.y * self.y, axis=0)
        return np.sqrt(np.array([ms[groups == g].mean() for g in groups]))


@dataclass
class Fit:
    names: tuple[str, ...]
    given: np.ndarray
    estimate: np.ndarray
    se: np.ndarray
    cov: np.ndarray
    ci: np.ndarray                      # (p, 2): the CONFIDENCE interval
    components: tuple[str, ...]
    fitted: np.ndarray                  # (N, C)
    residuals: np.ndarray               # (N, C)
    sigma: np.ndarray                   # (C,) rms of the standard deviations the weights come from
    dof: int
    cond: float
    t_quantile: float
    unconstrained: np.ndarray           # the estimate before the constraints (equal when none was active)
    violated: list[str]                 # constraints the unconstrained estimate broke
    active: list[str]                   # constraints active at the estimate
    passes: int
    params: dict[str, float]            # every parameter, estimated ones replaced
    held: tuple[str, ...] = ()          # held at a bound by an active constraint: not estimated (se NaN)
    noise: tuple[noise_models.NoiseModel, ...] = ()   # per component: the noise model of the weights
    candidates: tuple[tuple[noise_models.NoiseModel, ...], ...] = ()   # per component: every model fitted
    weights: np.ndarray | None = None   # (N, C) 1 / sigma of each value
    se_iid: np.ndarray | None = None    # the standard errors for independent residuals (se: the coloured ones)
    se_hc3: np.ndarray | None = None    # the HC3 sandwich's (Problem.hc3)
    colored_lag: int = 0                # the lag of the coloured-residual correction (0: none)
    se_colored: np.ndarray | None = None   # the coloured-residual standard errors (Problem.colored)
    se_jackknife: np.ndarray | None = None  # the block jackknife's (Problem.jackknife)
    interval_from: str = "independent"  # the standard errors: "independent" or "colored" residuals
    jackknifed: tuple[str, ...] = ()    # the parameters whose wider jackknife interval is taken (Problem.jackknife)
    t_each: np.ndarray | None = None    # (p,) the t quantile of each parameter's interval
    se_between: np.ndarray | None = None   # (p,) the uncertainty from Problem.alternatives (in se, cov: added)
    se_systematic: np.ndarray | None = None   # (p,) the uncertainty from Problem.systematic (in se, cov: added)
    se_inputs: dict[str, np.ndarray] = field(default_factory=dict)   # label -> (p,): Problem.input_errors' (added)
    se_statistical: np.ndarray | None = None   # (p,) se without it
    design: np.ndarray | None = None    # (N, C, p) the weighted Jacobian at the estimate (d fitted / d theta / sigma)

    @property
    def corr(self) -> np.ndarray:
        d = np.sqrt(np.clip(np.diag(self.cov), 0.0, None))   # a held parameter's variance is 0 (or round-off)
        with np.errstate(invalid="ignore", divide="ignore"):
            c = self.cov / np.outer(d, d)
        return np.where(np.isfinite(c), c, 0.0)

    def value(self, name: str) -> float:
        return float(self.estimate[self.names.index(name)])


def _full(pr: Problem, theta: np.ndarray) -> dict[str, complex]:
    out: dict[str, complex] = dict(pr.params)
    out.update(zip(pr.names, theta))
    return out


def _eval(pr: Problem, theta: np.ndarray) -> np.ndarray:
    with np.errstate(all="ignore"):      # a trial step beyond phi > 0 or J > 0 gives NaN or inf, which is refused
        g = np.asarray(pr.model(_full(pr, theta)))
    return g.real if np.iscomplexobj(g) else g


def jacobian(pr: Problem, theta: np.ndarray, scales: np.ndarray) -> np.ndarray:
    """(N, C, p): d g / d theta by complex steps (exact to round-off for analytic models)."""
    cols = []
    for k in range(len(pr.names)):
        h = CS_STEP * scales[k]
        th = theta.astype(complex)
        th[k] += 1j * h
        cols.append(np.imag(np.asarray(pr.model(_full(pr, th)))) / h)
    return np.stack(cols, axis=-1)


def _lstsq(A: np.ndarray, b: np.ndarray, lam: float = 0.0) -> np.ndarray:
    """argmin |A x - b|^2 + lam |D x|^2 (D = A's column norms) by the normal equations of the unit-column
    A, with one step of iterative refinement (the corrected semi-normal equations: accurate to about
    cond(A) eps).  A LAPACK least-squares solve is ten times slower here where BLAS threads compete."""
    d = np.sqrt(np.einsum("ij,ij->j", A, A))
    d = np.where(d > 0.0, d, 1.0)
    U = A / d
    N = U.T @ U + lam * np.eye(A.shape[1])
    try:
        x = np.linalg.solve(N, U.T @ b)
        x += np.linalg.solve(N, U.T @ (b - U @ x) - lam * x)
    except np.linalg.LinAlgError:       # singular undamped: no step, which makes the caller damp it
        return np.full(A.shape[1], np.nan)
    return x / d


def _lm(pr: Problem, theta: np.ndarray, w: np.ndarray, scales: np.ndarray, maxit: int = 60) -> np.ndarray:
    """Levenberg-Marquardt on the residuals weighted by ``w`` (N, C), in parameters scaled by ``scales``;
    stops when the step is below 1e-12 of the scales or the cost no longer decreases beyond round-off."""
    r = (pr.y - _eval(pr, theta)) * w
    cost = float(np.sum(r * r))
    lam = 0.0
    for _ in range(maxit):
        A = (jacobian(pr, theta, scales) * w[:, :, None] * scales).reshape(-1, len(theta))
        b = r.ravel()
        while True:
            step = _lstsq(A, b, lam)
            if np.max(np.abs(step)) < 1e-12:
                return theta
            trial = theta + step * scales
            rt = (pr.y - _eval(pr, trial)) * w
            ct = float(np.sum(rt * rt))
            if np.isfinite(ct) and ct <= cost:
                break
            if lam > 1e10 or (np.isfinite(ct) and ct - cost <= 1e-12 * cost):
                return theta           # no descent left beyond round-off
            lam = max(4.0 * lam, 1e-6)
        small = cost - ct <= 1e-14 * cost
        theta, r, cost = trial, rt, ct
        lam = lam / 3.0 if lam > 1e-9 else 0.0
        if small:
            break
    return theta


def _leverage(A: np.ndarray) -> np.ndarray:
    """(N, C) the leverage of each value in the weighted fit, A (N, C, p) its weighted Jacobian: the
    diagonal of A (A^T A)^-1 A^T (unit columns; 0 where singular)."""
    B = A.reshape(-1, A.shape[-1])
    d = np.sqrt(np.einsum("ij,ij->j", B, B))
    U = B / np.where(d > 0.0, d, 1.0)
    try:
        Hi = np.linalg.inv(U.T @ U)
    except np.linalg.LinAlgError:
        return np.zeros(A.shape[:2])
    return np.einsum("ij,ij->i", U @ Hi, U).reshape(A.shape[:2])


def _weights(pr: Problem, theta: np.ndarray, w: np.ndarray, scales: np.ndarray
             ) -> tuple[np.ndarray, list[noise_models.NoiseModel], list[list[noise_models.NoiseModel]]]:
    """(N, C) 1 / sigma from the residuals at ``theta`` (noise.py: each component's model of least BIC
    among ``pr.noise``, its squared residuals over 1 - leverage in the fit weighted by ``w``), sigma
    floored at SIGMA_FLOOR of the group's rms; the chosen models; every model tried."""
    g = _eval(pr, theta)
    res = pr.y - g
    lev = _leverage(jacobian(pr, theta, scales) * w[:, :, None] * scales)
    floor = SIGMA_FLOOR * pr.group_rms() + 1e-300
    out = np.empty_like(res)
    chosen, tried = [], []
    extra = tuple(k for k in pr.noise_report if k not in pr.noise)
    for k in range(res.shape[1]):
        best, models = noise_models.choose(res[:, k], g[:, k], lev[:, k], pr.noise)
        out[:, k] = 1.0 / np.maximum(best.sigma(g[:, k]), floor[k])
        chosen.append(best)
        tried.append(models + [noise_models.fit_kind(x, res[:, k], g[:, k], lev[:, k]) for x in extra])
    return out, chosen, tried


def _eq_gn(pr: Problem, theta: np.ndarray, w: np.ndarray, scales: np.ndarray, active: list[Constraint],
           maxit: int = 60) -> tuple[np.ndarray, np.ndarray]:
    """Gauss-Newton on the weighted residuals with the ``active`` constraints held as equalities
    (h = margin), by the linearised KKT system; returns (theta, the KKT multipliers mu, <= 0 where the
    constraint holds the estimate back)."""
    p, m = len(theta), len(active)
    mu = np.zeros(m)
    with np.errstate(all="ignore"):          # a diverging step is refused below, by name
        for _ in range(maxit):
            theta, mu, done = _eq_gn_step(pr, theta, w, scales, active)
            if done:
                break
    return theta, mu


def _eq_gn_step(pr: Problem, theta: np.ndarray, w: np.ndarray, scales: np.ndarray,
                active: list[Constraint]) -> tuple[np.ndarray, np.ndarray, bool]:
    """One step of ``_eq_gn``: (theta, mu, converged)."""
    p, m = len(theta), len(active)
    r = ((pr.y - _eval(pr, theta)) * w).ravel()
    J = (jacobian(pr, theta, scales) * w[:, :, None] * scales).reshape(-1, p)
    A = np.array([_cgrad(pr, c, theta, scales) * scales for c in active]).reshape(m, p)
    h = np.array([float(np.real(c.fun(_full(pr, theta)))) - c.margin for c in active])
    d = np.sqrt(np.einsum("ij,ij->j", J, J))
    d = np.where(d > 0.0, d, 1.0)
    K = np.block([[(J / d).T @ (J / d), (A / d).T], [A / d, np.zeros((m, m))]])
    try:
        sol = np.linalg.solve(K, np.concatenate([(J / d).T @ r, -h]))
    except np.linalg.LinAlgError:
        sol = np.full(p + m, np.nan)
    step, mu = sol[:p] / d, sol[p:]
    theta = theta + step * scales
    if not np.all(np.isfinite(theta)):
        raise IdentificationError(
            "the fit under the positive-definiteness and bound constraints is degenerate (the active "
            f"constraints {', '.join(c.name for c in active)} leave no step, or its steps diverge); the data do "
            "not fit the model near the given values, or are too few or too noisy to determine every parameter: "
            "check them (a log: its actuators, the time range), fit more of them (a longer flight), or keep some "
            "parameters at their given values with --fix NAME")
    return theta, mu, bool(np.max(np.abs(step)) < 1e-12)


def _constrained(pr: Problem, theta: np.ndarray, w: np.ndarray, scales: np.ndarray) -> np.ndarray:
    """min |W (y - g)|^2 subject to every constraint >= its margin: an active-set method whose
    subproblems are equality-constrained Gauss-Newton (``_eq_gn``), from the unconstrained estimate."""
    def value(c: Constraint, th: np.ndarray) -> float:
        return float(np.real(c.fun(_full(pr, th)))) - c.margin

    with np.errstate(all="ignore"):         # far from the given values: refused by _eq_gn_step, by name
        return _active_set(pr, theta, w, scales, value)


def _active_set(pr: Problem, theta: np.ndarray, w: np.ndarray, scales: np.ndarray,
                value: Callable[[Constraint, np.ndarray], float]) -> np.ndarray:
    start = theta.copy()
    active = [c for c in pr.constraints if value(c, theta) < 0.0]
    for _ in range(4 * len(pr.constraints) + 4):
        theta, mu = _eq_gn(pr, start, w, scales, active)
        released = [c for c, m in zip(active, mu) if m > 1e-12 * max(1.0, np.max(np.abs(mu)))]
        broken = [c for c in pr.constraints if c not in active and value(c, theta) < -1e-12 * max(1.0, abs(c.margin))]
        if not released and not broken:
            return theta
        if broken:
            active = active + [min(broken, key=lambda c: value(c, theta))]
        else:
            active = [c for c in active if c is not released[0]]
    raise IdentificationError("the fit under the positive-definiteness and bound constraints did not settle on a set "
                              "of active constraints; check the given values (the damping phi_mw_* above all)")


def _onto_bounds(pr: Problem, theta: np.ndarray, scales: np.ndarray) -> np.ndarray:
    """A parameter that a bound of its own (km >= 0) holds, left beyond it by round-off (-3e-25), put on
    it: the FMU refuses the smallest step beyond."""
    theta = theta.copy()
    for c in pr.constraints:
        if len(c.uses) != 1 or c.uses[0] not in pr.names:
            continue
        k = pr.names.index(c.uses[0])
        short = c.margin - float(np.real(c.fun(_full(pr, theta))))
        if 0.0 < short <= 1e-9 * scales[k]:
            g = float(_cgrad(pr, c, theta, scales)[k])
            if g > 0.0:
                theta[k] += 2.0 * short / g
    return theta


def _cgrad(pr: Problem, c: Constraint, theta: np.ndarray, scales: np.ndarray) -> np.ndarray:
    g = np.zeros(len(theta))
    for k in range(len(theta)):
        h = CS_STEP * scales[k]
        th = theta.astype(complex)
        th[k] += 1j * h
        g[k] = np.imag(c.fun(_full(pr, th))) / h
    return g


def _information_inverse(A: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(H^-1 of the unit-column weighted Jacobian, its column norms d): the covariance for independent
    residuals is H^-1 / (d d^T).  Unit columns: the parameters' units and the weights differ by many
    orders of magnitude."""
    B = A.reshape(-1, A.shape[-1])
    d = np.sqrt(np.einsum("ij,ij->j", B, B))
    d = np.where(d > 0.0, d, 1.0)
    U = B / d
    try:
        return np.linalg.inv(U.T @ U), d
    except np.linalg.LinAlgError:       # singular: no variance (refused by _check_singular, naming them)
        return np.full((B.shape[1], B.shape[1]), np.nan), d


def _hc3(A: np.ndarray, res_w: np.ndarray, Hi: np.ndarray, d: np.ndarray) -> np.ndarray:
    """The HC3 sandwich H^-1 (sum_k a_k a_k^T u_k^2 / (1 - h_k)^2) H^-1 over every value k (a_k its
    weighted Jacobian row, u_k its weighted residual, h_k its leverage): right whatever the size of
    each value's noise (MacKinnon and White 1985)."""
    U = A.reshape(-1, A.shape[-1]) / d
    h = np.einsum("ij,ij->i", U @ Hi, U)
    e = res_w.ravel() / (1.0 - np.clip(h, 0.0, 0.99))
    G = U * e[:, None]
    return Hi @ (G.T @ G) @ Hi / np.outer(d, d)


def _jackknife(J: np.ndarray, res_w: np.ndarray, blocks: int) -> np.ndarray:
    """The delete-a-block jackknife covariance (K - 1) / K sum_k (theta_(k) - mean)(theta_(k) - mean)^T,
    theta_(k) the estimate without the k-th of K consecutive blocks of samples: right whatever the size
    and the correlation of the errors within a block, and it sees every error whose effect on the estimate
    changes over the data (Kunsch 1989).  Each theta_(k) is the Gauss-Newton step from the estimate on the
    data without block k, ``(H - H_k)^-1 (-g_k)`` (H_k, g_k the block's information and score; the weights
    kept): the one-step jackknife, exact for a model affine in the parameters."""
    n, c, p = J.shape
    B = J
    d = np.sqrt(np.einsum("ncp,ncp->p", B, B))
    d = np.where(d > 0.0, d, 1.0)
    U = B / d
    H = np.einsum("ncp,ncq->pq", U, U)
    steps = []
    for b in np.array_split(np.arange(n), blocks):
        Hk = np.einsum("ncp,ncq->pq", U[b], U[b])
        gk = np.einsum("ncp,nc->p", U[b], res_w[b])
        try:
            steps.append(np.linalg.solve(H - Hk, -gk) / d)
        except np.linalg.LinAlgError:
            steps.append(np.full(p, np.nan))
    e = np.array(steps)
    dev = e - np.nanmean(e, axis=0)
    return (blocks - 1.0) / blocks * np.nan_to_num(dev).T @ np.nan_to_num(dev)


def _names(names: list[str]) -> tuple[str, str, str]:
    """(the names, "it"/"them", "--fix A --fix B")"""
    return ", ".join(names), "it" if len(names) == 1 else "them", " ".join(f"--fix {n}" for n in names)


def _check_far(pr: Problem, theta: np.ndarray, scales: np.ndarray, what: str) -> None:
    """Refuse an estimate that went FAR times its given scale away: the fit diverged (data that cannot
    determine the parameters, though the rank check at the given values passed: too few, too noisy)."""
    far = [k for k in range(len(theta)) if not abs(theta[k]) <= FAR * scales[k]]
    if far:
        names, it, fix = _names([pr.names[k] for k in far])
        values = ", ".join(f"{pr.names[k]} = {theta[k]:.3g}" for k in far)
        raise IdentificationError(
            f"{pr.what} cannot determine {names}: the {what} fit went to {values}, more than {FAR:g} times "
            f"{'its' if len(far) == 1 else 'their'} given size: the data are too few or too noisy for "
            f"{it}, or do not fit the model. Check the data, add more, or keep the given "
            f"value{'s' if len(far) > 1 else ''} with {fix}")


def _check_singular(pr: Problem, var: np.ndarray) -> None:
    """Refuse, naming them, the parameters whose variance (unconstrained) is not a positive number: the
    data do not determine them (a singular covariance at the estimate)."""
    singular = [n for n, v in zip(pr.names, var) if not (np.isfinite(v) and v > 0.0)]
    if singular:
        names, it, fix = _names(singular)
        raise IdentificationError(
            f"{pr.what} cannot determine {names}: the fit's covariance gives {it} no positive variance (the design "
            f"is singular at the estimate); {rank_needs(singular)}. Add data that determine {it}, or keep the given "
            f"value{'s' if len(singular) > 1 else ''} with {fix}")


def _held(pr: Problem, var: np.ndarray, free_var: np.ndarray) -> list[str]:
    """The parameters held by the active constraints: a variance below HELD of the unconstrained one (a
    parameter on a bound of its own has none). They are not estimated: their standard errors are NaN,
    not a 0 that would claim an exact estimate, and the report says which constraint holds them."""
    return [n for n, v, f in zip(pr.names, var, free_var) if not v > HELD * f]


def _changes(pr: Problem, models: tuple[Model, ...], theta: np.ndarray, w: np.ndarray,
             scales: np.ndarray) -> tuple[np.ndarray, int]:
    """(sum of delta delta^T, how many): delta the estimate's change, one Levenberg-Marquardt from ``theta``, with
    the model replaced by each of ``models`` (those whose change is not finite left out)."""
    from dataclasses import replace

    total, n = np.zeros((theta.size, theta.size)), 0
    for m in models:
        with np.errstate(all="ignore"):
            delta = _lm(replace(pr, model=m), theta.copy(), w, scales) - theta
        if np.all(np.isfinite(delta)):
            total += np.outer(delta, delta)
            n += 1
    return total, n


def fit(pr: Problem, max_passes: int = 12) -> Fit:
    """Estimate ``pr.names`` (see the module doc); raises IdentificationError for a design that cannot
    determine them."""
    names = pr.names
    theta0 = np.array([float(pr.params[n]) for n in names])
    scales = np.array([scale_of(n, v) for n, v in zip(names, theta0)])
    n, c = pr.y.shape
    dof = n * c - len(names)
    if dof <= 0:
        raise IdentificationError(f"{pr.what}: {n * c} measured values cannot determine {len(names)} parameters")
    w0 = 1.0 / np.maximum(pr.group_rms(), 1e-300)     # the rank checks use these (structural) weights
    rank_check(jacobian(pr, theta0, scales) * w0[None, :, None] * scales, names, pr.what)
    w = np.broadcast_to(w0, pr.y.shape).copy()
    theta = theta0.copy()
    passes = 0
    models: list[noise_models.NoiseModel] = []
    tried: list[list[noise_models.NoiseModel]] = []
    for passes in range(1, max_passes + 1):
        before = theta
        theta = _lm(pr, theta, w, scales)
        w_new, models, tried = _weights(pr, theta, w, scales)
        # the weights settled, or (noise-free data: rms at round-off) the estimate no longer moves
        still = passes > 1 and np.max(np.abs(theta - before) / scales) < 1e-12
        done = np.max(np.abs(w_new / w - 1.0)) < 1e-4 or still
        w = w_new
        if done:
            break
    _check_far(pr, theta, scales, "least-squares")
    unconstrained = theta.copy()
    violated = [k.name for k in pr.constraints if float(np.real(k.fun(_full(pr, theta)))) < k.margin]
    if violated:
        theta = _onto_bounds(pr, _constrained(pr, theta, w, scales), scales)
        _check_far(pr, theta, scales, "constrained least-squares")
        w, models, tried = _weights(pr, theta, w, scales)
    fitted = _eval(pr, theta)
    res = pr.y - fitted
    sig = 1.0 / w
    sigma = np.sqrt(np.mean(sig * sig, axis=0))
    J0 = jacobian(pr, theta, scales)
    cond = rank_check(J0 * w0[None, :, None] * scales, names, pr.what)
    J = J0 * w[:, :, None]
    Hi, d = _information_inverse(J)
    cov_iid = Hi / np.outer(d, d)
    free_var = np.diag(cov_iid).copy()
    _check_singular(pr, free_var)
    lag = choose_lag(res * w, pr.colored) if pr.colored > 0 else 0
    cov_col = colored_covariance(J, res * w, Hi, d, lag) if lag > 0 else None
    cov_hc3 = _hc3(J, res * w, Hi, d) if pr.hc3 else None
    active = [k for k in pr.constraints if float(np.real(k.fun(_full(pr, theta)))) - k.margin
              <= 1e-7 * max(abs(k.margin), 1e-12)] if violated else []
    A = np.array([_cgrad(pr, k, theta, scales) for k in active]) if active else None

    def along(C: np.ndarray) -> np.ndarray:
        """C restricted to the active constraints' tangent space (symmetrised)."""
        if A is not None:
            M = A @ C @ A.T
            C = C - C @ A.T @ np.linalg.pinv(M) @ A @ C
        return 0.5 * (C + C.T)

    cov_iid = along(cov_iid)
    held = _held(pr, np.diag(cov_iid), free_var)
    mask = np.array([n in held for n in names])

    def std(C: np.ndarray | None) -> np.ndarray | None:
        return None if C is None else np.sqrt(np.where(mask, np.nan, np.clip(np.diag(C), 0.0, None)))

    cov, source = cov_iid, "independent"
    if cov_col is not None:
        cov_col = along(cov_col)
        cov, source = cov_col, "colored"
    from scipy.special import stdtrit   # Student's t quantile (scipy.stats takes seconds to import)

    tq = float(stdtrit(dof, 0.5 + CONFIDENCE / 2.0))
    tq_each = np.full(len(names), tq)
    cov_jk = along(_jackknife(J, res * w, pr.jackknife)) if pr.jackknife > 1 else None
    jackknifed: tuple[str, ...] = ()
    if cov_jk is not None:
        # a parameter whose jackknife interval (K - 1 degrees of freedom) is the wider takes it: the
        # covariance is scaled per parameter to the jackknife's variance (its correlations kept)
        t_jk = float(stdtrit(pr.jackknife - 1, 0.5 + CONFIDENCE / 2.0))
        v_jk, v = np.clip(np.diag(cov_jk), 0.0, None), np.clip(np.diag(cov), 1e-300, None)
        wider = (t_jk * t_jk * v_jk > tq * tq * v) & ~mask
        sc = np.where(wider, np.sqrt(v_jk / v), 1.0)
        cov = cov * np.outer(sc, sc)
        tq_each = np.where(wider, t_jk, tq)
        jackknifed = tuple(n for n, x in zip(names, wider) if x)
    se_stat = std(cov)
    cov_b = None
    if pr.alternatives:
        cov_b = along(_changes(pr, pr.alternatives, theta, w, scales)[0])
        cov = cov + cov_b
    se_inputs: dict[str, np.ndarray] = {}
    for label, draws in pr.input_errors:
        cov_i, n = _changes(pr, draws, theta, w, scales)
        if n:
            cov_i = along(cov_i / n)
            cov = cov + cov_i
            se_inputs[label] = std(cov_i)
    cov_s = None
    if pr.systematic:
        cov_s = np.zeros_like(cov)
        for dy, sd in pr.systematic:
            g = np.einsum("ncp,nc->p", J / d, dy * w)
            delta = (Hi @ g) / d                      # the one-step change of the estimate for the error dy
            cov_s += sd * sd * np.outer(delta, delta)
        cov_s = along(cov_s)
        cov = cov + cov_s
    se = std(cov)
    ci = np.stack([theta - tq_each * se, theta + tq_each * se], axis=1)
    full = {k: float(v) for k, v in pr.params.items()}
    full.update({k: float(v) for k, v in zip(names, theta)})
    return Fit(names, theta0, theta, se, cov, ci, pr.components, fitted, res, sigma, dof, cond, tq, unconstrained,
               violated, [k.name for k in active], passes, full, held=tuple(held), noise=tuple(models),
               candidates=tuple(tuple(t) for t in tried), weights=w, se_iid=std(cov_iid),
               se_hc3=std(along(cov_hc3)) if cov_hc3 is not None else None, colored_lag=lag, se_colored=std(cov_col),
               se_jackknife=std(cov_jk), interval_from=source, jackknifed=jackknifed, t_each=tq_each, design=J,
               se_between=std(cov_b), se_statistical=se_stat, se_systematic=std(cov_s), se_inputs=se_inputs)
