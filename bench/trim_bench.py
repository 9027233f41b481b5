#!/usr/bin/env python3
"""phi-trim (Theorem VII.1) against the baseline a user would reach for: a nonlinear root finder.

    python bench/trim_bench.py [--n 1000] [--repeats 5]

Envelope: n pitch angles from 1 to 90 deg (MAVion defaults).  Baseline: scipy.optimize.root
(MINPACK hybr, the algorithm of fsolve) on the full nonlinear longitudinal equilibrium
(``tailsitter_fmu.trim.equilibrium_residual``: b1 force, b3 force, b2 moment) in the unknowns
(V, omega, delta), scaled as (V [m/s], omega / omega_hover, delta [rad]) with residuals divided by
m g (forces) and m g c (moment), one theta at a time, with two initial-guess strategies:

* cold: the same hover-like guess everywhere, V = 5 m/s, omega = omega_hover, delta = 0
  (V = 0 itself makes the Jacobian singular: |v| v has zero slope there);
* continuation: sweep from 90 deg down, each theta starting from the previous converged point
  (the first from the cold guess), with its V floored at 1 m/s: started from the hover point itself
  (V = 0) hybr fails at every later theta, for the same singular Jacobian.

A baseline point counts as a success iff the solver reports convergence AND its scaled residual
is below 1e-9 AND it is physically valid (V >= 0, omega > 0).  The figures are printed and
written as JSON to bench/results/trim.json (git-ignored).
"""

from __future__ import annotations

import argparse
import json
import math
import statistics
import sys
import time
from pathlib import Path

import numpy as np
from scipy.optimize import root

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from tailsitter_fmu.files import atomic_open  # noqa: E402
from tailsitter_fmu.parameters import hover_omega  # noqa: E402
from tailsitter_fmu.trim import equilibrium_residual, resolve_parameters, trim  # noqa: E402

RES_TOL = 1e-9
RESULTS = ROOT / "bench" / "results" / "trim.json"


def scaled_residual(theta: float, x: np.ndarray, p: dict[str, float], w_h: float) -> np.ndarray:
    r = equilibrium_residual(theta, x[0], x[1] * w_h, x[2], p)[0]
    mg = p["mass"] * p["g"]
    return np.array([r[0] / mg, r[1] / mg, r[2] / (mg * p["chord"])])


def baseline(thetas: np.ndarray, p: dict[str, float], continuation: bool) -> dict[str, np.ndarray]:
    """One root-finder solve per theta; arrays V, omega, delta, success, residual, nfev."""
    w_h = hover_omega(p)
    cold = np.array([5.0, 1.0, 0.0])
    n = thetas.size
    out = {k: np.zeros(n) for k in ("V", "omega", "delta", "residual", "nfev")}
    out["success"] = np.zeros(n, dtype=bool)
    order = np.argsort(-thetas) if continuation else np.arange(n)
    guess = cold
    for i in order:
        th = float(thetas[i])
        sol = root(lambda x: scaled_residual(th, x, p, w_h), guess, method="hybr", options={"xtol": 1e-13})
        x = sol.x
        res = float(np.abs(scaled_residual(th, x, p, w_h)).max())
        ok = bool(sol.success) and res < RES_TOL and x[0] >= 0.0 and x[1] > 0.0
        out["V"][i], out["omega"][i], out["delta"][i] = x[0], x[1] * w_h, x[2]
        out["residual"][i], out["nfev"][i], out["success"][i] = res, sol.nfev, ok
        if continuation and ok:
            guess = np.array([max(x[0], 1.0), x[1], x[2]])  # V floored: at V = 0 the Jacobian is singular
    return out


def median_time(fn, repeats: int) -> float:
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return statistics.median(times)


