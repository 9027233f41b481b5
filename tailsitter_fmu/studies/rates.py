"""The success rate of a study and its confidence interval.

A run is a *success* when it completed (status ``ok``) and, if the study collects the figure
``success`` (scenario studies: the flight stayed within ``success_max_position_error``), that figure
is 1.  A run that failed (status ``failed``: the run raised, e.g. a vehicle the checks refuse or a
flight that diverged) is not a success; pending runs are not counted.  For a study without the
``success`` figure the rate is the share of runs that completed.

The interval is Wilson's score interval (Wilson 1927; Brown, Cai and DasGupta, Statist. Sci. 16(2),
2001, who recommend it over the Wald interval p +- z sqrt(p (1 - p) / n), which collapses to a
point at 0 or n successes and undercovers for small n):

    centre = (p + z^2 / 2n) / (1 + z^2 / n),
    half   = z / (1 + z^2 / n) * sqrt(p (1 - p) / n + z^2 / 4n^2),   p = k / n,

inside [0, 1] for every k, of non-zero width at k = 0 and k = n.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

Z95 = 1.959963984540054  # the standard normal's 97.5 % quantile: a two-sided 95 % interval

SUCCESS, UNSUCCESSFUL, FAILED, PENDING = 0, 1, 2, 3  # outcome codes of a run


def wilson_interval(k: int, n: int, z: float = Z95) -> tuple[float, float]:
    """Wilson score interval of a binomial proportion with k successes in n trials."""
    if n <= 0 or not 0 <= k <= n:
        raise ValueError(f"no interval for {k} successes in {n} runs")
    p = k / n
    d = 1.0 + z * z / n
    centre = (p + z * z / (2 * n)) / d
    half = z / d * math.sqrt(p * (1.0 - p) / n + z * z / (4 * n * n))
    lo, hi = max(0.0, centre - half), min(1.0, centre + half)
    return (0.0 if k == 0 else lo), (1.0 if k == n else hi)   # exactly, where the formula rounds


@dataclass(frozen=True)
class Rate:
    k: int  # successes
    n: int  # runs done (successes, unsuccessful and failed runs)
    label: str  # "success" or "completed"

    @property
    def p(self) -> float:
        return self.k / self.n if self.n else math.nan

    @property
    def interval(self) -> tuple[float, float]:
        return wilson_interval(self.k, self.n) if self.n else (math.nan, math.nan)

    def text(self) -> str:
        if not self.n:
            return f"{self.label} rate: no run done"
        lo, hi = self.interval
        return f"{self.label} rate {self.k}/{self.n} = {self.p:.3g} (95 % Wilson interval {lo:.3g} to {hi:.3g})"


def has_success_figure(figures: Sequence[str]) -> bool:
    return "success" in figures


def outcomes(records: Sequence, figures: Sequence[str]) -> np.ndarray:
    """The outcome code of each run (SUCCESS, UNSUCCESSFUL, FAILED, PENDING), in record order."""
    judge = has_success_figure(figures)
    out = np.full(len(records), PENDING, dtype=int)
    for i, r in enumerate(records):
        if r.status == "failed":
            out[i] = FAILED
        elif r.status == "ok":
            ok = not judge or r.figures.get("success") == 1.0
            out[i] = SUCCESS if ok else UNSUCCESSFUL
    return out


def rate_of(codes: np.ndarray, figures: Sequence[str]) -> Rate:
    done = codes != PENDING
    return Rate(int(np.count_nonzero(codes == SUCCESS)), int(np.count_nonzero(done)),
                "success" if has_success_figure(figures) else "completed")


def success_rate(records: Sequence, figures: Sequence[str]) -> Rate:
    return rate_of(outcomes(records, figures), figures)
