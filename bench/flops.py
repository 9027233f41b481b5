"""The physical limit: floating-point operations of one RHS evaluation against what this core can do.

    python bench/flops.py [--fmu X.fmu]

How the operations are counted: the model driver (bench/fmu_raw.c, `model_raw count N`, the FMU's
own model sources and compiler flags) runs under `valgrind --tool=callgrind --dump-instr=yes`,
which gives the execution count of every machine instruction.  Each executed instruction of the
model (every function except the driver's main) is classified from `objdump -d`: scalar
add/sub/mul/div/sqrt (addsd, ...) count 1 flop, packed two-lane (addpd, ...) count 2, FMA
count 2 per lane; moves, shuffles, and/xor (fabs, negation), min/max, compares and conversions
count 0.  Two runs (N1 and N2 calls) are differenced, so set-up work cancels; the result is
flops and machine instructions per RHS evaluation as actually executed.  (The VM exposes no
hardware performance counters, so `perf stat` is not an option.)

The peak: a tiny C microbenchmark (written and compiled here with -O2) runs independent chains of
a = a * b + c for (1) scalar SSE2 doubles -- what the FMU's -O2 x86-64 baseline code can use,
(2) two-lane SSE2 vectors, (3) four-lane AVX2 with FMA (-mavx2 -mfma) -- the core's peak; and a
chain of dependent integer adds (1 cycle each) to measure the clock the process actually gets.
"""

from __future__ import annotations

import argparse
import json
import re
import shutil
import subprocess
import sys
import tempfile
from collections import Counter
from pathlib import Path

if __package__ in (None, ""):
    sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from bench import ROOT, summary  # noqa: E402
from bench.fmu_bench import Drivers, prepare  # noqa: E402

N1, N2 = 2000, 12000

_BASE = ("add", "sub", "mul", "div", "sqrt")


def classify(mnemonic: str) -> tuple[str, int] | None:
    """(category, flops) of one x86 instruction, or None if it is not floating-point arithmetic."""
    m = mnemonic.lower()
    if m.startswith("v"):
        m = m[1:]
    fma = re.fullmatch(r"f(n?m(add|sub))(132|213|231)?(s|p)(d|s)", m)
    if fma:
        lanes = 1 if fma.group(4) == "s" else (2 if "x" in m else 2)
        return ("fma", 2 * lanes)
    r = re.fullmatch(r"(add|sub|mul|div|sqrt)(s|p)(d|s)", m)
    if r:
        return (r.group(1), 1 if r.group(2) == "s" else 2)
    return None


def disassemble(exe: Path) -> dict[int, str]:
    out = subprocess.run(["objdump", "-d", "--no-show-raw-insn", str(exe)], capture_output=True, text=True,
                         check=True).stdout
    ins: dict[int, str] = {}
    for line in out.splitlines():
        m = re.match(r"\s+([0-9a-f]+):\s+(\S+)", line)
        if m:
            ins[int(m.group(1), 16)] = m.group(2)
    return ins


def callgrind_counts(exe: Path, n: int, work: Path) -> dict[int, int]:
    """Executed count of each instruction address outside main."""
    out = work / f"cg.{n}.out"
    subprocess.run(["valgrind", "--tool=callgrind", "--dump-instr=yes", "--compress-pos=no",
                    "--compress-strings=no", f"--callgrind-out-file={out}", str(exe), "count", str(n)],
                   capture_output=True, text=True, check=True)
    counts: Counter = Counter()
    fn = ""
    skip_next = False
    for line in out.read_text().splitlines():
        if line.startswith("fn="):
            fn = line[3:]
            continue
        if line.startswith("calls="):
            skip_next = True  # the next cost line is the call's inclusive cost
            continue
        if skip_next:
            skip_next = False
            continue
        m = re.match(r"0x([0-9a-f]+)\s+\S+\s+(\d+)$", line)
        if m and fn != "main":
            counts[int(m.group(1), 16)] += int(m.group(2))
    return counts


def count_rhs(d: Drivers, work: Path) -> dict:
    ins = disassemble(d.model_exe)
    c1 = callgrind_counts(d.model_exe, N1, work)
    c2 = callgrind_counts(d.model_exe, N2, work)
    dn = N2 - N1
    flops: Counter = Counter()
    instr = 0
    for addr in set(c1) | set(c2):
        k = c2.get(addr, 0) - c1.get(addr, 0)
        instr += k
        mn = ins.get(addr)
        cls = classify(mn) if mn else None
        if cls:
            flops[cls[0]] += k * cls[1]
    per = {k: v / dn for k, v in flops.items()}
    return {"flops_per_rhs": sum(per.values()), "by_kind": dict(sorted(per.items())),
            "instructions_per_rhs": instr / dn,
            "fma_used": per.get("fma", 0) > 0,
            "packed_share": None,
            "method": f"callgrind --dump-instr=yes, {N2} minus {N1} model_rhs calls, objdump classification"}


