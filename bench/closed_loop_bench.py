"""The closed loop at C speed (issue 14): the 35 s `transition` through the controller FMU against the
plant alone and against the Python controller, and the Monte Carlo of
examples/studies/transition_monte_carlo.toml with both controllers on 1 and 2 Dask workers.

    python bench/closed_loop_bench.py [--repeats 5] [--mc-runs 60] [--big 1000] [--out bench/results/closed_loop.json]

Per-run figures are CPU time of this process (time.process_time), medians over interleaved repeats
(A B C ... A B C ...), so that the load of this shared machine hits every side alike:

* ``c_plant`` / ``c_loop``: the compiled master (fmu_src/cosim_loop.c), 3500 steps of 10 ms, the plant
  alone with the hover trim held / the plant and the controller FMU (per step: get the plant's
  outputs, step the controller, set the commands and the wind, record 44 + 10 values, step the plant);
* ``py_plant`` / ``py_loop``: the same calls from Python (flight/masters.py, ctypes);
* ``fastio_plant``: the plant alone stepped through simulation.FastIO at 10 ms (simulation.simulate);
* ``one_dostep``: the plant alone, 35 s in one fmi2DoStep;
* ``python_controller``: flight/runner.py's loop with the Python controller (the flight only, design
  excluded); ``run_python`` / ``run_fmu``: a whole scenarios.run / closed_loop.run (validation,
  design, data file, flight, metrics).

Monte Carlo: runs per second of the study (journal and CSV included, plot excluded) with
``controller_fmu`` false (the Python controller) and true, each on a fresh LocalCluster of 1 and of
2 workers after a warm-up; then ``--big`` runs with the controller FMU on 2 workers.  A profile of
closed_loop.run says where a run's time goes.
"""

from __future__ import annotations

import argparse
import cProfile
import dataclasses
import io
import json
import logging
import os
import pstats
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from tailsitter_fmu.flight import closed_loop, scenarios  # noqa: E402
from tailsitter_fmu.flight.masters import Loop, run_c, run_python  # noqa: E402
from tailsitter_fmu.flight.runner import RESULT_COLUMNS  # noqa: E402
from tailsitter_fmu.fmu import controller_for, default_fmu, loop_library  # noqa: E402
from tailsitter_fmu.simulation import RECORD_DEFAULT, Instance, simulate, unpack  # noqa: E402
from tailsitter_fmu.studies.study import load_study  # noqa: E402
from tailsitter_fmu.studies.sweep import run_study  # noqa: E402

STUDY = ROOT / "examples" / "studies" / "transition_monte_carlo.toml"


def cpu(f) -> float:
    t = time.process_time()
    f()
    return time.process_time() - t


