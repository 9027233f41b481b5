"""Issue 20's flight test with the real ArduPlane: the shipped circuit (VTOL take-off, transition, circuit,
back-transition, VTOL landing, in still air) flown by ArduPlane 4.5.7 SITL through the bridge with a
PERTURBED vehicle (every estimable parameter moved, 5 to 67 %, within what the MAVion's ArduPlane tuning
still flies), then ``tailsitter-fmu identify flight`` from the MAVion's values:

(a) from the bridge's CSV (the FMU's truth at 100 Hz, the actuators acting, the ground contact): every
    parameter back within CSV_TOL.  Measured on six flights (this vehicle three times, another
    perturbation twice, the MAVion): the force side and xi_m to round-off (1e-14, 7e-6), the damping
    to 1e-3, km 4e-3, the inertias 0.1 to 1.1 % low (the moment's trapezoid over 10 ms steps of the
    20-30 ms actuator lags);
(b) from ArduPilot's own DataFlash log, what an autopilot knows: its EKF3's attitude and velocity (25 Hz),
    its IMU (300 Hz, after its 20 Hz low-pass filters: read 11.3 ms later), its servo outputs (RCOU at
    25 Hz) through the SITL mixer and the given actuator lags (``--set actuator_dynamics=1``), resampled
    onto 100 Hz (``--rate 100``: three times faster to fit than the IMU's 300 Hz, the default, and
    within 2 % points of it), the ground found from the log.  Looser, and only for what the log
    determines (BIN_TOL; the worst of the six flights is 0.28 to 0.41 of each bound): Cd0 0.9 %, Cy0
    2.9 % (the EKF's velocity wanders by 5-7 cm/s, like a wind), kf 0.16 %, xi_m 0.55 %, Jyy 6 %,
    Jzz 5 %, phi_mw_r 9 %.  The others are data-limited: the lift's split (Cla, xi_f) and the roll
    axis (Jxx, phi_mw_p, km) by the 25 Hz servo log (the differential elevon, which the roll loop
    moves at 5-12 Hz, is known to 20 % rms between its samples): 13 to 27 % off on Jxx; ac_offset
    4-10 %; the pitch damping by the EKF's velocity wander (12 to 46 %).  BIN_GUARD only bounds those
    (a fit without the actuator lags fails it: km -54 %, phi_mw_p -62 %), phi_mw_q not at all
    (docs/identification.md has the figures).

Every bound is below the perturbation of its parameter: the MAVion's values, the fit's start, fail it.
"""

from __future__ import annotations

import contextlib
import io
import re
from pathlib import Path

import numpy as np
import pytest

from conftest import ArduPilotFlight, fly_ardupilot
from sitl_support import instance
from tailsitter_fmu.cli import main
from tailsitter_fmu.parameters import load_parameter_file, with_overrides
from tailsitter_fmu.simulation import read_result

PERTURBED = dict(Cd0=0.12, Cy0=0.12, Cla=6.6, ac_offset=-0.025, xi_f=0.30, xi_m=0.72, kf=4.7e-6, km=3.0e-7,
                 phi_mw_p=0.30, phi_mw_q=0.40, phi_mw_r=0.15, Jxx=0.0045, Jyy=0.0045, Jzz=0.0090)
CSV_TOL = dict(Cd0=1e-9, Cy0=1e-9, Cla=1e-9, ac_offset=1e-9, xi_f=1e-9, kf=1e-9, xi_m=1e-4, km=1.5e-2,
               phi_mw_p=5e-3, phi_mw_q=5e-3, phi_mw_r=5e-3, Jxx=3e-2, Jyy=3e-2, Jzz=3e-2)
BIN_TOL = dict(Cd0=0.03, Cy0=0.08, kf=0.005, xi_m=0.02, Jyy=0.15, Jzz=0.12, phi_mw_r=0.25)
BIN_GUARD = dict(Cla=0.4, xi_f=0.4, ac_offset=0.4, km=0.4, phi_mw_p=0.4, Jxx=0.4)
PHYSICS_PER_LOG_SECOND = (1e6 / 1200.0) / 833.0    # ArduPilot SITL's clock: 833 us per 1/1200 s frame


