"""Coverage of the wind-tunnel fit's 95 % intervals when the balance's noise is constant, proportional to
the load, or both (docs/identification.md, "Noise models and coverage").  Run from the repository root:

    python examples/identification/windtunnel_coverage.py [--campaigns 200] [--fmu dist/TailSitter.fmu]

For each noise model, ``--campaigns`` campaigns of the standard design (synthetic.standard_conditions,
308 rows), each of its own vehicle (not the MAVion: its tunnel parameters each the MAVion's times a
log-normal factor of 20 % spread, drawn per campaign, Phi kept positive definite with the MAVion's
damping), measured through the TailSitter FMU (synthetic.fmu_wrench) plus noise of standard deviation
sqrt(floor^2 + (share |load|)^2) (synthetic.noisy_load):

* constant: floor 0.01 N on the forces, 5e-4 N.m on the moments, share 0;
* load-proportional: floor 0, share 1 % of each reading;
* mixed (a strain-gauge balance's specification): 1 % of each reading plus a floor of 0.002 N / 1e-4 N.m;

identified from the MAVion's values, each with the weights of the mixed noise model per channel (the
default; the model BIC prefers is tallied) and, as the control, with a constant noise per channel
(``noise=("constant",)``, the fit before the noise models).
Printed: the intervals that hold the true value per parameter and in all, against the two-sided 99 %
acceptance regions (identify/coverage.py: binomial per parameter; for the total, the count's
distribution with the estimates' correlation within a campaign), the noise models chosen, the spread
of the standardised errors.  Seeds: campaign k of model m draws its vehicle and its noise from seed
100000 m + k.
"""

from __future__ import annotations

import argparse
import math
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(ROOT))

MODELS = {                      # name: (floor (forces, moments), share)
    "constant": ((0.01, 5e-4), 0.0),
    "proportional": ((0.0, 0.0), 0.01),
    "mixed": ((0.002, 1e-4), 0.01),
}
SPREAD = 0.2


def vehicle(rng: np.random.Generator) -> dict[str, float]:
    """A vehicle's tunnel parameters: the MAVion's times log-normal factors, Phi positive definite."""
    from tailsitter_fmu.identify.catalog import WINDTUNNEL
    from tailsitter_fmu.identify.constraints import phi_min_eigenvalue
    from tailsitter_fmu.parameters import with_overrides

    base = with_overrides(None, {})
    while True:
        p = {n: base[n] * math.exp(SPREAD * rng.standard_normal()) for n in WINDTUNNEL}
        if phi_min_eigenvalue(with_overrides(None, p)) > 1e-3:
            return p


def campaigns(model: str, n: int, fmu) -> list[tuple[dict[str, float], np.ndarray, np.ndarray]]:
    """[(true parameters, conditions, noisy wrench)] of ``n`` campaigns with noise ``model``."""
    from tailsitter_fmu.identify import synthetic
    from tailsitter_fmu.parameters import with_overrides

    (ff, fm), share = MODELS[model]
    floor = np.array([ff] * 3 + [fm] * 3)
    cond = synthetic.standard_conditions()
    m = list(MODELS).index(model)
    out = []
    for k in range(n):
        rng = np.random.default_rng(100000 * m + k)
        truth = vehicle(rng)
        clean = synthetic.fmu_wrench(fmu, with_overrides(None, truth), cond)
        out.append((truth, cond, synthetic.noisy_load(clean, floor, share, int(rng.integers(2**31)))))
    return out


def coverage(rows, noise: tuple[str, ...] | None) -> dict:
    """Fit every campaign; the hits per campaign and parameter, the standardised errors, the models."""
    from tailsitter_fmu.identify import campaign, windtunnel
    from tailsitter_fmu.identify.noise import best
    from tailsitter_fmu.parameters import with_overrides

    given = with_overrides(None, {})
    hits, z, kinds, corr, hc3 = [], [], [], [], []
    for truth, cond, wrench in rows:
        f = windtunnel.identify(campaign.from_arrays(cond, wrench), given, noise=noise).fit
        t = np.array([truth[n] for n in f.names])
        hits.append((f.ci[:, 0] <= t) & (t <= f.ci[:, 1]))
        z.append((f.estimate - t) / f.se)
        hc3.append(np.abs(f.estimate - t) <= f.t_quantile * f.se_hc3)
        kinds.append([best(c).kind for c in f.candidates])
        corr.append(f.corr)
    return {"names": f.names, "hits": np.array(hits), "z": np.array(z), "kinds": kinds,
            "corr": np.mean(corr, axis=0), "hc3": np.array(hc3), "components": f.components}


def report(model: str, res: dict, label: str) -> list[str]:
    from tailsitter_fmu.identify.coverage import acceptance, total_acceptance

    hits, names = res["hits"], res["names"]
    n = hits.shape[0]
    lo, hi = acceptance(n)
    tlo, thi = total_acceptance(n, res["corr"])
    counts = hits.sum(axis=0)
    ok = bool(np.all((counts >= lo) & (counts <= hi)) and tlo <= hits.sum() <= thi)
    out = [f"{model} noise, {label}: {int(hits.sum())} of {hits.size} intervals hold the truth "
           f"({100 * hits.mean():.2f} %; region {tlo}..{thi}); per parameter (region {lo}..{hi} of {n}): "
           + ", ".join(f"{p} {c}" for p, c in zip(names, counts)) + f"  -> {'within' if ok else 'OUTSIDE'}",
           "    spread of the standardised errors: " + ", ".join(f"{p} {s:.2f}" for p, s in zip(names,
                                                                                           res["z"].std(axis=0))),
           f"    HC3 intervals: {int(res['hc3'].sum())} of {res['hc3'].size}"]
    if label == "noise models":
        comp = res["components"]
        tally = {c: {} for c in comp}
        for row in res["kinds"]:
            for c, k in zip(comp, row):
                tally[c][k] = tally[c].get(k, 0) + 1
        out.append("    models BIC finds: " + "; ".join(f"{c} " + ", ".join(f"{k} {v}" for k, v in sorted(t.items()))
                                                  for c, t in tally.items()))
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--campaigns", type=int, default=200)
    ap.add_argument("--fmu", help="TailSitter FMU (default: the checkout's)")
    args = ap.parse_args()
    from tailsitter_fmu.fmu import default_fmu
    from tailsitter_fmu.simulation import unpack

    u = unpack(args.fmu or default_fmu())
    t0 = time.monotonic()
    try:
        for model in MODELS:
            rows = campaigns(model, args.campaigns, u)
            for label, noise in (("noise models", None), ("constant noise per channel", ("constant",))):
                print("\n".join(report(model, coverage(rows, noise), label)), flush=True)
    finally:
        u.close()
    print(f"{time.monotonic() - t0:.0f} s")


if __name__ == "__main__":
    main()
