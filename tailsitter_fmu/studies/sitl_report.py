"""The summary of a sitl study (a campaign of autopilot flights): how often it lands, against what.

* the success rate (landed upright) with its Wilson 95 % interval, overall and in bins of each varied
  quantity (rates.py; the bins of the summary plot: each distinct value when there are at most 8, else up
  to 8 bins of equal counts);
* how the flights ended (``endings``): landed upright, crashed (by the phase of the crash), not landed by the
  mission's time limit, otherwise not upright, and failed (no figures) by cause, an autopilot that aborted
  named apart from a worker that died;
* ``campaign.png``: the rate against the wind speed and against the wind direction (each flight's own
  steady wind, varied or fixed), and the touchdown points on a map around the mission's landing point;
* the worst flights, each with the command that flies it again (its settings and autopilot parameters
  written beside it in DIR/runs/) and, when its files were kept, the one that replays it in the viewer.

``campaign.md`` holds the same text as the command prints.
"""

from __future__ import annotations

import math
import re
from collections import Counter
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from ..files import atomic_write
from ..flight.phases import phase_name
from ..sitl.config import TIME_LIMIT
from .plot import COLOURS, DPI, _bins
from .rates import FAILED, PENDING, SUCCESS, UNSUCCESSFUL, outcomes, rate_of, wilson_interval

REPORT_MD = "campaign.md"
REPORT_PNG = "campaign.png"
RUNS_DIR = "runs"
WORST = 10


def _setting(study, records, name: str) -> np.ndarray:
    """Each run's value of a setting: varied, else the study's fixed value (its nominal)."""
    if name in study.varied:
        return np.array([r.values.get(name, np.nan) for r in records], dtype=float)
    base = study.kind_impl.inputs(study.computation).get(name, math.nan)
    return np.full(len(records), base)


def binned_rates(x: np.ndarray, codes: np.ndarray) -> list[tuple[float, float, int, int, float, float]]:
    """(low, high, successes, runs, Wilson low, Wilson high) per bin of x over the runs done."""
    done = (codes != PENDING) & np.isfinite(x)
    xd, cd = x[done], codes[done]
    out = []
    for idx in _bins(xd) if xd.size else []:
        k, n = int(np.count_nonzero(cd[idx] == SUCCESS)), int(idx.size)
        lo, hi = wilson_interval(k, n)
        out.append((float(xd[idx].min()), float(xd[idx].max()), k, n, lo, hi))
    return out


def worst(records: Sequence) -> list:
    """The flights that went worst: failed runs, then crashes, then the other unsuccessful ones, then the
    successes farthest from the landing point; each group by touchdown distance (farthest first)."""
    def key(r):  # type: ignore[no-untyped-def]
        f = r.figures or {}
        group = 0 if r.status == "failed" else 1 if f.get("crashed") == 1.0 else 2 if f.get("success") != 1.0 else 3
        d = f.get("touchdown_distance")
        return (group, -(d if d is not None else math.inf), r.index)

    return sorted((r for r in records if r.status != "pending"), key=key)


_CRASH_NOTE = re.compile(r"^crashed at t = \S+ s in ([\w-]+)")
_ABORTS = (("Floating point exception", "the autopilot aborted on a floating-point exception"),
           ("Segmentation fault", "the autopilot crashed on a segmentation fault"))
_SIGNAL = re.compile(r"killed by signal (\d+)")


def failure_cause(error: str | None) -> str:
    """A short cause of a failed flight (no figures) from its error text: an autopilot's abort is named by
    what it printed (``ERROR: Floating point exception``) or the signal that stopped it, anything else by
    its first line (a worker that died: ``task error on the cluster: ...``)."""
    text = (error or "").strip() or "no error recorded"
    if text.startswith(("ArduPilot", "PX4")):
        for key, cause in _ABORTS:
            if key in text:
                return cause
        m = _SIGNAL.search(text.splitlines()[0])
        if m:
            return f"the autopilot was killed by signal {m.group(1)}"
    first = text.splitlines()[0]
    return first if len(first) <= 80 else first[:77] + "..."


