"""Issues 20 and 26: the real ArduPlane flies the shipped circuit (VTOL take-off, transition, circuit,
back-transition, VTOL landing, in still air) through the bridge with a PERTURBED vehicle (every estimable
parameter moved, 5 to 67 %, within what the MAVion's ArduPlane tuning still flies), with the shipped
mavion.parm and its logging block (LOG_BITMASK bit 20: the rate controllers' outputs every loop), the
bridge recording its CSV at 300 Hz; then ``tailsitter-fmu identify flight`` from the MAVion's values:

(a) from the bridge's CSV (the FMU's truth: the actuators acting, the ground contact): every parameter
    back within CSV_TOL (the force side and xi_m to round-off, the damping to 5e-3, km and the inertias
    to 1.5-3 %: the moment's trapezoid over the samples of the 20-30 ms actuator lags);
(b) the same CSV with the noise of a real MEMS IMU added (examples/identification/flight_coverage.py: a
    BMI088's densities), NOISE_SEEDS draws: the 95 % intervals (the coloured-residual one or the block
    jackknife's, the wider) hold the truth as often as the two-sided 99 % region of the count allows
    (identify/coverage.py, with the estimates' correlation within one fit), where the independent-sample
    intervals do not;
(c) from ArduPilot's own DataFlash log, what an autopilot knows: its EKF3's attitude and velocity, its IMU
    after its 20 Hz filters (read 11.3 ms later), its servo outputs (RCOU at 25 Hz) reconstructed at the
    loop rate between their samples from the rate controllers' outputs (logs/servo_rate.py) through the
    SITL mixer and the given actuator lags (``--set actuator_dynamics=1``), resampled onto 100 Hz, its
    EKF's velocity error in the intervals (--velocity-sd 0.05, --sideslip-scale-sd 0.015, the defaults for
    a log: identify/velocity_error.py).  On six new flights of three vehicles the log's intervals held the
    truth 83 times of 84 (docs/identification.md; 68 of 84 without the velocity's error), every one of them
    13 or 14 of its 14, and every parameter the report called determined (95 % interval within +-5 %) was
    inside its interval and within 2.8 % of the truth.  So the test requires: every determined parameter
    inside its interval and within DETERMINED_TOL of the truth, at least BIN_INSIDE of the 14 intervals
    holding the truth, at least ROBUST_INSIDE of the seven ROBUST ones (one flight cannot ask more of 95 %
    intervals), and all of those once twice as wide.

Every CSV bound is below the perturbation of its parameter: the MAVion's values, the fit's start, fail it.
The coverage studies over more flights and vehicles: docs/identification.md.
"""

from __future__ import annotations

import contextlib
import io
import re
import sys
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
DETERMINED_TOL = 0.05        # a parameter the report calls determined: within 5 % of the truth (docstring)
ROBUST = ("xi_m", "kf", "km", "phi_mw_q", "Jxx", "Jyy", "Jzz")   # inside their intervals in every study flight
BIN_INSIDE = 12
ROBUST_INSIDE = len(ROBUST) - 1
NOISE_SEEDS = (0, 1, 2)
PHYSICS_PER_LOG_SECOND = (1e6 / 1200.0) / 833.0    # ArduPilot SITL's clock: 833 us per 1/1200 s frame


@pytest.fixture(scope="module")
def perturbed_flight(ardupilot_binary: Path, fmu_path: Path, tmp_path_factory: pytest.TempPathFactory) -> ArduPilotFlight:
    sets = [a for k, v in PERTURBED.items() for a in ("--set", f"{k}={v!r}")]
    f = fly_ardupilot(tmp_path_factory.mktemp("perturbed") / "perturbed.csv", instance(16), "--record-rate", "300",
                      *sets, fmu=fmu_path)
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
    worst = {k: abs(mavion[k] / PERTURBED[k] - 1.0) for k in CSV_TOL}
    assert all(worst[k] > CSV_TOL[k] for k in CSV_TOL), {k: (worst[k], CSV_TOL[k]) for k in CSV_TOL
                                                        if worst[k] <= CSV_TOL[k]}
    assert set(CSV_TOL) == set(PERTURBED)


@pytest.mark.requires_ardupilot
def test_the_bridge_s_csv_is_identified_back(perturbed_flight: ArduPilotFlight, tmp_path: Path) -> None:
    got = _identify(perturbed_flight.csv, tmp_path / "csv.toml")
    rel = _rel(got, CSV_TOL)
    assert all(rel[k] < CSV_TOL[k] for k in CSV_TOL), rel
    report = (tmp_path / "csv.report.txt").read_text()
    assert "actuators with dynamics (the lag states *_act" in report
    assert re.search(r"\d+ samples on or near the ground left out", report)


def _inside(fit, truth: dict[str, float]) -> np.ndarray:
    t = np.array([truth[n] for n in fit.names])
    return (fit.ci[:, 0] <= t) & (t <= fit.ci[:, 1])


