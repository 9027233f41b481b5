"""``identify flight``: a scenario of this project flown through the FMU by a perturbed vehicle
(``simulate turn --params``) is identified back to its parameters within stated tolerances:

* from the result CSV (inputs held over each step): the force-side parameters to 1e-9, the moment
  side (xi_m, km, damping, inertias) to 2e-3 (measured: 6.4e-4 at worst, Jxx), phi and Jxz when freed;
* from a log's columns (continuous actuator samples, no FMU-only columns) of a flight with actuator
  lags: the force side to 1e-9, the moment side to 1e-2, the pitch damping to 0.15 (measured 8.8 %:
  the 20 ms elevon lag at 10 ms samples, docs/identification.md);
* a flight without lateral motion is refused, naming the lateral parameters;
* the filter's derivative is exactly its weighted interval means (the identity the fit rests on);
* .bin/.ulg go through tailsitter_fmu.logs.read_log (a clear error where it is missing).
"""

from __future__ import annotations

import contextlib
import io
import re
import sys
import types
from pathlib import Path

import numpy as np
import pytest

from tailsitter_fmu.cli import main
from tailsitter_fmu.identify import flight
from tailsitter_fmu.identify.catalog import IdentificationError
from tailsitter_fmu.identify.flight_data import apply, apply_intervals, filters, read_flight, samples, savgol
from tailsitter_fmu.parameters import load_parameter_file, with_overrides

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


def test_a_log_of_a_flight_with_actuator_lags(fmu_path: Path, tmp_path: Path) -> None:
    """The columns a log reader gives (tailsitter_fmu.logs: no *_act, no FMU-only outputs; the actuators
    those acting on the airframe, as from ESC telemetry and servo feedback), of a flight with the FMU's
    actuator lags: continuous actuators with the propellers' spin-up torque."""
    csv = _fly(fmu_path, tmp_path, "lags", "--set", "actuator_dynamics=1")
    r = read_flight(csv)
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


def test_bin_and_ulg_logs_go_through_the_log_readers(turn_csv: Path, tmp_path: Path, monkeypatch) -> None:
    """Without tailsitter_fmu.logs: a clear error.  With it (a stand-in returning a log's columns), the
    log is fitted like a CSV, with the mixer passed on."""
    log = tmp_path / "flight.bin"
    log.write_bytes(b"\x00")
    monkeypatch.setitem(sys.modules, "tailsitter_fmu.logs", None)       # "import" fails
    with pytest.raises(IdentificationError, match=r"reading \.bin logs needs the module tailsitter_fmu\.logs"):
        read_flight(log)
    r = read_flight(turn_csv)
    seen = {}

    def read_log(path, mixer=None):
        seen["call"] = (Path(path), mixer)
        return {k: r[k] for k in r}

    monkeypatch.setitem(sys.modules, "tailsitter_fmu.logs", types.SimpleNamespace(read_log=read_log))
    cols = read_flight(log, mixer="sitl")
    assert seen["call"] == (log, "sitl") and set(cols) == set(r)
    ulg = tmp_path / "flight.ulg"
    ulg.write_bytes(b"\x00")
    out = tmp_path / "v.toml"
    with contextlib.redirect_stdout(io.StringIO()):
        assert main(["identify", "flight", str(ulg), "--out", str(out)]) == 0
    assert max(_rel(load_parameter_file(out), FORCE_SIDE).values()) < 1e-9
