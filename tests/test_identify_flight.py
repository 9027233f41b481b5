"""``identify flight``: a scenario of this project flown through the FMU by a perturbed vehicle
(``simulate turn --params``) is identified back to its parameters within stated tolerances:

* from the result CSV (inputs held over each step): the force-side parameters to 1e-9, the moment
  side (xi_m, km, damping, inertias) to 2e-3 (measured: 6.4e-4 at worst, Jxx), phi and Jxz when freed;
* from a log's columns (continuous actuator samples, no FMU-only columns) of a flight with actuator
  lags: the force side to 1e-9, the moment side to 1e-2, the pitch damping to 0.15 (measured 8.8 %:
  the 20 ms elevon lag at 10 ms samples, docs/identification.md);
* a flight without lateral motion is refused, naming the lateral parameters;
* the filter's derivative is exactly its weighted interval means (the identity the fit rests on);
* a PX4 log of that flight (a .ulg file through pyulog: uneven times, the attitude at half the rate)
  identified back within stated bounds, its gyro filter's delay taken, ``--mixer`` for swapped motors;
  a log without what the fit needs, a mixer for a CSV, a bad rate: refused, naming it (the ArduPlane
  SITL flight of a perturbed vehicle: tests/test_identify_sitl.py).
"""

from __future__ import annotations

import contextlib
import io
import re
import sys
from pathlib import Path

import numpy as np
import pytest

from tailsitter_fmu.cli import main
from tailsitter_fmu.identify import flight
from tailsitter_fmu.identify.catalog import IdentificationError
from tailsitter_fmu.identify.flight_data import apply, apply_intervals, filters, read_flight, samples, savgol
from tailsitter_fmu.parameters import load_parameter_file, with_overrides

sys.path.insert(0, str(Path(__file__).parent))

PERTURBED = dict(Cd0=0.12, Cy0=0.12, Cla=6.6, ac_offset=-0.025, xi_f=0.30, xi_m=0.72, kf=4.7e-6, km=2.6e-7,
                 phi_mw_p=0.30, phi_mw_q=0.30, phi_mw_r=0.20, Jxx=0.0040, Jyy=0.0034, Jzz=0.0068)
FORCE_SIDE = ("Cd0", "Cy0", "Cla", "ac_offset", "xi_f", "kf")
MOMENT_SIDE = ("xi_m", "km", "phi_mw_p", "phi_mw_q", "phi_mw_r", "Jxx", "Jyy", "Jzz")
LOG_COLUMNS = ("time", "pos_n", "pos_e", "pos_d", "vel_n", "vel_e", "vel_d", "quat_w", "quat_x", "quat_y", "quat_z",
               "p", "q", "r", "accel_x", "accel_y", "accel_z", "wind_n", "wind_e", "wind_d", "phase")


def _fly(fmu_path: Path, directory: Path, name: str, *extra: str) -> Path:
    params = directory / "perturbed.toml"
    params.write_text("".join(f"{k} = {v!r}\n" for k, v in PERTURBED.items()))
    out = directory / f"{name}.csv"
    with contextlib.redirect_stdout(io.StringIO()):
        rc = main(["simulate", "turn", "--params", str(params), "--out", str(out), "--fmu", str(fmu_path),
                   "--no-progress", *extra])
    assert rc == 0
    return out


@pytest.fixture(scope="module")
def turn_csv(fmu_path: Path, tmp_path_factory: pytest.TempPathFactory) -> Path:
    """The built-in climbing turn flown by the perturbed vehicle (the paper's model: inputs act at once)."""
    return _fly(fmu_path, tmp_path_factory.mktemp("turn"), "turn")


def _rel(p: dict, names) -> dict[str, float]:
    return {n: abs(p[n] / PERTURBED[n] - 1.0) for n in names}


