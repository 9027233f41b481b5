"""scripts/crosscheck.py writes an FMI Cross-Check submission (fmus/2.0/cs/linux64/<tool>/<version>/
TailSitter/: .fmu, _in.csv, _ref.csv, _ref.opt, README.md) that FMPy's cross-check validation
accepts, that follows the CSV rules of the cross-check (Appendix B), and whose reference result an
independent importer (fmpy.simulate_fmu on _in.csv and _ref.opt) reproduces."""

from __future__ import annotations

import csv
import re
import subprocess
import sys
import warnings
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parent.parent


@pytest.fixture(scope="module")
def submission(fmu_path: Path, tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("xc")
    proc = subprocess.run([sys.executable, str(ROOT / "scripts" / "crosscheck.py"), str(out), "--fmu", str(fmu_path)],
                          capture_output=True, text=True, cwd=ROOT)
    assert proc.returncode == 0, proc.stderr
    dirs = list((out / "fmus").glob("2.0/cs/linux64/*/*/TailSitter"))
    assert len(dirs) == 1, dirs
    return dirs[0]


def test_the_submission_has_the_files_the_rules_ask_for(submission: Path) -> None:
    names = sorted(p.name for p in submission.iterdir())
    assert names == ["README.md", "TailSitter.fmu", "TailSitter_in.csv", "TailSitter_ref.csv", "TailSitter_ref.opt"]
    for p in submission.iterdir():
        assert p.stat().st_size < (10e6 if p.suffix == ".fmu" else 1e6), p


@pytest.mark.filterwarnings("ignore::DeprecationWarning")
def test_fmpy_cross_check_validation_finds_no_problem(submission: Path) -> None:
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", DeprecationWarning)   # scipy.ndimage.filters inside fmpy
        from fmpy.cross_check.validate_vendor_repo import validate_repo, validate_test_fmu

        assert validate_test_fmu(str(submission)) == []
        repo = submission.parents[6]
        fmu_count, result_count, problems = validate_repo(str(repo))
    assert (fmu_count, result_count, problems) == (1, 0, [])


def read_rows(path: Path) -> tuple[list[str], np.ndarray]:
    text = path.read_text()
    header = text.splitlines()[0]
    assert re.fullmatch(r'"[^"]+"(,"[^"]+")*', header), f"{path.name}: names must be double-quoted: {header}"
    rows = list(csv.reader(text.splitlines()[1:]))
    assert all(len(r) == header.count(",") + 1 for r in rows)
    float_literal = re.compile(r"-?(\d+\.?\d*|\.\d+)([eE][-+]?\d+)?")
    assert all(float_literal.fullmatch(c) for r in rows for c in r), f"{path.name}: not C float literals"
    assert not any(line.endswith(",") for line in text.splitlines())
    return [n.strip('"') for n in header.split(",")], np.array(rows, dtype=float)


def test_csv_files_follow_the_cross_check_csv_rules(submission: Path) -> None:
    from fmpy import read_model_description
    from fmpy.util import read_ref_opt_file

    md = read_model_description(str(submission / "TailSitter.fmu"))
    causality = {v.name: v.causality for v in md.modelVariables}
    opt = read_ref_opt_file(str(submission / "TailSitter_ref.opt"))
    names_in, data_in = read_rows(submission / "TailSitter_in.csv")
    names_ref, data_ref = read_rows(submission / "TailSitter_ref.csv")
    assert names_in[0] == names_ref[0] == "time"
    assert sorted(names_in[1:]) == sorted(n for n, c in causality.items() if c == "input")
    assert all(causality[n] == "output" for n in names_ref[1:]) and len(names_ref) - 1 <= 10
    for data in (data_in, data_ref):
        assert np.all(np.diff(data[:, 0]) >= 0)
        assert data[0, 0] <= opt["StartTime"] and data[-1, 0] >= opt["StopTime"]
    assert np.isfinite(data_ref).all()
    assert (opt["StartTime"], opt["StopTime"], opt["StepSize"], opt["RelTol"]) == (0.0, 10.0, 0.01, 1e-6)


@pytest.mark.filterwarnings("ignore::DeprecationWarning")
def test_fmpy_simulation_from_the_input_and_options_reproduces_the_reference(submission: Path) -> None:
    import fmpy
    from fmpy.util import read_csv, read_ref_opt_file

    with warnings.catch_warnings():
        warnings.simplefilter("ignore", DeprecationWarning)
        from fmpy.cross_check import validate_result

    opt = read_ref_opt_file(str(submission / "TailSitter_ref.opt"))
    ref = read_csv(str(submission / "TailSitter_ref.csv"))
    res = fmpy.simulate_fmu(str(submission / "TailSitter.fmu"), fmi_type="CoSimulation", start_time=opt["StartTime"],
                            stop_time=opt["StopTime"], step_size=opt["StepSize"], relative_tolerance=opt["RelTol"],
                            input=read_csv(str(submission / "TailSitter_in.csv")), output=list(ref.dtype.names[1:]))
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", DeprecationWarning)
        assert validate_result(result=res, reference=ref, t_start=opt["StartTime"], t_stop=opt["StopTime"]) is None
    assert np.array_equal(res["time"], ref["time"]) or np.allclose(res["time"], ref["time"], rtol=0, atol=1e-12)
    # FMPy samples the outputs after fmi2DoStep, before it sets the inputs of the new instant; the
    # reference samples y(t) = g(x(t), u(t)).  Outputs with direct feedthrough (ModelStructure) thus
    # differ exactly at the samples where an input ramp ends; everywhere else the two agree.
    from fmpy import read_model_description

    md = read_model_description(str(submission / "TailSitter.fmu"))
    feedthrough = {o.variable.name for o in md.outputs if any(d.causality == "input" for d in (o.dependencies or []))}
    inp = read_csv(str(submission / "TailSitter_in.csv"))
    u = np.stack([np.interp(ref["time"], inp["time"], inp[n]) for n in inp.dtype.names[1:]])
    changed = np.concatenate([[False], np.any(np.diff(u, axis=1) != 0, axis=0)])
    worst = {}
    for n in ref.dtype.names[1:]:
        mask = ~changed if n in feedthrough else np.ones(len(ref), bool)
        worst[n] = float(np.max(np.abs(res[n][mask] - ref[n][mask])))
    print("max |FMPy - reference|:", worst, "feedthrough:", sorted(feedthrough & set(ref.dtype.names)))
    for n in ref.dtype.names[1:]:
        scale = max(1.0, float(np.max(np.abs(ref[n]))))
        assert worst[n] <= 1e-9 * scale, (n, worst[n])


@pytest.mark.filterwarnings("ignore::DeprecationWarning")
def test_a_wrong_reference_is_caught(submission: Path, tmp_path: Path) -> None:
    """Negative control: FMPy's validation rejects a reference with a corrupted signal."""
    from fmpy.util import read_csv

    with warnings.catch_warnings():
        warnings.simplefilter("ignore", DeprecationWarning)
        from fmpy.cross_check import validate_result

    ref = read_csv(str(submission / "TailSitter_ref.csv"))
    bad = ref.copy()
    bad["pos_d"] = bad["pos_d"] + 0.5 * (np.abs(bad["pos_d"]).max() + 1.0)
    assert validate_result(result=bad, reference=ref, t_start=0.0, t_stop=10.0) is not None
