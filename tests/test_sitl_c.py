"""The SITL bridge's C (fmu_src/sitl_bridge.c) under AddressSanitizer + UBSan against the sanitized
plant, and under valgrind memcheck against the release plant: the protocol, repeats, restarts, 32
channels, every refusal and timeout of tests/c/sitl_driver.c, with no memory error, no undefined
behaviour, nothing leaked; and -Wall -Wextra -Wpedantic -Werror for every target's compiler."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).resolve().parent / "c"))
import cdriver  # noqa: E402
from sitl_support import instance  # noqa: E402
from tailsitter_fmu.sitl.ardupilot import ports  # noqa: E402
from tailsitter_fmu.sitl.bridge import BRIDGE_INPUTS, RECORDED, SENSORS  # noqa: E402
from test_sanitizers import assert_clean, run_sanitized  # noqa: E402
from test_valgrind import run_valgrind  # noqa: E402
from tailsitter_fmu import variables as V  # noqa: E402

DRIVER = cdriver.HERE / "sitl_driver.c"
SRC = cdriver.ROOT / "fmu_src"


def _args(unpacked: Path, port: int) -> list[str]:
    from fmpy import read_model_description

    guid = read_model_description(str(unpacked)).guid
    vrs = lambda names: ",".join(str(V.BY_NAME[n].vr) for n in names)  # noqa: E731
    return [str(cdriver.binary(unpacked)), guid, (unpacked / "resources").resolve().as_uri() + "/", str(port),
            vrs(BRIDGE_INPUTS), vrs(SENSORS), vrs(RECORDED[:40])]


def test_the_bridge_is_clean_under_asan_and_ubsan(tmp_path: Path) -> None:
    fmu = cdriver.build_fmu(tmp_path / "TailSitter.fmu", sanitize=True)
    u = cdriver.extract(fmu, tmp_path / "unpacked")
    exe = cdriver.compile_c(DRIVER, tmp_path / "sitl_driver", include=[SRC], sanitize=True)
    proc = run_sanitized(exe, *_args(u, ports(instance(14))[1]))
    assert_clean(proc)
    assert "0 failures" in proc.stdout, proc.stdout


def test_the_bridge_is_clean_under_valgrind(fmu_path: Path, tmp_path: Path) -> None:
    u = cdriver.extract(fmu_path, tmp_path / "unpacked")
    exe = cdriver.compile_c(DRIVER, tmp_path / "sitl_driver", include=[SRC])
    proc, s = run_valgrind(exe, *_args(u, ports(instance(15))[1]))
    assert proc.returncode == 0 and "0 failures" in proc.stdout, proc.stdout + proc.stderr[-3000:]
    assert s["errors"] == 0 and s["definitely_lost"] == 0 and s["indirectly_lost"] == 0, s


@pytest.mark.parametrize("target", ["x86_64-windows", "x86_64-darwin", "aarch64-darwin", "aarch64-linux"])
def test_the_bridge_compiles_warning_free_for_every_platform(tmp_path: Path, target: str) -> None:
    """The host library is built for this machine only, but the source is every platform's
    (winsock on Windows): -Werror for each target's compiler."""
    from fmubuild import fmi_headers
    from fmubuild.toolchains import CFLAGS, TARGETS, compiler

    t = TARGETS[target]
    cmd = [*compiler(t), *CFLAGS, "-c", f"-I{SRC}", "-isystem", str(fmi_headers()), str(SRC / "sitl_bridge.c"),
           "-o", str(tmp_path / "sitl_bridge.o")]
    proc = subprocess.run(cmd, capture_output=True, text=True)
    assert proc.returncode == 0, " ".join(cmd) + "\n" + proc.stderr
