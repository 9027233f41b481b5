"""Polyline decimation that keeps the endpoints and the shape with a bounded point count.

Greedy Ramer-Douglas-Peucker: start from the two endpoints and repeatedly insert the point that
deviates most from the current polyline, until ``max_points`` are kept or every remaining point is
within ``tolerance`` of it.  Cost is O(n log n) for typical flights.
"""

from __future__ import annotations

import heapq

import numpy as np
import numpy.typing as npt


def _farthest(points: npt.NDArray[np.float64], i: int, j: int) -> tuple[float, int]:
    """Largest distance of points[i+1:j] from the segment points[i]-points[j], and its index."""
    if j - i < 2:
        return 0.0, -1
    a = points[i]
    b = points[j]
    seg = points[i + 1:j] - a
    ab = b - a
    L2 = float(ab @ ab)
    if L2 > 0.0:
        s = np.clip(seg @ ab / L2, 0.0, 1.0)
        d = seg - s[:, None] * ab
    else:
        d = seg
    dist2 = np.einsum("ij,ij->i", d, d)
    k = int(np.argmax(dist2))
    return float(np.sqrt(dist2[k])), i + 1 + k


def decimate_indices(points: npt.ArrayLike, max_points: int = 3000, tolerance: float = 0.0) -> npt.NDArray[np.int64]:
    """Sorted indices of the kept points: always the first and the last, at most ``max_points``."""
    p = np.asarray(points, dtype=np.float64)
    if p.ndim != 2:
        raise ValueError("points must have shape (N, D)")
    n = p.shape[0]
    if max_points < 2:
        raise ValueError("max_points must be >= 2")
    if n <= max_points:
        return np.arange(n, dtype=np.int64)
    kept = {0, n - 1}
    heap: list[tuple[float, int, int, int]] = []
    d, k = _farthest(p, 0, n - 1)
    if k >= 0:
        heap.append((-d, k, 0, n - 1))
    while heap and len(kept) < max_points:
        negd, k, i, j = heapq.heappop(heap)
        if -negd <= tolerance:
            break
        kept.add(k)
        for a, b in ((i, k), (k, j)):
            d, m = _farthest(p, a, b)
            if m >= 0:
                heapq.heappush(heap, (-d, m, a, b))
    return np.array(sorted(kept), dtype=np.int64)


def decimate(points: npt.ArrayLike, max_points: int = 3000, tolerance: float = 0.0) -> npt.NDArray[np.float64]:
    """The decimated polyline itself (see :func:`decimate_indices`)."""
    p = np.asarray(points, dtype=np.float64)
    return p[decimate_indices(p, max_points, tolerance)]


def uniform_indices(n: int, max_points: int) -> npt.NDArray[np.int64]:
    """Evenly spread indices including both ends (for time-series plots)."""
    if n <= max_points:
        return np.arange(n, dtype=np.int64)
    return np.unique(np.round(np.linspace(0, n - 1, max_points)).astype(np.int64))
