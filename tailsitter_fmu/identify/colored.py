"""Standard errors of an equation-error fit whose residuals are coloured (correlated in time): Morelli
and Klein, "Accuracy of aerodynamic model parameters estimated from flight test data", JGCD 20(1),
1997, as NASA's SIDPAC computes them for a regression (``r_colores``).

For the weighted least-squares estimate with weighted Jacobian rows ``A_i`` (C components x p
parameters, sample i) and weighted residuals ``v_i``, the estimate's covariance is

    Cov = H^-1  [ sum_i sum_j A_i^T R(j - i) A_j ]  H^-1,      H = sum_i A_i^T A_i,

``R(k) = E[v_i v_{i+k}^T]`` (C x C) the residuals' auto- and cross-covariance at lag k, estimated from
the residuals themselves (the biased estimate ``1/N sum_m v_m v_{m+k}^T``, as SIDPAC: the unbiased one
has large end effects) up to ``L`` lags and tapered by the Bartlett window ``1 - k / (L + 1)``, which
keeps the matrix in brackets positive semi-definite (the lag choice: flight.py, docs/identification.md).
With R(k) = 0 for k != 0 and a constant R(0) it is the independent-sample ``H^-1``.

The double sum over samples is computed in the frequency domain: it is
``1/M sum_f A(f)^T S(f) conj(A(f))`` with ``A(f)`` the DFT of the Jacobian rows and ``S(f)`` the DFT of
the windowed R (a smoothed cross-periodogram of the residuals), on M >= N + L points so that the
circular correlations equal the linear ones at every lag the window keeps: O(N log N) rather than
O(N L).
"""

from __future__ import annotations

import numpy as np


def fft_length(n: int) -> int:
    """The smallest power of two >= n."""
    return 1 << max(int(n - 1).bit_length(), 1)


def autocovariance(v: np.ndarray, lags: int) -> np.ndarray:
    """(lags + 1, C, C): R[k] = 1/N sum_m v_m v_{m+k}^T of residuals v (N, C), the biased estimate."""
    n = v.shape[0]
    m = fft_length(n + lags + 1)
    V = np.fft.rfft(v, n=m, axis=0)                                   # (m/2+1, C)
    cross = np.fft.irfft(np.conj(V)[:, :, None] * V[:, None, :], n=m, axis=0)   # [k, c, d] = sum v_c(m) v_d(m+k)
    return cross[:lags + 1] / n


def bartlett(lags: int) -> np.ndarray:
    """(lags + 1,) the Bartlett window 1 - k / (lags + 1)."""
    return 1.0 - np.arange(lags + 1) / (lags + 1.0)


def meat(A: np.ndarray, R: np.ndarray, window: np.ndarray) -> np.ndarray:
    """sum_i sum_j A_i^T (w R)(j - i) A_j for A (N, C, p), R (L+1, C, C), window w (L+1,), with
    R(-k) = R(k)^T; by FFTs (module doc)."""
    n, c, p = A.shape
    lags = R.shape[0] - 1
    m = fft_length(n + lags + 1)
    r = np.zeros((m, c, c))
    r[:lags + 1] = window[:, None, None] * R
    if lags > 0:
        r[m - lags:] = (window[1:, None, None] * np.transpose(R[1:], (0, 2, 1)))[::-1]
    S = np.fft.fft(r, axis=0)                                         # (m, C, C)
    Af = np.fft.fft(A, n=m, axis=0)                                   # (m, C, p)
    T = np.einsum("fcd,fdq->fcq", S, np.conj(Af))                     # S conj(A)
    out = np.einsum("fcp,fcq->pq", Af, T).real / m
    return 0.5 * (out + out.T)


def meat_direct(A: np.ndarray, R: np.ndarray, window: np.ndarray) -> np.ndarray:
    """:func:`meat` by the lag sums (O(N L): for the tests)."""
    n = A.shape[0]
    out = np.einsum("icp,cd,idq->pq", A, window[0] * R[0], A)
    for k in range(1, R.shape[0]):
        if k >= n:
            break
        T = np.einsum("icp,cd,idq->pq", A[:-k], window[k] * R[k], A[k:])
        out += T + T.T
    return out


DECAYED = 0.1          # the residual autocorrelation the lag rule waits for
LAG_FACTOR = 4         # the lag: this many times the lag at which it has decayed to DECAYED
MAX_SHARE = 0.25       # at most this share of the samples


def choose_lag(res_w: np.ndarray, shortest: int) -> int:
    """The lag of the Bartlett window: LAG_FACTOR times the first lag k at which the autocorrelation
    R_cc(k) / R_cc(0) of every component c is below DECAYED (Bartlett's taper underestimates the sum of
    an exponentially correlated sequence by about (correlation time) / L: 4 times the 0.1 point is about
    9 correlation times, an 11 % shortfall), at least ``shortest``, at most MAX_SHARE of the samples."""
    n = res_w.shape[0]
    longest = max(int(MAX_SHARE * n), 1)
    R = autocovariance(res_w, longest)
    r0 = np.diagonal(R[0]).copy()
    live = r0 > 0.0
    if not live.any():
        return max(min(shortest, longest), 1)
    rho = np.diagonal(R, axis1=1, axis2=2)[:, live] / r0[live]
    below = np.all(np.abs(rho) < DECAYED, axis=1)
    k = int(np.argmax(below)) if below.any() else longest
    return int(min(max(LAG_FACTOR * k, shortest, 1), longest))


def colored_covariance(J: np.ndarray, res_w: np.ndarray, Hi: np.ndarray, d: np.ndarray, lags: int) -> np.ndarray:
    """The coloured-residual covariance (module doc) of the fit with weighted Jacobian J (N, C, p) and
    weighted residuals res_w (N, C), the autocorrelation to ``lags``; Hi, d: the inverse information of
    the unit-column Jacobian J / d."""
    A = J / d
    R = autocovariance(res_w, lags)
    return Hi @ meat(A, R, bartlett(lags)) @ Hi / np.outer(d, d)
