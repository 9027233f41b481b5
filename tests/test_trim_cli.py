"""``python -m tailsitter_fmu trim``: CSV, PNG, summary, and clean failures (exit 2, no file left)."""

from __future__ import annotations

import csv
import json
import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from tailsitter_fmu.envelope_plot import (
    REQUIRED_COLUMNS, EnvelopeFileError, envelope_data, load_envelope_csv, plot_series, write_envelope_png,
)
from tailsitter_fmu.parameters import default_parameters, hover_omega
from tailsitter_fmu.trim import envelope, equilibrium_residual

ROOT = Path(__file__).resolve().parent.parent
PNG_MAGIC = b"\x89PNG\r\n\x1a\n"


def run_trim(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "tailsitter_fmu", "trim", *args], cwd=ROOT,
                          capture_output=True, text=True, timeout=120)


def read_csv(path: Path) -> tuple[list[str], list[dict[str, str]]]:
    with open(path, newline="") as f:
        r = csv.DictReader(f)
        rows = list(r)
        return list(r.fieldnames or []), rows


def test_valid_csv_png_and_summary(tmp_path):
    out, png = tmp_path / "envelope.csv", tmp_path / "envelope.png"
    proc = run_trim("--out", str(out), "--plot", str(png), "--theta-min", "1", "--theta-max", "90", "--n", "179")
    assert proc.returncode == 0, proc.stderr
    header, rows = read_csv(out)
    for c in REQUIRED_COLUMNS + ("alpha_deg", "omega1", "omega2", "within_limits"):
        assert c in header
    assert len(rows) == 179
    a = {c: np.array([float(r[c]) for r in rows]) for c in header}
    np.testing.assert_allclose(a["theta_deg"], np.linspace(1, 90, 179))
    np.testing.assert_array_equal(a["alpha_deg"], a["theta_deg"])
    np.testing.assert_array_equal(a["omega1"], -a["omega"])
    np.testing.assert_array_equal(a["omega2"], a["omega"])
    assert np.all(np.isfinite(np.column_stack(list(a.values()))))
    assert a["omega"][-1] == pytest.approx(hover_omega(default_parameters()), rel=1e-9)
    assert a["airspeed"][-1] < 1e-6
    # the written numbers are trim points of the model (full precision round trip)
    res = equilibrium_residual(np.radians(a["theta_deg"]), a["airspeed"], a["omega"], np.radians(a["delta_deg"]))
    assert np.abs(res).max() < 1e-8
    assert png.read_bytes()[:8] == PNG_MAGIC and png.stat().st_size > 10_000
    s = proc.stdout
    assert "hover (theta = 90 deg): omega = 715.7 rad/s" in s
    assert "20 m/s" in s and "27 deg" in s and "alpha = 40 deg" in s
    assert "largest elevon deflection: -28.4" in s and "trailing edge up" in s
    assert not [p for p in tmp_path.iterdir() if p.name.startswith(".")]


def test_params_file_and_set(tmp_path):
    pf = tmp_path / "p.json"
    pf.write_text(json.dumps({"mass": 0.5}))
    out = tmp_path / "e.csv"
    proc = run_trim("--out", str(out), "--params", str(pf), "--set", "kf=5e-6", "--theta-min", "90",
                    "--theta-max", "90", "--n", "1")
    assert proc.returncode == 0, proc.stderr
    _, rows = read_csv(out)
    p = default_parameters() | {"mass": 0.5, "kf": 5e-6}
    assert float(rows[0]["omega"]) == pytest.approx(hover_omega(p), rel=1e-9)
    pt = tmp_path / "p.toml"
    pt.write_text("[parameters]\nmass = 0.5\nkf = 5e-6\n")
    proc = run_trim("--out", str(out), "--params", str(pt), "--theta-min", "90", "--theta-max", "90", "--n", "1")
    assert proc.returncode == 0, proc.stderr
    assert float(read_csv(out)[1][0]["omega"]) == pytest.approx(hover_omega(p), rel=1e-9)


BAD = [
    (["--theta-min", "50", "--theta-max", "10"], "reversed"),
    (["--theta-min", "10", "--theta-max", "10"], "empty range"),
    (["--theta-min", "nan"], "theta-min"),
    (["--theta-max", "inf"], "theta-max"),
    (["--n", "0"], "n = 0"),
    (["--set", "Cd0=-1"], "positive definite"),
    (["--set", "Cla=-20"], "positive definite"),
    (["--set", "mass=0"], "mass"),
    (["--set", "bogus=1"], "unknown parameter"),
    (["--set", "mass"], "name=value"),
    (["--params", "/nonexistent/p.toml"], "cannot read parameter file"),
]


