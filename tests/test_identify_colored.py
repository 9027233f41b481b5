"""The standard errors of a regression whose residuals are coloured (identify/colored.py: Morelli and
Klein 1997, SIDPAC's r_colores, with a Bartlett window over a lag chosen from the residuals) and the
block jackknife (identify/lsq.py), on regressions with known answers:

* the FFT computation equals the double sum over the lags, for several components with
  cross-correlation;
* white residuals: the correction changes nothing beyond its sampling noise (and the lag rule picks
  the shortest lag);
* AR(1) residuals (correlation RHO = 0.8 per sample: an integrated correlation of 9 samples) on a
  constant and a slow regressor: over REPS regressions the coloured-residual 95 % intervals hold the
  truth as often as the binomial 99 % region allows, the jackknife's too, where the independent-sample
  intervals hold it about half the time.  (At 0.95 per sample, 100 effective samples of 4000, the
  coloured-residual intervals held the slow regressor's truth 179 times of 200, the jackknife's 190:
  docs/identification.md.)
"""

from __future__ import annotations

import numpy as np
import pytest

from tailsitter_fmu.identify import colored
from tailsitter_fmu.identify.coverage import acceptance
from tailsitter_fmu.identify.lsq import _information_inverse, _jackknife

N = 4000
REPS = 200
RHO = 0.8


def test_the_fft_sum_is_the_lag_sum() -> None:
    rng = np.random.default_rng(1)
    A = rng.standard_normal((300, 3, 4))
    v = rng.standard_normal((300, 3))
    v[:, 1] += 0.5 * np.roll(v[:, 0], 2)               # cross-correlation between components, at a lag
    for lags in (0, 1, 7, 60, 299):
        R = colored.autocovariance(v, lags)
        direct = np.zeros((lags + 1, 3, 3))
        for k in range(lags + 1):
            direct[k] = v[:300 - k].T @ v[k:] / 300.0
        np.testing.assert_allclose(R, direct, atol=1e-12)
        w = colored.bartlett(lags)
        np.testing.assert_allclose(colored.meat(A, R, w), colored.meat_direct(A, R, w), rtol=1e-10, atol=1e-10)


def _regression(rho: float, seed: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(X (N, 1, 2): a constant and a slow sine, y (N, 1), the truth): y = X theta + AR(1) noise."""
    rng = np.random.default_rng(seed)
    t = np.arange(N)
    X = np.stack([np.ones(N), np.sin(2 * np.pi * t / 700.0)], axis=1)[:, None, :]
    e = np.empty(N)
    e[0] = rng.standard_normal() / np.sqrt(1 - rho * rho)
    w = rng.standard_normal(N)
    for i in range(1, N):
        e[i] = rho * e[i - 1] + w[i]
    theta = np.array([1.0, 0.5])
    return X, (X[:, 0, :] @ theta + e)[:, None], theta


def _ses(X: np.ndarray, y: np.ndarray) -> tuple[np.ndarray, dict[str, np.ndarray], int]:
    A = X[:, 0, :]
    est = np.linalg.solve(A.T @ A, A.T @ y[:, 0])
    v = y - (A @ est)[:, None]
    s = np.sqrt(np.sum(v * v) / (N - 2))
    J, r = X / s, v / s                                  # weighted as lsq.fit weights them
    Hi, d = _information_inverse(J)
    lag = colored.choose_lag(r, 5)
    out = {"iid": np.sqrt(np.diag(Hi) / d ** 2),
           "colored": np.sqrt(np.diag(colored.colored_covariance(J, r, Hi, d, lag))),
           "jackknife": np.sqrt(np.diag(_jackknife(J, r, 10)))}
    return est, out, lag


def test_white_residuals_need_no_correction() -> None:
    ratios = []
    for seed in range(20):
        X, y, _ = _regression(0.0, seed)
        _, se, lag = _ses(X, y)
        assert lag == 5
        ratios.append(se["colored"] / se["iid"])
    assert np.all(np.abs(np.mean(ratios, axis=0) - 1.0) < 0.05), np.mean(ratios, axis=0)


@pytest.fixture(scope="module")
def ar1() -> dict[str, np.ndarray]:
    """REPS regressions with AR(1) residuals: hits of each interval kind (REPS, 2)."""
    from scipy.special import stdtrit

    hits: dict[str, list] = {"iid": [], "colored": [], "jackknife": []}
    t95, t9 = float(stdtrit(N - 2, 0.975)), float(stdtrit(9, 0.975))
    for seed in range(REPS):
        X, y, theta = _regression(RHO, 1000 + seed)
        est, se, _ = _ses(X, y)
        for k, s in se.items():
            hits[k].append(np.abs(est - theta) <= (t9 if k == "jackknife" else t95) * s)
    return {k: np.array(v) for k, v in hits.items()}


def test_coloured_residual_intervals_hold_the_truth_at_their_rate(ar1) -> None:
    lo, hi = acceptance(REPS)
    for kind in ("colored", "jackknife"):
        counts = ar1[kind].sum(axis=0)
        assert np.all((counts >= lo) & (counts <= hi)), (kind, counts, lo, hi)


def test_independent_sample_intervals_do_not(ar1) -> None:
    """With 0.8 correlation per sample the independent-sample standard errors are 3 times too small:
    their intervals hold the truth about half the time."""
    assert np.all(ar1["iid"].sum(axis=0) < 0.6 * REPS), ar1["iid"].sum(axis=0)
