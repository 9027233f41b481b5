"""uPlot time-series helpers: decimated signals with a vertical cursor at the current time.

The cursor is one extra series that is NaN everywhere except at two points inserted at the cursor
time (at the bottom and the top of the data range); the signals are interpolated at the inserted
points, so their curves are unchanged.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

FloatArray = npt.NDArray[np.float64]
PALETTE = ("#1f77b4", "#d62728", "#2ca02c", "#ff7f0e", "#9467bd", "#8c564b")


@dataclass
class CursorPlot:
    """The arrays of one plot (x, series...) and how to place the cursor."""

    x: FloatArray
    ys: list[FloatArray]
    lo: float
    hi: float

    @classmethod
    def make(cls, x: FloatArray, ys: Sequence[FloatArray]) -> "CursorPlot":
        finite = [y[np.isfinite(y)] for y in ys]
        vals = np.concatenate(finite) if finite else np.zeros(0)
        if vals.size == 0:
            lo, hi = -1.0, 1.0
        else:
            lo, hi = float(vals.min()), float(vals.max())
            if hi - lo < 1e-9:
                lo, hi = lo - 1.0, hi + 1.0
        return cls(np.asarray(x, dtype=np.float64), [np.asarray(y, dtype=np.float64) for y in ys], lo, hi)

    def data(self, t: float | None) -> tuple[FloatArray, ...]:
        """(x, y1..yk, cursor) arrays for uPlot with the cursor at ``t`` (None: no cursor)."""
        x = self.x
        if t is None or x.size == 0:
            cur = np.full_like(x, np.nan)
            return (x, *self.ys, cur)
        tc = float(np.clip(t, x[0], x[-1]))
        k = int(np.searchsorted(x, tc, side="left"))
        xx = np.concatenate([x[:k], [tc, tc], x[k:]])
        ys = []
        for y in self.ys:
            v = float(np.interp(tc, x, y))
            ys.append(np.concatenate([y[:k], [v, v], y[k:]]))
        cur = np.full_like(xx, np.nan)
        cur[k] = self.lo
        cur[k + 1] = self.hi
        return (xx, *ys, cur)


def series_config(x_label: str, labels: Sequence[str], cursor_label: str = "now") -> tuple[dict, ...]:
    """uPlot series options: x, one coloured line per label, and the cursor line."""
    out: list[dict] = [{"label": x_label}]
    for i, lab in enumerate(labels):
        out.append({"label": lab, "stroke": PALETTE[i % len(PALETTE)], "width": 1.5, "spanGaps": True})
    out.append({"label": cursor_label, "stroke": "#000000", "width": 1.0, "points": {"show": False}})
    return tuple(out)
