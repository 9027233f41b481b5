"""``identify windtunnel``: campaigns measured through the FMU with known, perturbed parameters.

* noise-free: the parameters come back to round-off, from a start far from them;
* with noise, over many seeds: each 95 % interval covers the true value at its stated rate (a
  binomial tolerance), and the standardised errors have unit spread; a negative control shows the
  test fails for intervals half as wide;
* a campaign that cannot determine a parameter is refused, naming it (no elevons: xi_f and xi_m);
* a fit that would leave Phi indefinite is constrained, and the report says so;
* the command writes a parameter file that --params reads and the FMU accepts, a report and a PNG
  (its pixels checked), and refuses bad files with one line, writing nothing.
"""

from __future__ import annotations

import math
import re
import subprocess
import sys
import warnings
from pathlib import Path

import numpy as np
import pytest

from tailsitter_fmu.cli import main
from tailsitter_fmu.identify import campaign, regressors, synthetic, windtunnel
from tailsitter_fmu.identify.catalog import WINDTUNNEL, IdentificationError
from tailsitter_fmu.identify.constraints import DEFAULT_MARGIN, phi_min_eigenvalue
from tailsitter_fmu.parameters import check, load_parameter_file, with_overrides
from tailsitter_fmu.simulation import Instance

ROOT = Path(__file__).resolve().parent.parent
EXAMPLE = ROOT / "examples" / "identification"
TRUE = dict(Cd0=0.12, Cy0=0.13, Cla=5.9, ac_offset=-0.025, xi_f=0.30, xi_m=0.72, kf=4.7e-6, km=2.6e-7)
SIGMA_F, SIGMA_M = 0.01, 5e-4
SEEDS = 250
Z_BAND = 3.5      # the binomial tolerance, in standard deviations of the count


@pytest.fixture(scope="module")
def measured(unpacked) -> tuple[np.ndarray, np.ndarray, dict[str, float]]:
    """(conditions, the FMU's wrench without noise, the true parameters)."""
    truth = with_overrides(None, TRUE)
    cond = synthetic.standard_conditions()
    return cond, synthetic.fmu_wrench(unpacked, truth, cond), truth


def test_noise_free_campaign_recovers_the_parameters_to_round_off(measured) -> None:
    cond, wrench, truth = measured
    far = with_overrides(None, dict(Cd0=0.05, Cy0=0.3, Cla=3.0, ac_offset=-0.005, xi_f=0.1, xi_m=1.5, kf=2e-6,
                                    km=1e-7))
    for given in (with_overrides(None, {}), far):
        fit = windtunnel.identify(campaign.from_arrays(cond, wrench), given).fit
        rel = {n: abs(fit.value(n) / truth[n] - 1.0) for n in fit.names}
        assert max(rel.values()) < 1e-12, rel
        assert not fit.violated
    # the residuals are round-off of the wrench
    assert np.all(np.abs(fit.residuals) <= 1e-12 * np.max(np.abs(wrench), axis=0))


def _coverage(measured) -> tuple[np.ndarray, np.ndarray, np.ndarray, tuple[str, ...]]:
    """(|error| / interval half-width, error / standard error, per seed and parameter; the names)."""
    cond, wrench, truth = measured
    given = with_overrides(None, {})
    ratio, z = [], []
    for seed in range(SEEDS):
        noisy = synthetic.noisy(wrench, SIGMA_F, SIGMA_M, seed)
        fit = windtunnel.identify(campaign.from_arrays(cond, noisy), given).fit
        t = np.array([truth[n] for n in fit.names])
        ratio.append(np.abs(fit.estimate - t) / ((fit.ci[:, 1] - fit.ci[:, 0]) / 2.0))
        z.append((fit.estimate - t) / fit.se)
    return np.array(ratio), np.array(z), fit.names


def test_confidence_intervals_cover_the_truth_at_their_stated_rate(measured) -> None:
    """250 noisy campaigns (seeds 0..249): for each parameter the number of 95 % intervals that contain
    the true value is within 3.5 binomial standard deviations of 0.95 x 250 (the band [0.902, 0.998]);
    the estimates' errors over their standard errors have a spread within 3.5 of its sampling sd of
    1 (measured with 2000 seeds: 94.98 % overall, 94.4 to 95.7 % per parameter, docs/identification.md)."""
    ratio, z, names = _coverage(measured)
    hits = ratio <= 1.0
    p = 0.95
    band = Z_BAND * math.sqrt(SEEDS * p * (1 - p))
    counts = hits.sum(axis=0)
    assert np.all(np.abs(counts - p * SEEDS) <= band), dict(zip(names, counts))
    spread = z.std(axis=0)
    assert np.all(np.abs(spread - 1.0) <= Z_BAND / math.sqrt(2 * SEEDS)), dict(zip(names, spread))
    assert np.all(np.abs(z.mean(axis=0)) <= Z_BAND / math.sqrt(SEEDS)), dict(zip(names, z.mean(axis=0)))
    # negative control: intervals half as wide cover about 68 %, far outside the band
    assert np.all((ratio <= 0.5).sum(axis=0) < p * SEEDS - band)