@pytest.mark.parametrize("extra,needle", BAD)
def test_bad_input_exit_2_no_file(tmp_path, extra, needle):
    out = tmp_path / "envelope.csv"
    png = tmp_path / "envelope.png"
    proc = run_trim("--out", str(out), "--plot", str(png), *extra)
    assert proc.returncode == 2, (proc.stdout, proc.stderr)
    lines = proc.stderr.strip().splitlines()
    assert lines[-1].startswith("error: ") and needle in lines[-1], proc.stderr
    assert "Traceback" not in proc.stderr
    assert list(tmp_path.iterdir()) == []


def test_malformed_params_file(tmp_path):
    pf = tmp_path / "p.toml"
    pf.write_text("mass = = 1\n")
    proc = run_trim("--out", str(tmp_path / "e.csv"), "--params", str(pf))
    assert proc.returncode == 2 and "malformed" in proc.stderr
    assert [p.name for p in tmp_path.iterdir()] == ["p.toml"]


@pytest.mark.parametrize("path,needle", [("/proc/x.csv", "/proc"), ("{tmp}/missing/x.csv", "does not exist"),
                                         ("{tmp}", "is a directory")])
def test_unwritable_output_exit_2(tmp_path, path, needle):
    target = path.format(tmp=tmp_path)
    proc = run_trim("--out", target)
    assert proc.returncode == 2 and proc.stderr.startswith("error: ") and needle in proc.stderr, proc.stderr
    assert "Traceback" not in proc.stderr
    assert not Path(target).is_file()
    assert list(tmp_path.iterdir()) == []


def test_unwritable_plot_leaves_no_csv(tmp_path):
    out = tmp_path / "e.csv"
    proc = run_trim("--out", str(out), "--plot", str(tmp_path / "nodir" / "e.png"))
    assert proc.returncode == 2 and "does not exist" in proc.stderr
    assert list(tmp_path.iterdir()) == []


def test_same_out_and_plot(tmp_path):
    out = tmp_path / "e.csv"
    proc = run_trim("--out", str(out), "--plot", str(out))
    assert proc.returncode == 2 and "same file" in proc.stderr
    assert list(tmp_path.iterdir()) == []


def test_existing_output_is_replaced_not_truncated_on_error(tmp_path):
    out = tmp_path / "e.csv"
    out.write_text("old\n")
    proc = run_trim("--out", str(out), "--set", "Cd0=-1")
    assert proc.returncode == 2 and out.read_text() == "old\n"


# --- library side: loader and plot data (what the viewer uses) -------------------------------------

def test_csv_round_trip_and_plot_series(tmp_path):
    r = envelope(1, 90, 90)
    path = tmp_path / "e.csv"
    r.write_csv(path)
    d = load_envelope_csv(path)
    ref = envelope_data(r)
    assert len(d) == len(r) == 90
    for k in ("alpha_deg", "airspeed", "omega", "delta_deg", "thrust", "branch", "within_limits"):
        np.testing.assert_array_equal(getattr(d, k), getattr(ref, k))
    s = plot_series(d)
    assert list(s) == [1] and np.all(np.diff(s[1]["alpha_deg"]) > 0)
    assert set(s[1]) == {"alpha_deg", "airspeed", "delta_deg", "omega", "within_limits"}
    png = tmp_path / "e.png"
    write_envelope_png(d, png, omega_max=850.0, delta_max_deg=math.degrees(0.5))
    assert png.read_bytes()[:8] == PNG_MAGIC


@pytest.mark.parametrize("text,needle", [
    ("", "empty"),
    ("theta_deg,airspeed,omega,delta_deg,thrust\n1,2,3,4,5\n", "lacks column(s) branch"),
    ("theta_deg,airspeed,omega,delta_deg,thrust,branch\n", "no trim point"),
    ("theta_deg,airspeed,omega,delta_deg,thrust,branch\n1,2,x,4,5,1\n", "line 2: column 'omega'"),
    ("theta_deg,airspeed,omega,delta_deg,thrust,branch\n1,2,nan,4,5,1\n", "not a finite number"),
    ("theta_deg,airspeed,omega,delta_deg,thrust,branch\n1,2,3,4\n", "column 'thrust'"),
    ("theta_deg,airspeed,omega,delta_deg,thrust,branch\n1,-2,3,4,5,1\n", "negative"),
    ("theta_deg,airspeed,omega,delta_deg,thrust,branch\n1,2,3,4,5,7\n", "branch"),
])
def test_load_envelope_csv_errors(tmp_path, text, needle):
    p = tmp_path / "e.csv"
    p.write_text(text)
    with pytest.raises(EnvelopeFileError, match=None) as ei:
        load_envelope_csv(p)
    assert needle in str(ei.value) and str(p) in str(ei.value)


def test_load_envelope_csv_missing_file(tmp_path):
    with pytest.raises(EnvelopeFileError, match="cannot read envelope file"):
        load_envelope_csv(tmp_path / "nope.csv")