def per_run(plant, ctl, repeats: int) -> dict:
    sc = scenarios.load("transition")
    prepared = closed_loop.prepare(sc)
    d = closed_loop.design(sc, plant, prepared)
    pl = d.plan
    n = pl.t.size - 1
    trim = pl.start
    fixed = (-trim.omega, trim.omega, trim.delta, trim.delta)
    lib = loop_library()
    init = {"pos_d0": float(pl.pos[0, 2]), "pitch0": float(trim.theta)}
    res = Path(tempfile.mkdtemp(prefix="bench-ctl-"))
    (res / "controller.dat").write_bytes(d.data(plant.guid))

    def loop(with_ctl: bool) -> Loop:
        rows = np.zeros((n + 1, len(RESULT_COLUMNS)))
        return Loop(plant=plant, plant_real=init, plant_int={"solver": 0}, controller=ctl if with_ctl else None,
                    resources=res, ctl_int={"profile": 1}, t0=0.0, h=sc.step, n_steps=n,
                    observed=closed_loop.OBSERVED, wind=pl.wind, record=RECORD_DEFAULT,
                    ctl_record=closed_loop.CTL_RECORD if with_ctl else (), rows=rows, rec_col=1,
                    ctl_col=len(RECORD_DEFAULT) + 2, fixed=fixed)

    def one_dostep() -> None:
        inst = Instance(plant, params=init)
        inst.set(omega1=fixed[0], omega2=fixed[1], delta1=fixed[2], delta2=fixed[3])
        inst.step(35.0)
        inst.close()

    from tailsitter_fmu.flight.control import Controller
    from tailsitter_fmu.flight.runner import _fly

    cases = {
        "c_plant": lambda: run_c(loop(False), lib),
        "c_loop": lambda: run_c(loop(True), lib),
        "py_plant": lambda: run_python(loop(False)),
        "py_loop": lambda: run_python(loop(True)),
        "fastio_plant": lambda: simulate(plant, 35.0, 0.01, params=init, inputs=dict(zip(
            ("omega1", "omega2", "delta1", "delta2"), fixed)), record=RECORD_DEFAULT),
        "one_dostep": one_dostep,
        "python_controller": lambda: _fly(sc, plant, d.params, Controller(d.controller.schedule, d.params,
                                                                          heading=sc.controller), pl, False),
        "run_python": lambda: scenarios.run(sc, fmu=plant),
        "run_fmu": lambda: closed_loop.run(sc, fmu=plant, controller=ctl),
    }
    for f in cases.values():   # warm-up
        f()
    times = {k: [] for k in cases}
    for _ in range(repeats):
        for k, f in cases.items():
            times[k].append(cpu(f))
    med = {k: float(np.median(v)) for k, v in times.items()}
    ratio = lambda a, b: [float(x / y) for x, y in zip(times[a], times[b])]   # noqa: E731
    out = {"median_cpu_s": med, "spread_cpu_s": {k: [min(v), max(v)] for k, v in times.items()},
           "ratios": {
               "c_loop / c_plant (target <= 2)": float(np.median(ratio("c_loop", "c_plant"))),
               "py_loop / py_plant": float(np.median(ratio("py_loop", "py_plant"))),
               "python_controller / fastio_plant (issue: ~25)": float(np.median(ratio("python_controller", "fastio_plant"))),
               "python_controller / one_dostep (issue: ~100)": float(np.median(ratio("python_controller", "one_dostep"))),
               "python_controller / c_loop": float(np.median(ratio("python_controller", "c_loop"))),
               "run_python / run_fmu": float(np.median(ratio("run_python", "run_fmu"))),
           }}
    prof = cProfile.Profile()
    prof.enable()
    for _ in range(5):
        closed_loop.run(sc, fmu=plant, controller=ctl)
    prof.disable()
    s = io.StringIO()
    pstats.Stats(prof, stream=s).sort_stats("cumulative").print_stats(25)
    out["profile_run_fmu"] = s.getvalue()
    return out


def monte_carlo(fmu: Path, ctl: Path, runs: int, workers: int, controller_fmu: bool, tag: str) -> dict:
    from distributed import Client, LocalCluster

    base = load_study(STUDY)
    spec = dataclasses.replace(base.computation, controller_fmu=controller_fmu)
    cl = LocalCluster(n_workers=workers, threads_per_worker=1, processes=True, dashboard_address=":0",
                      silence_logs=logging.ERROR)
    client = Client(cl)
    try:
        with tempfile.TemporaryDirectory() as tmp:
            warm = dataclasses.replace(base, computation=spec, samples=2 * workers, seed=999)
            run_study(warm, Path(tmp) / "warm", client=client, fmu=fmu, controller_fmu=ctl, plot=False)
            s = dataclasses.replace(base, computation=spec, samples=runs)
            t = time.perf_counter()
            res = run_study(s, Path(tmp) / "timed", client=client, fmu=fmu, controller_fmu=ctl, plot=False)
            elapsed = time.perf_counter() - t
    finally:
        client.close()
        cl.close()
    rec = res.records
    return {"case": tag, "workers": workers, "controller_fmu": controller_fmu, "runs": runs, "ok": res.n_ok,
            "elapsed_s": elapsed, "runs_per_s": runs / elapsed, "runs_per_s_per_worker": runs / elapsed / workers,
            "mean_run_s_in_worker": float(np.mean([r.elapsed for r in rec])),
            "successes": int(sum(1 for r in rec if r.figures.get("success") == 1.0))}