@pytest.mark.parametrize("change, named, words", [
    (lambda c: c[:, 5:7].__imul__(0.0), ("xi_f", "xi_m"), "elevon deflections"),
    (lambda c: c[:, 3].__setitem__(slice(None), -c[:, 4]), ("km",), "|omega1| != |omega2|"),
    (lambda c: c[:, 2].__imul__(0.0), ("Cy0",), "sideslip"),
])
def test_a_campaign_that_cannot_determine_a_parameter_is_refused_naming_it(measured, change, named, words) -> None:
    cond, _, truth = measured
    c = cond.copy()
    change(c)
    wrench = _model_wrench(c, truth)       # what the changed campaign would measure
    with pytest.raises(IdentificationError) as e:
        windtunnel.identify(campaign.from_arrays(c, wrench), with_overrides(None, {}))
    msg = str(e.value)
    assert f"cannot determine {', '.join(named)}:" in msg and words in msg, msg
    assert all(f"--fix {n}" in msg for n in named)
    # fixing them makes the same campaign usable, and the rest is still estimated
    fit = windtunnel.identify(campaign.from_arrays(c, wrench), with_overrides(None, {}), fix=list(named)).fit
    assert not set(named) & set(fit.names) and len(fit.names) == 8 - len(named)


def _model_wrench(conditions: np.ndarray, params: dict[str, float]) -> np.ndarray:
    """The model's wrench of a campaign (regressors.py: the FMU's to round-off, tests/test_identify_regressors.py)."""
    flow = campaign.from_arrays(conditions, np.zeros((conditions.shape[0], 6))).flow()
    return regressors.wrench(flow, params)


def test_a_static_only_campaign_cannot_tell_the_aerodynamics_apart(measured) -> None:
    cond, wrench, _ = measured
    c = cond.copy()
    c[:, 0] = 0.0
    with pytest.raises(IdentificationError, match=r"cannot tell .*Cla.* apart: the relative changes"):
        windtunnel.identify(campaign.from_arrays(c, wrench), with_overrides(None, {}), fix=["Cy0"])


def test_a_fit_that_would_leave_phi_indefinite_is_constrained_and_says_so(unpacked, tmp_path) -> None:
    """The truth has ac_offset = -0.04 with a pitch damping 0.5 (Phi > 0); the user's given damping
    0.2 cannot hold that ac_offset (the pitch Schur pivot phi_mw_q - ac^2 (Cla + Cd0) / c^2 < 0), so
    the estimate is held on the constraint at the margin, and the report says so."""
    truth = with_overrides(None, dict(ac_offset=-0.04, phi_mw_q=0.5))
    cond = synthetic.standard_conditions()
    data = synthetic.noisy(synthetic.fmu_wrench(unpacked, truth, cond), SIGMA_F, SIGMA_M, 1)
    path = tmp_path / "c.csv"
    path.write_text(campaign.write_csv(cond, data))
    given = with_overrides(None, dict(phi_mw_q=0.2))
    res = windtunnel.identify(campaign.read(path), given)
    f = res.fit
    pivot = lambda p: p["phi_mw_q"] - p["ac_offset"] ** 2 * (p["Cla"] + p["Cd0"]) / p["chord"] ** 2  # noqa: E731
    unconstrained = dict(given, **dict(zip(f.names, f.unconstrained)))
    assert pivot(unconstrained) < 0.0 and phi_min_eigenvalue(unconstrained) < 0.0
    assert f.violated == f.active == ["phi_mw_q > ac_offset^2 (Cla + Cd0) / chord^2"]
    assert abs(pivot(res.params) - DEFAULT_MARGIN) < 1e-9
    assert phi_min_eigenvalue(res.params) > 0.0
    check(res.params)        # the FMU's rules accept it
    text = windtunnel.report(res, "test")
    assert "CONSTRAINED" in text and "Phi needs phi_mw_q > 0.23" in text, text
    # on the constraint the standard errors are those along it: ac_offset follows Cla + Cd0 and phi_mw_q
    i = f.names.index("ac_offset")
    assert f.se[i] < abs(f.value("ac_offset") - unconstrained["ac_offset"])


