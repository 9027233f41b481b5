"""The PX4 SITL bridge's speed (issue 25): PX4's real-time factor against the FMU bridge and against a
backend that costs nothing, and the bridge's own cost per frame.

    python bench/sitl_px4_bench.py [--seconds 40] [--repeats 2] [--out bench/results/sitl_px4.json]

Two backends answer the same PX4 (v1.16.0 px4_sitl_default, the MAVion's parameters, 250 Hz lockstep)
for ``--seconds`` of physics time after PX4's first answer, the vehicle standing on its tail (disarmed:
the same PX4 work for both), interleaved (A B A B) so that this shared 2-core machine's load hits them
alike:

* ``null``: fmu_src/sitl_px4.c with ``null_model`` (no FMU step: the same MAVLink messages of a vehicle
  standing still; the cheapest backend there is, i.e. PX4's own limit here);
* ``bridge``: the FMU bridge (the FMU stepped per frame, ground contact and actuators on, recording);
* both again unpinned: PX4 and the bridge's thread where the scheduler puts them instead of on one claimed core
  (flight.run's default, sitl/affinity.py);

then the whole shipped mission (take-off, transition, circuit, landing) through ``sitl.flight.run``, with
the bridge's share of the wall time and the bound it implies for any backend: PX4, armed and flying
(and logging), would go at most RTF / (1 - share) with a backend that cost nothing.  Figures: the
real-time factor (physics s / wall s from PX4's first answer), the bridge's time per frame inside the C
loop between sending and receiving, and its thread's own CPU time per frame (``cpu``: the FMU step, the
messages, the system calls; the wall time inside a send also holds PX4's wake-up, and, on one core, PX4
itself), against the 4 ms frame period and the wall time, and the ratio of the bridge's real-time factor
to the null backend's.
"""

from __future__ import annotations

import argparse
import json
import statistics
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from tailsitter_fmu.fmu import default_fmu, loop_library  # noqa: E402
from tailsitter_fmu.simulation import unpack  # noqa: E402
from tailsitter_fmu.sitl import affinity, flight, px4_params  # noqa: E402
from tailsitter_fmu.sitl.environment import Environment, wind_table  # noqa: E402
from tailsitter_fmu.sitl.geomagnetic import field  # noqa: E402
from tailsitter_fmu.sitl.instances import claim  # noqa: E402
from tailsitter_fmu.sitl.mixer import load_px4_mixer  # noqa: E402
from tailsitter_fmu.sitl.px4 import (MAX_INSTANCE, SIM_PORT, UNUSABLE_INSTANCES, Px4, bound_ports,  # noqa: E402
                                     find_build)
from tailsitter_fmu.sitl.px4_bridge import Home, Px4Bridge  # noqa: E402
from tailsitter_fmu.sitl.session import Session  # noqa: E402

RATE = 250.0


def standing(seconds: float, work: Path, u, lib: Path, instance: int, null: bool, pin: bool) -> dict:  # type: ignore[no-untyped-def]
    cfg = flight.Config(fmu=Path(u.path), loop_library=lib, autopilot="px4")
    home = Home()
    b = Px4Bridge(u, lib, load_px4_mixer(), flight.start_values(cfg), wind_table(Environment()),
                  field(home.lat, home.lon, home.alt, 2026.0).ned, port=SIM_PORT + instance, null_model=null)
    session = Session(b, lambda: None, who="PX4", waits_for="answer")
    px4 = Px4(find_build(), work, instance, px4_params.load([flight.data_file("mavion-px4.params")]))
    core = affinity.claim_core() if pin else None
    px4.start()
    session.start()
    if core is not None:   # as flight.run does by default: PX4 and the bridge's thread take turns on one core
        affinity.pin_process(px4.pid, core.number)
        affinity.pin_thread(session.thread_id, core.number)
    try:
        while not b.status.locked and session.running:   # PX4's boot runs on the wall clock: from its first answer
            time.sleep(0.005)
        t0, w0, busy0, steps0, cpu0 = b.status.t, time.monotonic(), b.status.busy_s, b.status.steps, b.status.cpu_s
        while session.t < t0 + seconds and session.running:
            time.sleep(0.01)
        wall = time.monotonic() - w0
        st = b.status
    finally:
        px4.stop()
        session.stop()
        b.close()
        if core is not None:
            core.release()
    if session.error:
        raise RuntimeError(session.error)
    steps, busy, cpu = st.steps - steps0, st.busy_s - busy0, st.cpu_s - cpu0
    return {"rtf": (st.t - t0) / wall, "frames_per_s": steps / wall, "busy_us_per_frame": busy / steps * 1e6,
            "cpu_us_per_frame": cpu / steps * 1e6, "cpu_of_wall": cpu / wall,
            "encode_us_per_frame": st.encode_s / st.steps * 1e6, "send_us_per_frame": st.send_s / st.steps * 1e6,
            "fmu_us_per_frame": st.fmu_s / st.steps * 1e6,
            "busy_of_frame_period": busy / steps * RATE, "busy_of_wall": busy / wall}


