"""The noise of one measured component (a balance channel) as the residuals show it: a variance that
may grow with the load.

    sigma_i^2 = a^2 + (b m_i)^2,     m_i = max(|mu_i|, LOAD_FLOOR rms(mu))

``mu_i`` is the fitted value of sample i (its load), ``a`` the constant part (units of the component),
``b`` the part proportional to the load (a fraction).  Three models: **constant** (b = 0),
**proportional** (a = 0: a strain-gauge balance specified as a percentage of the reading) and
**mixed** (both: a percentage plus a floor).  The fitted values, not the readings, carry the load: a
weight from the reading itself is correlated with its own noise (a reading with a negative error gets
a larger weight) and biases the fit.  ``m_i`` is floored at LOAD_FLOOR of the component's rms load, so
that a sample at zero load does not get an infinite weight under a proportional model.  A value
whose reading and fitted load are both zero to EXACT of the component's rms (a symmetry of the
design: no side force at zero sideslip, measured as exactly 0) carries no noise to measure and is left
out of the noise model's likelihood (under a proportional model it would claim one of exactly 0).

**Estimate**: maximum likelihood of the Gaussian residuals, by Fisher scoring on (a^2, b^2), which is
the regression of the squared residuals on (1, m^2) weighted by 1 / sigma^4, iterated (the
"regression of squared residuals on the fitted loads"), a and b kept >= 0.  The squared residuals
are divided by 1 - h_i, h_i the sample's leverage in the weighted fit: the residuals of a fit are
smaller than its errors by that much on average (this is what the n / (n - p) of a constant-variance
fit does, sample by sample).  **Choice**: the model of least BIC = -2 log L + k ln n (k = 1, 1, 2
parameters), reported with it.  Standard errors of a and b from the Fisher information.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

KINDS = ("constant", "proportional", "mixed")
LOAD_FLOOR = 1e-3
EXACT = 1e-9
MAX_ITER = 200


@dataclass(frozen=True)
class NoiseModel:
    kind: str                 # "constant", "proportional", "mixed"
    a: float                  # constant part (the component's units)
    b: float                  # proportional part (fraction of the load)
    se_a: float
    se_b: float
    loglik: float
    n: int
    floor: float              # the load floor LOAD_FLOOR rms(mu), in the component's units

    @property
    def k(self) -> int:
        return 2 if self.kind == "mixed" else 1

    @property
    def bic(self) -> float:
        return -2.0 * self.loglik + self.k * math.log(self.n)

    def sigma(self, mu: np.ndarray) -> np.ndarray:
        """(n,) the standard deviation of each sample of fitted value ``mu``."""
        m = np.maximum(np.abs(mu), self.floor)
        return np.sqrt(self.a * self.a + (self.b * m) ** 2)


def _loglik(r2: np.ndarray, v: np.ndarray) -> float:
    return float(-0.5 * np.sum(np.log(2.0 * math.pi * v) + r2 / v))


def fit_kind(kind: str, r: np.ndarray, mu: np.ndarray, leverage: np.ndarray | None = None,
             floor: float | None = None) -> NoiseModel:
    """The maximum-likelihood ``kind`` model of residuals ``r`` at fitted values ``mu`` (module doc)."""
    rms = float(np.sqrt(np.mean(mu * mu)))
    if floor is None:
        floor = LOAD_FLOOR * rms
    floor = max(floor, 1e-150)
    used = ~((np.abs(mu) <= EXACT * rms) & (np.abs(mu + r) <= EXACT * rms))
    if np.count_nonzero(used) < 2:
        used = np.ones(r.size, dtype=bool)
    h = np.zeros(r.size) if leverage is None else np.clip(leverage, 0.0, 0.99)
    r2 = (r * r / (1.0 - h))[used]
    m2 = np.maximum(np.abs(mu[used]), floor) ** 2
    n = r2.size
    if kind not in KINDS:
        raise ValueError(f"unknown noise model {kind!r} (one of {', '.join(KINDS)})")
    if not np.any(r2 > 0.0):       # an exact fit (noise-free data): no noise to size; the caller floors sigma
        return NoiseModel(kind, 0.0, 0.0, math.nan, math.nan, 0.0, n, floor)
    # in units of the residuals' mean square and the loads' (the scoring's weights 1 / v^2 would under-
    # or overflow for round-off residuals)
    c = float(np.mean(r2))
    mm = float(np.mean(m2)) or 1.0
    r2n, m2n = r2 / c, m2 / mm
    tiny = 1e-300
    if kind == "constant":
        sn, tn = max(float(np.mean(r2n)), tiny), 0.0
    elif kind == "proportional":
        sn, tn = 0.0, max(float(np.mean(r2n / m2n)), tiny)
    elif kind == "mixed":
        sn, tn = _scoring(r2n, m2n)
    else:
        raise ValueError(f"unknown noise model {kind!r} (one of {', '.join(KINDS)})")
    se_sn, se_tn = _fisher_se(kind, np.maximum(sn + tn * m2n, tiny), m2n)
    s, t, se_s, se_t = sn * c, tn * c / mm, se_sn * c, se_tn * c / mm
    v = np.maximum(s + t * m2, tiny)
    a, b = math.sqrt(s), math.sqrt(t)
    se_a = se_s / (2.0 * a) if a > 0.0 else math.nan
    se_b = se_t / (2.0 * b) if b > 0.0 else math.nan
    return NoiseModel(kind, a, b, se_a, se_b, _loglik(r2, v), n, floor)


def _scoring(r2: np.ndarray, m2: np.ndarray) -> tuple[float, float]:
    """argmax over s, t >= 0 of the log-likelihood with v = s + t m2: Fisher scoring, each step the
    weighted regression of r2 on (1, m2) with weights 1 / v^2, projected onto s, t >= 0."""
    X = np.stack([np.ones_like(m2), m2], axis=1)
    s, t = float(np.mean(r2)) * 0.5, 0.5 * float(np.mean(r2 / m2))
    for _ in range(MAX_ITER):
        v = np.maximum(s + t * m2, 1e-300)
        w = 1.0 / (v * v)
        A = X.T @ (X * w[:, None])
        try:
            s_new, t_new = np.linalg.solve(A, X.T @ (r2 * w))
        except np.linalg.LinAlgError:
            break
        if s_new < 0.0 or t_new < 0.0:           # on a boundary: the better of the two one-parameter models
            cands = [(max(float(np.sum(r2 * w) / np.sum(w)), 1e-300), 0.0),
                     (0.0, max(float(np.sum(r2 * m2 * w) / np.sum(m2 * m2 * w)), 1e-300))]
            s_new, t_new = max(cands, key=lambda st: _loglik(r2, np.maximum(st[0] + st[1] * m2, 1e-300)))
        done = abs(s_new - s) <= 1e-10 * (s_new + s + 1e-300) and abs(t_new - t) <= 1e-10 * (t_new + t + 1e-300)
        s, t = float(s_new), float(t_new)
        if done:
            break
    return s, t


def _fisher_se(kind: str, v: np.ndarray, m2: np.ndarray) -> tuple[float, float]:
    """Standard errors of s = a^2 and t = b^2 from the Fisher information 1/2 sum [1, m2][1, m2]^T / v^2."""
    w = 0.5 / (v * v)
    I = np.array([[np.sum(w), np.sum(w * m2)], [np.sum(w * m2), np.sum(w * m2 * m2)]])
    if kind == "constant":
        return 1.0 / math.sqrt(I[0, 0]), math.nan
    if kind == "proportional":
        return math.nan, 1.0 / math.sqrt(I[1, 1])
    try:
        C = np.linalg.inv(I)
    except np.linalg.LinAlgError:
        return math.nan, math.nan
    return math.sqrt(max(C[0, 0], 0.0)), math.sqrt(max(C[1, 1], 0.0))


def choose(r: np.ndarray, mu: np.ndarray, leverage: np.ndarray | None = None,
           kinds: tuple[str, ...] = KINDS) -> tuple[NoiseModel, list[NoiseModel]]:
    """(the model of least BIC among ``kinds``, every fitted one)."""
    models = [fit_kind(k, r, mu, leverage) for k in kinds]
    return best(models), models


def best(models: list[NoiseModel] | tuple[NoiseModel, ...]) -> NoiseModel:
    """The model of least BIC (the simpler one of a tie)."""
    return min(models, key=lambda m: (m.bic, m.k))


def describe(m: NoiseModel, unit: str) -> str:
    """'0.81 % of the load + 0.0102 N (mixed)'."""
    pct = f"{100.0 * m.b:.3g} % of the load"
    floor = f"{m.a:.3g} {unit}".rstrip()
    if m.kind == "constant":
        return f"{floor} (constant)"
    if m.kind == "proportional":
        return f"{pct} (load-proportional)"
    return f"{pct} + {floor} (mixed)"
