"""The identification's figure: measured against fitted values of every component (forces and
moments over alpha for a wind tunnel, specific force and angular acceleration over time for a
flight), with the residuals below each (matplotlib Agg, written atomically)."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from ..files import atomic_write
from .report import UNITS

MEASURED = "#000000"
FITTED = "#ff7f0e"
RESIDUAL = "#1f77b4"
DPI = 100


def write_fit_png(path: str | Path, x: np.ndarray, xlabel: str, components: tuple[str, ...], measured: np.ndarray,
                  fitted: np.ndarray, title: str, lines: bool = False) -> dict[str, tuple[int, int, int, int]]:
    """Write the figure; return each panel's box in the PNG's pixels, (left, top, right, bottom), keyed
    ``"<component>"`` and ``"<component> residual"`` (the tests look at the pixels inside them)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    ncol = 3
    nblock = (len(components) + ncol - 1) // ncol
    fig, axes = plt.subplots(2 * nblock, ncol, figsize=(15, 4.2 * nblock + 0.6), squeeze=False,
                             gridspec_kw={"height_ratios": [2.2, 1.0] * nblock}, sharex=True)
    order = np.argsort(x, kind="stable") if lines else np.arange(x.size)
    for k, c in enumerate(components):
        top, bottom = axes[2 * (k // ncol), k % ncol], axes[2 * (k // ncol) + 1, k % ncol]
        y, f = measured[:, k], fitted[:, k]
        if lines:
            top.plot(x[order], y[order], color=MEASURED, lw=1.6, label="measured")
            top.plot(x[order], f[order], color=FITTED, lw=1.0, label="fitted")
            bottom.plot(x[order], (y - f)[order], color=RESIDUAL, lw=0.8)
        else:
            top.scatter(x, y, s=22, facecolors="none", edgecolors=MEASURED, linewidths=0.8, label="measured")
            top.scatter(x, f, s=7, color=FITTED, label="fitted")
            bottom.scatter(x, y - f, s=6, color=RESIDUAL)
        unit = UNITS.get(c, "")
        top.set_title(c, fontsize=10)
        top.set_ylabel(f"{c} ({unit})", fontsize=8)
        bottom.set_ylabel(f"residual ({unit})", fontsize=8)
        bottom.axhline(0.0, color="#888888", lw=0.6)
        for ax in (top, bottom):
            ax.tick_params(labelsize=7)
            ax.grid(True, lw=0.3, alpha=0.5)
        if k == 0:
            top.legend(fontsize=7, loc="best")
        if k // ncol == nblock - 1:
            bottom.set_xlabel(xlabel, fontsize=8)
    for k in range(len(components), nblock * ncol):
        axes[2 * (k // ncol), k % ncol].set_visible(False)
        axes[2 * (k // ncol) + 1, k % ncol].set_visible(False)
    fig.suptitle(title, fontsize=10)
    fig.tight_layout()
    H = fig.bbox.height * DPI / fig.dpi
    boxes = {}
    for k, c in enumerate(components):
        for ax, key in ((axes[2 * (k // ncol), k % ncol], c), (axes[2 * (k // ncol) + 1, k % ncol], f"{c} residual")):
            b = ax.get_window_extent().transformed(fig.dpi_scale_trans.inverted())
            boxes[key] = (int(round(b.x0 * DPI)), int(round(H - b.y1 * DPI)), int(round(b.x1 * DPI)),
                          int(round(H - b.y0 * DPI)))
    try:
        atomic_write(path, lambda tmp: fig.savefig(tmp, format="png", dpi=DPI))
    finally:
        plt.close(fig)
    return boxes
