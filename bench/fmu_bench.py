"""The FMU without any Python: bench/fmu_raw.c drives the built binary through the FMI 2.0 API.

    python bench/fmu_bench.py [--fmu X.fmu] [--repeats N]

Figures (60 s of flight at 10 ms communication steps, CPU time of the process):

* simulated seconds per CPU second, hover and an open-loop manoeuvre, for the adaptive
  Dormand-Prince 5(4) (solver = 0, tolerance 1e-6) and fixed-step RK4 (solver = 1, 1 ms);
* RHS evaluations: the FMU exports no counter, so they are counted by replaying exactly what
  fmi2DoStep does (the FMU's own model and solver sources, from the FMU's sources/ folder, with
  its compiler flags) and reading the solver's counters; the replay's final state must equal the
  FMU's bit for bit, which proves the count is the FMU's.  For RK4 the count is also derived
  (4 per substep, ceil(h / fixed_step) substeps) and checked against the replay;
* pure RHS evaluations per second (model_rhs alone in a loop), and from it the share of the
  FMU's step time spent in the right-hand side; the rest is the integrator and the FMI layer.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import shutil
import subprocess
import sys
import tempfile
import zipfile
from dataclasses import dataclass
from pathlib import Path

if __package__ in (None, ""):
    sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from bench import ROOT, built_fmu, ratio_summary, round_robin, summary  # noqa: E402

DRIVER = ROOT / "bench" / "fmu_raw.c"
SIM_T = 60.0
COMM_H = 0.01
FIXED_STEP = 1e-3
TOL = 1e-6
RHS_CALLS = 2_000_000
TARGET_RHS_PER_S = 1e6


@dataclass
class Drivers:
    directory: Path      # the unzipped FMU
    so: Path
    sources: Path
    fmu_exe: Path
    model_exe: Path
    cflags: list[str]


def fmi_headers() -> Path:
    import fmpy

    return Path(fmpy.__file__).parent / "c-code"


def _cc(cmd: list[str]) -> None:
    proc = subprocess.run(cmd, capture_output=True, text=True)
    if proc.returncode != 0:
        raise RuntimeError("compilation failed:\n  " + " ".join(cmd) + "\n" + proc.stderr.strip())


def prepare(fmu: Path, work: Path) -> Drivers:
    """Unzip the FMU into work/ and compile both drivers against its own sources."""
    sys.path.insert(0, str(ROOT))
    import build  # the project's build script: same compiler flags as the FMU binary

    d = work / "fmu"
    if d.exists():
        shutil.rmtree(d)
    with zipfile.ZipFile(fmu) as z:
        z.extractall(d)
    so = d / "binaries" / "linux64" / "TailSitter.so"
    src = d / "sources"
    cc = os.environ.get("CC", "gcc")
    # the model's flags minus the ones that only concern a shared library's hygiene
    cflags = [f for f in build.CFLAGS if f not in ("-Werror", "-Wpedantic")]
    fmu_exe = work / "fmu_raw"
    model_exe = work / "model_raw"
    _cc([cc, "-std=c99", "-O2", "-I", str(src), "-I", str(fmi_headers()), str(DRIVER), "-ldl", "-lm",
         "-o", str(fmu_exe)])
    model_sources = sorted(str(p) for p in src.glob("*.c") if p.name != "fmi2.c")
    _cc([cc, *cflags, "-DBENCH_MODEL", "-I", str(src), str(DRIVER), *model_sources, "-lm", "-o", str(model_exe)])
    return Drivers(d, so, src, fmu_exe, model_exe, cflags)


def _run(cmd: list[str]) -> dict:
    proc = subprocess.run([str(c) for c in cmd], capture_output=True, text=True, timeout=600)
    if proc.returncode != 0:
        raise RuntimeError(f"{' '.join(map(str, cmd))} failed ({proc.returncode}): {proc.stderr.strip()}")
    return json.loads(proc.stdout)


def run_fmu(d: Drivers, solver: int, scenario: str, T: float = SIM_T, h: float = COMM_H, io: int = 0,
            fixed_step: float = FIXED_STEP, tol: float = TOL) -> dict:
    return _run([d.fmu_exe, "fmu", d.so, solver, repr(fixed_step), repr(tol), repr(T), repr(h), scenario, io])


def run_replay(d: Drivers, solver: int, scenario: str, T: float = SIM_T, h: float = COMM_H,
               fixed_step: float = FIXED_STEP, tol: float = TOL) -> dict:
    return _run([d.model_exe, "replay", solver, repr(fixed_step), repr(tol), repr(T), repr(h), scenario])


def run_rhs(d: Drivers, n: int = RHS_CALLS) -> dict:
    return _run([d.model_exe, "rhs", n])


CONFIGS = [(0, "hover"), (0, "manoeuvre"), (1, "hover"), (1, "manoeuvre")]
SOLVER_NAME = {0: "dopri5", 1: "rk4"}


def bench(fmu: Path, work: Path, repeats: int) -> dict:
    d = prepare(fmu, work)
    tasks = {f"{SOLVER_NAME[s]}_{sc}": (lambda s=s, sc=sc: run_fmu(d, s, sc)) for s, sc in CONFIGS}
    tasks["pure_rhs"] = lambda: run_rhs(d)
    runs = round_robin(tasks, repeats, warmup=False)
    rhs_runs = runs.pop("pure_rhs")
    rhs_rate = [r["calls"] / r["cpu_s"] for r in rhs_runs]
    pure = summary(rhs_rate)
    out: dict = {
        "setup": {"simulated_s": SIM_T, "communication_step_s": COMM_H, "tolerance": TOL,
                  "rk4_fixed_step_s": FIXED_STEP, "repeats": repeats, "clock": "CLOCK_PROCESS_CPUTIME_ID",
                  "cflags": " ".join(d.cflags)},
        "pure_rhs": {"calls_per_run": RHS_CALLS, "rhs_per_s": pure,
                     "ns_per_rhs": 1e9 / pure["median"], "target_rhs_per_s": TARGET_RHS_PER_S},
        "configs": {},
    }
    for s, sc in CONFIGS:
        name = f"{SOLVER_NAME[s]}_{sc}"
        rs = runs[name]
        rep = run_replay(d, s, sc)
        exact = all(a == b for a, b in zip(rep["x_final"], rs[0]["x_final"]))
        if not exact:
            diff = max(abs(a - b) for a, b in zip(rep["x_final"], rs[0]["x_final"]))
        n_rhs = rep["n_rhs"]
        cpu = [r["cpu_s"] for r in rs]
        entry = {
            "solver": SOLVER_NAME[s], "scenario": sc, "comm_steps": rs[0]["steps"],
            "cpu_s": summary(cpu),
            "sim_s_per_cpu_s": summary([SIM_T / c for c in cpu]),
            "rhs_evaluations": n_rhs,
            "rhs_count_method": "replay of fmi2DoStep with the FMU's own sources (solver counters)",
            "replay_matches_fmu_bitwise": exact,
            "internal_steps": rep["n_steps"], "rejected_steps": rep["n_rejected"],
            "rhs_per_comm_step": n_rhs / rs[0]["steps"],
            "rhs_per_s": summary([n_rhs / c for c in cpu]),
            # share of the FMU's CPU time spent in model_rhs at the pure-RHS rate
            "rhs_share_of_step_time": (n_rhs / pure["median"]) / summary(cpu)["median"],
            # the brief's timing estimate: every CPU second of the FMU spent in RHS (an upper bound)
            "rhs_upper_bound_from_timing": summary(cpu)["median"] * pure["median"],
        }
        if not exact:
            entry["replay_max_abs_diff"] = diff
        if s == 1:
            sub = math.ceil(COMM_H / FIXED_STEP * (1 - 1e-12))
            entry["rhs_derived_4_per_substep"] = 4 * sub * rs[0]["steps"]
            entry["rhs_derived_matches_replay"] = entry["rhs_derived_4_per_substep"] == n_rhs
        entry["meets_target_rhs_per_s"] = entry["rhs_per_s"]["median"] >= TARGET_RHS_PER_S
        out["configs"][name] = entry
    out["rk4_vs_dopri5_hover_cpu"] = ratio_summary([r["cpu_s"] for r in runs["rk4_hover"]],
                                                   [r["cpu_s"] for r in runs["dopri5_hover"]])
    return out


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--fmu", type=Path, help="a built FMU (default: build one into a temp dir)")
    ap.add_argument("--repeats", type=int, default=9)
    args = ap.parse_args(argv)
    with tempfile.TemporaryDirectory(prefix="bench-fmu-") as tmp:
        fmu = built_fmu(args.fmu, Path(tmp))
        print(json.dumps(bench(fmu, Path(tmp), args.repeats), indent=2))
    return 0


if __name__ == "__main__":
    sys.exit(main())
