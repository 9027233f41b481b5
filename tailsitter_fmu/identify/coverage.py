"""How many of n 95 % intervals may hold the truth when the intervals are right: the acceptance regions
the coverage checks (tests/test_identify_*.py) and studies (examples/identification/) use.

* One parameter over n independent campaigns: the count is binomial(n, 0.95); the two-sided region at
  ``level`` is [lo, hi] with P(count < lo) <= (1 - level) / 2 and P(count > hi) <= (1 - level) / 2.
* Every parameter of n campaigns together: within one campaign the estimates are correlated, and so are
  their hits (two strongly correlated estimates tend to miss together), so the total is not
  binomial(n p, 0.95): its spread is larger.  The count of hits of one campaign, K, has the distribution
  of the number of |Z_j| <= z among p standard normals with the estimates' correlation ``corr`` (drawn
  ``draws`` times); the total over n independent campaigns is the n-fold convolution of K's
  distribution, whose quantiles give the region.
"""

from __future__ import annotations

import numpy as np

CONFIDENCE = 0.95


def acceptance(n: int, p: float = CONFIDENCE, level: float = 0.99) -> tuple[int, int]:
    """[lo, hi]: the two-sided ``level`` acceptance region of a binomial(n, p) count."""
    from scipy.special import bdtr

    tail = (1.0 - level) / 2.0
    k = np.arange(n + 1)
    cdf = bdtr(k, n, p)                                   # P(X <= k)
    lo = int(np.argmax(cdf > tail))                       # P(X < lo) = cdf[lo - 1] <= tail
    above = 1.0 - np.concatenate([[0.0], cdf[:-1]])       # P(X >= k)
    hi = int(np.flatnonzero(above > tail)[-1])            # P(X > hi) = above[hi + 1] <= tail
    return lo, hi


def campaign_counts(corr: np.ndarray, p: float = CONFIDENCE, draws: int = 200_000, seed: int = 0) -> np.ndarray:
    """(m + 1,) the distribution of the number of hits among m correlated estimates (``corr``, m x m)."""
    from scipy.special import ndtri

    m = corr.shape[0]
    c = 0.5 * (corr + corr.T)
    w, V = np.linalg.eigh(c)
    L = V * np.sqrt(np.clip(w, 0.0, None))
    z = np.random.default_rng(seed).standard_normal((draws, m)) @ L.T
    hits = np.count_nonzero(np.abs(z) <= ndtri(0.5 + p / 2.0), axis=1)
    return np.bincount(hits, minlength=m + 1) / draws


def total_acceptance(n: int, corr: np.ndarray, p: float = CONFIDENCE, level: float = 0.99) -> tuple[int, int]:
    """[lo, hi]: the two-sided ``level`` region of the total hits of n campaigns whose m estimates have
    the correlation ``corr`` (module doc)."""
    one = campaign_counts(np.asarray(corr, dtype=float), p)
    total = np.array([1.0])
    for _ in range(n):
        total = np.convolve(total, one)
    cdf = np.cumsum(total)
    tail = (1.0 - level) / 2.0
    lo = int(np.argmax(cdf > tail))
    above = 1.0 - np.concatenate([[0.0], cdf[:-1]])
    hi = int(np.flatnonzero(above > tail)[-1])
    return lo, hi
