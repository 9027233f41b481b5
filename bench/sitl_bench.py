"""The ArduPilot SITL bridge's speed (issue 19): ArduPlane's real-time factor against the FMU bridge and
against the cheapest backends, and the bridge's own cost per frame.

    python bench/sitl_bench.py [--seconds 60] [--repeats 2] [--out bench/results/sitl.json]

Three physics backends answer the same ArduPlane (V4.5.7 SITL, mavion.parm, --speedup 1000, the default
physics rate of 1200 Hz) for ``--seconds`` of physics time, the vehicle standing on its tail (disarmed:
the same ArduPlane work for all), interleaved round-robin (A B C A B C) so that this shared 2-core
machine's load hits them alike:

* ``null``: bench/sitl_null.c, no model: one fixed JSON line per packet (ArduPlane's own limit here);
* ``null_spin``: the same, spinning on non-blocking reads for up to 200 us before it sleeps, so that
  ArduPlane's packet does not have to wake it through the scheduler (the cheapest backend there is; it
  costs a core);
* ``python``: a per-packet Python loop (recvfrom, json.dumps of a vehicle at rest, sendto), the loop the
  issue measured at 4,200-5,000 packets/s;
* ``bridge``: the FMU bridge (fmu_src/sitl_bridge.c through sitl/session.py: the FMU stepped per packet,
  ground contact and actuators on, 100 Hz recording);

then the whole shipped mission (take-off, transition, circuit, landing) through ``sitl.flight.run``, with
the bridge's share of the wall time and the bound it implies for any backend: ArduPlane, armed and
flying (and logging), would go at most RTF / (1 - share) with a backend that cost nothing.
Figures: packets per second and real-time factor (physics s / wall s from the first packet), the
bridge's time per frame inside the C loop (packet received to reply sent, FMU step and recording
included) against the 833 us frame period and against the wall time per frame, and the ratio of the
bridge's real-time factor to the null backend's.
"""

from __future__ import annotations

import argparse
import json
import os
import socket
import statistics
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from tailsitter_fmu.fmu import default_fmu, loop_library  # noqa: E402
from tailsitter_fmu.simulation import unpack  # noqa: E402
from tailsitter_fmu.sitl import flight  # noqa: E402
from tailsitter_fmu.sitl.ardupilot import ArduPilot, find_binary, ports  # noqa: E402
from tailsitter_fmu.sitl.bridge import Bridge  # noqa: E402
from tailsitter_fmu.sitl.environment import Environment, wind_table  # noqa: E402
from tailsitter_fmu.sitl.mixer import load_mixer  # noqa: E402
from tailsitter_fmu.sitl.session import Session  # noqa: E402

INSTANCE = 60
RATE = 1200.0


def _gcs(tcp: int, stop: threading.Event) -> None:
    """A MAVLink client on SERIAL0 (ArduPlane waits for one), reading and dropping everything."""
    from pymavlink import mavutil

    deadline = time.monotonic() + 30
    while True:
        try:
            c = mavutil.mavlink_connection(f"tcp:127.0.0.1:{tcp}", retries=0)
            break
        except OSError:
            if time.monotonic() > deadline:
                return
            time.sleep(0.05)
    while not stop.is_set():
        try:
            c.recv_match(blocking=True, timeout=0.2)
        except Exception:
            break
    c.close()


def _ardupilot(work: Path) -> ArduPilot:
    ap = ArduPilot(find_binary(), work, (flight.data_file("mavion.parm"),), INSTANCE, speedup=1000.0)
    ap.start()
    return ap


SPIN_US = 200   # null_spin: non-blocking reads for up to 200 us before sleeping (no scheduler wake-up)


