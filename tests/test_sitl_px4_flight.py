"""The real PX4 SITL binary (PX4 v1.16.0 px4_sitl_default in ../shared/px4/) flying the shipped mission against
the FMU through `tailsitter-fmu sitl px4`: in still air and in a 3 m/s steady wind it takes off from the
ground, transitions, flies the circuit above 10 m/s and lands upright on its tail within a few metres of
home; PX4's own ULog agrees with the physics (its estimated attitude, vehicle_attitude, is the FMU's once
turned into the wing frame; its clock is the physics'); `identify flight` and the viewer read that ULog."""

from __future__ import annotations

import re
import subprocess
import sys
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pytest

from px4_support import px4_instance
from sitl_support import ROOT
from tailsitter_fmu.flight.phases import CODES
from tailsitter_fmu.simulation import read_result
from tailsitter_fmu.sitl.session import tilt_deg

pytestmark = pytest.mark.requires_px4

HOME_RADIUS = 3.0     # m: "within a few metres of home"
MIN_CRUISE = 10.0     # m/s: the circuit is flown above this


@dataclass
class Px4Flight:
    csv: Path
    ulg: Path
    stdout: str
    stderr: str
    returncode: int


def fly_px4(out: Path, instance: int, *extra: str, fmu: Path | None = None) -> Px4Flight:
    cmd = [sys.executable, "-m", "tailsitter_fmu", "sitl", "px4", "--mission", "circuit", "--out", str(out), "-I",
           str(instance), *(["--fmu", str(fmu)] if fmu else []), *extra]
    proc = subprocess.run(cmd, capture_output=True, text=True, cwd=ROOT, timeout=900)
    return Px4Flight(out, out.with_suffix(".ulg"), proc.stdout, proc.stderr, proc.returncode)


@pytest.fixture(scope="module")
def px4_flight(fmu_path: Path, tmp_path_factory: pytest.TempPathFactory) -> Px4Flight:
    """The shipped circuit flown once in still air by the real PX4 binary."""
    return fly_px4(tmp_path_factory.mktemp("px4") / "circuit.csv", px4_instance(10), fmu=fmu_path)