def test_a_perturbed_vehicle_is_identified_back_from_its_flight(turn_csv: Path, tmp_path: Path) -> None:
    out = tmp_path / "vehicle.toml"
    text = io.StringIO()
    with contextlib.redirect_stdout(text):
        rc = main(["identify", "flight", str(turn_csv), "--out", str(out)])
    assert rc == 0, text.getvalue()
    got = load_parameter_file(out)
    force, moment = _rel(got, FORCE_SIDE), _rel(got, MOMENT_SIDE)
    assert max(force.values()) < 1e-9, force
    assert max(moment.values()) < 2e-3, moment
    report = out.with_suffix(".report.txt").read_text()
    for ratio, value in (("Jyy/Jxx", 0.85), ("Jzz/Jxx", 1.7)):
        m = re.search(rf"{ratio} = (\S+) \+- (\S+)", report)
        assert m and abs(float(m.group(1)) / value - 1.0) < 2e-3, report
    assert "inputs held over each step (the rows recorded after the inputs were set)" in report
    assert "mass = 0.438: weighed" in report
    # the figure: measured (black) and fitted (orange) curves in every panel, residuals below
    from matplotlib.image import imread

    img = (imread(out.with_suffix(".fit.png"))[:, :, :3] * 255).astype(int)
    res = flight.identify(read_flight(turn_csv), with_overrides(None, {}))
    boxes = flight.figure(res, tmp_path / "again.png")
    for c in flight.COMPONENTS:
        for key, rgb in ((c, (255, 127, 14)), (c, (0, 0, 0)), (f"{c} residual", (31, 119, 180))):
            x0, y0, x1, y1 = boxes[key]
            n = np.count_nonzero(np.abs(img[y0:y1, x0:x1] - np.array(rgb)).max(axis=2) <= 40)
            assert n > 150, f"{key}: no curve in {rgb}"


def test_phi_and_jxz_are_identified_when_freed(turn_csv: Path) -> None:
    """phi enters eta (not affine): from a start at twice its value it comes back through the force
    side's rate terms (Phi_fw B w); Jxz (0 in the truth) too."""
    res = flight.identify(read_flight(turn_csv), with_overrides(None, dict(phi=0.2)), free=["phi", "Jxz"])
    assert abs(res.params["phi"] / 0.1 - 1.0) < 1e-9
    assert abs(res.params["Jxz"]) < 1e-3 * PERTURBED["Jxx"]
    assert max(_rel(res.params, MOMENT_SIDE).values()) < 2e-3


def test_without_an_accelerometer_the_velocity_is_differentiated(turn_csv: Path) -> None:
    """No accel columns: the specific force from D[vel], the model's force through the same filter
    (in NED axes over the intervals, then back in body axes): measured 2.2e-3 at worst (ac_offset)."""
    cols = {k: v for k, v in read_flight(turn_csv).items() if not k.startswith("accel_")}
    res = flight.identify(cols, with_overrides(None, {}))
    assert any("differentiated velocity" in n for n in res.notes)
    rel = _rel(res.params, FORCE_SIDE + MOMENT_SIDE)
    assert max(rel.values()) < 5e-3, rel


def test_a_log_of_a_flight_with_actuator_lags(lags_csv: Path) -> None:
    """The columns a log reader gives (tailsitter_fmu.logs: no *_act, no FMU-only outputs; the actuators
    those acting on the airframe, as from ESC telemetry and servo feedback), of a flight with the FMU's
    actuator lags: continuous actuators with the propellers' spin-up torque."""
    r = read_flight(lags_csv)
    cols = {k: r[k] for k in LOG_COLUMNS}
    for a in ("omega1", "omega2", "delta1", "delta2"):
        cols[a] = r[f"{a}_act"]
    res = flight.identify(cols, with_overrides(None, {}))
    assert any("continuous samples" in n for n in res.notes)
    assert max(_rel(res.params, FORCE_SIDE).values()) < 1e-9
    moment = _rel(res.params, MOMENT_SIDE)
    assert moment.pop("phi_mw_q") < 0.15 and max(moment.values()) < 1e-2, moment


