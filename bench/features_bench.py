"""What the features beyond the paper (issue 15: actuator dynamics, sensors, ground contact) cost with
them off: the FMU against a reference FMU built before them, measured interleaved in one run.

    python bench/features_bench.py --base OLD.fmu [--fmu NEW.fmu] [--repeats N]

Figures (medians, spread min .. max of the paired ratios): ``model_rhs`` alone (pure RHS evaluations per
CPU second, bench/fmu_raw.c built from each FMU's own sources with the build's flags), and ``fmi2DoStep``
for 60 s of hover and of the open-loop manoeuvre at 10 ms, DOPRI5 and RK4 (simulated s per CPU s); the
final states of old and new are compared bit for bit (the features off are the paper's model).  The
ratio is new / old: 1 = no change.
"""

from __future__ import annotations

import argparse
import json
import sys
import tempfile
from pathlib import Path

if __package__ in (None, ""):
    sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from bench import built_fmu, ratio_summary, round_robin  # noqa: E402
from bench.fmu_bench import CONFIGS, SIM_T, SOLVER_NAME, prepare, run_fmu, run_rhs  # noqa: E402


def compare(new: Path, old: Path, work: Path, repeats: int) -> dict:
    dn, do = prepare(new, work / "new"), prepare(old, work / "old")
    tasks = {"rhs_new": lambda: run_rhs(dn), "rhs_old": lambda: run_rhs(do)}
    for s, sc in CONFIGS:
        name = f"{SOLVER_NAME[s]}_{sc}"
        tasks[f"{name}_new"] = lambda s=s, sc=sc: run_fmu(dn, s, sc)
        tasks[f"{name}_old"] = lambda s=s, sc=sc: run_fmu(do, s, sc)
    runs = round_robin(tasks, repeats, warmup=True)
    rate = {k: [r["calls"] / r["cpu_s"] for r in runs[f"rhs_{k}"]] for k in ("new", "old")}
    out: dict = {"repeats": repeats, "pure_rhs_new_over_old": ratio_summary(rate["new"], rate["old"]),
                 "pure_rhs_ns": {k: 1e9 / sorted(v)[len(v) // 2] for k, v in rate.items()}, "doStep": {}}
    for s, sc in CONFIGS:
        name = f"{SOLVER_NAME[s]}_{sc}"
        a, b = runs[f"{name}_new"], runs[f"{name}_old"]
        out["doStep"][name] = {"cpu_new_over_old": ratio_summary([r["cpu_s"] for r in a], [r["cpu_s"] for r in b]),
                               "sim_s_per_cpu_s_new": SIM_T / sorted(r["cpu_s"] for r in a)[len(a) // 2],
                               "final_state_bitwise_equal": a[0]["x_final"] == b[0]["x_final"]}
    return out


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--base", type=Path, required=True, help="the reference FMU (built before the features)")
    ap.add_argument("--fmu", type=Path, help="the FMU to measure (default: build the working tree's)")
    ap.add_argument("--repeats", type=int, default=7)
    a = ap.parse_args(argv)
    with tempfile.TemporaryDirectory(prefix="bench-features-") as tmp:
        fmu = built_fmu(a.fmu, Path(tmp))
        print(json.dumps(compare(fmu, a.base, Path(tmp), a.repeats), indent=2))
    return 0


if __name__ == "__main__":
    sys.exit(main())