PEAK_C = r"""
#define _POSIX_C_SOURCE 199309L
#include <stdio.h>
#include <time.h>
static double now(void) { struct timespec t; clock_gettime(CLOCK_PROCESS_CPUTIME_ID, &t); return t.tv_sec + 1e-9 * t.tv_nsec; }
#if VBYTES == 8
typedef double V;
#define LANE(v, l) (v)
#else
typedef double V __attribute__((vector_size(VBYTES)));
#define LANE(v, l) (v)[l]
#endif
#define LANES (VBYTES / 8)
/* 12 independent chains held in registers (named variables: -O2 does not unroll an array loop) */
#define CH 12
#define ALL(X) X(0) X(1) X(2) X(3) X(4) X(5) X(6) X(7) X(8) X(9) X(10) X(11)
#define DECL(i) V a##i;
#define INIT(i) for (int l = 0; l < LANES; l++) LANE(a##i, l) = 1.0 + 1e-3 * i + 1e-4 * l;
#define STEP(i) a##i = a##i * b + c;
#define SUM(i) for (int l = 0; l < LANES; l++) s += LANE(a##i, l);
int main(void) {
    ALL(DECL)
    V b, c;
    ALL(INIT)
    for (int l = 0; l < LANES; l++) { LANE(b, l) = 0.999999; LANE(c, l) = 1e-7; }
    long iters = ITERS;
    double t0 = now();
    for (long k = 0; k < iters; k++) {
        ALL(STEP)
        __asm__ volatile("" : "+x"(b));
    }
    double t1 = now();
    double s = 0; ALL(SUM)
    printf("{\"flops_per_s\": %.6g, \"sink\": %g}\n", 2.0 * LANES * CH * (double)iters / (t1 - t0), s);
    /* clock: dependent integer adds, one cycle each */
    long x = 0; long n = ITERS;
    t0 = now();
    for (long k = 0; k < n; k++) __asm__ volatile("add $1,%0\n\tadd $1,%0\n\tadd $1,%0\n\tadd $1,%0\n\tadd $1,%0\n\t"
                                                   "add $1,%0\n\tadd $1,%0\n\tadd $1,%0\n\tadd $1,%0\n\tadd $1,%0" : "+r"(x));
    t1 = now();
    fprintf(stderr, "%.6g %ld\n", 10.0 * (double)n / (t1 - t0), x);
    return 0;
}
"""


def measure_peaks(work: Path, iters: int = 50_000_000, repeats: int = 3) -> dict:
    src = work / "peak.c"
    src.write_text(PEAK_C)
    variants = {"scalar_sse2": (8, []), "sse2_2lane": (16, []), "avx2_fma_4lane": (32, ["-mavx2", "-mfma"])}
    out: dict = {}
    clocks = []
    for name, (vb, extra) in variants.items():
        exe = work / f"peak_{name}"
        p = subprocess.run(["gcc", "-O2", "-std=gnu99", *extra, f"-DVBYTES={vb}", f"-DITERS={iters}L", str(src),
                            "-o", str(exe)], capture_output=True, text=True)
        if p.returncode != 0:
            raise RuntimeError(f"peak microbenchmark {name} does not compile: {p.stderr}")
        rates = []
        for _ in range(repeats):
            p = subprocess.run([str(exe)], capture_output=True, text=True, check=True)
            rates.append(json.loads(p.stdout)["flops_per_s"])
            clocks.append(float(p.stderr.split()[0]))
        out[name] = summary(rates)
    out["clock_hz_measured"] = summary(clocks)
    out["cpu_model"] = _cpuinfo("model name")
    out["cpu_mhz_cpuinfo"] = float(_cpuinfo("cpu MHz") or "nan")
    flags = (_cpuinfo("flags") or "").split()
    out["simd"] = [f for f in ("sse2", "avx", "avx2", "fma", "avx512f") if f in flags]
    return out


def _cpuinfo(key: str) -> str | None:
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith(key):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return None


def bench(d: Drivers, work: Path, rhs_per_s: float | None, quick: bool = False) -> dict:
    if shutil.which("valgrind") is None or shutil.which("objdump") is None:
        cnt = {"error": "valgrind or objdump not installed: flops not counted"}
    else:
        cnt = count_rhs(d, work)
    peaks = measure_peaks(work, iters=20_000_000 if quick else 50_000_000, repeats=2 if quick else 3)
    out = {"count": cnt, "peaks": peaks}
    if rhs_per_s and "flops_per_rhs" in cnt:
        achieved = rhs_per_s * cnt["flops_per_rhs"]
        clock = peaks["clock_hz_measured"]["median"]
        out["achieved"] = {
            "rhs_per_s": rhs_per_s, "flops_per_s": achieved,
            "share_of_scalar_sse2_peak": achieved / peaks["scalar_sse2"]["median"],
            "share_of_sse2_2lane_peak": achieved / peaks["sse2_2lane"]["median"],
            "share_of_avx2_fma_peak": achieved / peaks["avx2_fma_4lane"]["median"],
            "instructions_per_cycle": rhs_per_s * cnt["instructions_per_rhs"] / clock,
            "cycles_per_rhs": clock / rhs_per_s,
            "rhs_per_s_if_flop_bound_scalar": peaks["scalar_sse2"]["median"] / cnt["flops_per_rhs"],
        }
    return out


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--fmu", type=Path, help="a built FMU (default: build one into a temp dir)")
    ap.add_argument("--quick", action="store_true")
    args = ap.parse_args(argv)
    from bench.fmu_bench import run_rhs

    with tempfile.TemporaryDirectory(prefix="bench-flops-") as tmp:
        fmu = args.fmu
        if fmu is None:
            sys.path.insert(0, str(ROOT))
            import build

            fmu = build.build(Path(tmp) / "TailSitter.fmu", verbose=False)
        d = prepare(fmu, Path(tmp))
        r = run_rhs(d)
        print(json.dumps(bench(d, Path(tmp), r["calls"] / r["cpu_s"], args.quick), indent=2))
    return 0


if __name__ == "__main__":
    sys.exit(main())