def run_cli(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "tailsitter_fmu", "identify", *args], capture_output=True, text=True,
                          cwd=ROOT)


def test_the_example_campaign_end_to_end(unpacked, tmp_path) -> None:
    """The documented example: the vehicle file is read by --params and accepted by the FMU, its
    estimates are within 4 standard errors of the values the example was made from, the report has
    the estimates, and the PNG shows measured and fitted points in every panel."""
    from matplotlib.image import imread

    out = tmp_path / "vehicle.toml"
    proc = run_cli("windtunnel", str(EXAMPLE / "windtunnel_campaign.csv"), "--params",
                   str(EXAMPLE / "vehicle_given.toml"), "--out", str(out))
    assert proc.returncode == 0, proc.stderr
    assert f"wrote {out}" in proc.stdout
    vehicle = load_parameter_file(out)
    given = load_parameter_file(EXAMPLE / "vehicle_given.toml")
    assert all(vehicle[k] == v for k, v in given.items())          # the given values are kept
    header = (EXAMPLE / "windtunnel_campaign.csv").read_text().splitlines()[2]
    true = {k: float(v) for k, v in re.findall(r"(\w+) = ([-0-9.e]+)", header)}
    assert set(true) == set(WINDTUNNEL)
    report = out.with_suffix(".report.txt").read_text()
    for name, value in true.items():
        m = re.search(rf"^  {name} +\S+ +(\S+) +(\S+)", report, re.M)
        est, se = float(m.group(1)), float(m.group(2))
        assert abs(est - value) < 4 * se and abs(vehicle[name] - est) <= 1e-6 * abs(est), name
    inst = Instance(unpacked, params=vehicle)           # the FMU starts with it
    inst.close()
    png = out.with_suffix(".fit.png")
    img = (imread(png)[:, :, :3] * 255).astype(int)
    boxes = windtunnel.figure(windtunnel.identify(campaign.read(EXAMPLE / "windtunnel_campaign.csv"),
                                                  with_overrides(None, given)), tmp_path / "again.png")
    assert img.shape[:2] == (900, 1500)

    def pixels(box, rgb, tol=40):
        x0, y0, x1, y1 = box
        sub = img[y0:y1, x0:x1]
        return int(np.count_nonzero(np.abs(sub - np.array(rgb)).max(axis=2) <= tol))

    for c in campaign.WRENCH:
        assert pixels(boxes[c], (255, 127, 14)) > 150, f"no fitted points in the {c} panel"
        assert pixels(boxes[c], (0, 0, 0), 60) > 150, f"no measured points in the {c} panel"
        assert pixels(boxes[f"{c} residual"], (31, 119, 180)) > 150, f"no residuals in the {c} panel"
    # negative control: the gap between the two rows of panels has none of them
    gap = (boxes["F_x residual"][0], boxes["F_x residual"][3] + 40, boxes["F_x residual"][2], boxes["M_x"][1] - 25)
    assert pixels(gap, (255, 127, 14)) == 0 and pixels(gap, (31, 119, 180)) == 0