def null_backend(seconds: float, exe: Path, work: Path, spin_us: int = 0) -> dict:
    tcp, udp = ports(INSTANCE)
    proc = subprocess.Popen([str(exe), str(udp), str(seconds), str(spin_us)], stdout=subprocess.PIPE, text=True)
    ap = _ardupilot(work)
    stop = threading.Event()
    th = threading.Thread(target=_gcs, args=(tcp, stop), daemon=True)
    th.start()
    try:
        out, _ = proc.communicate(timeout=seconds * 5 + 60)
    finally:
        stop.set()
        ap.stop()
        proc.kill()
    n, wall = int(out.split()[0]), float(out.split()[3])
    return {"packets_per_s": n / wall, "rtf": seconds / wall}


def python_backend(seconds: float, work: Path) -> dict:
    tcp, udp = ports(INSTANCE)
    s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    s.bind(("127.0.0.1", udp))
    s.settimeout(30)
    ap = _ardupilot(work)
    stop = threading.Event()
    th = threading.Thread(target=_gcs, args=(tcp, stop), daemon=True)
    th.start()
    t, n, last, wall0 = 0.0, 0, None, 0.0
    try:
        while t < seconds:
            data, peer = s.recvfrom(256)
            if len(data) < 8:
                continue
            rate = int.from_bytes(data[2:4], "little") or 1200
            count = int.from_bytes(data[4:8], "little")
            if n == 0:
                wall0 = time.perf_counter()
            if count != last:
                t += 1.0 / rate
            last = count
            n += 1
            msg = {"timestamp": t, "imu": {"gyro": [0, 0, 0], "accel_body": [9.81, 0, 0]}, "position": [0, 0, -0.18],
                   "velocity": [0, 0, 0], "quaternion": [0.70710678, 0, 0.70710678, 0], "airspeed": 0}
            s.sendto((json.dumps(msg, separators=(",", ":")) + "\n").encode(), peer)
        wall = time.perf_counter() - wall0
    finally:
        stop.set()
        ap.stop()
        s.close()
    return {"packets_per_s": n / wall, "rtf": seconds / wall}


def bridge_backend(seconds: float, work: Path, fmu_unpacked, lib: Path) -> dict:
    tcp, udp = ports(INSTANCE)
    cfg = flight.Config(fmu=Path(fmu_unpacked.path), loop_library=lib)
    b = Bridge(fmu_unpacked, lib, load_mixer(), flight.start_values(cfg), wind_table(Environment()), port=udp)
    session = Session(b, lambda: None)
    ap = _ardupilot(work)
    stop = threading.Event()
    th = threading.Thread(target=_gcs, args=(tcp, stop), daemon=True)
    th.start()
    session.start()
    try:
        while session.t < seconds and session.running:
            time.sleep(0.01)
        wall = time.monotonic() - (session.started_wall or time.monotonic())
        st = b.status
    finally:
        stop.set()
        ap.stop()
        session.stop()
        b.close()
    if session.error:
        raise RuntimeError(session.error)
    return {"packets_per_s": st.packets / wall, "rtf": st.t / wall, "busy_us_per_frame": st.busy_s / st.steps * 1e6,
            "fmu_us_per_frame": st.fmu_s / st.steps * 1e6, "json_us_per_frame": st.json_s / st.steps * 1e6,
            "send_us_per_frame": st.send_s / st.steps * 1e6,
            "busy_of_frame_period": st.busy_s / st.steps * RATE, "busy_of_wall": st.busy_s / wall}


