"""Lockstep at the machine's speed (issue 28): one whole `circuit` flight of ArduPlane SITL against the FMU
bridge, in several ways of waiting for the next packet, interleaved in one run (A B C ... A B C ...) so that
the load of this shared machine hits them alike.

    python bench/lockstep_bench.py [--repeats 3] [--variants plain,busy,spin200,pinned] [--out FILE.json]

Variants (any subset, in this order per round):

* ``plain``: the bridge blocks in poll for each packet; ArduPlane and the bridge where the scheduler puts them;
* ``busy``: the same with a busy loop (a spinning process, as many as the machine has cores minus one) keeping
  the other cores awake: the reference of the issue (what the flight reaches when no core ever halts);
* ``spinN``: the bridge spins on non-blocking reads for up to N us before it blocks (``Config.spin_us``);
* ``pinned``: ArduPlane and the bridge's thread pinned to one core (``Config.cpu``, sitl/affinity.py);
* ``pinned_spinN``: both;
* ``fifo``: ``plain`` with this process (so the bridge's thread and ArduPlane, which inherit it) under
  SCHED_FIFO priority 1 (needs the privilege).

Then, with ``--campaign N`` (0: skipped), a campaign of N calm flights of the sitl study kind
(``examples/studies/mavion/calm.toml``'s, N replicates) on a local Dask cluster of 1 and of 2 workers, and on an
external ``dask scheduler`` with one ``dask worker --nworkers 2 --nthreads 1``, each pinned (the default) and
not (``[sitl] pin = false``), interleaved: flights per hour per worker core (flights / wall hours / workers;
the wall time of ``run_study`` from the call to its return, the cluster's start included) and the median
real-time factor of the flights.

Figures per flight: the real-time factor (physics s / wall s from ArduPlane's first packet, the summary's),
the wall time, the CPU time of this process and of ArduPlane (getrusage of the reaped child) per simulated
second (what the flight costs the machine: a spin costs CPU, pinning should save some), the bridge's spin
counters (packets caught spinning, waits that ran out, time spent spinning), and whether it landed.
Medians over the repeats, and each variant's paired ratio to ``plain`` of the same round.
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import shutil
import signal
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from tailsitter_fmu.fmu import default_fmu, loop_library  # noqa: E402
from tailsitter_fmu.sitl import affinity, flight  # noqa: E402
from tailsitter_fmu.sitl.ardupilot import bound_ports  # noqa: E402
from tailsitter_fmu.sitl.instances import claim  # noqa: E402

BUSY = "import os, sys\nos.nice(0)\nwhile True: pass\n"


def _children_cpu() -> float:
    r = resource.getrusage(resource.RUSAGE_CHILDREN)
    return r.ru_utime + r.ru_stime


def _self_cpu() -> float:
    r = resource.getrusage(resource.RUSAGE_SELF)
    return r.ru_utime + r.ru_stime


def parse_variant(name: str) -> tuple[int, bool, bool]:
    """(spin_us, pinned, busy) of a variant's name."""
    if name == "plain":
        return 0, False, False
    if name == "busy":
        return 0, False, True
    if name == "pinned":
        return 0, True, False
    if name == "fifo":
        return 0, False, False
    for prefix, pinned in (("pinned_spin", True), ("spin", False)):
        if name.startswith(prefix) and name[len(prefix):].isdigit():
            return int(name[len(prefix):]), pinned, False
    raise SystemExit(f"unknown variant {name!r}: plain, busy, pinned, spinN, pinned_spinN")


