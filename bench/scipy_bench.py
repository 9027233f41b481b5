"""The FMU against the alternative a user would write: bench/numpy_model.py with scipy's solve_ivp.

    python bench/scipy_bench.py [--fmu X.fmu] [--repeats N]

Same model (tests/test_bench_models.py), same method family (RK45 = Dormand-Prince 5(4), the
FMU's adaptive solver), same tolerance (rtol = atol = 1e-6, the same RMS error norm), same
largest step (0.02 s), 60 s of hover.  Three comparisons, each interleaved round-robin:

* one_shot: one solve_ivp call over 60 s with output every 10 ms (t_eval) -- the most favourable
  use of scipy -- against the raw C driver stepping the FMU at 10 ms;
* loop: a controller loop over 10 s of flight, one solve_ivp call per 10 ms step (inputs held, quaternion renormalised
  after each step like the FMU) against FMPy's FMU2Slave loop doing set inputs + doStep + get
  outputs at 10 ms (and against the tailsitter_fmu Instance loop);
* rhs: one right-hand-side evaluation, numpy against model_rhs in C.

Ratios are CPU time of the numpy side over CPU time of the FMU side (speed-ups of the FMU).
"""

from __future__ import annotations

import argparse
import json
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

if __package__ in (None, ""):
    sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from bench import ROOT, built_fmu, ratio_summary, round_robin, summary  # noqa: E402
from bench.fmpy_bench import loop_fmu2slave, loop_instance  # noqa: E402
from bench.fmu_bench import Drivers, prepare, run_fmu, run_rhs  # noqa: E402
from bench.numpy_model import NumpyModel, initial_state  # noqa: E402

sys.path.insert(0, str(ROOT))
from tailsitter_fmu.parameters import default_parameters, hover_omega  # noqa: E402
from tailsitter_fmu.simulation import Unpacked, unpack  # noqa: E402

SIM_T = 60.0
H = 0.01
TOL = 1e-6
MAX_STEP = 0.02   # the FMU's max_step default
TARGET_SPEEDUP = 50.0
LOOP_T = 10.0     # the per-step loop is slow on the numpy side (~0.5 s per simulated s): 10 s of flight


def _model():
    p = default_parameters()
    m = NumpyModel(p)
    wh = hover_omega(p)
    u = m.saturate([-wh, wh, 0.0, 0.0])
    return m, initial_state(p), u, np.zeros(3)


def numpy_one_shot(T: float = SIM_T) -> dict:
    from scipy.integrate import solve_ivp

    m, x0, u, wind = _model()
    t_eval = np.linspace(0.0, T, int(round(T / H)) + 1)
    w0, c0 = time.perf_counter(), time.process_time()
    sol = solve_ivp(m.rhs, (0.0, T), x0, method="RK45", rtol=TOL, atol=TOL, max_step=MAX_STEP, t_eval=t_eval,
                    args=(u, wind))
    c1, w1 = time.process_time(), time.perf_counter()
    if not sol.success:
        raise RuntimeError(sol.message)
    return {"wall_s": w1 - w0, "cpu_s": c1 - c0, "nfev": int(sol.nfev)}


def numpy_loop(T: float = SIM_T) -> dict:
    from scipy.integrate import solve_ivp

    m, x, u, wind = _model()
    n = int(round(T / H))
    nfev = 0
    w0, c0 = time.perf_counter(), time.process_time()
    for k in range(n):
        t = k * H
        sol = solve_ivp(m.rhs, (t, t + H), x, method="RK45", rtol=TOL, atol=TOL, max_step=MAX_STEP, args=(u, wind))
        x = sol.y[:, -1].copy()
        x[9:13] /= np.linalg.norm(x[9:13])
        nfev += sol.nfev
    c1, w1 = time.process_time(), time.perf_counter()
    return {"wall_s": w1 - w0, "cpu_s": c1 - c0, "nfev": nfev}


def numpy_rhs(n: int = 5000) -> dict:
    m, x, u, wind = _model()
    x = x + np.array([0, 0, 0, 6.0, 0.4, 1.2, 0.2, -0.3, 0.1, 0, 0, 0, 0])
    c0 = time.process_time()
    for _ in range(n):
        m.rhs(0.0, x, u, wind)
    return {"cpu_s": time.process_time() - c0, "calls": n}


