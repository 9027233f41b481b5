"""The summary plot of a study (matplotlib Agg, written atomically).

Every summary's title gives the success rate with its 95 % Wilson interval (rates.py).

* a pure grid over two quantities: one heat map per figure, failed runs crossed out (a success map);
* a pure grid over one quantity: each figure against it, failed runs marked;
* anything random (a Monte Carlo) or a grid over three or more quantities: "which quantity breaks
  it": the first row is the success rate, overall with its interval, then in bins of each varied
  quantity (rate and interval per bin, failed and unsuccessful runs marked under the axis); each
  further row is a figure: its histogram, then the figure against each varied quantity (successful
  runs blue, completed but unsuccessful orange, failed runs, which have no figures, red crosses under
  the points).

:func:`write_summary_png` returns where each panel is in the PNG (pixel boxes), for the tests.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..files import atomic_write
from .rates import FAILED, PENDING, SUCCESS, UNSUCCESSFUL, Rate, outcomes, rate_of, wilson_interval

DPI = 110
COLOURS = {SUCCESS: "#1f77b4", UNSUCCESSFUL: "#ff7f0e", FAILED: "#d62728"}  # blue, orange, red
CI_COLOUR = "#000000"
RATE_YLIM = (-0.12, 1.08)  # the rate panels' fixed y range: markers of failed runs go under 0
MARK_Y = -0.06  # where failed and unsuccessful runs are marked in the rate panels
MAX_BINS = 8



@dataclass(frozen=True)
class Panel:
    """Where a panel is in the PNG: its axes box in image pixels (y down) and its data limits."""

    x0: int
    y0: int
    x1: int
    y1: int
    xlim: tuple[float, float]
    ylim: tuple[float, float]

    def pixel(self, x: float, y: float) -> tuple[float, float]:
        """Image pixel (column, row) of the data point (x, y) (linear axes)."""
        u = (x - self.xlim[0]) / (self.xlim[1] - self.xlim[0])
        v = (y - self.ylim[0]) / (self.ylim[1] - self.ylim[0])
        return self.x0 + u * (self.x1 - self.x0), self.y1 - v * (self.y1 - self.y0)


def _figure_values(records: Sequence, name: str) -> np.ndarray:
    return np.array([r.figures.get(name) if r.status == "ok" and r.figures.get(name) is not None else np.nan
                     for r in records], dtype=float)


def _title(study, records, rate: Rate) -> str:
    n_ok = sum(r.status == "ok" for r in records)
    n_f = sum(r.status == "failed" for r in records)
    n_p = sum(r.status == "pending" for r in records)
    t = f"{study.name} ({study.kind}): {len(records)} runs, {n_ok} ok, {n_f} failed"
    return t + (f", {n_p} pending" if n_p else "") + "\n" + rate.text()


def write_summary_png(study, records: Sequence, path: str | Path) -> dict[str, Panel]:
    """Write the summary of ``records`` (a study's runs, in plan order) to ``path``; returns where
    each panel is, by name (``rate``, ``rate:<varied>``, ``hist:<figure>``, ``<figure>:<varied>``
    for a Monte Carlo; ``<figure>`` for the other layouts)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    codes = outcomes(records, study.figures)
    rate = rate_of(codes, study.figures)
    grid = study.grid_axes
    bottom = 0.0  # inches kept under the panels for a legend
    if not study.is_random and len(grid) == 2:
        fig, panels = _heat_maps(plt, study, records, list(study.figures))
    elif not study.is_random and len(grid) == 1:
        fig, panels = _lines(plt, study, records, codes, list(study.figures))
    elif not study.vary:
        fig, panels = _bars(plt, records, list(study.figures))
    else:
        fig, panels = _against_varied(plt, study, records, codes, rate)
        bottom = 0.35
    fig.suptitle(_title(study, records, rate), fontsize=10)
    h = fig.get_size_inches()[1]
    fig.tight_layout(rect=(0.0, bottom / h, 1.0, 1.0 - 0.45 / h))
    try:
        fig.canvas.draw()
        height = fig.canvas.get_width_height()[1]
        boxes: dict[str, Panel] = {}
        for name, ax in panels.items():
            b = ax.get_window_extent()
            boxes[name] = Panel(int(round(b.x0)), int(round(height - b.y1)), int(round(b.x1)), int(round(height - b.y0)),
                                tuple(map(float, ax.get_xlim())), tuple(map(float, ax.get_ylim())))
        atomic_write(path, lambda tmp: fig.savefig(tmp, format="png", dpi=DPI))
    finally:
        plt.close(fig)
    return boxes


def _grid_of(plt, n: int, width: float = 4.6, height: float = 3.8):  # type: ignore[no-untyped-def]
    ncols = min(3, max(1, n))
    nrows = max(1, math.ceil(n / ncols))
    fig, axes = plt.subplots(nrows, ncols, figsize=(width * ncols, height * nrows), squeeze=False, dpi=DPI)
    for k in range(n, nrows * ncols):
        axes.flat[k].set_visible(False)
    return fig, axes


# --- a Monte Carlo: the success rate and the figures against each varied quantity --------------------

def _bins(x: np.ndarray) -> list[np.ndarray]:
    """Index sets of the runs in each bin of x: each distinct value when there are few, else up to
    MAX_BINS bins of equal counts (quantiles), about 12 runs or more each."""
    order = np.argsort(x, kind="stable")
    u = np.unique(x)
    if u.size <= MAX_BINS:
        return [np.flatnonzero(x == v) for v in u]
    nb = int(np.clip(round(x.size / 12), 2, MAX_BINS))
    return [idx for idx in np.array_split(order, nb) if idx.size]


def _mark_runs(ax, x: np.ndarray, codes: np.ndarray, y: float) -> None:
    for code, marker in ((UNSUCCESSFUL, "x"), (FAILED, "x")):
        sel = codes == code
        if sel.any():
            ax.plot(x[sel], np.full(sel.sum(), y), marker, color=COLOURS[code], ms=5, mew=1.5, ls="none")


def _rate_panel(ax, rate: Rate) -> None:
    if rate.n:
        lo, hi = rate.interval
        ax.errorbar([0.0], [rate.p], yerr=[[rate.p - lo], [hi - rate.p]], fmt="o", color=CI_COLOUR, ms=6,
                    capsize=8, elinewidth=2.5, capthick=2.5)
        ax.text(0.35, min(0.8, max(0.2, rate.p)), f"{rate.k}/{rate.n}\n= {rate.p:.3g}\n[{lo:.3g}, {hi:.3g}]",
                va="center", fontsize=8)
    else:
        ax.text(0.0, 0.5, "no run done", ha="center", va="center", fontsize=8)
    ax.set_xlim(-1.0, 1.6)
    ax.set_xticks([])
    ax.set_ylim(*RATE_YLIM)
    ax.set_ylabel(f"{rate.label} rate", fontsize=8)
    ax.set_title(f"{rate.label} rate (95 % Wilson)", fontsize=9)
    ax.grid(axis="y", alpha=0.3)


def _binned_rate_panel(ax, x: np.ndarray, codes: np.ndarray, rate: Rate, name: str) -> None:
    done = codes != PENDING
    xd, cd = x[done], codes[done]
    for idx in _bins(xd) if xd.size else []:
        k, n = int(np.count_nonzero(cd[idx] == SUCCESS)), idx.size
        lo, hi = wilson_interval(k, n)
        p = k / n
        xm = float(np.mean(xd[idx]))
        ax.errorbar([xm], [p], yerr=[[p - lo], [hi - p]], fmt="o", color=CI_COLOUR, ms=4, capsize=3, elinewidth=1.2)
    if rate.n:
        ax.axhline(rate.p, color="#888888", lw=1, ls="--")
    _mark_runs(ax, xd, cd, MARK_Y)
    ax.set_ylim(*RATE_YLIM)
    ax.set_title(f"{rate.label} rate vs {name}", fontsize=9)
    ax.grid(alpha=0.3)


def _scatter_panel(ax, x: np.ndarray, y: np.ndarray, codes: np.ndarray) -> None:
    finite = np.isfinite(y)
    for code in (SUCCESS, UNSUCCESSFUL):
        sel = (codes == code) & finite
        if sel.any():
            ax.plot(x[sel], y[sel], "o", color=COLOURS[code], ms=3, alpha=0.8, ls="none")
    lo, hi = (float(np.min(y[finite])), float(np.max(y[finite]))) if finite.any() else (0.0, 1.0)
    span = hi - lo if hi > lo else max(1.0, abs(hi))
    under = lo - 0.08 * span
    sel = codes == FAILED
    if sel.any():
        ax.plot(x[sel], np.full(sel.sum(), under), "x", color=COLOURS[FAILED], ms=5, mew=1.5, ls="none")
    ax.set_ylim(under - 0.06 * span, hi + 0.06 * span)
    ax.grid(alpha=0.3)


def _histogram_panel(ax, y: np.ndarray, name: str) -> None:
    y = y[np.isfinite(y)]
    if y.size:
        bins = 1 if np.ptp(y) == 0 else min(40, max(5, int(np.sqrt(y.size)) + 1))
        ax.hist(y, bins=bins, color=COLOURS[SUCCESS], alpha=0.8)
        ax.axvline(float(np.mean(y)), color="k", lw=1, ls="--", label=f"mean {np.mean(y):.4g}")
        ax.legend(fontsize=7)
    else:
        ax.text(0.5, 0.5, "no successful run", ha="center", va="center", transform=ax.transAxes)
    ax.set_title(f"{name} (n = {y.size})", fontsize=9)
    ax.set_ylabel(name, fontsize=8)


def _against_varied(plt, study, records, codes: np.ndarray, rate: Rate):  # type: ignore[no-untyped-def]
    names = list(study.varied)
    others = [f for f in study.figures if f != "success"]
    nrows, ncols = 1 + len(others), 1 + len(names)
    fig, axes = plt.subplots(nrows, ncols, figsize=(2.7 * ncols, 2.2 * nrows + 0.6), squeeze=False, dpi=DPI)
    panels = {"rate": axes[0, 0]}
    _rate_panel(axes[0, 0], rate)
    xs = {n: np.array([r.values.get(n, np.nan) for r in records], dtype=float) for n in names}
    for j, name in enumerate(names, start=1):
        _binned_rate_panel(axes[0, j], xs[name], codes, rate, name)
        panels[f"rate:{name}"] = axes[0, j]
    for i, fname in enumerate(others, start=1):
        y = _figure_values(records, fname)
        _histogram_panel(axes[i, 0], y, fname)
        panels[f"hist:{fname}"] = axes[i, 0]
        for j, name in enumerate(names, start=1):
            _scatter_panel(axes[i, j], xs[name], y, codes)
            panels[f"{fname}:{name}"] = axes[i, j]
    from matplotlib.ticker import MaxNLocator

    for j, name in enumerate(names, start=1):
        axes[-1, j].set_xlabel(name, fontsize=8)
        for i in range(nrows):
            axes[i, j].tick_params(labelsize=7)
            axes[i, j].xaxis.set_major_locator(MaxNLocator(4))
    handles = [plt.Line2D([], [], color=COLOURS[SUCCESS], marker="o", ls="none", label="success"),
               plt.Line2D([], [], color=COLOURS[UNSUCCESSFUL], marker="x", ls="none", label="completed, not a success"),
               plt.Line2D([], [], color=COLOURS[FAILED], marker="x", ls="none", label="failed (no figures)"),
               plt.Line2D([], [], color=CI_COLOUR, marker="o", label="rate, 95 % Wilson interval")]
    fig.legend(handles=handles, loc="lower center", ncol=4, fontsize=8, frameon=False)
    return fig, panels


# --- grids -------------------------------------------------------------------------------------------

def _heat_maps(plt, study, records, figs):  # type: ignore[no-untyped-def]
    fig, axes = _grid_of(plt, len(figs))
    ax_x, ax_y = study.grid_axes[1], study.grid_axes[0]  # plan order: the first axis varies slowest
    xs = sorted(set(r.values[ax_x.name] for r in records))
    ys = sorted(set(r.values[ax_y.name] for r in records))
    ix = {v: i for i, v in enumerate(xs)}
    iy = {v: i for i, v in enumerate(ys)}
    status = np.zeros((len(ys), len(xs)), dtype=int)  # 0 ok, 1 failed, 2 pending
    for r in records:
        status[iy[r.values[ax_y.name]], ix[r.values[ax_x.name]]] = {"ok": 0, "failed": 1}.get(r.status, 2)
    panels = {}
    for ax, name in zip(axes.flat, figs):
        z = np.full((len(ys), len(xs)), np.nan)
        for r, v in zip(records, _figure_values(records, name)):
            z[iy[r.values[ax_y.name]], ix[r.values[ax_x.name]]] = v
        im = ax.imshow(np.ma.masked_invalid(z), origin="lower", aspect="auto", cmap="viridis",
                       extent=(-0.5, len(xs) - 0.5, -0.5, len(ys) - 0.5))
        fig.colorbar(im, ax=ax, shrink=0.85)
        fy, fx = np.nonzero(status == 1)
        if fx.size:
            ax.plot(fx, fy, "x", color="red", ms=8, mew=2, label="failed")
            ax.legend(loc="upper right", fontsize=7)
        _ticks(ax.set_xticks, ax.set_xticklabels, xs)
        _ticks(ax.set_yticks, ax.set_yticklabels, ys)
        ax.set_xlabel(ax_x.name)
        ax.set_ylabel(ax_y.name)
        ax.set_title(name, fontsize=9)
        panels[name] = ax
    return fig, panels


def _ticks(set_ticks, set_labels, values) -> None:
    step = max(1, math.ceil(len(values) / 8))
    idx = list(range(0, len(values), step))
    set_ticks(idx)
    set_labels([f"{values[i]:.4g}" for i in idx], fontsize=7)


def _lines(plt, study, records, codes: np.ndarray, figs):  # type: ignore[no-untyped-def]
    fig, axes = _grid_of(plt, len(figs))
    name_x = study.grid_axes[0].name
    x = np.array([r.values[name_x] for r in records])
    order = np.argsort(x)
    panels = {}
    for ax, name in zip(axes.flat, figs):
        y = _figure_values(records, name)
        ax.plot(x[order], y[order], "o-", ms=3, color=COLOURS[SUCCESS])
        ok = np.isfinite(y)
        base = np.nanmin(y) if ok.any() else 0.0
        for code, label in ((UNSUCCESSFUL, "not a success"), (FAILED, "failed")):
            sel = codes == code
            if sel.any():
                yy = y[sel] if code == UNSUCCESSFUL else np.full(sel.sum(), base)
                ax.plot(x[sel], yy, "x", color=COLOURS[code], ms=7, mew=2, ls="none", label=label)
        if np.isin(codes, (UNSUCCESSFUL, FAILED)).any():
            ax.legend(fontsize=7)
        ax.set_xlabel(name_x)
        ax.set_title(name, fontsize=9)
        ax.grid(alpha=0.3)
        panels[name] = ax
    return fig, panels


def _bars(plt, records, figs):  # type: ignore[no-untyped-def]
    fig, axes = _grid_of(plt, len(figs))
    panels = {}
    for ax, name in zip(axes.flat, figs):
        y = _figure_values(records, name)
        ax.bar(range(y.size), np.nan_to_num(y))
        ax.set_title(name, fontsize=9)
        panels[name] = ax
    return fig, panels