@pytest.fixture(scope="module")
def perturbed_flight(ardupilot_binary: Path, fmu_path: Path, tmp_path_factory: pytest.TempPathFactory) -> ArduPilotFlight:
    sets = [a for k, v in PERTURBED.items() for a in ("--set", f"{k}={v!r}")]
    f = fly_ardupilot(tmp_path_factory.mktemp("perturbed") / "perturbed.csv", instance(16), *sets, fmu=fmu_path)
    assert f.returncode == 0 and "landed upright" in f.stdout, f.stdout + f.stderr
    return f


def _identify(log: Path, out: Path, *extra: str, said: list[str] | None = None) -> dict[str, float]:
    text = io.StringIO()
    with contextlib.redirect_stdout(text):
        rc = main(["identify", "flight", str(log), "--out", str(out), *extra])
    assert rc == 0, text.getvalue()
    if said is not None:
        said.append(text.getvalue())
    return load_parameter_file(out)


def _rel(got: dict[str, float], names) -> dict[str, float]:
    return {n: abs(got[n] / PERTURBED[n] - 1.0) for n in names}


def test_the_bounds_would_fail_the_mavion_s_values() -> None:
    mavion = with_overrides(None, {})
    for tol in (CSV_TOL, BIN_TOL):
        worst = {k: abs(mavion[k] / PERTURBED[k] - 1.0) for k in tol}
        assert all(worst[k] > tol[k] for k in tol), {k: (worst[k], tol[k]) for k in tol if worst[k] <= tol[k]}
    assert set(CSV_TOL) == set(PERTURBED) and set(BIN_TOL) | set(BIN_GUARD) == set(PERTURBED) - {"phi_mw_q"}


@pytest.mark.requires_ardupilot
def test_the_bridge_s_csv_is_identified_back(perturbed_flight: ArduPilotFlight, tmp_path: Path) -> None:
    got = _identify(perturbed_flight.csv, tmp_path / "csv.toml")
    rel = _rel(got, CSV_TOL)
    assert all(rel[k] < CSV_TOL[k] for k in CSV_TOL), rel
    report = (tmp_path / "csv.report.txt").read_text()
    assert "actuators with dynamics (the lag states *_act" in report
    assert re.search(r"\d+ samples on or near the ground left out", report)


@pytest.mark.requires_ardupilot
def test_ardupilot_s_log_is_identified_back(perturbed_flight: ArduPilotFlight, tmp_path: Path) -> None:
    said: list[str] = []
    got = _identify(perturbed_flight.bin, tmp_path / "bin.toml", "--set", "actuator_dynamics=1", "--rate", "100",
                    said=said)
    assert "note: the log holds the actuator outputs at 25 Hz only" in said[0] and "act at once" not in said[0]
    rel = _rel(got, {**BIN_TOL, **BIN_GUARD})
    assert all(rel[k] < BIN_TOL[k] for k in BIN_TOL), rel
    assert all(rel[k] < BIN_GUARD[k] for k in BIN_GUARD), rel
    assert got["actuator_dynamics"] == 1                        # the identified vehicle keeps its given lags
    report = (tmp_path / "bin.report.txt").read_text()
    for words in ("p, q, r, accel_x, accel_y, accel_z read 11.3 ms later", "steps 3.332 to 4.165 ms) onto",
                  "the logged commands through the given actuator dynamics (tau_omega 0.03 s, tau_delta 0.02 s",
                  "or at rest on less than 90% of the weight in thrust) or within 0.5 s of it left out",
                  "the log holds the actuator outputs at 25 Hz only"):   # (the roll axis is log-limited)
        assert words in report, words
    # the samples fitted are in the air: after the lift-off, before the touchdown (the bridge's truth)
    m = re.search(r"samples at (\S+) Hz, t = (\S+) to (\S+) s", report)
    assert m and m.group(1) == "100", report
    r = read_result(perturbed_flight.csv)
    air = np.flatnonzero(r["ground_force"][100:] == 0.0) + 100
    lift_off, touchdown = r["time"][air[0]], r["time"][air[-1]]
    first, last = (float(m.group(k)) * PHYSICS_PER_LOG_SECOND for k in (2, 3))
    assert lift_off < first < lift_off + 1.5 and touchdown - 1.5 < last < touchdown, (lift_off, first, last, touchdown)