def test_a_flight_without_lateral_motion_is_refused_naming_the_lateral_parameters(turn_csv: Path) -> None:
    """Before the turn (t < 2.9 s) the flight is straight and level: nothing lateral moves."""
    with pytest.raises(IdentificationError) as e:
        flight.identify(read_flight(turn_csv), with_overrides(None, {}), t1=2.9)
    assert "cannot determine Cy0, km, phi_mw_p, phi_mw_r, Jxx, Jzz: no sample excites them" in str(e.value)
    assert "km needs |omega1| != |omega2|" in str(e.value)


def test_the_derivative_filter_is_its_weighted_interval_means() -> None:
    """D w_k = sum_i K_i h mean(dw/dt over interval k+i) exactly, for any w (here one whose derivative
    jumps at every sample, as with inputs held over each step), so the model's angular acceleration
    averaged with K over the same intervals sees the same filter; and the coefficients are
    scipy.signal.savgol_coeffs'."""
    from scipy.signal import savgol_coeffs

    h = 0.01
    for window in (5, 7, 21):
        for deriv in (0, 1):
            ours = savgol(window, 3, deriv, h)
            ref = savgol_coeffs(window, 3, deriv=deriv, delta=h, use="dot")
            assert np.max(np.abs(ours - ref)) <= 1e-12 * np.max(np.abs(ref))
        D, S, K = filters(window, h)
        assert abs(K.sum() - 1.0) < 1e-12
        rng = np.random.default_rng(window)
        n = 80
        slopes = rng.normal(size=n - 1)        # dw/dt piecewise linear with jumps: exact interval means
        curv = rng.normal(size=n - 1)
        w = np.concatenate([[0.0], np.cumsum(slopes * h + 0.5 * curv * h * h)])
        means = slopes + 0.5 * curv * h
        lhs = apply(D, w)
        rhs = apply_intervals(K, means, n)
        H = window // 2
        assert np.max(np.abs(lhs[H:n - H] - rhs[H:n - H])) < 1e-11 * np.max(np.abs(means))


def test_flight_columns_problems_are_named(turn_csv: Path, tmp_path: Path) -> None:
    r = read_flight(turn_csv)
    given = with_overrides(None, {})
    bad = dict(r)
    del bad["q"]
    with pytest.raises(IdentificationError, match="missing column"):
        samples(bad, given)
    uneven = dict(r, time=r["time"] * (1 + 0.01 * np.sin(r["time"])))
    with pytest.raises(IdentificationError, match="not evenly spaced"):
        samples(uneven, given)
    nan = dict(r, p=np.where(r["time"] > 5, np.nan, r["p"]))
    with pytest.raises(IdentificationError, match="column p is not finite at t = 5.01 s"):
        samples(nan, given)
    with pytest.raises(IdentificationError, match="unknown kind '.txt'"):
        (tmp_path / "x.txt").write_text("x")
        read_flight(tmp_path / "x.txt")
    # through the command: one line, exit 2, nothing written
    out = tmp_path / "v.toml"
    assert main(["identify", "flight", str(turn_csv), "--out", str(out), "--free", "mass"]) == 2
    assert main(["identify", "flight", str(turn_csv), "--out", str(out), "--filter-window", "0"]) == 2
    assert not out.exists()


@pytest.fixture(scope="module")
def lags_csv(fmu_path: Path, tmp_path_factory: pytest.TempPathFactory) -> Path:
    """The turn flown by the perturbed vehicle with the FMU's actuator lags (actuator_dynamics = 1)."""
    return _fly(fmu_path, tmp_path_factory.mktemp("lags"), "lags", "--set", "actuator_dynamics=1")


SWAPPED_MAP = "[omega1]\nmotor = 2\nomega_at_max = 850.0\ndirection = -1\n[omega2]\nmotor = 1\nomega_at_max = 850.0\n" \
              "direction = 1\n[delta1]\nservo = 1\ndeflection = 0.5\nsign = -1\n[delta2]\nservo = 2\n" \
              "deflection = 0.5\nsign = -1\n"
# |estimate / truth - 1| from the PX4 log of the lags flight (measured: 3 to 14 times below each bound)
PX4_TOL = dict(Cd0=1e-3, Cy0=1e-3, Cla=2e-2, ac_offset=1e-2, xi_f=3e-2, kf=1e-3, xi_m=2e-3, km=5e-2, phi_mw_p=5e-2,
               phi_mw_r=1e-3, Jxx=4e-2, Jyy=2e-3, Jzz=2e-3)


