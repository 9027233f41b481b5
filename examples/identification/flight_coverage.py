"""Coverage of the flight fit's 95 % intervals on ArduPlane SITL flights of vehicles with known parameters
(docs/identification.md, "Coverage on SITL flights").

    python examples/identification/flight_coverage.py fly DIR [--flights 2]     # the flights (ArduPlane SITL)
    python examples/identification/flight_coverage.py study DIR [--seeds 3]    # identify them, count the hits

``fly`` flies the shipped circuit (tailsitter-fmu sitl ardupilot --mission circuit, the shipped mavion.parm
with its logging block) for each vehicle of VEHICLES, ``--flights`` times, recording the bridge's CSV at
300 Hz and ArduPilot's .bin, into DIR (a flight already there is kept).  ``study`` identifies every flight

* from the bridge's CSV (the FMU's truth: the actuators acting, the ground contact) with the noise of a
  real MEMS IMU added to the rates and the specific force, ``--seeds`` noise draws per flight: Bosch
  BMI088 (Pixhawk 6C/6X), gyro 0.014 deg/s/sqrt(Hz), accelerometer 175 ug/sqrt(Hz), white, the
  per-sample deviation density x sqrt(rate / 2) at the CSV's rate;
* from ArduPilot's .bin (what the autopilot knew: its EKF's attitude and velocity, its IMU after the
  20 Hz filters, RCOU at 25 Hz with the servo outputs reconstructed between its samples from the rate
  controllers' outputs logged every loop), resampled at 100 Hz, ``--set actuator_dynamics=1``,

and counts, per parameter and in all, the intervals that hold the true value, with the two-sided 99 %
acceptance region of that count (binomial per parameter; for the total, the count's distribution with
the estimates' correlation within one flight, as coverage.py computes it).  It writes DIR/coverage.json
and prints the table docs/identification.md shows.
"""

from __future__ import annotations

import argparse
import json
import math
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(ROOT))

# the vehicles: the MAVion and three perturbations the MAVion's ArduPlane tuning still flies and lands
VEHICLES: dict[str, dict[str, float]] = {
    "mavion": {},
    "test": dict(Cd0=0.12, Cy0=0.12, Cla=6.6, ac_offset=-0.025, xi_f=0.30, xi_m=0.72, kf=4.7e-6, km=3.0e-7,
                 phi_mw_p=0.30, phi_mw_q=0.40, phi_mw_r=0.15, Jxx=0.0045, Jyy=0.0045, Jzz=0.0090),
    "turn": dict(Cd0=0.12, Cy0=0.12, Cla=6.6, ac_offset=-0.025, xi_f=0.30, xi_m=0.72, kf=4.7e-6, km=2.6e-7,
                 phi_mw_p=0.30, phi_mw_q=0.30, phi_mw_r=0.20, Jxx=0.0040, Jyy=0.0034, Jzz=0.0068),
    # (a milder perturbation, Cd0 0.095, Cla 5.6, kf 5.3e-6, ..., hovered to the time limit: left out)
}
RECORD_RATE = 300.0           # Hz: the bridge's CSV
BIN_RATE = 100.0              # Hz: the .bin resampled
GYRO_DENSITY = math.radians(0.014)   # rad/s/sqrt(Hz): BMI088
ACCEL_DENSITY = 175e-6 * 9.80665     # m/s^2/sqrt(Hz): BMI088


def fly(directory: Path, flights: int) -> None:
    from tailsitter_fmu.sitl.ardupilot import bound_ports
    from tailsitter_fmu.sitl.instances import claim

    directory.mkdir(parents=True, exist_ok=True)
    with claim("ardupilot", bound_ports, first=60, last=100) as inst:
        for name, pert in VEHICLES.items():
            for k in range(flights):
                out = directory / f"{name}-{k + 1}.csv"
                if out.exists() and out.with_suffix(".bin").exists():
                    continue
                sets = [a for n, v in pert.items() for a in ("--set", f"{n}={v!r}")]
                cmd = [sys.executable, "-m", "tailsitter_fmu", "sitl", "ardupilot", "--mission", "circuit", "--out",
                       str(out), "-I", str(inst.number), "--record-rate", f"{RECORD_RATE:g}", *sets]
                t0 = time.monotonic()
                proc = subprocess.run(["nice", "-n", "10", *cmd], capture_output=True, text=True, cwd=ROOT)
                ok = proc.returncode == 0 and "landed upright" in proc.stdout
                print(f"{out.name}: {'flown' if ok else 'FAILED'} in {time.monotonic() - t0:.0f} s", flush=True)
                if not ok:
                    (directory / f"{name}-{k + 1}.failed.txt").write_text(proc.stdout + proc.stderr)
                    out.unlink(missing_ok=True)
                    out.with_suffix(".bin").unlink(missing_ok=True)


def _noisy(cols: dict, seed: int) -> dict:
    """The CSV's columns with the IMU's white noise on p, q, r and accel_x..z."""
    t = np.asarray(cols["time"])
    rate = 1.0 / float(np.median(np.diff(t)))
    rng = np.random.default_rng(seed)
    out = dict(cols)
    for c, dens in (("p", GYRO_DENSITY), ("q", GYRO_DENSITY), ("r", GYRO_DENSITY), ("accel_x", ACCEL_DENSITY),
                    ("accel_y", ACCEL_DENSITY), ("accel_z", ACCEL_DENSITY)):
        out[c] = np.asarray(cols[c]) + dens * math.sqrt(rate / 2.0) * rng.standard_normal(t.size)
    return out


