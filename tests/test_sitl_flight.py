"""The real ArduPlane SITL binary (ArduPlane V4.5.7: --ardupilot, $TAILSITTER_ARDUPLANE or ../shared/ardupilot/)
flying the shipped mission against the FMU through `tailsitter-fmu sitl ardupilot`: in still air and in a 3
m/s steady wind it takes off from the ground, transitions, flies the circuit above 10 m/s and lands upright on
its tail within a few metres of home; ArduPilot's own log agrees with the physics (its AHRS reads pitch 90 deg
standing on the tail); a vehicle whose elevons are wired backwards crashes, and the command says so."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from conftest import ArduPilotFlight, fly_ardupilot
from sitl_support import instance
from tailsitter_fmu.flight.phases import CODES
from tailsitter_fmu.simulation import read_result
from tailsitter_fmu.sitl.mixer import default_mixer_text
from tailsitter_fmu.sitl.session import tilt_deg

pytestmark = pytest.mark.requires_ardupilot   # every test here flies the real ArduPlane SITL binary

HOME_RADIUS = 3.0     # m: "within a few metres of home"
MIN_CRUISE = 10.0     # m/s: the circuit is flown above this


def _check_mission(f: ArduPilotFlight, home_radius: float) -> np.ndarray:
    assert f.returncode == 0, f.stdout + f.stderr
    r = read_result(f.csv)
    t, ph = r["time"], r["phase"]
    ground = r["ground_force"] > 0
    # it stood on the ground, then flew, then stood again
    assert ground[10:100].all() and not ground[len(t) // 2] and ground[-1]   # (it starts 1 mm above the ground)
    # take-off, transition, fixed-wing flight, back-transition, landing, in that order
    order = [c for k, c in enumerate(ph) if k == 0 or c != ph[k - 1]]
    want = [CODES[n] for n in ("ground", "takeoff", "transition", "cruise", "back-transition")]
    assert [c for c in order if c in want][: len(want)] == want, order
    assert CODES["landing"] in order[order.index(CODES["back-transition"]):]
    cruise = np.flatnonzero(ph == CODES["cruise"])
    # the circuit: fixed-wing flight after its first seconds, before the landing item (its approach slows)
    last = r["ap_mission_seq"].max()
    circuit = cruise[(t[cruise] > t[cruise[0]] + 5.0) & (r["ap_mission_seq"][cruise] < last)]
    assert t[circuit[-1]] - t[circuit[0]] > 20.0
    assert r["airspeed"][circuit].min() > MIN_CRUISE
    pos = np.stack([r["pos_n"], r["pos_e"]], axis=1)
    assert np.linalg.norm(pos[circuit] - pos[0], axis=1).max() > 100.0   # a circuit of some hundred metres
    # the touchdown: upright, slowly, near the take-off point
    air = np.flatnonzero(r["ground_clearance"] > 0.3)
    k = air[-1] + np.flatnonzero(ground[air[-1]:])[0]
    assert abs(r["vel_d"][k - 1]) < 1.0
    assert np.linalg.norm(pos[k] - pos[air[0]]) < home_radius
    ix = {n: i for i, n in enumerate(r.dtype.names)}
    rows = np.stack([r[n] for n in r.dtype.names], axis=1)
    assert tilt_deg(rows, ix)[-1] < 15.0
    assert "landed upright" in f.stdout
    return r


def test_the_shipped_mission_in_still_air(ardupilot_flight: ArduPilotFlight) -> None:
    r = _check_mission(ardupilot_flight, HOME_RADIUS)
    for words in ("take-off at t =", "transition started", "touchdown at t =", "cruise airspeed", "x real time"):
        assert words in ardupilot_flight.stdout


def test_the_shipped_mission_in_a_3_m_s_steady_wind(fmu_path: Path, tmp_path: Path) -> None:
    f = fly_ardupilot(tmp_path / "wind.csv", instance(11), "--wind", "3", "--wind-from", "270", fmu=fmu_path)
    r = _check_mission(f, 2 * HOME_RADIUS)
    np.testing.assert_allclose(r["wind_e"][-1], 3.0)   # blowing from the west


def test_ardupilot_s_log_agrees_with_the_physics(ardupilot_flight: ArduPilotFlight) -> None:
    """ArduPilot's DataFlash log beside the CSV: standing on its tail at arming, its EKF's attitude (XKQ, the
    body frame: ATT is the VTOL view of a tailsitter) reads pitch 90 deg; its modes are logged; its pitch
    through the whole flight is the FMU's (its clock is the physics' to a fraction of a second)."""
    from pymavlink import DFReader

    assert ardupilot_flight.bin.stat().st_size > 100_000
    log = DFReader.DFReader_binary(str(ardupilot_flight.bin))
    ekf, modes = [], []
    while (m := log.recv_match(type=["XKQ", "MODE"])) is not None:
        if m.get_type() == "XKQ" and m.C == 0:
            w, x, y, z = m.Q1, m.Q2, m.Q3, m.Q4
            ekf.append((m.TimeUS * 1e-6, math.degrees(math.asin(max(-1.0, min(1.0, 2 * (w * y - x * z)))))))
        elif m.get_type() == "MODE":
            modes.append(m.Mode)
    a = np.array(ekf)
    assert a[0, 1] == pytest.approx(90.0, abs=0.5)           # armed standing on the tail
    assert a[:, 1].min() < 20.0                              # ... and flew the circuit nose forward
    assert 10 in modes                                       # AUTO
    r = read_result(ardupilot_flight.csv)
    pitch = np.degrees(r["pitch"])
    offsets = np.arange(-1.0, 1.0, 0.005)
    err = [np.median(np.abs(np.interp(a[:, 0] + o, r["time"], pitch) - a[:, 1])) for o in offsets]
    k = int(np.argmin(err))
    assert abs(offsets[k]) < 0.5 and err[k] < 0.5, (offsets[k], err[k])


def test_elevons_wired_backwards_crash_and_the_command_says_so(fmu_path: Path, tmp_path: Path) -> None:
    mixer = tmp_path / "reversed.toml"
    mixer.write_text(default_mixer_text().replace("sign = -1", "sign = 1"))
    f = fly_ardupilot(tmp_path / "crash.csv", instance(12), "--mixer", str(mixer), fmu=fmu_path)
    assert f.returncode == 1
    assert "the vehicle crashed at t =" in f.stderr, f.stdout + f.stderr
    r = read_result(f.csv)                     # the flight up to the crash, complete
    assert r["time"][-1] > 40.0 and f.bin.exists()
    k = np.flatnonzero(r["ground_force"] > 0)[-1]
    w, x, y, z = (r[f"quat_{c}"][k] for c in "wxyz")
    assert math.degrees(math.acos(max(-1.0, min(1.0, -2 * (x * z - w * y))))) > 60.0 or \
        math.sqrt(r["vel_n"][k] ** 2 + r["vel_e"][k] ** 2 + r["vel_d"][k] ** 2) > 4.0


def test_attach_serves_an_ardupilot_the_user_started(fmu_path: Path, tmp_path: Path) -> None:
    """As with sim_vehicle.py: the user starts ArduPlane and its ground station, the bridge only serves the
    physics (and reads the flight mode on SERIAL1); when ArduPlane stops, the bridge writes the flight and ends."""
    import subprocess
    import sys
    import time

    from pymavlink import mavutil

    from sitl_support import ROOT
    from tailsitter_fmu.sitl.ardupilot import ArduPilot, find_binary, ports
    from tailsitter_fmu.sitl.flight import data_file

    inst = instance(13)
    tcp, _ = ports(inst)
    out = tmp_path / "attached.csv"
    bridge = subprocess.Popen([sys.executable, "-m", "tailsitter_fmu", "sitl", "ardupilot", "--attach", "-I", str(inst),
                               "--out", str(out), "--fmu", str(fmu_path), "--packet-timeout", "3"],
                              cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    ap = ArduPilot(find_binary(), tmp_path / "ap", (data_file("mavion.parm"),), inst)
    ap.start()
    gcs = None
    try:
        deadline = time.monotonic() + 60
        while gcs is None:
            try:
                gcs = mavutil.mavlink_connection(f"tcp:127.0.0.1:{tcp}", retries=0)
            except OSError:
                assert time.monotonic() < deadline, "ArduPlane did not listen"
                time.sleep(0.1)
        texts = []
        while not any("origin set" in t for t in texts):
            m = gcs.recv_match(type="STATUSTEXT", blocking=True, timeout=1)
            if m is not None:
                texts.append(m.text)
            assert time.monotonic() < deadline, texts
    finally:
        ap.stop()
        if gcs is not None:
            gcs.close()
    stdout, stderr = bridge.communicate(timeout=60)
    assert bridge.returncode == 0, stdout + stderr
    assert "sent no servo packet for 3 s: done" in stdout
    assert "ArduPilot's log is in the logs/ folder of the ArduPlane you started" in stdout
    r = read_result(out)
    assert r["time"][-1] > 15.0
    assert np.all(r["phase"] == CODES["ground"])
    assert (r["ap_mode"][-100:] == 19).all()      # QLOITER (mavion.parm's FLTMODEs), read on SERIAL1
    np.testing.assert_allclose(r["accel_x"][-1], 9.81, atol=0.01)


def test_ctrl_c_ends_the_flight_with_130_keeping_what_was_flown(fmu_path: Path, tmp_path: Path) -> None:
    """SIGINT once the command says the vehicle is taking off (its progress line, at once into a buffered
    pipe): status 130, ``interrupted`` and no traceback, ArduPlane gone, the flight so far written (a
    complete CSV ending in the air)."""
    import os
    import subprocess

    from cli_support import command, env_for, interrupt_when
    from sitl_support import ROOT, child_named

    out = tmp_path / "cut.csv"
    proc = subprocess.Popen(command(["sitl", "ardupilot", "--mission", "circuit", "--out", str(out), "--fmu",
                                     str(fmu_path), "--speedup", "10", "-I", str(instance(18))]),
                            cwd=ROOT, env=env_for(buffered=True), stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
                            text=True)
    arduplane: list[int] = []

    def taking_off(text: str) -> bool:
        if "s: takeoff" in text and not arduplane:
            arduplane.append(child_named(proc.pid, "arduplane"))
        return bool(arduplane)

    text = interrupt_when(proc, taking_off, timeout=600.0)
    assert proc.returncode == 130, text
    assert text.rstrip().endswith("interrupted") and "Traceback" not in text, text
    with pytest.raises(ProcessLookupError):
        os.kill(arduplane[0], 0)
    r = read_result(out)
    assert r["time"][-1] > 0 and r["phase"][-1] != CODES["ground"] and f"wrote {out}" in text