def bench(u: Unpacked, d: Drivers, repeats: int, loop_repeats: int | None = None, loop_t: float = LOOP_T) -> dict:
    loop_repeats = loop_repeats or repeats
    quick = {
        "numpy_one_shot": numpy_one_shot,
        "fmu_c_10ms": lambda: run_fmu(d, 0, "hover", T=SIM_T, h=H, io=0, tol=TOL),
        "numpy_rhs": numpy_rhs,
        "c_rhs": lambda: run_rhs(d, 1_000_000),
    }
    r1 = round_robin(quick, repeats, warmup=False)
    slow = {
        "numpy_loop": lambda: numpy_loop(loop_t),
        "fmu2slave_10ms": lambda: loop_fmu2slave(u, H, loop_t),
        "instance_10ms": lambda: loop_instance(u, H, loop_t),
    }
    r2 = round_robin(slow, loop_repeats, warmup=False)
    cpu = lambda rs: [r["cpu_s"] for r in rs]  # noqa: E731
    np_rhs_us = [1e6 * r["cpu_s"] / r["calls"] for r in r1["numpy_rhs"]]
    c_rhs_us = [1e6 * r["cpu_s"] / r["calls"] for r in r1["c_rhs"]]
    out = {
        "setup": {"simulated_s": SIM_T, "comm_step_s": H, "tolerance": TOL, "max_step_s": MAX_STEP,
                  "method": "solve_ivp RK45 (Dormand-Prince 5(4)) vs the FMU's DOPRI5", "scenario": "hover",
                  "repeats": repeats, "loop_repeats": loop_repeats, "target_speedup": TARGET_SPEEDUP},
        "one_shot": {
            "numpy_cpu_s": summary(cpu(r1["numpy_one_shot"])), "numpy_nfev": r1["numpy_one_shot"][0]["nfev"],
            "fmu_c_cpu_s": summary(cpu(r1["fmu_c_10ms"])),
            "speedup": ratio_summary(cpu(r1["numpy_one_shot"]), cpu(r1["fmu_c_10ms"])),
        },
        "loop": {
            "numpy_cpu_s": summary(cpu(r2["numpy_loop"])), "numpy_nfev": r2["numpy_loop"][0]["nfev"],
            "fmu2slave_cpu_s": summary(cpu(r2["fmu2slave_10ms"])),
            "instance_cpu_s": summary(cpu(r2["instance_10ms"])),
            "speedup_fmu2slave": ratio_summary(cpu(r2["numpy_loop"]), cpu(r2["fmu2slave_10ms"])),
            "speedup_instance": ratio_summary(cpu(r2["numpy_loop"]), cpu(r2["instance_10ms"])),
            "simulated_s": loop_t,
            "numpy_rtf_cpu": loop_t / summary(cpu(r2["numpy_loop"]))["median"],
        },
        "rhs": {"numpy_us": summary(np_rhs_us), "c_us": summary(c_rhs_us),
                "speedup": ratio_summary(np_rhs_us, c_rhs_us)},
    }
    out["meets_target"] = {
        "one_shot": out["one_shot"]["speedup"]["ratio_of_medians"] >= TARGET_SPEEDUP,
        "loop_fmu2slave": out["loop"]["speedup_fmu2slave"]["ratio_of_medians"] >= TARGET_SPEEDUP,
        "loop_instance": out["loop"]["speedup_instance"]["ratio_of_medians"] >= TARGET_SPEEDUP,
    }
    return out


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--fmu", type=Path, help="a built FMU (default: build one into a temp dir)")
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--loop-repeats", type=int, default=3)
    args = ap.parse_args(argv)
    with tempfile.TemporaryDirectory(prefix="bench-scipy-") as tmp:
        fmu = built_fmu(args.fmu, Path(tmp))
        d = prepare(fmu, Path(tmp))
        u = unpack(fmu)
        try:
            print(json.dumps(bench(u, d, args.repeats, args.loop_repeats), indent=2))
        finally:
            u.close()
    return 0


if __name__ == "__main__":
    sys.exit(main())