def fly(variant: str, work: Path, lib: Path, fmu: Path, speedup: float) -> dict:
    spin, pinned, busy = parse_variant(variant)
    inst = claim("ardupilot", bound_ports, first=60)
    core = affinity.claim_core() if pinned else None
    if pinned and core is None:
        raise SystemExit("no free core to pin to")
    hogs = [subprocess.Popen([sys.executable, "-c", BUSY]) for _ in range(max(1, (os.cpu_count() or 2) - 1))] \
        if busy else []
    try:
        cfg = flight.Config(fmu=fmu, loop_library=lib, mission=flight.data_file("circuit.waypoints"),
                            instance=inst.number, speedup=speedup, out=work / f"{variant}.csv", say=lambda s: None,
                            spin_us=spin, cpu=core.number if core else None)
        c0, s0, t0 = _children_cpu(), _self_cpu(), time.monotonic()
        if variant == "fifo":
            os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(1))
        try:
            res = flight.run(cfg)
        finally:
            os.sched_setscheduler(0, os.SCHED_OTHER, os.sched_param(0))
        wall = time.monotonic() - t0
        child, own = _children_cpu() - c0, _self_cpu() - s0
    finally:
        for h in hogs:
            h.kill()
            h.wait()
        inst.release()
        if core:
            core.release()
    s, b = res.summary, res.bridge
    sim = s.sim_time if s else float("nan")
    waits = (b.spin_hits + b.spin_misses) if b else 0
    return {"rtf": s.real_time_factor if s else float("nan"), "sim_s": sim, "wall_s": wall,
            "landed": bool(s and s.landed_upright), "error": res.error,
            "cpu_per_sim_s": (child + own) / sim, "ardupilot_cpu_per_sim_s": child / sim,
            "python_cpu_per_sim_s": own / sim,
            "bridge_us_per_frame": b.busy_s / b.steps * 1e6 if b and b.steps else float("nan"),
            "spin_hit_share": b.spin_hits / waits if waits else float("nan"),
            "spin_s_per_sim_s": b.spin_s / sim if b else float("nan"),
            "load_average": os.getloadavg()[0]}


CAMPAIGN = """
[study]
name = "bench_{tag}"
kind = "sitl"
figures = ["success", "real_time_factor", "wall_time", "instance", "cpu"]
[sitl]
autopilot = "ardupilot"
speedup = {speedup}
pin = {pin}
[vary.replicate]
grid = {{low = 0, high = {last}, n = {n}}}
"""


def _external_cluster(tmp: Path):  # type: ignore[no-untyped-def]
    """`dask scheduler` and `dask worker --nworkers 2 --nthreads 1` as separate processes; (address, procs)."""
    bindir = Path(sys.executable).parent
    sched_file = tmp / "scheduler.json"
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    sched = subprocess.Popen([str(bindir / "dask"), "scheduler", "--scheduler-file", str(sched_file), "--port", "0",
                              "--dashboard-address", ":0"], stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
                             env=env, start_new_session=True)
    deadline = time.monotonic() + 60
    while not sched_file.exists() and time.monotonic() < deadline:
        time.sleep(0.1)
    address = json.loads(sched_file.read_text())["address"]
    workers = subprocess.Popen([str(bindir / "dask"), "worker", "--scheduler-file", str(sched_file), "--nworkers", "2",
                                "--nthreads", "1", "--no-dashboard"], stdout=subprocess.DEVNULL,
                               stderr=subprocess.DEVNULL, env=env, start_new_session=True)
    from distributed import Client

    with Client(address, timeout="30s") as c:
        c.wait_for_workers(2, timeout=120)
    return address, (sched, workers)


