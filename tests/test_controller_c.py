"""The controller FMU and the compiled closed-loop master (fmu_src/cosim_loop.c) from C
(tests/c/ctl_driver.c: the closed loop, bad calls and bad data files):

* built with AddressSanitizer + UBSan (controller, plant and master): no memory error, no undefined
  behaviour, no leak;
* the release binaries under valgrind memcheck: no error, nothing lost;
* the win64 DLLs of both FMUs and the master cross-compiled with mingw, under wine: the closed
  loop computes what linux64 computes."""

from __future__ import annotations

import os
import subprocess
import sys
import zipfile
from pathlib import Path

import numpy as np
import pytest
from fmpy import read_model_description

sys.path.insert(0, str(Path(__file__).resolve().parent / "c"))
import cdriver  # noqa: E402
from test_platforms import need, wine_command  # noqa: E402
from test_sanitizers import assert_clean, run_sanitized  # noqa: E402
from test_valgrind import run_valgrind  # noqa: E402

from tailsitter_fmu import controller_variables as CV  # noqa: E402
from tailsitter_fmu import variables as V  # noqa: E402

DRIVER = cdriver.HERE / "ctl_driver.c"
SECONDS = "6"   # hover and the start of the transition


def test_the_driver_s_value_references_are_the_tables_ones() -> None:
    text = DRIVER.read_text()
    plant = [V.BY_NAME[n].vr for n in CV.OBSERVED]
    assert "plant_obs[16] = {" + ", ".join(map(str, plant)) + "}" in text
    assert "ctl_obs[16] = {" + ", ".join(str(CV.BY_NAME[n].vr) for n in CV.OBSERVED) + "}" in text
    assert "ctl_act[4] = {" + ", ".join(str(CV.BY_NAME[n].vr) for n in CV.ACTUATORS) + "}" in text
    assert f"pvr[2] = {{{V.BY_NAME['pos_d0'].vr}, {V.BY_NAME['pitch0'].vr}}}" in text
    assert f"rec_vr[4] = {{{V.BY_NAME['pos_n'].vr}, {V.BY_NAME['pos_d'].vr}, {V.BY_NAME['airspeed'].vr}, " \
           f"{V.BY_NAME['omega1'].vr}}}" in text
    assert f"ivr[1] = {{{CV.BY_NAME['profile'].vr}}}" in text


def _tree(fmu: Path, dest: Path) -> tuple[Path, str]:
    with zipfile.ZipFile(fmu) as z:
        z.extractall(dest)
    return dest, read_model_description(str(fmu)).guid


def _args(plant: tuple[Path, str], ctl: tuple[Path, str], plat: str, ext: str, uri: str) -> list[str]:
    return [str(plant[0] / "binaries" / plat / f"TailSitter.{ext}"),
            str(ctl[0] / "binaries" / plat / f"TailSitterController.{ext}"), uri, plant[1], ctl[1]]


def _rows(text: str) -> np.ndarray:
    return np.array([[float(x) for x in line.split()] for line in text.splitlines() if line and line[0].isdigit()])


@pytest.fixture(scope="module")
def release(fmu_path: Path, tmp_path_factory: pytest.TempPathFactory) -> dict:
    d = tmp_path_factory.mktemp("ctl-release")
    plant = _tree(fmu_path, d / "plant")
    ctl = _tree(fmu_path.with_name("TailSitterController.fmu"), d / "ctl")
    exe = cdriver.compile_c(DRIVER, d / "ctl_driver")
    uri = (ctl[0] / "resources").resolve().as_uri() + "/"
    return {"exe": exe, "plant": plant, "ctl": ctl, "uri": uri, "dir": d}