@pytest.mark.requires_ardupilot
def test_the_csv_with_imu_noise_holds_the_truth_in_its_intervals(perturbed_flight: ArduPilotFlight) -> None:
    """NOISE_SEEDS draws of a BMI088's noise on the CSV's rates and specific force: the count of intervals
    holding the truth within the 99 % region; the independent-sample intervals (Fit.se_iid) fall below it
    (the residuals are coloured: the filter's window, the actuator lags' trapezoid)."""
    sys.path.insert(0, str(Path(__file__).resolve().parent.parent / "examples" / "identification"))
    from flight_coverage import _noisy

    from tailsitter_fmu.identify import flight
    from tailsitter_fmu.identify.coverage import total_acceptance
    from tailsitter_fmu.identify.flight_data import read_flight

    cols = read_flight(perturbed_flight.csv)
    truth = with_overrides(None, PERTURBED)
    hits, iid, corr = [], [], []
    for seed in NOISE_SEEDS:
        f = flight.identify(_noisy(cols, seed), with_overrides(None, {})).fit
        hits.append(_inside(f, truth))
        t = np.array([truth[n] for n in f.names])
        iid.append(np.abs(f.estimate - t) <= f.t_quantile * f.se_iid)
        corr.append(f.corr)
    lo, hi = total_acceptance(len(NOISE_SEEDS), np.mean(corr, axis=0))
    assert lo <= int(np.sum(hits)) <= hi, (int(np.sum(hits)), lo, hi, dict(zip(f.names, np.sum(hits, axis=0))))
    assert int(np.sum(iid)) < lo, (int(np.sum(iid)), lo)


@pytest.mark.requires_ardupilot
def test_ardupilot_s_log_is_identified_back(perturbed_flight: ArduPilotFlight, tmp_path: Path) -> None:
    said: list[str] = []
    got = _identify(perturbed_flight.bin, tmp_path / "bin.toml", "--set", "actuator_dynamics=1", "--rate", "100",
                    said=said)
    assert "act at once" not in said[0]
    assert got["actuator_dynamics"] == 1                        # the identified vehicle keeps its given lags
    report = (tmp_path / "bin.report.txt").read_text()
    assert re.search(r"steps 3.332 to [0-9.]+ ms\) onto", report), report
    for words in ("p, q, r, accel_x, accel_y, accel_z read 11.3 ms later",
                  "the logged commands through the given actuator dynamics (tau_omega 0.03 s, tau_delta 0.02 s",
                  "or at rest on less than 90% of the weight in thrust) or within 0.5 s of it left out",
                  "standard errors: corrected for coloured residuals (Morelli and Klein 1997)"):
        assert words in report, words
    # the servo outputs between the 25 Hz RCOU samples from the rate controllers' loop-rate outputs
    m = re.search(r"the log holds the servo outputs at 25 Hz \(RCOU\), between its samples reconstructed at the loop "
                  r"rate \(300 Hz\) from the rate controllers' outputs \(PIDR, PIDP, RATE\) over (\d+) % of the log",
                  report)
    assert m and int(m.group(1)) >= 90, report
    # every parameter the report calls determined: within 5 % of the truth
    rows = {r[0]: r for r in re.findall(r"^  (\w+) +\S+ +(\S+) +(\S+) +\S+  \[(\S+), (\S+)\] +\S+ *(.*)$", report,
                                        re.M)}
    assert set(rows) == set(PERTURBED), report
    determined = [n for n, r in rows.items() if r[5] == ""]
    assert len(determined) >= 4, report
    assert all(abs(float(rows[n][1]) / PERTURBED[n] - 1.0) < DETERMINED_TOL for n in determined), \
        {n: rows[n] for n in determined}
    assert re.search(r"^Determined \(the 95 % interval within \+-5 % of the estimate\): " + ", ".join(determined)
                     + "$", report, re.M), report
    # the intervals hold the truth as they did in every flight of the study
    inside = {n: float(r[3]) <= PERTURBED[n] <= float(r[4]) for n, r in rows.items()}
    # (four to six determined ones: right 95 % intervals miss one of them in about a fifth of flights, two in
    # 2 %; a CI flight with the weathervaning file missed Cd0 by 0.0001 of its 0.0007 half-width)
    assert sum(not inside[n] for n in determined) <= 1, {n: rows[n] for n in determined if not inside[n]}
    # (one flight: seven 95 % intervals miss one of them about a third of the time even when they are right;
    # at least ROBUST_INSIDE of them hold the truth (three or more misses: 0.4 % for right intervals), and every
    # one holds it once twice as wide (z 3.9: 1e-4 each), which intervals too narrow by half would fail)
    assert sum(inside[n] for n in ROBUST) >= ROBUST_INSIDE, {n: rows[n] for n in ROBUST if not inside[n]}
    wide = {n: abs(PERTURBED[n] - float(r[1])) <= 2.0 * (float(r[4]) - float(r[3])) / 2.0 for n, r in rows.items()}
    assert all(wide[n] for n in ROBUST), {n: rows[n] for n in ROBUST if not wide[n]}
    assert sum(inside.values()) >= BIN_INSIDE, {n: rows[n] for n in rows if not inside[n]}
    assert "the IMU's scale factors known to 0.2 % (accelerometer) and 0.3 % (gyro)" in report
    assert "the actuators between their logged samples: the estimates with the other history the log allows" in report
    assert "the logged velocity's error (the EKF's), 5 cm/s rms per axis correlated over 1.2 s, 4 draws" in report
    assert "the logged lateral air velocity 1.5 % short (an EKF that fuses a zero sideslip" in report
    # the samples fitted are in the air: after the lift-off, before the touchdown (the bridge's truth)
    m = re.search(r"samples at (\S+) Hz, t = (\S+) to (\S+) s", report)
    assert m and m.group(1) == "100", report
    r = read_result(perturbed_flight.csv)
    air = np.flatnonzero(r["ground_force"][100:] == 0.0) + 100
    lift_off, touchdown = r["time"][air[0]], r["time"][air[-1]]
    first, last = (float(m.group(k)) * PHYSICS_PER_LOG_SECOND for k in (2, 3))
    assert lift_off < first and last < touchdown, (lift_off, first, last, touchdown)
    if not re.search(r"\d+ gaps in the samples", report):   # (on a loaded machine ArduPilot drops log messages)
        assert first < lift_off + 1.5 and touchdown - 1.5 < last, (lift_off, first, last, touchdown)
