"""The FMU built with AddressSanitizer + UndefinedBehaviorSanitizer (``build.py --sanitize``),
driven by the C importer tests/c/driver.c (also built with the sanitizers): a 4 s hover/pitch
manoeuvre on both solvers with state save/restore/serialize, then the bad calls.  No memory error,
no undefined behaviour, no leak, every check of the driver passing."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).resolve().parent / "c"))
import cdriver  # noqa: E402


@pytest.fixture(scope="module")
def sanitized(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, Path]:
    """(driver executable, sanitized TailSitter.so), both with -fsanitize=address,undefined."""
    d = tmp_path_factory.mktemp("sanitize")
    fmu = cdriver.build_fmu(d / "TailSitter.fmu", sanitize=True)
    u = cdriver.extract(fmu, d / "unpacked")
    exe = cdriver.compile_c(cdriver.HERE / "driver.c", d / "driver", include=[u / "sources"], sanitize=True)
    return exe, cdriver.binary(u)


def run_sanitized(*cmd: str | Path) -> subprocess.CompletedProcess:
    env = dict(os.environ, **cdriver.ASAN_ENV)
    env.pop("LD_PRELOAD", None)
    return subprocess.run([str(c) for c in cmd], capture_output=True, text=True, env=env, timeout=120)


def assert_clean(proc: subprocess.CompletedProcess) -> None:
    out = proc.stdout + proc.stderr
    found = [m for m in cdriver.SANITIZER_MARKERS if m in out]
    assert proc.returncode == 0 and not found, f"exit {proc.returncode}, sanitizer reports {found}:\n{out[-6000:]}"


def test_driver_scenario_and_bad_calls_are_clean_under_asan_and_ubsan(sanitized) -> None:
    exe, so = sanitized
    proc = run_sanitized(exe, so, "all")
    assert_clean(proc)
    assert "0 failures" in proc.stdout
    print(proc.stdout.strip())


def test_the_sanitized_binary_really_is_instrumented(sanitized) -> None:
    """A release binary has no ASan symbols; this one must (else the test above proves nothing)."""
    _, so = sanitized
    syms = subprocess.run(["nm", "-D", "--undefined-only", str(so)], capture_output=True, text=True).stdout
    assert "__asan_" in syms and "__ubsan_" in syms


@pytest.mark.parametrize("mode", ["overflow", "leak", "ub"])
def test_negative_control_the_sanitizer_flags_catch_each_error_kind(tmp_path: Path, mode: str) -> None:
    """A heap overflow (caught by ASan or UBSan's object-size check), a leak and a signed overflow."""
    exe = cdriver.compile_c(cdriver.HERE / "canary.c", tmp_path / "canary", sanitize=True, strict=False)
    proc = run_sanitized(exe, mode)
    out = proc.stdout + proc.stderr
    assert proc.returncode != 0 and any(m in out for m in cdriver.SANITIZER_MARKERS), out[-3000:]
    assert_clean(run_sanitized(exe, "clean"))


def test_free_instance_releases_outstanding_fmu_states(sanitized) -> None:
    exe, so = sanitized
    proc = run_sanitized(exe, so, "orphan-state")
    assert_clean(proc)