def _px4_log(lags_csv: Path, path: Path, topics=None, swapped: bool = False, params=None,
             disarmed: bool = False, edit=None) -> Path:
    """The flight as a PX4 tail sitter logs it (tests/ulog_writer.py): one sample in 25 lost (uneven
    times), the attitude and the position at half the rate (50 Hz); as actuator commands the actuators
    acting on the airframe (as ESC telemetry and servo feedback give them), the motors on the outputs
    of SWAPPED_MAP if ``swapped``; ``disarmed``: the whole log disarmed (on the ground); ``edit``: a
    function that changes the columns before they are logged."""
    from ulog_writer import TOPICS, tailsitter_samples, write_ulog

    fw = dict(read_flight(lags_csv))
    for a in ("omega1", "omega2", "delta1", "delta2"):
        fw[a] = fw[f"{a}_act"]
    if swapped:     # motor 1 right, motor 2 left: the default map reads them the wrong way round
        fw["omega1"], fw["omega2"] = -fw["omega2"], -fw["omega1"]
    if edit is not None:
        edit(fw)
    n = fw["time"].size
    logged = np.ones(n, dtype=bool)
    logged[np.random.default_rng(20).choice(np.arange(5, n - 5), n // 25, replace=False)] = False
    samples, _ = tailsitter_samples(fw, 30_000_000, logged=logged, attitude_every=2)
    if disarmed:
        samples["vehicle_status"] = [dict(m, arming_state=1) for m in samples["vehicle_status"]]
    return write_ulog(path, topics or TOPICS, samples, info={"sys_name": "PX4"}, params=params or {"VT_TYPE": 0},
                      start_us=29_000_000)


def test_a_px4_log_is_identified_back(lags_csv: Path, tmp_path: Path) -> None:
    """``identify flight x.ulg``: a real file through pyulog and the log reader, resampled from its uneven
    time base (one sample in 25 lost) onto its median 100 Hz, the attitude interpolated from 50 Hz: the
    perturbed vehicle back within PX4_TOL (measured: the force side to 1e-4 but the lift's Cla, xi_f
    1e-2 from the attitude's interpolation, the moment side to 2e-2), bounds that the MAVion's values
    would fail; the pitch damping, which the turn hardly excites, is not checked (14 %: 8.8 % of it the
    actuator lags at 10 ms samples).  With the motors on swapped outputs the default map reads the right
    propeller as the left; ``--mixer`` with the airframe's map reads the same flight, estimate for
    estimate."""
    ulg = _px4_log(lags_csv, tmp_path / "turn.ulg")
    out = tmp_path / "v.toml"
    text = io.StringIO()
    with contextlib.redirect_stdout(text):
        rc = main(["identify", "flight", str(ulg), "--out", str(out)])
    assert rc == 0, text.getvalue()
    got = load_parameter_file(out)
    rel = _rel(got, PX4_TOL)
    assert all(rel[k] < PX4_TOL[k] for k in PX4_TOL), rel
    default = with_overrides(None, {})
    assert all(abs(default[k] / PERTURBED[k] - 1.0) > PX4_TOL[k] for k in PX4_TOL)   # the start would fail them
    report = out.with_suffix(".report.txt").read_text()
    assert re.search(r"resampled from 20\d\d samples \(steps 10 to [23]0 ms\) onto 21\d\d at 100 Hz: linear, the "
                     r"quaternion renormalised, phase, mode, armed held", report), report
    assert "actuators taken as continuous samples acting at once" in report
    assert "names no low-pass filter of its IMU columns" in report
    said = text.getvalue()   # the notes are printed too, not only written in the report
    assert "note: the logged actuator commands were taken to act at once (actuator_dynamics = 0" in said, said
    assert "note: the log names no low-pass filter of its IMU columns" in said, said
    swapped = _px4_log(lags_csv, tmp_path / "swapped.ulg", swapped=True)
    wrong, right = read_flight(swapped), read_flight(ulg)
    np.testing.assert_allclose(wrong["omega1"], -right["omega2"], rtol=1e-6)    # the right propeller as the left
    assert np.max(np.abs(wrong["omega1"] - right["omega1"])) > 10.0                 # rad/s: they differ in the turn
    (tmp_path / "map.toml").write_text(SWAPPED_MAP)
    with contextlib.redirect_stdout(io.StringIO()):
        assert main(["identify", "flight", str(swapped), "--mixer", str(tmp_path / "map.toml"), "--out",
                     str(tmp_path / "mixed.toml")]) == 0
    again = load_parameter_file(tmp_path / "mixed.toml")
    assert all(again[k] == pytest.approx(got[k], rel=1e-12) for k in PX4_TOL)


def test_a_px4_log_s_gyro_filter_delays_its_rates(lags_csv: Path, tmp_path: Path) -> None:
    """PX4 low-passes vehicle_angular_velocity at IMU_GYRO_CUTOFF (a second-order Butterworth), not the
    accelerometer of sensor_combined: the log's rates are read sqrt(2) / (2 pi 30 Hz) = 7.50 ms later."""
    from tailsitter_fmu.identify.resample import lowpass_delay
    from tailsitter_fmu.logs import read_log_info

    ulg = _px4_log(lags_csv, tmp_path / "cut.ulg", params={"VT_TYPE": 0, "IMU_GYRO_CUTOFF": 30.0})
    raw, info = read_log_info(ulg)
    assert info.kind == "ulg" and info.lowpass_hz == {"p": 30.0, "q": 30.0, "r": 30.0}
    cols = read_flight(ulg)
    assert "p, q, r read 7.5 ms later: the delay of the autopilot's low-pass filter before it logged them" in cols.notes
    g, d = cols["time"], lowpass_delay(30.0)
    assert d == pytest.approx(0.0075026, rel=1e-4) and g[-1] + d <= raw["time"][-1]
    np.testing.assert_allclose(cols["q"], np.interp(g + d, raw["time"], raw["q"]), rtol=1e-12, atol=1e-15)
    np.testing.assert_allclose(cols["accel_z"], np.interp(g, raw["time"], raw["accel_z"]), rtol=1e-12, atol=1e-15)


def test_log_problems_are_named(lags_csv: Path, tmp_path: Path) -> None:
    """A log without what the fit needs, a mixer for a CSV, a bad mixer file: one line, exit 2, nothing
    written."""
    from ulog_writer import TOPICS

    out = tmp_path / "v.toml"
    cases = [
        ([str(_px4_log(lags_csv, tmp_path / "noact.ulg", topics=[t for t in TOPICS if t.name not in (
            "actuator_motors", "actuator_servos")]))], "the actuator commands are not in the log"),
        ([str(lags_csv), "--mixer", str(tmp_path / "m.toml")], "a CSV has the inputs as columns already"),
        ([str(_px4_log(lags_csv, tmp_path / "ok.ulg")), "--mixer", str(tmp_path / "missing.toml")], "missing.toml"),
        ([str(_px4_log(lags_csv, tmp_path / "disarmed.ulg", disarmed=True))], "only 0 samples in the air"),
        ([str(lags_csv), "--rate", "0"], "rate 0 Hz must be a positive number"),
        ([str(lags_csv), "--velocity-sd", "-0.1"], "--velocity-sd -0.1: must be m/s in [0, 10]"),
        ([str(lags_csv), "--velocity-sd", "nan"], "--velocity-sd nan: must be m/s in [0, 10]"),
        ([str(lags_csv), "--sideslip-scale-sd", "0.7"], "--sideslip-scale-sd 0.7: must be a fraction in [0, 0.5)"),
    ]
    for argv, words in cases:
        err = io.StringIO()
        with contextlib.redirect_stderr(err), contextlib.redirect_stdout(io.StringIO()):
            assert main(["identify", "flight", *argv, "--out", str(out)]) == 2, argv
        assert words in err.getvalue() and err.getvalue().startswith("error: "), err.getvalue()
        assert len(err.getvalue().strip().splitlines()) == 1
        assert not out.exists()


def _cli(argv: list[str]) -> tuple[int, str]:
    """(exit status, stderr) of the command, run here, with every warning an error (no RuntimeWarning)."""
    import warnings

    err = io.StringIO()
    with warnings.catch_warnings(), contextlib.redirect_stderr(err), contextlib.redirect_stdout(io.StringIO()):
        warnings.simplefilter("error")
        rc = main(argv)
    return rc, err.getvalue()


def _nothing_written(directory: Path, stem: str = "v") -> bool:
    return not any((directory / f"{stem}{suffix}").exists() for suffix in (".toml", ".report.txt", ".fit.png"))


def _edit_csv(src: Path, dst: Path, line: int, values: dict[str, str]) -> float:
    """``src`` with the fields ``values`` of the file's ``line`` replaced, as ``dst``; the time of that line."""
    lines = src.read_text().splitlines()
    header = [h.strip('"') for h in lines[0].split(",")]
    fields = lines[line - 1].split(",")
    for k, v in values.items():
        fields[header.index(k)] = v
    lines[line - 1] = ",".join(fields)
    dst.write_text("\n".join(lines) + "\n")
    return float(fields[header.index("time")])


QUAT_ZERO = {f"quat_{c}": "0" for c in "wxyz"}


@pytest.mark.parametrize("values, words", [
    ({"omega1": "1e12"}, "column omega1 = 1e+12 rad/s is beyond physical reason: |omega1| must be at most 10000 rad/s"),
    ({"omega2_act": "-3e4"}, "column omega2_act = -30000 rad/s is beyond physical reason"),
    ({"delta2": "-10"}, "column delta2 = -10 rad is beyond physical reason: |delta2| must be at most 3.14159 rad"),
    ({"accel_x": "1e200"}, "column accel_x = 1e+200 m/s2 is beyond physical reason: |accel_x| must be at most 10000"),
    ({"p": "-5e3"}, "column p = -5000 rad/s is beyond physical reason: |p| must be at most 1000 rad/s"),
    ({"vel_d": "1e9"}, "column vel_d = 1e+09 m/s is beyond physical reason: |vel_d| must be at most 1000 m/s"),
    ({"wind_e": "2e3"}, "column wind_e = 2000 m/s is beyond physical reason"),
    (QUAT_ZERO, "the attitude quaternion (quat_w, quat_x, quat_y, quat_z) = (0, 0, 0, 0) has norm 0, not 1"),
    ({"quat_w": "2"}, "has norm 2.1"),
])
@pytest.mark.parametrize("rate", [None, "50"])
def test_a_flight_value_beyond_physical_reason_is_refused(turn_csv: Path, tmp_path: Path, values, words,
                                                          rate) -> None:
    """One absurd sample (QA: omega1 = 1e12 gave exit 0 and Jyy 5 % off; accel_x = 1e200 an overflow
    warning and a misleading "cannot determine xi_f"; a zero quaternion a RuntimeWarning and "cannot
    determine Cd0, ...") is refused before the fit, at its own sample (also when the CSV is resampled:
    ``--rate``): exit 2, one line naming the file, the time, the column and the value; nothing written;
    no warning."""
    bad = tmp_path / "bad.csv"
    t = _edit_csv(turn_csv, bad, 1000, values)
    rc, err = _cli(["identify", "flight", str(bad), "--out", str(tmp_path / "v.toml")]
                   + (["--rate", rate] if rate else []))
    assert rc == 2, err
    assert err.startswith(f"error: {bad}: at t = {t:g} s, ") and words in err, err
    assert len(err.strip().splitlines()) == 1 and _nothing_written(tmp_path)


def test_the_flight_bounds_accept_real_flights(turn_csv: Path, lags_csv: Path) -> None:
    """The simulated flights are read and pass the bounds, their values a tenth of them at most (the
    quaternion unit to round-off)."""
    from tailsitter_fmu.identify import bounds

    for path in (turn_csv, lags_csv):
        cols = read_flight(path)
        bounds.check_flight(cols, cols["time"], str(path))
        for name, b in bounds.FLIGHT.items():
            assert np.max(np.abs(cols[name])) < 0.1 * b.limit, name
        q = np.stack([cols[c] for c in bounds.QUATERNION], axis=1)
        assert np.max(np.abs(np.linalg.norm(q, axis=1) - 1.0)) < 1e-12


def test_a_log_value_beyond_physical_reason_is_refused_at_the_log_s_own_sample(lags_csv: Path, tmp_path: Path) -> None:
    """A PX4 log whose accelerometer has one corrupt sample: named before the log is resampled (its
    value, not one interpolated from it)."""
    def corrupt(fw: dict) -> None:
        fw["accel_z"] = fw["accel_z"].copy()
        fw["accel_z"][800] = 1e30

    ulg = _px4_log(lags_csv, tmp_path / "corrupt.ulg", edit=corrupt)
    rc, err = _cli(["identify", "flight", str(ulg), "--out", str(tmp_path / "v.toml")])
    assert rc == 2 and err.startswith(f"error: {ulg}: at t = "), err
    assert re.search(r"column accel_[xyz] = -?1e\+30 m/s2 is beyond physical reason", err), err
    assert f"at t = {30.0 + read_flight(lags_csv)['time'][800]:g} s" in err, err    # the log's clock: 30 s at the start
    assert _nothing_written(tmp_path)


@pytest.mark.parametrize("make, words", [
    (lambda good: "", "the file is empty (no header, no rows)"),
    (lambda good: "\n\n", "the file is empty (no header, no rows)"),
    (lambda good: good[0] + "\n", "the file has a header but no data rows"),
    (lambda good: "\n".join(good[:1501] + [",".join(good[1501].split(",")[:65])] + good[1502:]),
     "line 1502 has 65 fields, the header has "),
    (lambda good: "\n".join(good[:1501] + [good[1501] + ",1"] + good[1502:]), "line 1502 has "),
    (lambda good: "\n".join(good[:1501] + [good[1501].replace(good[1501].split(",")[1], "abc", 1)] + good[1502:]),
     "line 1502, column 'pos_n': 'abc' is not a number"),
    (lambda good: "\n".join([good[0].replace('"q"', '"p"')] + good[1:]), "column(s) p appear more than once"),
    (lambda good: b"\xff\xfe\x00bad", "is not a text (UTF-8) CSV file: byte 0 is 0xff"),
])
def test_a_bad_flight_csv_is_refused_naming_the_line_and_column(turn_csv: Path, tmp_path: Path, make, words) -> None:
    """QA: an empty or header-only CSV said "list index out of range", a short row "could not assign
    tuple of length 65 to structure with 68 fields." (no line), text "could not convert string to
    float: 'abc'" (no line, no column)."""
    text = make(turn_csv.read_text().splitlines())
    bad = tmp_path / "bad.csv"
    bad.write_bytes(text) if isinstance(text, bytes) else bad.write_text(text)
    rc, err = _cli(["identify", "flight", str(bad), "--out", str(tmp_path / "v.toml")])
    assert rc == 2 and err.startswith(f"error: {str(bad)!r}") and words in err, err
    assert len(err.strip().splitlines()) == 1 and _nothing_written(tmp_path)


def test_the_flight_csv_reader_reads_what_read_result_reads(turn_csv: Path) -> None:
    from tailsitter_fmu.identify.result_csv import read_columns
    from tailsitter_fmu.simulation import read_result

    ours, theirs = read_columns(turn_csv), read_result(turn_csv)
    assert list(ours) == list(theirs.dtype.names)
    assert all(np.array_equal(ours[n], theirs[n]) for n in ours)


@pytest.mark.parametrize("log", [b"\xa3\x95\x80\x00 a DataFlash log's first bytes", b"ULog\x01\x12\x35\x01 a ULog's"])
def test_a_bad_mixer_file_is_named_as_the_mixer_s_not_the_log_s(tmp_path: Path, log: bytes) -> None:
    """QA: ``--mixer BAD.toml`` (not UTF-8) said "cannot read the log 'o.bin': 'utf-8' codec ...": the
    mixer is read before the log and its error is its own (a .bin's SITL mixer, a .ulg's actuator map)."""
    path = tmp_path / ("o.bin" if log.startswith(b"\xa3") else "o.ulg")
    path.write_bytes(log)
    (tmp_path / "m.toml").write_bytes(b"\xff\xfe\x00bad")
    argv = ["identify", "flight", str(path), "--mixer", str(tmp_path / "m.toml"), "--out", str(tmp_path / "v.toml")]
    rc, err = _cli(argv)
    assert rc == 2 and "m.toml" in err and "is not a text (UTF-8) file" in err, err
    assert "cannot read the log" not in err and str(path) not in err, err
    assert len(err.strip().splitlines()) == 1 and _nothing_written(tmp_path)
    # a good mixer file: then the log's own error
    from tailsitter_fmu.sitl.mixer import default_mixer_text

    (tmp_path / "m.toml").write_text(default_mixer_text() if path.suffix == ".bin" else SWAPPED_MAP)
    rc, err = _cli(argv)
    assert rc == 2 and f"cannot read the log {str(path)!r}" in err, err


def _write_columns(path: Path, cols: dict[str, np.ndarray]) -> None:
    names = list(cols)
    rows = np.column_stack([cols[n] for n in names])
    path.write_text(",".join(f'"{n}"' for n in names) + "\n"
                    + "".join(",".join(repr(float(x)) for x in row) + "\n" for row in rows))


def test_a_fit_that_holds_a_parameter_on_its_bound_says_so(turn_csv: Path, tmp_path: Path) -> None:
    """One second of the turn (t = 7 to 8 s) with the noise of a real IMU (gyro 0.002 rad/s, accelerometer
    0.02 m/s2; QA: half an ArduPilot log, 312 samples, gave Cd0 and phi_mw_p on their bounds with
    standard error 0, a RuntimeWarning in sqrt and exit 0): the fit holds phi_mw_p on phi_mw_p > 0 with
    no variance left. As Phi's other constraints, the estimate is constrained and says so (issue 20):
    no warning, "held" instead of a standard error of 0 in the report, the table and the parameter
    file, the unconstrained value and --fix named, and a note on the command line."""
    cols = read_flight(turn_csv)
    keep = (cols["time"] >= 7.0 - 1e-9) & (cols["time"] <= 8.0 + 1e-9)
    short = {k: v[keep].copy() for k, v in cols.items()}
    rng = np.random.default_rng(0)
    for n in ("p", "q", "r"):
        short[n] += rng.normal(0.0, 0.002, short[n].size)
    for n in ("accel_x", "accel_y", "accel_z"):
        short[n] += rng.normal(0.0, 0.02, short[n].size)
    path = tmp_path / "short.csv"
    _write_columns(path, short)
    import warnings

    out = io.StringIO()
    with warnings.catch_warnings(), contextlib.redirect_stdout(out):
        warnings.simplefilter("error")
        rc = main(["identify", "flight", str(path), "--out", str(tmp_path / "v.toml")])
    said = out.getvalue()
    assert rc == 0, said
    assert re.search(r"note: (\w+, )*phi_mw_p(, \w+)* held at their bounds by the constraints, not estimated", said), said
    report = (tmp_path / "v.report.txt").read_text()
    assert re.search(r"phi_mw_p .* held +- +at its bound: not estimated", report), report
    assert "CONSTRAINED" in report and re.search(r"phi_mw_p \(the data alone put it at -[0-9.e-]+\)", report), report
    assert "--fix phi_mw_p" in report and " 0 " not in report.split("Estimates")[1].split("Correlation")[0].split(
        "phi_mw_p")[1].splitlines()[0]
    toml = (tmp_path / "v.toml").read_text()
    assert re.search(r"phi_mw_p = [0-9.e-]+  # held at its bound by a constraint, not estimated", toml), toml