def _check_mission(f: Px4Flight, home_radius: float) -> np.ndarray:
    assert f.returncode == 0, f.stdout + f.stderr
    r = read_result(f.csv)
    t, ph = r["time"], r["phase"]
    ground = r["ground_force"] > 0
    assert ground[10:100].all() and not ground[len(t) // 2] and ground[-1]
    # take-off, transition, fixed-wing flight, back-transition, landing, in that order
    order = [c for k, c in enumerate(ph) if k == 0 or c != ph[k - 1]]
    want = [CODES[n] for n in ("ground", "takeoff", "transition", "cruise", "back-transition")]
    assert [c for c in order if c in want][: len(want)] == want, order
    assert CODES["landing"] in order[order.index(CODES["back-transition"]):]
    cruise = np.flatnonzero(ph == CODES["cruise"])
    last = r["ap_mission_seq"].max()
    circuit = cruise[(t[cruise] > t[cruise[0]] + 5.0) & (r["ap_mission_seq"][cruise] < last)]
    assert t[circuit[-1]] - t[circuit[0]] > 15.0
    assert r["airspeed"][circuit].min() > MIN_CRUISE
    pos = np.stack([r["pos_n"], r["pos_e"]], axis=1)
    assert np.linalg.norm(pos[circuit] - pos[0], axis=1).max() > 100.0   # a circuit of some hundred metres
    air = np.flatnonzero(r["ground_clearance"] > 0.3)
    k = air[-1] + np.flatnonzero(ground[air[-1]:])[0]
    assert abs(r["vel_d"][k - 1]) < 1.5                                 # a gentle touchdown
    assert np.linalg.norm(pos[k] - pos[air[0]]) < home_radius
    ix = {n: i for i, n in enumerate(r.dtype.names)}
    rows = np.stack([r[n] for n in r.dtype.names], axis=1)
    assert tilt_deg(rows, ix)[-1] < 15.0
    assert "landed upright" in f.stdout
    return r


def test_the_shipped_mission_in_still_air(px4_flight: Px4Flight) -> None:
    _check_mission(px4_flight, HOME_RADIUS)
    for words in ("take-off at t =", "transition started", "touchdown at t =", "cruise airspeed", "x real time"):
        assert words in px4_flight.stdout
    assert px4_flight.ulg.stat().st_size > 1_000_000                   # PX4's own log, kept beside the CSV


def test_the_shipped_mission_in_a_3_m_s_steady_wind(fmu_path: Path, tmp_path: Path) -> None:
    f = fly_px4(tmp_path / "wind.csv", px4_instance(11), "--wind", "3", "--wind-from", "270", fmu=fmu_path)
    r = _check_mission(f, 2 * HOME_RADIUS)
    np.testing.assert_allclose(r["wind_e"][-1], 3.0)


def test_px4_s_ulog_agrees_with_the_physics(px4_flight: Px4Flight) -> None:
    """PX4's estimated attitude (vehicle_attitude: its hover frame), turned into the wing frame by the log
    reader, follows the FMU's attitude through the whole mission; PX4's clock is the physics' (HIL_SENSOR's
    time_usec: the FMU's time plus one frame)."""
    from tailsitter_fmu.logs import read_log_info

    log, info = read_log_info(px4_flight.ulg)
    r = read_result(px4_flight.csv)
    assert info.kind == "ulg" and info.parameters["MAV_TYPE"] == 19

    def angle(qa: np.ndarray, qb: np.ndarray) -> np.ndarray:
        d = np.abs(np.sum(qa * qb, axis=1))
        return np.degrees(2 * np.arccos(np.clip(d, 0.0, 1.0)))

    q_log = np.stack([log[f"quat_{c}"] for c in "wxyz"], axis=1)
    offsets = np.arange(-0.2, 0.2, 0.004)
    q_fmu = lambda dt: np.stack([np.interp(log["time"] + dt, r["time"], r[f"quat_{c}"]) for c in "wxyz"], axis=1)  # noqa: E731
    err = [np.median(angle(q_log, q_fmu(o) / np.linalg.norm(q_fmu(o), axis=1, keepdims=True))) for o in offsets]
    k = int(np.argmin(err))
    assert abs(offsets[k]) < 0.05 and err[k] < 1.0, (offsets[k], err[k])
    flying = log["phase"] != CODES["ground"]
    ix = {n: i for i, n in enumerate(("quat_w", "quat_x", "quat_y", "quat_z"))}
    assert flying.sum() > 1000 and tilt_deg(q_log, ix)[flying].max() > 60.0   # it flew nose forward


def test_identify_flight_reads_the_ulog_px4_wrote(px4_flight: Px4Flight, tmp_path: Path) -> None:
    out = tmp_path / "vehicle.toml"
    proc = subprocess.run([sys.executable, "-m", "tailsitter_fmu", "identify", "flight", str(px4_flight.ulg), "--set",
                           "actuator_dynamics=1", "--out", str(out)], capture_output=True, text=True, cwd=ROOT,
                          timeout=900)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    assert "Estimates" in proc.stdout and out.is_file()
    from tailsitter_fmu.parameters import default_parameters, load_parameter_file

    p, truth = load_parameter_file(out), default_parameters()
    # the MAVion flew: what the flight determines comes back (the thrust through PX4's own thrust model,
    # THR_MDL_FAC, read from the log; the actuators at the control rate: SDLOG_PROFILE's high-rate topics)
    for name, rel in (("kf", 0.02), ("Cd0", 0.05), ("xi_m", 0.03)):
        assert p[name] == pytest.approx(truth[name], rel=rel), name
    # Cy0 and the yaw damping as the report states them: a flight determines them to 7-21 % (seen: phi_mw_r 11 %
    # low, +-21 %), so each holds the truth within twice its 95 % half-width (z 3.9)
    report = out.with_suffix(".report.txt").read_text()
    rows = {r[0]: r for r in re.findall(r"^  (\w+) +\S+ +(\S+) +\S+ +\S+  \[(\S+), (\S+)\]", report, re.M)}
    for name in ("Cy0", "phi_mw_r"):
        est, lo, hi = (float(x) for x in rows[name][1:])
        assert abs(truth[name] - est) <= (hi - lo), (name, rows[name])


def test_the_viewer_opens_the_csv_and_px4_s_ulog_on_one_timeline(px4_flight: Px4Flight) -> None:
    """`python -m viewer flight.csv flight.ulg`: both load; PX4's clock is the physics' (the log's time span lies
    within the CSV's, its attitude in the wing frame, as the CSV's)."""
    from viewer.loading import load_trajectory

    csv, ulg = load_trajectory(px4_flight.csv), load_trajectory(px4_flight.ulg)
    assert csv.n > 1000 and ulg.n > 1000
    assert csv.t0 - 1.0 <= ulg.t0 and ulg.t1 <= csv.t1 + 1.0
    assert ulg.duration > 0.6 * csv.duration
    for c in ("quat_w", "pos_n", "phase", "omega1", "delta1"):
        assert c in ulg.columns, c