def endings(records: Sequence) -> str:
    """How the flights done ended, one line: landed upright; crashed, by phase (``crash_phase``, else the
    note); not landed within the mission's time limit; not upright otherwise; failed, by cause."""
    done = [r for r in records if r.status != "pending"]
    ok = crashed = timed_out = other = 0
    phases: Counter[str] = Counter()
    failed: Counter[str] = Counter()
    for r in done:
        f, note = r.figures or {}, r.note or ""
        if r.status == "failed":
            failed[failure_cause(r.error)] += 1
        elif f.get("success") == 1.0:
            ok += 1
        elif f.get("crashed") == 1.0 or note.startswith("crashed"):
            crashed += 1
            code, m = f.get("crash_phase"), _CRASH_NOTE.match(note)
            phases[phase_name(code) if code is not None else (m.group(1) if m else "unknown")] += 1
        elif note.startswith(TIME_LIMIT):
            timed_out += 1
        else:
            other += 1

    def by(c: Counter[str], what: str) -> str:
        return " (" + ", ".join(f"{n} {what}{k}" for k, n in c.most_common()) + ")" if c else ""

    parts = [f"{ok} landed upright"]
    if crashed:
        parts.append(f"{crashed} crashed" + by(phases, "in "))
    if timed_out:
        parts.append(f"{timed_out} still flying at the time limit")
    if other:
        parts.append(f"{other} not landed upright otherwise")
    if failed:
        parts.append(f"{sum(failed.values())} failed, no figures" + by(failed, ""))
    return f"how the {len(done)} flights ended: " + "; ".join(parts)


def _why(r) -> str:  # type: ignore[no-untyped-def]
    if r.status == "failed":
        return f"failed: {r.error}"
    f = r.figures or {}
    if f.get("success") == 1.0:
        d = f.get("touchdown_distance")
        return "landed upright" + (f", {d:.2f} m from the landing point" if d is not None else "")
    return r.note or "not a success"


def report_lines(study, records: Sequence, out_dir: Path | None = None, n_worst: int = WORST) -> list[str]:
    codes = outcomes(records, study.figures)
    rate = rate_of(codes, study.figures)
    lines = [f"landed upright: {rate.text()}", endings(records)]
    for name in study.varied:
        x = _setting(study, records, name)
        bins = binned_rates(x, codes)
        if len(bins) < 2:
            continue
        lines.append(f"against {name}:")
        for lo, hi, k, n, a, b in bins:
            where = f"{lo:.4g}" if lo == hi else f"{lo:.4g} to {hi:.4g}"
            lines.append(f"  {where:>22}: {k}/{n} = {k / n:.2f} [{a:.2f}, {b:.2f}]")
    bad = [r for r in worst(records) if r.status == "failed" or (r.figures or {}).get("success") != 1.0]
    show = (bad or worst(records)[-1:])[:n_worst]
    if show:
        if bad:
            more = f"; the first {len(show)}" if len(bad) > len(show) else ""
            lines.append(f"the worst flights ({len(bad)} not a success{more}):")
        else:
            lines.append("the flight farthest from the landing point:")
        runs = Path(out_dir) / RUNS_DIR if out_dir is not None else Path(RUNS_DIR)
        for r in show:
            desc = ", ".join(f"{k} = {v:.6g}" for k, v in r.values.items())
            lines.append(f"  {r.id} ({desc or 'nothing varied'}): {_why(r)}")
            if (runs / f"{r.id}.csv").exists():
                logs = [(w, runs / f"{r.id}{x}") for w, x in (("ArduPilot", ".bin"), ("PX4", ".ulg"))
                        if (runs / f"{r.id}{x}").exists()]
                lines.append(f"    replay:    python -m viewer {runs / (r.id + '.csv')}"
                             + "".join(f"   ({w}'s log: {f})" for w, f in logs))
            cmd = runs / f"{r.id}.command"
            if cmd.exists():
                lines.append(f"    fly again: {cmd.read_text(encoding='utf-8').strip()}")
    return lines


def write_replays(study, records: Sequence, out: Path, n_worst: int = WORST) -> None:
    """The settings, autopilot parameters and command that fly each of the worst flights again."""
    show = worst(records)[:n_worst]
    if not show:
        return
    runs = out / RUNS_DIR
    runs.mkdir(exist_ok=True)
    plan = {r.id: r for r in study.plan()}
    tasks = {t.id: t for t in study.tasks([plan[r.id] for r in show if r.id in plan])}
    for r in show:
        t = tasks.get(r.id)
        if t is None:
            continue
        files, command = study.kind_impl.replay(t, runs, r.id)
        for name, text in {**files, f"{r.id}.command": command + "\n"}.items():
            atomic_write(runs / name, lambda tmp, text=text: Path(tmp).write_text(text, encoding="utf-8"))