def _record(fit, truth: dict[str, float]) -> dict:
    t = np.array([truth[n] for n in fit.names])
    return {"names": list(fit.names), "estimate": fit.estimate.tolist(), "truth": t.tolist(), "se": fit.se.tolist(),
            "lo": fit.ci[:, 0].tolist(), "hi": fit.ci[:, 1].tolist(), "corr": fit.corr.tolist(),
            "se_colored": None if fit.se_colored is None else fit.se_colored.tolist(),
            "se_jackknife": None if fit.se_jackknife is None else fit.se_jackknife.tolist(),
            "se_iid": fit.se_iid.tolist(), "jackknifed": list(fit.jackknifed)}


def study(directory: Path, seeds: int, kinds: tuple[str, ...] = ("csv", "bin")) -> dict:
    from tailsitter_fmu.identify import flight
    from tailsitter_fmu.identify.flight_data import read_flight
    from tailsitter_fmu.parameters import with_overrides

    results: dict[str, list] = {"csv": [], "bin": []}
    for csv in sorted(directory.glob("*-[0-9]*.csv")):
        name = csv.stem.rsplit("-", 1)[0]
        if name not in VEHICLES:
            continue
        truth = with_overrides(None, VEHICLES[name])
        cols = read_flight(csv) if "csv" in kinds else {}
        for seed in range(seeds if "csv" in kinds else 0):
            t0 = time.monotonic()
            f = flight.identify(_noisy(cols, 1000 * seeds + seed), with_overrides(None, {})).fit
            results["csv"].append({"flight": csv.name, "seed": seed, "seconds": time.monotonic() - t0,
                                   **_record(f, truth)})
            print(f"{csv.name} seed {seed}: {_line(results['csv'][-1])}", flush=True)
        if "bin" not in kinds:
            continue
        t0 = time.monotonic()
        f = flight.identify(read_flight(csv.with_suffix(".bin"), rate=BIN_RATE),
                            with_overrides(None, {"actuator_dynamics": 1}), imu_scale_sd=flight.LOG_IMU_SCALE_SD,
                            velocity_sd=flight.LOG_VELOCITY_SD, sideslip_scale_sd=flight.LOG_SIDESLIP_SCALE_SD).fit
        results["bin"].append({"flight": csv.with_suffix(".bin").name, "seconds": time.monotonic() - t0,
                               **_record(f, truth)})
        print(f"{csv.with_suffix('.bin').name}: {_line(results['bin'][-1])}", flush=True)
    return results


def _line(r: dict) -> str:
    est, t, lo, hi = (np.array(r[k]) for k in ("estimate", "truth", "lo", "hi"))
    inside = (lo <= t) & (t <= hi)
    worst = max(zip(np.abs(est / t - 1.0), r["names"]))
    return f"{int(inside.sum())} of {inside.size} inside, worst error {100 * worst[0]:.2g} % ({worst[1]})"


def summary(results: dict) -> str:
    from tailsitter_fmu.identify.coverage import acceptance, total_acceptance

    lines = []
    for kind, rows in results.items():
        if not rows:
            continue
        names = rows[0]["names"]
        inside = np.array([(np.array(r["lo"]) <= np.array(r["truth"])) & (np.array(r["truth"]) <= np.array(r["hi"]))
                           for r in rows])
        n = inside.shape[0]
        lo, hi = acceptance(n)
        corr = np.mean([np.array(r["corr"]) for r in rows], axis=0)
        tlo, thi = total_acceptance(n, corr)
        lines.append(f"{kind}: {n} fits, {int(inside.sum())} of {inside.size} intervals hold the truth "
                     f"({100 * inside.mean():.1f} %; 99 % acceptance region {tlo}..{thi}); per parameter "
                     f"(region {lo}..{hi} of {n}):")
        lines.append("  " + ", ".join(f"{p} {int(inside[:, j].sum())}" for j, p in enumerate(names)))
        rel = np.array([np.abs(np.array(r["estimate"]) / np.array(r["truth"]) - 1.0) for r in rows])
        width = np.array([(np.array(r["hi"]) - np.array(r["lo"])) / 2.0 / np.abs(np.array(r["truth"])) for r in rows])
        lines.append("  median |error| %: " + ", ".join(f"{p} {100 * np.median(rel[:, j]):.2g}" for j, p in enumerate(names)))
        lines.append("  median half-width %: " + ", ".join(f"{p} {100 * np.median(width[:, j]):.2g}"
                                                          for j, p in enumerate(names)))
        lines.append(f"  fit time: median {np.median([r['seconds'] for r in rows]):.0f} s")
    return "\n".join(lines)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    sub = ap.add_subparsers(dest="what", required=True)
    f = sub.add_parser("fly")
    f.add_argument("directory", type=Path)
    f.add_argument("--flights", type=int, default=2)
    s = sub.add_parser("study")
    s.add_argument("directory", type=Path)
    s.add_argument("--seeds", type=int, default=3)
    s.add_argument("--only", choices=("csv", "bin"), help="identify only the CSVs or only the .bin logs")
    args = ap.parse_args()
    if args.what == "fly":
        fly(args.directory, args.flights)
        return
    results = study(args.directory, args.seeds, (args.only,) if args.only else ("csv", "bin"))
    (args.directory / f"coverage{'-' + args.only if args.only else ''}.json").write_text(json.dumps(results))
    print(summary(results))


if __name__ == "__main__":
    main()