def test_bad_campaign_files_are_refused_with_one_line_and_nothing_written(tmp_path) -> None:
    good = (EXAMPLE / "windtunnel_campaign.csv").read_text().splitlines()
    out = tmp_path / "vehicle.toml"
    out.write_text("kept = 1\n")
    cases = {
        "missing.csv": ("\n".join(l.replace(",M_z", "") if l.startswith("airspeed") else l for l in good),
                        "missing column(s) M_z"),
        "text.csv": ("\n".join(good[:10] + [good[10].replace("0.0,", "zero,", 1)] + good[11:]),
                     "line 11, column 'airspeed': 'zero' is not a number"),
        "negative.csv": ("\n".join(good[:10] + ["-1" + good[10][3:]] + good[11:]), "airspeed = -1 m/s"),
        "fields.csv": ("\n".join(good[:10] + [good[10] + ",3"] + good[11:]),
                       "line 11 has 14 fields, the header has 13"),
        "short.csv": ("\n".join(good[:10] + [good[10].rsplit(",", 2)[0]] + good[11:]),
                      "line 11 has 11 fields, the header has 13"),
        "header.csv": ("\n".join(good[:7]), "the file has a header but no measurement rows"),
        "nan.csv": ("\n".join(good[:10] + [good[10].replace("0.0,", "nan,", 1)] + good[11:]), "is not finite"),
        "empty.csv": ("# nothing\n", "empty"),
    }
    for name, (text, words) in cases.items():
        p = tmp_path / name
        p.write_text(text + "\n")
        proc = run_cli("windtunnel", str(p), "--out", str(out))
        assert proc.returncode == 2, (name, proc.stderr)
        lines = proc.stderr.strip().splitlines()
        assert len(lines) == 1 and lines[0].startswith("error: ") and words in lines[0], (name, proc.stderr)
        if name not in ("missing.csv", "empty.csv", "header.csv"):
            assert "line 11" in lines[0], lines[0]
    assert out.read_text() == "kept = 1\n"
    assert sorted(q.name for q in tmp_path.iterdir() if not q.name.endswith(".csv")) == ["vehicle.toml"]
    # a rank-deficient campaign through the command: one line naming xi_f and xi_m
    cond = campaign.read(EXAMPLE / "windtunnel_campaign.csv")
    c = cond.conditions.copy()
    c[:, 5:7] = 0.0
    (tmp_path / "noelevon.csv").write_text(campaign.write_csv(c, cond.wrench))
    proc = run_cli("windtunnel", str(tmp_path / "noelevon.csv"), "--out", str(out))
    assert proc.returncode == 2 and "cannot determine xi_f, xi_m" in proc.stderr and out.read_text() == "kept = 1\n"
    # bad requests
    for args, words in ((["--fix", "mass"], "--fix: 'mass' cannot be estimated here"),
                        (["--out", str(tmp_path / "nodir" / "v.toml")], "does not exist"),
                        (["--set", "Cd0=abc"], "is not a number")):
        argv = ["windtunnel", str(EXAMPLE / "windtunnel_campaign.csv"), "--out", str(out), *args]
        if args[0] == "--out":
            argv = argv[:2] + args
        assert main(["identify", *argv]) == 2


def test_campaign_rows_from_the_fmu_are_what_the_example_says(unpacked) -> None:
    """The example file is the FMU's wrench at its header's parameters plus noise of the stated size."""
    camp = campaign.read(EXAMPLE / "windtunnel_campaign.csv")
    header = (EXAMPLE / "windtunnel_campaign.csv").read_text().splitlines()[2]
    true = {k: float(v) for k, v in re.findall(r"(\w+) = ([-0-9.e]+)", header)}
    given = load_parameter_file(EXAMPLE / "vehicle_given.toml")
    clean = synthetic.fmu_wrench(unpacked, with_overrides(None, {**given, **true}), camp.conditions)
    noise = (camp.wrench - clean) / np.array([SIGMA_F] * 3 + [SIGMA_M] * 3)
    assert np.all(np.abs(noise.std(axis=0) - 1.0) < 0.15) and np.max(np.abs(noise)) < 5.0


def _edited(tmp_path: Path, column: str, value: str, line: int) -> Path:
    """The example campaign with ``column`` = ``value`` on the file's ``line``."""
    lines = (EXAMPLE / "windtunnel_campaign.csv").read_text().splitlines()
    header = next(l for l in lines if not l.startswith("#")).split(",")
    fields = lines[line - 1].split(",")
    fields[header.index(column)] = value
    lines[line - 1] = ",".join(fields)
    path = tmp_path / "edited.csv"
    path.write_text("\n".join(lines) + "\n")
    return path


def _cli_error(argv: list[str]) -> tuple[int, str]:
    import contextlib
    import io

    err = io.StringIO()
    with contextlib.redirect_stderr(err), contextlib.redirect_stdout(io.StringIO()):
        rc = main(argv)
    return rc, err.getvalue()


