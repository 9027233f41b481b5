"""The release FMU (the one shipped: -O2, no instrumentation) driven by tests/c/driver.c under
valgrind memcheck: zero errors (invalid reads/writes, uninitialised values in conditions, bad
frees) and zero definitely/indirectly lost bytes.

CI needs the Debian package ``valgrind``; when it is missing these tests FAIL with that message
(they are never skipped silently)."""

from __future__ import annotations

import re
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).resolve().parent / "c"))
import cdriver  # noqa: E402

VALGRIND_ARGS = ["--error-exitcode=3", "--leak-check=full", "--errors-for-leak-kinds=definite,indirect",
                 "--track-origins=yes"]


def valgrind() -> str:
    path = shutil.which("valgrind")
    if path is None:
        pytest.fail("valgrind is not installed: `apt-get install valgrind` (Debian package 'valgrind'); "
                    "these memory checks are required, not optional")
    return path


def run_valgrind(*cmd: str | Path) -> tuple[subprocess.CompletedProcess, dict[str, int]]:
    proc = subprocess.run([valgrind(), *VALGRIND_ARGS, *[str(c) for c in cmd]], capture_output=True, text=True,
                          timeout=300)
    return proc, summary(proc.stderr)


def summary(text: str) -> dict[str, int]:
    """The figures of valgrind's summary: errors and bytes definitely/indirectly/possibly lost."""
    def grab(pattern: str) -> int:
        m = re.search(pattern, text)
        return int(m.group(1).replace(",", "")) if m else 0

    out = {"errors": grab(r"ERROR SUMMARY: ([\d,]+) errors"),
           "definitely_lost": grab(r"definitely lost: ([\d,]+) bytes"),
           "indirectly_lost": grab(r"indirectly lost: ([\d,]+) bytes"),
           "possibly_lost": grab(r"possibly lost: ([\d,]+) bytes"),
           "in_use_at_exit": grab(r"in use at exit: ([\d,]+) bytes")}
    if "ERROR SUMMARY" not in text:
        raise AssertionError(f"no valgrind summary in the output:\n{text[-3000:]}")
    return out


@pytest.fixture(scope="module")
def release_driver(fmu_path: Path, tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, Path]:
    d = tmp_path_factory.mktemp("valgrind")
    u = cdriver.extract(fmu_path, d / "unpacked")
    exe = cdriver.compile_c(cdriver.HERE / "driver.c", d / "driver", include=[u / "sources"])
    return exe, cdriver.binary(u)


def test_driver_under_valgrind_has_no_errors_and_no_leaks(release_driver) -> None:
    exe, so = release_driver
    proc, s = run_valgrind(exe, so, "all")
    print(f"valgrind summary: {s}; {proc.stdout.strip()}")
    assert proc.returncode == 0, proc.stderr[-6000:]
    assert s["errors"] == 0 and s["definitely_lost"] == 0 and s["indirectly_lost"] == 0, s
    assert "0 failures" in proc.stdout


@pytest.mark.parametrize("mode", ["overflow", "leak", "uninit"])
def test_negative_control_valgrind_catches_each_error_kind(tmp_path: Path, mode: str) -> None:
    exe = cdriver.compile_c(cdriver.HERE / "canary.c", tmp_path / "canary", opt="-O0", strict=False)
    proc, s = run_valgrind(exe, mode)
    assert proc.returncode == 3, (proc.returncode, s)
    assert s["errors"] > 0
    proc, s = run_valgrind(exe, "clean")
    assert proc.returncode == 0 and s["errors"] == 0
