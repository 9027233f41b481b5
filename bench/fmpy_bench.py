"""The FMU through FMPy, as a controller loop would drive it, against the same loop in C.

    python bench/fmpy_bench.py [--fmu X.fmu] [--repeats N]

60 s of hover (adaptive solver, tolerance 1e-6) at 1 ms, 5 ms and 10 ms communication steps; at
every step the four inputs are set, fmi2DoStep is called and the 13 state outputs are read.  Four
tiers do exactly the same FMI calls, interleaved round-robin:

* instance : tailsitter_fmu.simulation.Instance (set(**inputs), step(h), get(names))
* fastio   : tailsitter_fmu.simulation.FastIO (the product's controller-loop path: arrays allocated once)
* fmu2slave: FMPy's FMU2Slave methods (setReal, doStep, getReal: new ctypes arrays every call)
* ctypes   : FMPy's ctypes function pointers with preallocated arrays (the floor of any Python loop)
* c        : bench/fmu_raw.c, the same calls from C (io = 1)

Real-time factor = simulated time / wall time.  The share of the Python layer in a tier is
(t_tier - t_c) / t_tier: what is not spent inside the FMU (the C loop's time is the FMU's own time
for the same work).  A cProfile of the `instance` tier at 10 ms names where that time goes.
"""

from __future__ import annotations

import argparse
import cProfile
import ctypes
import io
import json
import pstats
import sys
import tempfile
import time
from pathlib import Path

if __package__ in (None, ""):
    sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from bench import ROOT, built_fmu, round_robin, summary  # noqa: E402
from bench.fmu_bench import Drivers, prepare, run_fmu  # noqa: E402

sys.path.insert(0, str(ROOT))
from tailsitter_fmu.parameters import default_parameters, hover_omega  # noqa: E402
from tailsitter_fmu.simulation import FastIO, Instance, Unpacked, unpack  # noqa: E402

SIM_T = 60.0
STEPS = (0.001, 0.005, 0.01)
TOL = 1e-6
TARGET_RTF_10MS = 1000.0
STATE = ("pos_n", "pos_e", "pos_d", "u", "v", "w", "p", "q", "r", "quat_w", "quat_x", "quat_y", "quat_z")
INPUT_NAMES = ("omega1", "omega2", "delta1", "delta2")


def hover_inputs() -> dict[str, float]:
    wh = hover_omega(default_parameters())
    return {"omega1": -wh, "omega2": wh, "delta1": 0.0, "delta2": 0.0}


def loop_instance(u: Unpacked, h: float, T: float = SIM_T) -> dict[str, float]:
    inputs = hover_inputs()
    inst = Instance(u, tolerance=TOL)
    try:
        n = int(round(T / h))
        w0, c0 = time.perf_counter(), time.process_time()
        for _ in range(n):
            inst.set(**inputs)
            inst.step(h)
            inst.get(STATE)
        c1, w1 = time.process_time(), time.perf_counter()
    finally:
        inst.close()
    return {"wall_s": w1 - w0, "cpu_s": c1 - c0}


def loop_fastio(u: Unpacked, h: float, T: float = SIM_T) -> dict[str, float]:
    inputs = hover_inputs()
    inst = Instance(u, tolerance=TOL)
    io = FastIO(inst, INPUT_NAMES, STATE)
    try:
        n = int(round(T / h))
        w0, c0 = time.perf_counter(), time.process_time()
        for _ in range(n):
            io.u[:] = [inputs[k] for k in INPUT_NAMES]
            io.exchange(h)
        c1, w1 = time.process_time(), time.perf_counter()
    finally:
        inst.close()
    return {"wall_s": w1 - w0, "cpu_s": c1 - c0}


def loop_fmu2slave(u: Unpacked, h: float, T: float = SIM_T) -> dict[str, float]:
    inputs = hover_inputs()
    inst = Instance(u, tolerance=TOL)
    s = inst.slave
    in_vr = [u.vr[k] for k in INPUT_NAMES]
    vals = [inputs[k] for k in INPUT_NAMES]
    out_vr = [u.vr[k] for k in STATE]
    try:
        n = int(round(T / h))
        t = 0.0
        w0, c0 = time.perf_counter(), time.process_time()
        for k in range(n):
            s.setReal(in_vr, vals)
            s.doStep(t, h)
            s.getReal(out_vr)
            t = (k + 1) * h
        c1, w1 = time.process_time(), time.perf_counter()
    finally:
        inst.close()
    return {"wall_s": w1 - w0, "cpu_s": c1 - c0}


def loop_ctypes(u: Unpacked, h: float, T: float = SIM_T) -> dict[str, float]:
    inputs = hover_inputs()
    inst = Instance(u, tolerance=TOL)
    s = inst.slave
    f = s._functions  # FMPy's ctypes function pointers (argtypes and restype set by FMPy)
    set_real, do_step, get_real = f["fmi2SetReal"], f["fmi2DoStep"], f["fmi2GetReal"]
    comp = s.component
    in_vr = (ctypes.c_uint * 4)(*[u.vr[k] for k in INPUT_NAMES])
    in_val = (ctypes.c_double * 4)(*[inputs[k] for k in INPUT_NAMES])
    out_vr = (ctypes.c_uint * len(STATE))(*[u.vr[k] for k in STATE])
    out_val = (ctypes.c_double * len(STATE))()
    try:
        n = int(round(T / h))
        t = 0.0
        w0, c0 = time.perf_counter(), time.process_time()
        for k in range(n):
            if set_real(comp, in_vr, 4, in_val) > 1:
                raise RuntimeError("fmi2SetReal failed")
            if do_step(comp, t, h, 1) > 1:
                raise RuntimeError("fmi2DoStep failed")
            if get_real(comp, out_vr, len(STATE), out_val) > 1:
                raise RuntimeError("fmi2GetReal failed")
            t = (k + 1) * h
        c1, w1 = time.process_time(), time.perf_counter()
    finally:
        inst.close()
    return {"wall_s": w1 - w0, "cpu_s": c1 - c0}