def mission(work: Path, lib: Path, fmu: Path, instance: int) -> dict:
    cfg = flight.Config(fmu=fmu, loop_library=lib, autopilot="px4", speedup=0.0, mission=flight.data_file("circuit.plan"),
                        instance=instance, out=work / "mission.csv", say=lambda s: None)
    t0 = time.monotonic()
    res = flight.run(cfg)
    s, b = res.summary, res.bridge
    wall = s.sim_time / s.real_time_factor if s else float("nan")
    return {"rtf": s.real_time_factor if s else None, "sim_s": s.sim_time if s else None,
            "wall_s": time.monotonic() - t0, "landed_upright": bool(s and s.landed_upright), "error": res.error,
            "busy_us_per_frame": b.busy_s / b.steps * 1e6, "busy_of_wall": b.busy_s / wall,
            "cpu_us_per_frame": b.cpu_s / b.steps * 1e6, "cpu_of_wall": b.cpu_s / wall,
            "fmu_us_per_frame": b.fmu_s / b.steps * 1e6, "encode_us_per_frame": b.encode_s / b.steps * 1e6,
            "send_us_per_frame": b.send_s / b.steps * 1e6, "wait_of_wall": b.wait_s / wall,
            # a backend costing nothing would leave PX4 all the CPU time the bridge's thread takes (on its one
            # core with PX4: the share of the wall time the bridge's own CPU is)
            "rtf_bound_zero_cost_backend": s.real_time_factor / (1.0 - b.cpu_s / wall) if s else None}


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seconds", type=float, default=40.0)
    ap.add_argument("--repeats", type=int, default=2)
    ap.add_argument("--out", type=Path, default=ROOT / "bench" / "results" / "sitl_px4.json")
    args = ap.parse_args()
    lib = loop_library()
    fmu = default_fmu()
    u = unpack(fmu)
    inst = claim("px4", bound_ports, first=1, last=MAX_INSTANCE, avoid=UNUSABLE_INSTANCES)
    runs: dict[str, list[dict]] = {"null": [], "bridge": [], "null_unpinned": [], "bridge_unpinned": []}
    with tempfile.TemporaryDirectory(prefix="sitl-px4-bench-") as tmp:
        tmp = Path(tmp)
        for r in range(args.repeats):
            for name in runs:
                d = tmp / f"{name}{r}"
                runs[name].append(standing(args.seconds, d, u, lib, inst.number, null=name.startswith("null"),
                                           pin=not name.endswith("unpinned")))
                print(name, r, json.dumps(runs[name][-1]), flush=True)
        (tmp / "mission").mkdir()
        m = mission(tmp / "mission", lib, fmu, inst.number)
    u.close()
    med = {k: {f: statistics.median(x[f] for x in v) for f in v[0]} for k, v in runs.items()}
    result = {"seconds": args.seconds, "repeats": args.repeats, "runs": runs, "median": med, "mission": m,
              "bridge_over_null_rtf": med["bridge"]["rtf"] / med["null"]["rtf"],
              "pinned_over_unpinned_rtf": med["bridge"]["rtf"] / med["bridge_unpinned"]["rtf"],
              "mission_over_bound": (m["rtf"] / m["rtf_bound_zero_cost_backend"]) if m["rtf"] else None}
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(result, indent=2) + "\n")
    print(json.dumps({k: result[k] for k in ("median", "mission", "bridge_over_null_rtf", "pinned_over_unpinned_rtf",
                                             "mission_over_bound")},
                     indent=2))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
