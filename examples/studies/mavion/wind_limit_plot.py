"""The wind-limit figure of docs/sitl.md ("Up to what wind does it land?").

Top: the landing rate of a sitl study against the steady wind speed (the study's journal runs.jsonl, e.g. of
wind_limit.toml), with Wilson 95 % intervals.  Bottom: the elevon deflection phi-trim needs to hold
the vehicle still in that wind (level flight at an airspeed equal to the wind, Theorem VII.1), with the
default lift slope and with Cla lowered to pi, against delta_max, and the size of light Dryden gusts at
the turbulence height of a SITL flight.  Prints both as Markdown tables.

    python examples/studies/mavion/wind_limit_plot.py /tmp/wind_limit/runs.jsonl --out docs/sitl-wind-limit.png
"""

from __future__ import annotations

import argparse
import json
import math
from pathlib import Path

import numpy as np

from tailsitter_fmu import trim
from tailsitter_fmu.flight import turbulence
from tailsitter_fmu.studies.rates import wilson_interval

TURBULENCE_HEIGHT = 15.0  # m: [sitl] turbulence_height's default (docs/sitl.md, Wind and turbulence)


def rates(journal: Path, key: str = "wind.speed") -> list[tuple[float, int, int]]:
    """(value, landed, flights) per value of ``key`` from a study's journal (runs.jsonl; read while it runs too):
    a flight that finished counts, landed when its status is ok and its ``success`` figure 1 (a failed run
    is a flight that did not land, as in the study's own summary)."""
    last: dict[str, dict] = {}
    lines = journal.read_text().splitlines()
    for line in lines[1:]:  # the first line is the journal's header
        if line.strip():
            rec = json.loads(line)
            last[rec["id"]] = rec
    by: dict[float, list[int]] = {}
    for rec in last.values():
        if rec["status"] not in ("ok", "failed"):
            continue
        ok = rec["status"] == "ok" and (rec.get("figures") or {}).get("success") == 1.0
        by.setdefault(float(rec["values"][key]), []).append(int(ok))
    return [(v, sum(s), len(s)) for v, s in sorted(by.items())]


def hover_trim(params: dict[str, float] | None) -> tuple[np.ndarray, np.ndarray, np.ndarray, float]:
    """phi-trim from hover down to theta = 20 deg: airspeed, |delta| (deg), theta (deg), delta_max (deg)."""
    r = trim.envelope(20.0, 90.0, 1401, params)
    order = np.argsort(r.airspeed)
    return (r.airspeed[order], np.degrees(np.abs(r.delta[order])), np.degrees(r.point_theta[order]),
            math.degrees(r.delta_max))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("journal", type=Path, help="runs.jsonl of the wind-limit study")
    ap.add_argument("--out", type=Path, help="the PNG to write")
    args = ap.parse_args()

    rows = rates(args.journal)
    print("| wind (m/s) | landed | rate | Wilson 95 % |\n|---|---|---|---|")
    for v, k, n in rows:
        lo, hi = wilson_interval(k, n)
        print(f"| {v:g} | {k}/{n} | {k / n:.2f} | {lo:.2f} to {hi:.2f} |")

    su, _, sw = turbulence.intensities(TURBULENCE_HEIGHT, turbulence.Dryden.named("light"))
    su, sw = float(su), float(sw)
    cases = {"Cla = 2 pi (default)": None, "Cla = pi": {"Cla": math.pi}}
    trims = {name: hover_trim(p) for name, p in cases.items()}
    print(f"\nlight Dryden turbulence at {TURBULENCE_HEIGHT:g} m: sigma_u = sigma_v = {su:.2f} m/s, sigma_w = {sw:.2f} m/s")
    print("\n| wind (m/s) | " + " | ".join(f"{n}: theta, |delta|, margin" for n in cases) + " |")
    print("|---|" + "---|" * len(cases))
    for w in range(0, 9):
        cells = []
        for V, d, th, dmax in trims.values():
            dw, tw = float(np.interp(w, V, d)), float(np.interp(w, V, th))
            cells.append(f"{tw:.0f} deg, {dw:.1f} deg, {dmax - dw:.1f} deg ({(dmax - dw) / dmax:.0%})"
                         if w <= V.max() else "no trim")
        print(f"| {w} | " + " | ".join(cells) + " |")
    for name, (V, d, _, dmax) in trims.items():
        k = int(np.argmax(d))
        over = V[d > dmax]
        band = f"; beyond delta_max from {over.min():.1f} to {over.max():.1f} m/s" if over.size else ""
        print(f"{name}: largest |delta| {d[k]:.1f} deg at {V[k]:.1f} m/s (delta_max {dmax:.1f}){band}")

    if args.out is None:
        return
    import matplotlib
    matplotlib.use("Agg")
    from matplotlib.figure import Figure

    fig = Figure(figsize=(6.4, 6.0), layout="constrained")
    top, bottom = fig.subplots(2, 1, sharex=True)
    v = np.array([r[0] for r in rows])
    p = np.array([r[1] / r[2] for r in rows])
    ci = np.array([wilson_interval(k, n) for _, k, n in rows])
    top.errorbar(v, p, yerr=[p - ci[:, 0], ci[:, 1] - p], fmt="o-", capsize=4, color="C0")
    for x, (_, k, n) in zip(v, rows):
        top.annotate(f"{k}/{n}", (x, p[list(v).index(x)]), textcoords="offset points", xytext=(6, 6), fontsize=8)
    top.axhline(0.95, ls=":", color="grey")
    top.set_ylim(-0.05, 1.1)
    top.set_ylabel("landed upright")
    top.set_title("MAVion, shipped mavion.parm: steady wind from 8 random directions")
    for (name, (V, d, _, dmax)), c in zip(trims.items(), ("C0", "C3")):
        bottom.plot(V, d, color=c, label=f"phi-trim, {name}")
    bottom.axhline(dmax, color="k", ls="--", label="delta_max")
    bottom.axvspan(3.0 - su, 3.0 + su, color="C2", alpha=0.2, label=f"3 m/s +- sigma_u of light turbulence ({su:.1f} m/s)")
    bottom.set_xlim(-0.2, 8.2)
    bottom.set_ylim(0, 45)
    bottom.set_xlabel("wind = airspeed held (m/s)")
    bottom.set_ylabel("|elevon| to hold still (deg)")
    bottom.legend(fontsize=8, loc="upper left")
    args.out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(args.out, dpi=90)
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
