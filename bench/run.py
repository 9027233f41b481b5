#!/usr/bin/env python3
"""Every benchmark in one run: `python -m bench` (or `python bench/run.py`).

    python -m bench [--quick] [--only fmu,fmpy,scipy,trim,viewer,flops] [--out DIR]

Builds the FMU from the working tree into a temp dir (build.build), then runs, each measured
side by side (interleaved round-robin) in this run: the raw FMU from C (bench/fmu_bench.py), the
FMU through FMPy (bench/fmpy_bench.py), the numpy + solve_ivp alternative (bench/scipy_bench.py),
phi-trim against a root finder (bench/trim_bench.py), the viewer (bench/viewer_bench.py) and the
flop count against the core's peak (bench/flops.py).  Writes bench/results/results.json (every
figure with its spread) and bench/results/results.md (the table).  A benchmark that fails is
reported in the table; it does not stop the others.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import subprocess
import sys
import tempfile
import time
import traceback
from pathlib import Path

if __package__ in (None, ""):
    sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from bench import RESULTS, ROOT  # noqa: E402

NAMES = ("fmu", "fmpy", "scipy", "trim", "viewer", "flops")

# (full, quick) settings
SETTINGS = {
    "fmu_repeats": (15, 5),
    "fmpy_repeats": (5, 2), "fmpy_T": (60.0, 20.0),
    "scipy_repeats": (3, 1), "scipy_loop_repeats": (3, 1), "scipy_loop_T": (10.0, 2.0),
    "trim_repeats": (5, 1),
    "viewer_timeout_s": (300, 180),
}


def _git() -> dict:
    def g(*a: str) -> str:
        p = subprocess.run(["git", *a], cwd=ROOT, capture_output=True, text=True)
        return p.stdout.strip()
    return {"commit": g("rev-parse", "HEAD"), "dirty_files": len(g("status", "--porcelain").splitlines())}


def _machine() -> dict:
    import fmpy
    import numpy
    import scipy

    from bench.flops import _cpuinfo

    return {"cpu": _cpuinfo("model name"), "cores": os.cpu_count(), "load_average": os.getloadavg(),
            "python": platform.python_version(), "numpy": numpy.__version__, "scipy": scipy.__version__,
            "fmpy": fmpy.__version__, "platform": platform.platform()}


def _script(name: str, args: list[str], timeout: float, out_json: Path, t_start: float) -> dict:
    script = ROOT / "bench" / f"{name}.py"
    if not script.is_file():
        return {"status": "absent", "error": f"bench/{name}.py does not exist"}
    t0 = time.perf_counter()
    try:
        p = subprocess.run([sys.executable, str(script), *args], cwd=ROOT, capture_output=True, text=True,
                           timeout=timeout)
    except subprocess.TimeoutExpired:
        return {"status": "failed", "error": f"timed out after {timeout:g} s"}
    res: dict = {"elapsed_s": time.perf_counter() - t0, "stdout_tail": p.stdout.strip().splitlines()[-12:]}
    if p.returncode != 0:
        res.update(status="failed", error=f"exit {p.returncode}: " + " | ".join(p.stderr.strip().splitlines()[-5:]))
        return res
    if not out_json.is_file() or out_json.stat().st_mtime < t_start:
        res.update(status="failed", error=f"{out_json.name} was not written by this run")
        return res
    res.update(status="ok", result=json.loads(out_json.read_text()))
    return res


def run(quick: bool, only: list[str], out_dir: Path) -> dict:
    q = 1 if quick else 0
    S = {k: v[q] for k, v in SETTINGS.items()}
    t_start = time.time()
    report: dict = {"quick": quick, "settings": S, "git": _git(), "machine": _machine(),
                    "started": time.strftime("%Y-%m-%d %H:%M:%S"), "benchmarks": {}}
    B = report["benchmarks"]

    def log(msg: str) -> None:
        print(f"[{time.time() - t_start:6.1f} s] {msg}", flush=True)

    import build  # the project's build script

    from bench import fmu_bench
    from tailsitter_fmu.simulation import unpack

    with tempfile.TemporaryDirectory(prefix="bench-") as tmp:
        work = Path(tmp)
        fmu = build.build(work / "TailSitter.fmu", verbose=False)
        report["fmu_guid"] = build.model_guid()
        log(f"built {fmu.name} (GUID {report['fmu_guid']})")
        drivers = fmu_bench.prepare(fmu, work)
        u = unpack(fmu)

        def guarded(name: str, fn) -> None:
            if name not in only:
                return
            log(f"{name} ...")
            t0 = time.perf_counter()
            try:
                B[name] = {"status": "ok", "result": fn()}
            except Exception as e:  # a failing benchmark is reported, the run goes on
                B[name] = {"status": "failed", "error": f"{type(e).__name__}: {e}",
                           "traceback": traceback.format_exc().splitlines()[-6:]}
            B[name]["elapsed_s"] = time.perf_counter() - t0
            log(f"{name}: {B[name]['status']} ({B[name]['elapsed_s']:.1f} s)")

        try:
            guarded("fmu", lambda: fmu_bench.bench(fmu, work, S["fmu_repeats"]))
            from bench import fmpy_bench, scipy_bench

            guarded("fmpy", lambda: fmpy_bench.bench(u, drivers, S["fmpy_repeats"], T=S["fmpy_T"]))
            guarded("scipy", lambda: scipy_bench.bench(u, drivers, S["scipy_repeats"], S["scipy_loop_repeats"],
                                                       S["scipy_loop_T"]))
            if "flops" in only:
                from bench import flops

                def _flops() -> dict:
                    rate = None
                    if B.get("fmu", {}).get("status") == "ok":
                        rate = B["fmu"]["result"]["pure_rhs"]["rhs_per_s"]["median"]
                    else:
                        r = fmu_bench.run_rhs(drivers)
                        rate = r["calls"] / r["cpu_s"]
                    return flops.bench(drivers, work, rate, quick)

                guarded("flops", _flops)
        finally:
            u.close()

    if "trim" in only:
        log("trim ...")
        B["trim"] = _script("trim_bench", ["--repeats", str(S["trim_repeats"])], 900, RESULTS / "trim.json",
                            t_start)
        log(f"trim: {B['trim']['status']}")
    if "viewer" in only:
        log("viewer ...")
        B["viewer"] = _script("viewer_bench", [], S["viewer_timeout_s"], RESULTS / "viewer.json", t_start)
        log(f"viewer: {B['viewer']['status']}")

    report["machine"]["load_average_end"] = os.getloadavg()
    report["elapsed_s"] = time.time() - t_start
    report["table"] = summary_rows(report)
    out_dir.mkdir(parents=True, exist_ok=True)
    _atomic(out_dir / "results.json", json.dumps(report, indent=2, default=float) + "\n")
    _atomic(out_dir / "results.md", markdown(report))
    log(f"wrote {out_dir / 'results.md'} and results.json")
    return report


# ---- the table -------------------------------------------------------------------------------

def _fmt(x, unit: str = "") -> str:
    if x is None:
        return "n/a"
    if isinstance(x, bool):
        return "yes" if x else "no"
    if isinstance(x, (int, float)):
        a = abs(x)
        if a != 0 and (a >= 1e6 or a < 1e-3):
            s = f"{x:.3g}"
        elif a >= 100:
            s = f"{x:,.0f}"
        elif a >= 10:
            s = f"{x:.1f}"
        else:
            s = f"{x:.3g}"
        return s + (f" {unit}" if unit else "")
    return str(x)


def _spread(s: dict | None, unit: str = "", scale: float = 1.0) -> str:
    if not s or "min" not in s:
        if s and "paired_min" in s:
            return f"{_fmt(s['paired_min'] * scale)} .. {_fmt(s['paired_max'] * scale)}"
        return ""
    return f"{_fmt(s['min'] * scale)} .. {_fmt(s['max'] * scale)}"


def summary_rows(report: dict) -> list[dict]:
    """Rows (section, figure, median, spread, target, met) of the results table."""
    B = report["benchmarks"]
    rows: list[dict] = []

    def row(section, figure, value, spread="", target="", met=None, unit=""):
        rows.append({"section": section, "figure": figure, "value": _fmt(value, unit), "spread": spread,
                     "target": target, "met": met})

    def failed(section, b):
        rows.append({"section": section, "figure": f"{b.get('status', 'not run')}", "value": "",
                     "spread": "", "target": "", "met": None, "note": b.get("error", "")})

    b = B.get("fmu")
    if b and b["status"] == "ok":
        r = b["result"]
        p = r["pure_rhs"]
        row("FMU raw (C)", "model_rhs alone: RHS evaluations / CPU s", p["rhs_per_s"]["median"],
            _spread(p["rhs_per_s"]), ">= 1e6", p["rhs_per_s"]["median"] >= 1e6)
        row("FMU raw (C)", "model_rhs alone: ns per RHS", p["ns_per_rhs"])
        for name, e in r["configs"].items():
            label = f"{e['solver']} {e['scenario']}, 60 s at 10 ms"
            row("FMU raw (C)", f"{label}: simulated s / CPU s", e["sim_s_per_cpu_s"]["median"],
                _spread(e["sim_s_per_cpu_s"]))
            row("FMU raw (C)", f"{label}: RHS evaluations / CPU s ({e['rhs_evaluations']} RHS, "
                f"{e['rhs_per_comm_step']:.2f} per step, count {'exact' if e['replay_matches_fmu_bitwise'] else 'NOT verified'})",
                e["rhs_per_s"]["median"], _spread(e["rhs_per_s"]), ">= 1e6", e["meets_target_rhs_per_s"])
            row("FMU raw (C)", f"{label}: share of step time in model_rhs (rest: integrator, FMI layer)",
                f"{100 * e['rhs_share_of_step_time']:.0f} %")
    elif b:
        failed("FMU raw (C)", b)

    b = B.get("fmpy")
    if b and b["status"] == "ok":
        r = b["result"]
        for tag, e in r["steps"].items():
            for tier in ("instance", "fastio", "fmu2slave", "ctypes", "c"):
                t = e[tier]
                target = ">= 1000" if tag == "10ms" and tier in ("instance", "fastio", "fmu2slave") else ""
                met = t["rtf_wall"]["median"] >= 1000 if target else None
                share = f", Python layer {100 * t['python_layer_share_cpu']:.0f} % of CPU" if tier != "c" else ""
                share += f"; CPU-time RTF {t['rtf_cpu']['median']:,.0f} x, {t['us_per_step_cpu']:.1f} us/step"
                row("FMU via FMPy", f"{tag} steps, {tier}: real-time factor (wall){share}",
                    t["rtf_wall"]["median"], _spread(t["rtf_wall"]), target, met, "x")
        top = r.get("profile_instance_10ms", [])[:3]
        if top:
            row("FMU via FMPy", "cProfile, Instance loop at 10 ms: top self time",
                "; ".join(f"{p['function']} {100 * p['tottime_share']:.0f} %" for p in top))
    elif b:
        failed("FMU via FMPy", b)

    b = B.get("scipy")
    if b and b["status"] == "ok":
        r = b["result"]
        o, lp, rh = r["one_shot"], r["loop"], r["rhs"]
        row("vs numpy + solve_ivp", f"one solve_ivp over 60 s ({o['numpy_nfev']} RHS) vs FMU from C at 10 ms: speed-up",
            o["speedup"]["ratio_of_medians"], _spread(o["speedup"]), ">= 50", o["speedup"]["ratio_of_medians"] >= 50, "x")
        row("vs numpy + solve_ivp", f"solve_ivp per 10 ms step vs FMU2Slave loop ({lp['simulated_s']:g} s): speed-up",
            lp["speedup_fmu2slave"]["ratio_of_medians"], _spread(lp["speedup_fmu2slave"]), ">= 50",
            lp["speedup_fmu2slave"]["ratio_of_medians"] >= 50, "x")
        row("vs numpy + solve_ivp", "solve_ivp per 10 ms step vs tailsitter_fmu Instance loop: speed-up",
            lp["speedup_instance"]["ratio_of_medians"], _spread(lp["speedup_instance"]), ">= 50",
            lp["speedup_instance"]["ratio_of_medians"] >= 50, "x")
        row("vs numpy + solve_ivp", "numpy solve_ivp loop: real-time factor (CPU)", lp["numpy_rtf_cpu"], unit="x")
        row("vs numpy + solve_ivp", "one RHS: numpy us / C us", rh["speedup"]["ratio_of_medians"],
            _spread(rh["speedup"]), unit="x")
        row("vs numpy + solve_ivp", "one RHS in numpy", rh["numpy_us"]["median"], _spread(rh["numpy_us"]), unit="us")
    elif b:
        failed("vs numpy + solve_ivp", b)

    b = B.get("trim")
    if b and b["status"] == "ok":
        r = b["result"]
        pt = r["phi_trim"]
        row("Trim", f"phi-trim, {r['envelope']['n']}-point envelope", 1e3 * pt["median_time_s"], unit="ms")
        for k in ("cold", "continuation"):
            e = r["baseline"][k]
            row("Trim", f"scipy root (hybr), {k} guess: time ratio to phi-trim", e["ratio_to_phi_trim"],
                target=">= 100", met=e["ratio_to_phi_trim"] >= 100, unit="x")
            fails = e.get("successes") is not None and r["envelope"]["n"] - e["successes"]
            row("Trim", f"scipy root (hybr), {k} guess: failures where trims exist", fails, target="0",
                met=fails == 0)
    elif b:
        failed("Trim", b)

    b = B.get("viewer")
    if b and b["status"] == "ok":
        r = b["result"]
        row("Viewer", "start to first frame", r.get("start_to_first_frame_s"), unit="s")
        row("Viewer", "fps, idle", r.get("fps_idle"))
        row("Viewer", "fps, playback x1", r.get("fps_playback_x1"), target=f">= {r.get('target_fps', 30):g}",
            met=r.get("meets_target"))
        if r.get("renderer"):
            row("Viewer", "renderer", r["renderer"])
    elif b:
        failed("Viewer", b)

    b = B.get("flops")
    if b and b["status"] == "ok":
        r = b["result"]
        c, pk = r["count"], r["peaks"]
        if "flops_per_rhs" in c:
            row("Physical limit", "flops per RHS (callgrind, executed)", c["flops_per_rhs"])
            row("Physical limit", "machine instructions per RHS", c["instructions_per_rhs"])
        row("Physical limit", "clock the process gets (dependent adds)", pk["clock_hz_measured"]["median"] / 1e9,
            _spread(pk["clock_hz_measured"], scale=1e-9), unit="GHz")
        for k in ("scalar_sse2", "sse2_2lane", "avx2_fma_4lane"):
            row("Physical limit", f"peak {k} (FMA-loop microbenchmark)", pk[k]["median"] / 1e9,
                _spread(pk[k], scale=1e-9), unit="GFLOP/s")
        a = r.get("achieved")
        if a:
            row("Physical limit", "model_rhs achieved", a["flops_per_s"] / 1e9, unit="GFLOP/s")
            row("Physical limit", "share of scalar SSE2 peak / of AVX2+FMA peak",
                f"{100 * a['share_of_scalar_sse2_peak']:.0f} % / {100 * a['share_of_avx2_fma_peak']:.0f} %")
            row("Physical limit", "instructions per cycle in model_rhs", a["instructions_per_cycle"])
    elif b:
        failed("Physical limit", b)
    return rows


def markdown(report: dict) -> str:
    m = report["machine"]
    lines = [f"# Benchmarks{' (quick)' if report['quick'] else ''}", "",
             f"Run {report['started']}, commit {report['git']['commit'][:10]} "
             f"({report['git']['dirty_files']} files modified in the tree), FMU GUID {report.get('fmu_guid', '?')}.  ",
             f"{m['cpu']}, {m['cores']} cores, load average {m['load_average'][0]:.2f} at start, "
             f"{m['load_average_end'][0]:.2f} at end; Python {m['python']}, numpy {m['numpy']}, scipy {m['scipy']}, "
             f"FMPy {m['fmpy']}.  Total {report['elapsed_s']:.0f} s.", "",
             "Medians over repeats, interleaved round-robin within each benchmark; spread = min .. max "
             "(for ratios: of the paired per-repeat ratios).", "",
             "| section | figure | median | spread | target | met |", "|---|---|---|---|---|---|"]
    for r in report["table"]:
        met = "" if r["met"] is None else ("yes" if r["met"] else "**NO**")
        fig = r["figure"] + (f" ({r['note']})" if r.get("note") else "")
        lines.append(f"| {r['section']} | {fig} | {r['value']} | {r['spread']} | {r['target']} | {met} |")
    return "\n".join(lines) + "\n"


def _atomic(path: Path, text: str) -> None:
    tmp = path.with_name(f".{path.name}.partial")
    tmp.write_text(text, encoding="utf-8")
    os.replace(tmp, path)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="fewer repeats and shorter runs (a smoke test)")
    ap.add_argument("--only", default=",".join(NAMES),
                    help=f"comma-separated subset of {', '.join(NAMES)} (default: all)")
    ap.add_argument("--out", type=Path, default=RESULTS, help="directory for results.json and results.md")
    args = ap.parse_args(argv)
    only = [s.strip() for s in args.only.split(",") if s.strip()]
    bad = [s for s in only if s not in NAMES]
    if bad:
        ap.error(f"unknown benchmark(s) {', '.join(bad)}; choose from {', '.join(NAMES)}")
    sys.path.insert(0, str(ROOT))
    report = run(args.quick, only, args.out)
    print()
    print((args.out / "results.md").read_text())
    failed = [k for k, v in report["benchmarks"].items() if v.get("status") == "failed" and k not in ("viewer",)]
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main())