def write_report(study, out: Path, records: Sequence, plot: bool = True) -> dict[str, Path]:
    write_replays(study, records, out)
    lines = report_lines(study, records, out)
    text = f"# {study.name}: {len(records)} flights\n\n" + "\n".join(f"    {ln}" for ln in lines) + "\n"
    atomic_write(out / REPORT_MD, lambda tmp: Path(tmp).write_text(text, encoding="utf-8"))
    files = {"campaign": out / REPORT_MD}
    if plot:
        write_campaign_png(study, records, out / REPORT_PNG)
        files["campaign_png"] = out / REPORT_PNG
    return files


def write_campaign_png(study, records: Sequence, path: Path) -> None:
    """Success against the wind speed and the wind direction; the touchdown points around the landing point."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    codes = outcomes(records, study.figures)
    rate = rate_of(codes, study.figures)
    fig, axes = plt.subplots(1, 3, figsize=(14.0, 4.4), dpi=DPI)
    for ax, name, unit in ((axes[0], "wind.speed", "m/s"), (axes[1], "wind.from_deg", "deg")):
        x = _setting(study, records, name)
        for lo, hi, k, n, a, b in binned_rates(x, codes):
            xm = 0.5 * (lo + hi)
            p = k / n
            ax.errorbar([xm], [p], yerr=[[p - a], [b - p]], xerr=[[xm - lo], [hi - xm]], fmt="o", color="k", ms=5,
                        capsize=3)
            ax.annotate(f"{k}/{n}", (xm, p), textcoords="offset points", xytext=(4, 6), fontsize=7)
        if rate.n:
            ax.axhline(rate.p, color="#888888", lw=1, ls="--")
        ax.set_ylim(-0.05, 1.08)
        ax.set_xlabel(f"{name} ({unit})" + ("" if name in study.varied else ": fixed"))
        ax.set_ylabel("landed upright (95 % Wilson)")
        ax.grid(alpha=0.3)
        if name == "wind.from_deg":
            ax.set_xlim(-10, 370)
            ax.set_xticks(range(0, 361, 90))
    ax = axes[2]
    n_e = [(r.figures.get("touchdown_n"), r.figures.get("touchdown_e"), c) for r, c in zip(records, codes)
           if r.status == "ok" and r.figures and r.figures.get("touchdown_n") is not None]
    reach = 1.0
    for code, label in ((SUCCESS, "landed upright"), (UNSUCCESSFUL, "crashed or not upright")):
        pts = np.array([(e, n) for n, e, c in n_e if c == code], dtype=float).reshape(-1, 2)
        if pts.size:
            ax.plot(pts[:, 0], pts[:, 1], "o" if code == SUCCESS else "x", color=COLOURS[code], ms=4, ls="none",
                    label=f"{label} ({len(pts)})")
            reach = max(reach, float(np.abs(pts).max()))
    for rad in (1.0, 5.0):
        t = np.linspace(0, 2 * np.pi, 100)
        ax.plot(rad * np.cos(t), rad * np.sin(t), color="#bbbbbb", lw=0.8)
    ax.plot([0], [0], "+", color="k", ms=12, mew=2, label="landing point")
    lim = 1.1 * reach
    ax.set_xlim(-lim, lim)
    ax.set_ylim(-lim, lim)
    ax.set_aspect("equal")
    ax.set_xlabel("east of the landing point (m)")
    ax.set_ylabel("north (m)")
    ax.set_title("touchdown points (circles: 1 m, 5 m)", fontsize=9)
    ax.legend(fontsize=7, loc="upper right")
    ax.grid(alpha=0.3)
    failed = int(np.count_nonzero(codes == FAILED))
    fig.suptitle(f"{study.name}: {rate.text()}" + (f"; {failed} failed (no figures)" if failed else ""), fontsize=10)
    fig.tight_layout()
    try:
        atomic_write(path, lambda tmp: fig.savefig(tmp, format="png", dpi=DPI))
    finally:
        plt.close(fig)
