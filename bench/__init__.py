"""Benchmarks: `python -m bench` (see bench/README.md).

Small shared helpers: summary statistics over repeats and side-by-side (round-robin) timing, so
that on a noisy machine every compared pair is measured interleaved in the same run.
"""

from __future__ import annotations

import statistics
import time
from collections.abc import Callable, Mapping
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
RESULTS = ROOT / "bench" / "results"


def summary(xs: list[float]) -> dict[str, float]:
    """Median, min, max, quartiles and count of a list of measurements."""
    xs = sorted(float(x) for x in xs)
    if not xs:
        return {"median": float("nan"), "min": float("nan"), "max": float("nan"), "n": 0}
    q = statistics.quantiles(xs, n=4, method="inclusive") if len(xs) >= 2 else [xs[0], xs[0], xs[0]]
    return {"median": statistics.median(xs), "min": xs[0], "max": xs[-1], "q1": q[0], "q3": q[2], "n": len(xs)}


def ratio_summary(num: list[float], den: list[float]) -> dict[str, float]:
    """num/den: ratio of the medians, and min/max of the per-repeat (paired, interleaved) ratios."""
    r = [a / b for a, b in zip(num, den) if b > 0]
    s = summary(r)
    mn, md = summary(num)["median"], summary(den)["median"]
    return {"ratio_of_medians": mn / md if md > 0 else float("nan"), "paired_min": s["min"],
            "paired_max": s["max"], "paired_median": s["median"], "n": s["n"]}


def round_robin(tasks: Mapping[str, Callable[[], object]], repeats: int,
                warmup: bool = True) -> dict[str, list[object]]:
    """Run every task once per round, `repeats` rounds, interleaved (A B C A B C ...).

    Each task returns its own measurement (a dict or a float); the lists are returned by name.
    """
    if warmup:
        for fn in tasks.values():
            fn()
    out: dict[str, list[object]] = {k: [] for k in tasks}
    for _ in range(repeats):
        for k, fn in tasks.items():
            out[k].append(fn())
    return out


def timed(fn: Callable[[], object]) -> dict[str, float]:
    """Wall (perf_counter) and CPU (process_time) seconds of one call."""
    w0, c0 = time.perf_counter(), time.process_time()
    fn()
    c1, w1 = time.process_time(), time.perf_counter()
    return {"wall_s": w1 - w0, "cpu_s": c1 - c0}


def built_fmu(fmu: Path | None, tmp: Path) -> Path:
    """The FMU given on the command line, or one freshly built from the working tree into ``tmp``."""
    if fmu is not None:
        return fmu
    import sys

    sys.path.insert(0, str(ROOT))
    import build

    return build.build(Path(tmp) / "TailSitter.fmu", verbose=False)
