"""build.py: a clear report and a non-zero exit on compiler errors, and no partial archive."""

from __future__ import annotations

import shutil
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent


def run_build(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, str(ROOT / "build.py"), *args], capture_output=True, text=True)


def test_compiler_error_is_reported_and_nothing_is_written(tmp_path: Path) -> None:
    src = tmp_path / "src"
    shutil.copytree(ROOT / "fmu_src", src)
    model = src / "model.c"
    model.write_text(model.read_text().replace("vehicle_setup(&mc->vc, &vp);", "vehicle_setup(&mc->vc, &vp)"))
    assert "vehicle_setup(&mc->vc, &vp)\n" in model.read_text(), "the injection must find model_setup's call"
    out = tmp_path / "X.fmu"
    proc = run_build("--src", str(src), "--out", str(out))
    assert proc.returncode == 1
    assert "C compilation failed" in proc.stderr and "model.c" in proc.stderr and "error" in proc.stderr
    assert not out.exists() and not list(tmp_path.glob(".X.fmu*"))


def test_warnings_are_errors(tmp_path: Path) -> None:
    src = tmp_path / "src"
    shutil.copytree(ROOT / "fmu_src", src)
    model = src / "model.c"
    model.write_text(model.read_text().replace("void model_setup(ModelConst *mc, const double *real, const int *integer) {",
                                               "void model_setup(ModelConst *mc, const double *real, const int *integer) {\n    int unused;"))
    assert "int unused;" in model.read_text(), "the injection must find model_setup"
    proc = run_build("--src", str(src), "--out", str(tmp_path / "X.fmu"))
    assert proc.returncode == 1 and "unused" in proc.stderr


def test_missing_source_is_a_clear_error(tmp_path: Path) -> None:
    src = tmp_path / "src"
    shutil.copytree(ROOT / "fmu_src", src)
    (src / "solver.c").unlink()
    proc = run_build("--src", str(src), "--out", str(tmp_path / "X.fmu"))
    assert proc.returncode == 1 and "solver.c" in proc.stderr and "Traceback" not in proc.stderr