def disagreement(thetas: np.ndarray, r, b: dict[str, np.ndarray]) -> dict[str, float]:
    """Largest |difference| between a baseline success and the nearest phi-trim point at its theta."""
    dV = dw = dd = 0.0
    unmatched = 0
    for i in np.flatnonzero(b["success"]):
        j = np.flatnonzero(r.index == i)
        if j.size == 0:
            unmatched += 1
            continue
        err = np.abs(r.airspeed[j] - b["V"][i]) + np.abs(r.omega[j] - b["omega"][i]) / 100 + np.abs(r.delta[j] - b["delta"][i])
        k = j[np.argmin(err)]
        dV = max(dV, abs(r.airspeed[k] - b["V"][i]))
        dw = max(dw, abs(r.omega[k] - b["omega"][i]))
        dd = max(dd, abs(r.delta[k] - b["delta"][i]))
    return {"max_dV_m_s": dV, "max_domega_rad_s": dw, "max_ddelta_deg": math.degrees(dd),
            "baseline_successes_without_phi_trim_point": unmatched}


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--n", type=int, default=1000)
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--theta-min", type=float, default=1.0)
    ap.add_argument("--theta-max", type=float, default=90.0)
    args = ap.parse_args(argv)
    p = resolve_parameters(None)
    thetas = np.radians(np.linspace(args.theta_min, args.theta_max, args.n))

    r = trim(thetas, p)
    t_phi = median_time(lambda: trim(thetas, p), max(args.repeats, 20))
    res_phi = np.abs(equilibrium_residual(r.point_theta, r.airspeed, r.omega, r.delta, p))
    mg = p["mass"] * p["g"]
    phi_res = float(max(res_phi[:, :2].max() / mg, res_phi[:, 2].max() / (mg * p["chord"])))

    report: dict[str, object] = {
        "envelope": {"n": args.n, "theta_min_deg": args.theta_min, "theta_max_deg": args.theta_max,
                     "vehicle": "MAVion defaults"},
        "phi_trim": {"median_time_s": t_phi, "points": len(r), "thetas_with_point": int((r.n_points > 0).sum()),
                     "max_scaled_residual": phi_res},
        "baseline": {"method": "scipy.optimize.root(method='hybr') per theta, residual = equilibrium_residual",
                     "success_rule": f"converged and scaled residual < {RES_TOL:g} and V >= 0 and omega > 0"},
    }
    print(f"envelope: {args.n} pitch angles, {args.theta_min:g} to {args.theta_max:g} deg (MAVion defaults)")
    print(f"phi-trim: median {t_phi * 1e3:.3f} ms over {max(args.repeats, 20)} runs; {len(r)} points, "
          f"max scaled residual {phi_res:.2g}")
    for name, cont in (("cold", False), ("continuation", True)):
        runs = []
        t_base = median_time(lambda: runs.append(baseline(thetas, p, cont)), args.repeats)
        b = runs[-1]
        rate = float(b["success"].mean())
        dis = disagreement(thetas, r, b)
        fails = thetas[~b["success"]]
        entry = {"guess": "V=5 m/s, omega=omega_hover, delta=0 at every theta" if not cont else
                 "previous converged point (V floored at 1 m/s), sweeping 90 deg -> min (first: the cold guess)",
                 "median_time_s": t_base, "ratio_to_phi_trim": t_base / t_phi, "success_rate": rate,
                 "successes": int(b["success"].sum()), "median_nfev": float(np.median(b["nfev"])),
                 "failed_theta_deg_range": [float(np.degrees(fails.min())), float(np.degrees(fails.max()))]
                 if fails.size else None, **dis}
        report["baseline"][name] = entry
        print(f"baseline ({name}: {entry['guess']}): median {t_base:.3f} s over {args.repeats} runs = "
              f"{t_base / t_phi:.0f} x phi-trim; success {rate * 100:.1f} % ({entry['successes']}/{args.n}), "
              f"median {entry['median_nfev']:.0f} residual evaluations per point")
        if fails.size:
            print(f"  failures between theta = {entry['failed_theta_deg_range'][0]:.2f} and "
                  f"{entry['failed_theta_deg_range'][1]:.2f} deg")
        print(f"  largest disagreement where both succeed: |dV| {dis['max_dV_m_s']:.2g} m/s, "
              f"|domega| {dis['max_domega_rad_s']:.2g} rad/s, |ddelta| {dis['max_ddelta_deg']:.2g} deg; "
              f"baseline successes with no phi-trim point at that theta: {dis['baseline_successes_without_phi_trim_point']}")
    RESULTS.parent.mkdir(parents=True, exist_ok=True)
    with atomic_open(RESULTS, "w", encoding="utf-8") as f:
        json.dump(report, f, indent=2)
        f.write("\n")
    print(f"wrote {RESULTS.relative_to(ROOT)}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