def campaign(setup: str, pin: bool, n: int, tmp: Path, fmu: Path, speedup: float, address: str | None) -> dict:
    from tailsitter_fmu.studies.study import load_study
    from tailsitter_fmu.studies.sweep import run_study

    tag = f"{setup}_{'pinned' if pin else 'plain'}"
    f = tmp / f"{tag}.toml"
    f.write_text(CAMPAIGN.format(tag=tag, speedup=f"{speedup:g}", pin="true" if pin else "false", last=n - 1, n=n))
    study = load_study(f)
    workers = {"local1": 1, "local2": 2, "external2": 2}[setup]
    out = tmp / tag
    t0 = time.monotonic()
    res = run_study(study, out, fmu=fmu, workers=workers, scheduler=address if setup == "external2" else None,
                    plot=False)
    wall = time.monotonic() - t0
    shutil.rmtree(out, ignore_errors=True)
    rtf = [r.figures["real_time_factor"] for r in res.records if r.status == "ok" and r.figures.get("real_time_factor")]
    return {"setup": setup, "pinned": pin, "flights": n, "ok": res.n_ok, "landed": sum(r.figures.get("success") == 1.0
            for r in res.records), "wall_s": wall, "flights_per_hour_per_core": n / (wall / 3600.0) / workers,
            "median_rtf": statistics.median(rtf) if rtf else float("nan"), "load_average": os.getloadavg()[0]}


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--variants", default="plain,busy,spin200,pinned")
    ap.add_argument("--speedup", type=float, default=1000.0)
    ap.add_argument("--campaign", type=int, default=0, metavar="N", help="flights per campaign (0: no campaigns)")
    ap.add_argument("--out", type=Path, default=ROOT / "bench" / "results" / "lockstep.json")
    args = ap.parse_args()
    variants = [v for v in args.variants.split(",") if v]
    for v in variants:
        parse_variant(v)
    lib, fmu = loop_library(), default_fmu()
    runs: dict[str, list[dict]] = {v: [] for v in variants}
    camps: list[dict] = []
    with tempfile.TemporaryDirectory(prefix="lockstep-bench-") as tmp:
        for k in range(args.repeats if variants else 0):
            for v in variants:
                r = fly(v, Path(tmp), lib, fmu, args.speedup)
                runs[v].append(r)
                print(f"round {k} {v:16s} {r['rtf']:6.1f} x real time, {r['wall_s']:5.1f} s wall, CPU "
                      f"{r['cpu_per_sim_s']:.3f} s per simulated s (ArduPlane {r['ardupilot_cpu_per_sim_s']:.3f}, "
                      f"bridge process {r['python_cpu_per_sim_s']:.3f}), spin caught {r['spin_hit_share']:.2f} of "
                      f"the packets, landed {r['landed']}, load {r['load_average']:.1f}"
                      + (f", error: {r['error']}" if r["error"] else ""), flush=True)
        if args.campaign:
            address, procs = _external_cluster(Path(tmp))
            try:
                for setup in ("local1", "local2", "external2"):
                    for pin in (True, False):
                        c = campaign(setup, pin, args.campaign, Path(tmp), fmu, args.speedup, address)
                        camps.append(c)
                        print(f"campaign {setup:9s} {'pinned' if pin else 'plain ':6s} {c['landed']}/{c['flights']} "
                              f"landed in {c['wall_s']:.0f} s: {c['flights_per_hour_per_core']:.0f} flights per hour "
                              f"per core, median {c['median_rtf']:.1f} x real time, load {c['load_average']:.1f}",
                              flush=True)
            finally:
                for p in procs:
                    os.killpg(p.pid, signal.SIGTERM)
                    p.wait(timeout=30)
    runs = {v: rs for v, rs in runs.items() if rs}
    med: dict = {}
    ratio: dict = {}
    if runs:
        first = next(iter(runs))
        keys = [k for k in runs[first][0] if isinstance(runs[first][0][k], (int, float))]
        med = {v: {k: statistics.median(float(r[k]) for r in rs) for k in keys} for v, rs in runs.items()}
        ratio = {v: statistics.median(a["rtf"] / b["rtf"] for a, b in zip(rs, runs[first])) for v, rs in runs.items()}
    result = {"repeats": args.repeats, "speedup": args.speedup, "runs": runs, "median": med,
              "rtf_over_first": ratio, "campaigns": camps, "cpus": os.cpu_count()}
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(result, indent=2))
    for v, m in med.items():
        print(f"{v:16s} median {m['rtf']:6.1f} x real time ({ratio[v]:.2f} x the first), CPU {m['cpu_per_sim_s']:.3f}"
              f" s per simulated s")
    print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