def loop_c(d: Drivers, h: float, T: float = SIM_T) -> dict[str, float]:
    r = run_fmu(d, 0, "hover", T=T, h=h, io=1, tol=TOL)
    return {"wall_s": r["wall_s"], "cpu_s": r["cpu_s"]}


def profile_instance(u: Unpacked, h: float = 0.01, T: float = 10.0, top: int = 10) -> list[dict]:
    pr = cProfile.Profile()
    pr.enable()
    loop_instance(u, h, T)
    pr.disable()
    st = pstats.Stats(pr, stream=io.StringIO())
    total = sum(v[2] for v in st.stats.values())  # tottime
    rows = sorted(st.stats.items(), key=lambda kv: -kv[1][2])[:top]
    out = []
    for (fn, line, name), (cc, nc, tt, ct, _) in rows:
        where = f"{Path(fn).name}:{line}({name})" if fn != "~" else name
        out.append({"function": where, "calls": nc, "tottime_share": tt / total if total else 0.0})
    return out


TIERS = ("instance", "fastio", "fmu2slave", "ctypes", "c")


def bench(u: Unpacked, d: Drivers, repeats: int, T: float = SIM_T) -> dict:
    tasks = {}
    for h in STEPS:
        tag = f"{h * 1e3:g}ms"
        tasks[f"instance_{tag}"] = lambda h=h: loop_instance(u, h, T)
        tasks[f"fastio_{tag}"] = lambda h=h: loop_fastio(u, h, T)
        tasks[f"fmu2slave_{tag}"] = lambda h=h: loop_fmu2slave(u, h, T)
        tasks[f"ctypes_{tag}"] = lambda h=h: loop_ctypes(u, h, T)
        tasks[f"c_{tag}"] = lambda h=h: loop_c(d, h, T)
    runs = round_robin(tasks, repeats, warmup=False)
    out: dict = {"setup": {"simulated_s": T, "tolerance": TOL, "scenario": "hover",
                           "per_step": "set 4 inputs, fmi2DoStep, get 13 state outputs",
                           "repeats": repeats, "target_rtf_10ms": TARGET_RTF_10MS},
                 "steps": {}}
    for h in STEPS:
        tag = f"{h * 1e3:g}ms"
        n = int(round(T / h))
        entry: dict = {"comm_step_s": h, "comm_steps": n}
        c_wall = summary([r["wall_s"] for r in runs[f"c_{tag}"]])["median"]
        c_cpu = summary([r["cpu_s"] for r in runs[f"c_{tag}"]])["median"]
        for tier in TIERS:
            rs = runs[f"{tier}_{tag}"]
            wall = [r["wall_s"] for r in rs]
            cpu = [r["cpu_s"] for r in rs]
            e = {"wall_s": summary(wall), "rtf_wall": summary([T / w for w in wall]),
                 "rtf_cpu": summary([T / c for c in cpu]),
                 "us_per_step_cpu": 1e6 * summary(cpu)["median"] / n}
            if tier != "c":
                e["python_layer_share_cpu"] = 1.0 - c_cpu / summary(cpu)["median"]
                e["python_layer_share_wall"] = 1.0 - c_wall / summary(wall)["median"]
                e["python_us_per_step"] = 1e6 * (summary(cpu)["median"] - c_cpu) / n
            entry[tier] = e
        out["steps"][tag] = entry
    rtf = out["steps"]["10ms"]["instance"]["rtf_wall"]["median"]
    out["meets_target_rtf_10ms_instance"] = rtf >= TARGET_RTF_10MS
    out["meets_target_rtf_10ms_fastio"] = out["steps"]["10ms"]["fastio"]["rtf_wall"]["median"] >= TARGET_RTF_10MS
    out["meets_target_rtf_10ms_fmu2slave"] = out["steps"]["10ms"]["fmu2slave"]["rtf_wall"]["median"] >= TARGET_RTF_10MS
    out["profile_instance_10ms"] = profile_instance(u)
    return out


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--fmu", type=Path, help="a built FMU (default: build one into a temp dir)")
    ap.add_argument("--repeats", type=int, default=5)
    args = ap.parse_args(argv)
    with tempfile.TemporaryDirectory(prefix="bench-fmpy-") as tmp:
        fmu = built_fmu(args.fmu, Path(tmp))
        d = prepare(fmu, Path(tmp))
        u = unpack(fmu)
        try:
            print(json.dumps(bench(u, d, args.repeats), indent=2))
        finally:
            u.close()
    return 0


if __name__ == "__main__":
    sys.exit(main())