@pytest.fixture(scope="module")
def linux_rows(release: dict) -> np.ndarray:
    r = release
    proc = subprocess.run([str(r["exe"]), "fly", *_args(r["plant"], r["ctl"], "linux64", "so", r["uri"]), "35"],
                          capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0, proc.stdout[-2000:] + proc.stderr
    rows = _rows(proc.stdout)
    assert rows.shape == (351, 6)
    assert rows[:, 3].max() == pytest.approx(12.0, abs=0.05) and rows[-1, 2] == pytest.approx(-61.46, abs=0.01)
    return rows


def test_the_closed_loop_in_c_flies_what_the_python_loop_flies(linux_rows: np.ndarray, fmu_path: Path) -> None:
    from tailsitter_fmu.flight import closed_loop, scenarios

    r = closed_loop.run(scenarios.load("transition"), fmu=fmu_path, master="python").result
    for j, c in enumerate(("pos_n", "pos_d", "airspeed", "omega1"), start=1):
        np.testing.assert_allclose(linux_rows[:, j], r[c][::10], rtol=0, atol=1e-9 * max(1.0, np.abs(r[c]).max()))


def test_controller_and_master_are_clean_under_asan_and_ubsan(fmu_path: Path, tmp_path: Path) -> None:
    plant_fmu = cdriver.build_fmu(tmp_path / "TailSitter.fmu", sanitize=True)
    cmd = [sys.executable, str(cdriver.ROOT / "build.py"), "--model", "controller", "--fmi", "2", "--platforms",
           "linux64", "--sanitize", "--quiet", "--out", str(tmp_path / "TailSitterController.fmu")]
    proc = subprocess.run(cmd, capture_output=True, text=True, cwd=cdriver.ROOT)
    assert proc.returncode == 0, proc.stderr
    plant = _tree(plant_fmu, tmp_path / "plant")
    ctl = _tree(tmp_path / "TailSitterController.fmu", tmp_path / "ctl")
    syms = subprocess.run(["nm", "-D", "--undefined-only", str(ctl[0] / "binaries/linux64/TailSitterController.so")],
                          capture_output=True, text=True).stdout
    assert "__asan_" in syms and "__ubsan_" in syms, "the controller binary must be instrumented"
    exe = cdriver.compile_c(DRIVER, tmp_path / "ctl_driver", sanitize=True)
    uri = (ctl[0] / "resources").resolve().as_uri() + "/"
    fly = run_sanitized(exe, "fly", *_args(plant, ctl, "linux64", "so", uri), SECONDS)
    assert_clean(fly)
    assert _rows(fly.stdout).shape[0] == 61
    bad = run_sanitized(exe, "bad", _args(plant, ctl, "linux64", "so", uri)[1], uri, ctl[1])
    assert_clean(bad)
    assert "0 failures" in bad.stdout


def test_controller_and_master_are_clean_under_valgrind(release: dict) -> None:
    r = release
    proc, s = run_valgrind(r["exe"], "fly", *_args(r["plant"], r["ctl"], "linux64", "so", r["uri"]), "2")
    assert proc.returncode == 0 and s["errors"] == 0 and s["definitely_lost"] == 0 and s["indirectly_lost"] == 0, \
        proc.stderr[-4000:]
    proc, s = run_valgrind(r["exe"], "bad", _args(r["plant"], r["ctl"], "linux64", "so", r["uri"])[1], r["uri"],
                           r["ctl"][1])
    assert proc.returncode == 0 and "0 failures" in proc.stdout, proc.stdout + proc.stderr[-4000:]
    assert s["errors"] == 0 and s["definitely_lost"] == 0 and s["indirectly_lost"] == 0, proc.stderr[-4000:]


def test_win64_controller_and_master_under_wine_compute_what_linux64_computes(release: dict, linux_rows: np.ndarray,
                                                                            tmp_path: Path, artifacts_dir: Path) -> None:
    need("x86_64-w64-mingw32-gcc", "gcc-mingw-w64-x86-64")
    wine = wine_command()
    exe = tmp_path / "ctl_driver.exe"
    cmd = ["x86_64-w64-mingw32-gcc", *cdriver.WARNINGS, "-O2", "-isystem", str(cdriver.fmi_headers()), str(DRIVER),
           "-o", str(exe), "-static-libgcc"]
    proc = subprocess.run(cmd, capture_output=True, text=True)
    assert proc.returncode == 0, proc.stderr
    r = release
    env = {k: v for k, v in os.environ.items() if k != "DISPLAY"}
    env.update(WINEDEBUG="-all", WINEPREFIX=str(tmp_path / "wineprefix"), WINEDLLOVERRIDES="mscoree,mshtml=")
    uri = "file:///Z:" + str((r["ctl"][0] / "resources").resolve()) + "/"   # wine's Z: is the Linux root
    run = subprocess.run([wine, str(exe), "fly", *_args(r["plant"], r["ctl"], "win64", "dll", uri), "35"],
                         capture_output=True, text=True, env=env, timeout=600)
    subprocess.run([wine.replace("wine64", "wineserver") if "wine64" in wine else "wineserver", "-k"], env=env,
                   capture_output=True)
    assert run.returncode == 0, run.stdout[-2000:] + run.stderr[-3000:]
    rows = _rows(run.stdout)
    assert rows.shape == linux_rows.shape
    scale = np.maximum(np.abs(linux_rows).max(axis=0), 1.0)
    worst = float(np.max(np.abs(rows - linux_rows) / scale))
    (artifacts_dir / "controller_wine.txt").write_text(f"win64 closed loop under wine vs linux64: {worst:.2e}\n")
    assert worst < 1e-9, worst