def perturbed_design(plant, ctl, n: int) -> dict:
    """design = "perturbed": the whole design per run (trim table, ~25 linearisations, LQR, data file)."""
    sc = scenarios.with_settings(scenarios.load("transition"), {"gust.start": 5.0})
    rng = np.random.default_rng(3)
    t_all, t_design = [], []
    for _ in range(n):
        p = {"mass": 0.438 * rng.uniform(0.8, 1.2), "kf": 4.48e-6 * rng.uniform(0.8, 1.2)}
        t0 = time.process_time()
        prepared = closed_loop.prepare(sc, p)
        d = closed_loop.design(sc, plant, prepared)
        d.data(plant.guid)
        t1 = time.process_time()
        closed_loop.fly(d, plant, ctl)
        t2 = time.process_time()
        t_design.append(t1 - t0)
        t_all.append(t2 - t0)
    return {"runs": n, "median_run_cpu_s": float(np.median(t_all)), "median_design_cpu_s": float(np.median(t_design)),
            "design_share": float(np.median(np.array(t_design) / np.array(t_all)))}


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--mc-runs", type=int, default=100, help="runs of the FMU Monte Carlo per worker count (0: skip)")
    ap.add_argument("--big", type=int, default=1000, help="runs of the big Monte Carlo on 2 workers (0: skip)")
    ap.add_argument("--fmu", type=Path)
    ap.add_argument("--out", type=Path, default=ROOT / "bench" / "results" / "closed_loop.json")
    args = ap.parse_args()
    fmu = args.fmu or default_fmu()
    ctl_path = controller_for(fmu)
    plant, ctl = unpack(fmu), unpack(ctl_path)
    out = {"benchmark": "closed loop through the controller FMU (issue 14)", "load_average_start": os.getloadavg(),
           "cpu_count": os.cpu_count(), "date": time.strftime("%Y-%m-%dT%H:%M:%S%z")}
    try:
        out["per_run"] = per_run(plant, ctl, args.repeats)
        for k, v in out["per_run"]["ratios"].items():
            print(f"{k}: {v:.2f}")
        print({k: round(v * 1e3, 2) for k, v in out["per_run"]["median_cpu_s"].items()}, "ms CPU")
        out["perturbed_design"] = perturbed_design(plant, ctl, 5)
        print("design = perturbed:", out["perturbed_design"])
    finally:
        plant.close()
        ctl.close()
    mc = []
    for workers in ((1, 2) if args.mc_runs else ()):   # Python then FMU on the same number of workers
        for use_fmu in (False, True):
            runs = args.mc_runs if use_fmu else max(4, args.mc_runs // 10)
            r = monte_carlo(fmu, ctl_path, runs, workers, use_fmu, "fmu" if use_fmu else "python")
            print(f"{r['case']:6s} {workers} worker(s): {r['runs']} runs in {r['elapsed_s']:.1f} s = "
                  f"{r['runs_per_s']:.2f} runs/s ({r['runs_per_s_per_worker']:.2f} per worker)")
            mc.append(r)
    out["monte_carlo"] = mc
    for w in ((1, 2) if mc else ()):
        py = next(r for r in mc if r["workers"] == w and not r["controller_fmu"])
        fm = next(r for r in mc if r["workers"] == w and r["controller_fmu"])
        out[f"throughput_ratio_{w}_workers (target >= 10)"] = fm["runs_per_s"] / py["runs_per_s"]
        print(f"throughput ratio on {w} worker(s): {fm['runs_per_s'] / py['runs_per_s']:.1f}")
    if args.big:
        big = monte_carlo(fmu, ctl_path, args.big, 2, True, "fmu-big")
        out["big"] = big
        print(f"{args.big} runs on 2 workers: {big['elapsed_s']:.1f} s ({big['successes']} successes)")
    out["load_average_end"] = os.getloadavg()
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(out, indent=2) + "\n")
    print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
