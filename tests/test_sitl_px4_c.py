"""The PX4 SITL bridge's C (fmu_src/sitl_px4.c over sitl_core.h and sitl_mavlink.h) under AddressSanitizer +
UBSan against the sanitized plant, and under valgrind memcheck against the release plant, driven by
tests/c/sitl_px4_driver.c, which plays PX4's side of simulator_mavlink in the same process: the frames
before PX4's first answer (not waited on, paced, the motors stopped), the lockstep (one HIL_SENSOR per frame,
each frame stepped with the mixer's inputs of its own answer), the sensors in PX4's frame, the mixer's known
answer and its edges, every refusal (out of range, not a number, a mixer output PX4 does not send, an answer
from the future), no connection, no answer, the connection closed, MAVLink 1, truncated and signed frames,
garbage, split frames, the null model, and the MAVLink parser on crafted byte streams and on pymavlink's own
frames, with no memory error, no undefined behaviour, nothing leaked; and -Wall -Wextra -Wpedantic -Werror
for every target's compiler."""

from __future__ import annotations

import math
import subprocess
import sys
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).resolve().parent / "c"))
import cdriver  # noqa: E402
from px4_support import px4_instance  # noqa: E402
from tailsitter_fmu import variables as V  # noqa: E402
from tailsitter_fmu.parameters import default_parameters, standing_pos_d  # noqa: E402
from tailsitter_fmu.sitl.core import BRIDGE_INPUTS  # noqa: E402
from tailsitter_fmu.sitl.px4 import SIM_PORT  # noqa: E402
from tailsitter_fmu.sitl.px4_bridge import SENSORS  # noqa: E402
from test_sanitizers import assert_clean, run_sanitized  # noqa: E402
from test_valgrind import run_valgrind  # noqa: E402

DRIVER = cdriver.HERE / "sitl_px4_driver.c"
SRC = cdriver.ROOT / "fmu_src"


def _frames() -> str:
    """pymavlink's frames the driver reads and writes again byte for byte (see the driver's header)."""
    from pymavlink.dialects.v10 import common as mav1
    from pymavlink.dialects.v20 import common as mav2

    def link(module, seq: int = 7, signed: bool = False):  # type: ignore[no-untyped-def]
        m = module.MAVLink(None, srcSystem=1, srcComponent=1)
        m.seq = seq
        if signed:
            m.signing.secret_key = bytes(range(32))
            m.signing.link_id = 0
            m.signing.timestamp = 1
            m.signing.sign_outgoing = True
        return m

    ctl = [(i + 1) / 32 for i in range(16)]
    out = {}
    for name, module, signed, controls, mode in (("v2", mav2, False, ctl, 129), ("v1", mav1, False, ctl, 129),
                                                 ("signed", mav2, True, ctl, 129),
                                                 ("trunc", mav2, False, [0.25, 0.5] + [0.0] * 14, 0)):
        m = link(module, signed=signed)
        out[name] = m.hil_actuator_controls_encode(123456789012, controls, mode, 1).pack(m)
    m = link(mav2, seq=0)
    out["attitude"] = m.attitude_encode(1, 0.1, 0.2, 0.3, 0.4, 0.5, 0.6).pack(m)
    out["heartbeat"] = m.heartbeat_encode(0, 12, 0, 0, 0).pack(m)                        # PX4's greeting on the link
    out["command"] = m.command_long_encode(0, 0, 511, 0, 115, 5000, 0, 0, 0, 0, 0).pack(m)  # (truncated: 30 bytes)
    assert len(out["trunc"]) == 12 + 24 and len(out["command"]) == 12 + 30
    return ",".join(f"{k}={v.hex()}" for k, v in out.items())


def _args(unpacked: Path, ports: list[int]) -> list[str]:
    from fmpy import read_model_description

    guid = read_model_description(str(unpacked)).guid
    vrs = lambda names: ",".join(str(V.BY_NAME[n].vr) for n in names)  # noqa: E731
    p = default_parameters()
    reals = {"pitch0": math.pi / 2, "pos_d0": standing_pos_d(p) - 0.001}   # standing on its tail
    ints = {"actuator_dynamics": 1, "ground_contact": 1}
    starts = lambda d: ",".join(f"{V.BY_NAME[k].vr}={v!r}" for k, v in d.items())  # noqa: E731
    return [str(cdriver.binary(unpacked)), guid, (unpacked / "resources").resolve().as_uri() + "/",
            ",".join(map(str, ports)), vrs(BRIDGE_INPUTS), vrs(SENSORS), vrs((*BRIDGE_INPUTS, *SENSORS)),
            starts(reals), starts(ints), _frames()]


def _ports(first: int) -> list[int]:
    return [SIM_PORT + px4_instance(first + i) for i in range(3)]


def _failures(stdout: str) -> int:
    last = stdout.strip().splitlines()[-1] if stdout.strip() else ""
    assert last.endswith(" failures") and "checks" in last, stdout
    return int(last.split(",")[1].split()[0])


def test_the_px4_bridge_is_clean_under_asan_and_ubsan(tmp_path: Path) -> None:
    fmu = cdriver.build_fmu(tmp_path / "TailSitter.fmu", sanitize=True)
    u = cdriver.extract(fmu, tmp_path / "unpacked")
    exe = cdriver.compile_c(DRIVER, tmp_path / "sitl_px4_driver", include=[SRC], sanitize=True)
    proc = run_sanitized(exe, *_args(u, _ports(0)))
    assert_clean(proc)
    assert _failures(proc.stdout) == 0, proc.stdout
    print(proc.stdout.strip().splitlines()[-1])


def test_the_px4_bridge_is_clean_under_valgrind(fmu_path: Path, tmp_path: Path) -> None:
    u = cdriver.extract(fmu_path, tmp_path / "unpacked")
    exe = cdriver.compile_c(DRIVER, tmp_path / "sitl_px4_driver", include=[SRC])
    proc, s = run_valgrind(exe, *_args(u, _ports(3)))
    assert proc.returncode == 0 and _failures(proc.stdout) == 0, proc.stdout + proc.stderr[-3000:]
    assert s["errors"] == 0 and s["definitely_lost"] == 0 and s["indirectly_lost"] == 0, s
    print(proc.stdout.strip().splitlines()[-1], s)


@pytest.mark.parametrize("target", ["x86_64-windows", "x86_64-darwin", "aarch64-darwin", "aarch64-linux"])
def test_the_px4_bridge_compiles_warning_free_for_every_platform(tmp_path: Path, target: str) -> None:
    """The host library is built for this machine only, but the source is every platform's (winsock on
    Windows, SO_NOSIGPIPE on macOS): -Werror for each target's compiler."""
    from fmubuild import fmi_headers
    from fmubuild.toolchains import CFLAGS, TARGETS, compiler

    t = TARGETS[target]
    cmd = [*compiler(t), *CFLAGS, "-c", f"-I{SRC}", "-isystem", str(fmi_headers()), str(SRC / "sitl_px4.c"),
           "-o", str(tmp_path / "sitl_px4.o")]
    proc = subprocess.run(cmd, capture_output=True, text=True)
    assert proc.returncode == 0, " ".join(cmd) + "\n" + proc.stderr
    assert (tmp_path / "sitl_px4.o").stat().st_size > 0