@pytest.mark.parametrize("column, value, shown, unit", [
    ("F_x", "1e200", "1e+200", "N"), ("M_z", "1e300", "1e+300", "N.m"), ("F_y", "-2e6", "-2e+06", "N"),
    ("omega1", "1e12", "1e+12", "rad/s"), ("omega2", "-20000", "-20000", "rad/s"), ("delta2", "4", "4", "rad"),
    ("alpha_deg", "1e5", "100000", "deg"), ("beta_deg", "-400", "-400", "deg"),
])
def test_a_value_beyond_physical_reason_is_refused_naming_line_column_and_value(tmp_path, column, value, shown,
                                                                                unit) -> None:
    """One absurd value (QA: F_x = 1e200 gave exit 0, overflow warnings and Cla 6.03 instead of 5.20;
    M_z = 1e300 and omega1 = 1e12 a misleading "no sample excites them") is refused before the fit:
    exit 2, one line naming the file, line, column, value and bound, nothing written."""
    path = _edited(tmp_path, column, value, 30)
    out = tmp_path / "vehicle.toml"
    with warnings.catch_warnings():
        warnings.simplefilter("error")          # no RuntimeWarning on the way
        rc, err = _cli_error(["identify", "windtunnel", str(path), "--params", str(EXAMPLE / "vehicle_given.toml"),
                              "--out", str(out)])
    assert rc == 2, err
    assert err.startswith("error: ") and len(err.strip().splitlines()) == 1, err
    assert f"{path}: line 30: {column} = {shown} {unit} is beyond physical reason: |{column}| must be at most" in err, \
        err
    assert sorted(p.name for p in tmp_path.iterdir()) == ["edited.csv"]
    with pytest.raises(IdentificationError, match=f"line 30: {column} = "):     # the Python API alike
        campaign.read(path)


def test_the_bounds_accept_real_campaigns(measured) -> None:
    """The shipped campaign and the standard design (airspeed to 12 m/s, alpha to 90 deg, propellers to
    600 rad/s, elevons +-0.3 rad) are read, far inside the bounds: but for the flow angles, a tenth of
    them at most."""
    from tailsitter_fmu.identify import bounds

    cond, wrench, _ = measured
    for camp in (campaign.read(EXAMPLE / "windtunnel_campaign.csv"), campaign.from_arrays(cond, wrench)):
        values = np.hstack([camp.conditions, camp.wrench])
        for j, c in enumerate(campaign.COLUMNS):
            if c in bounds.CAMPAIGN:
                share = 1.0 if bounds.CAMPAIGN[c] is bounds.ANGLE else 0.1
                assert np.max(np.abs(values[:, j])) < share * bounds.CAMPAIGN[c].limit, c


def test_a_parameter_held_on_its_bound_is_reported_held(tmp_path) -> None:
    """Data whose drag coefficient would be negative: the fit holds Cd0 on its constraint Cd0 > 0 (Phi's
    first pivot) at the margin, where its variance along the active constraint is 0 (before: "Cd0 1e-4
    +- 0", an exact estimate claimed). Constrained and reported (issue 20): Cd0 at the margin, "held"
    with no standard error, the constraint and the unconstrained value named; a positive drag from the
    same design is estimated."""
    cond = synthetic.standard_conditions()
    given = with_overrides(None, {})
    for cd0, refused in ((-0.02, True), (0.02, False)):
        data = synthetic.noisy(_model_wrench(cond, with_overrides(None, dict(Cd0=cd0))), SIGMA_F, SIGMA_M, 1)
        path = tmp_path / f"cd0_{cd0:g}.csv"
        path.write_text(campaign.write_csv(cond, data))
        if not refused:
            fit = windtunnel.identify(campaign.read(path), given).fit
            assert abs(fit.value("Cd0") - cd0) < 4 * fit.se[0] and np.all(fit.se > 0.0) and not fit.violated
            continue
        res = windtunnel.identify(campaign.read(path), given)
        fit = res.fit
        k = fit.names.index("Cd0")
        assert fit.held == ("Cd0",) and "Cd0 > 0" in fit.active and math.isnan(fit.se[k])
        assert fit.value("Cd0") == pytest.approx(1e-4, rel=1e-6)          # at the margin
        assert -0.03 < fit.unconstrained[k] < -0.01                        # where the data alone put it
        assert all(fit.se[j] > 0.0 for j in range(len(fit.names)) if j != k)
        text = windtunnel.report(res, "the defaults")
        assert re.search(r"Cd0 +[0-9.e-]+ +[0-9.e-]+ +held +- +at its bound: not estimated", text), text
        assert re.search(r"Cd0 \(the data alone put it at -0\.0[12]\d*\)", text) and "--fix Cd0" in text, text
        out = tmp_path / "v.toml"
        rc, err = _cli_error(["identify", "windtunnel", str(path), "--out", str(out)])
        assert rc == 0 and err == "", err
        m = re.search(r"Cd0 = (\S+)  # held at its bound by a constraint, not estimated", out.read_text())
        assert m and float(m.group(1)) == pytest.approx(1e-4, rel=1e-9), out.read_text()     # at the margin