def mission(work: Path, lib: Path, fmu: Path) -> dict:
    cfg = flight.Config(fmu=fmu, loop_library=lib, mission=flight.data_file("circuit.waypoints"), instance=INSTANCE,
                        speedup=1000.0, out=work / "mission.csv", say=lambda s: None)
    t0 = time.monotonic()
    cpu0 = time.process_time()
    res = flight.run(cfg)
    cpu = time.process_time() - cpu0
    s, b = res.summary, res.bridge
    wall = s.sim_time / s.real_time_factor if s else float("nan")
    return {"rtf": s.real_time_factor if s else None, "sim_s": s.sim_time if s else None,
            "wall_s": time.monotonic() - t0, "landed_upright": bool(s and s.landed_upright), "error": res.error,
            "busy_us_per_frame": b.busy_s / b.steps * 1e6, "busy_of_wall": b.busy_s / wall,
            "fmu_us_per_frame": b.fmu_s / b.steps * 1e6, "send_us_per_frame": b.send_s / b.steps * 1e6,
            "python_process_cpu_of_wall": cpu / (time.monotonic() - t0),
            # a backend costing nothing would leave ArduPlane all the wall time the bridge takes
            "rtf_bound_zero_cost_backend": s.real_time_factor / (1.0 - b.busy_s / wall) if s else None}


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seconds", type=float, default=60.0)
    ap.add_argument("--repeats", type=int, default=2)
    ap.add_argument("--out", type=Path, default=ROOT / "bench" / "results" / "sitl.json")
    args = ap.parse_args()
    lib = loop_library()
    fmu = default_fmu()
    u = unpack(fmu)
    runs: dict[str, list[dict]] = {"null": [], "null_spin": [], "python": [], "bridge": []}
    with tempfile.TemporaryDirectory(prefix="sitl-bench-") as tmp:
        tmp = Path(tmp)
        exe = tmp / "sitl_null"
        subprocess.run(["gcc", "-std=c99", "-O2", "-Wall", "-Wextra", "-Werror", str(ROOT / "bench" / "sitl_null.c"),
                        "-o", str(exe)], check=True)
        for k in range(args.repeats):
            for name in runs:
                work = tmp / f"{name}{k}"
                spin = SPIN_US if name.endswith("_spin") else 0
                r = (null_backend(args.seconds, exe, work, spin) if name.startswith("null") else
                     python_backend(args.seconds, work) if name == "python" else
                     bridge_backend(args.seconds, work, u, lib))
                runs[name].append(r)
                print(f"{name:11s} {r['packets_per_s']:8.0f} packets/s  {r['rtf']:6.2f} x real time"
                      + (f"  bridge {r['busy_us_per_frame']:.1f} us/frame (FMU {r['fmu_us_per_frame']:.1f}, JSON "
                         f"{r['json_us_per_frame']:.1f}, sendto {r['send_us_per_frame']:.1f}) = "
                         f"{100 * r['busy_of_frame_period']:.1f} % of the frame period, {100 * r['busy_of_wall']:.1f} % "
                         "of the wall time"
                         if name.startswith("bridge") else ""), flush=True)
        m = mission(tmp, lib, fmu)
    u.close()
    med = {n: {k: statistics.median(r[k] for r in rs) for k in rs[0]} for n, rs in runs.items()}
    result = {"seconds": args.seconds, "repeats": args.repeats, "physics_rate_hz": RATE, "runs": runs, "median": med,
              "bridge_over_null_rtf": med["bridge"]["rtf"] / med["null"]["rtf"],
              "bridge_over_null_spin_rtf": med["bridge"]["rtf"] / med["null_spin"]["rtf"],
              "bridge_over_python_rtf": med["bridge"]["rtf"] / med["python"]["rtf"], "mission": m,
              "load_average": os.getloadavg()}
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(result, indent=2))
    print(f"bridge / null real-time factor: {result['bridge_over_null_rtf']:.2f}; bridge / python: "
          f"{result['bridge_over_python_rtf']:.2f}; mission: {m['rtf']:.1f} x real time ({m['sim_s']:.0f} s simulated"
          f" in {m['wall_s']:.0f} s, landed upright: {m['landed_upright']}); the bridge {m['busy_us_per_frame']:.1f} us "
          f"per frame, {100 * m['busy_of_wall']:.1f} % of the wall time (a zero-cost backend: at most "
          f"{m['rtf_bound_zero_cost_backend']:.1f} x); this process {100 * m['python_process_cpu_of_wall']:.0f} % of a core")
    print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
