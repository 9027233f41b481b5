"""What the SITL tests share: ports per pytest-xdist worker, a fresh bridge library, and ArduPilot's side
of the JSON protocol written from its source (libraries/SITL/SIM_JSON.cpp, AP_Math) so that the
bridge's replies are read exactly as ArduPilot reads them.

The peer here is a protocol fake for fault cases and analytic checks of the frames; the flights
themselves are flown by the real ArduPlane binary (tests/test_sitl_flight.py)."""

from __future__ import annotations

import functools
import math
import os
import re
import shutil
import socket
import struct
import subprocess
import sys
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parent.parent
MAGIC16, MAGIC32 = 18458, 29569


# --- the SITL builds a test needs: skipped with how to provide them, or required (CI) ------------------
REQUIRE_ENV = "TAILSITTER_REQUIRE_SITL"   # 1 (set by .ci/run): a missing build fails the test that needs it


@dataclass(frozen=True)
class Component:
    """An autopilot build some tests fly against, which a user's clone may not have."""

    key: str                              # the marker requires_<key>, pytest's --<key> option
    what: str                             # its name in the reason
    env: str                              # the variable that points at it (--<key> sets it for the session)
    looked: str                           # where it is looked for
    how: str                              # how a user gets one
    configured: Callable[[], bool]        # has the user pointed at one (then a bad one is a failure, not a skip)
    find: Callable[[], Path]              # the binary (an exception naming what is wrong when it is not there)


def _ardupilot_configured() -> bool:
    from tailsitter_fmu.sitl.ardupilot import ENV_BINARY, SHARED_BINARY

    return bool(os.environ.get(ENV_BINARY)) or shutil.which("arduplane") is not None or SHARED_BINARY.is_file()


def _ardupilot() -> Path:
    from tailsitter_fmu.sitl.ardupilot import find_binary

    return find_binary()


PX4_ENV = "TAILSITTER_PX4"


def _px4_shared() -> Path:
    from tailsitter_fmu.sitl.px4 import SHARED_BUILD

    return SHARED_BUILD


def _px4() -> Path:
    from tailsitter_fmu.sitl.px4 import find_build

    return find_build().binary


COMPONENTS = {
    "ardupilot": Component(
        "ardupilot", "the ArduPlane SITL binary", "TAILSITTER_ARDUPLANE",
        "no --ardupilot, no $TAILSITTER_ARDUPLANE, no arduplane on PATH, no ../shared/ardupilot/ beside the checkout",
        "build ArduPlane 4.5.7 for SITL (git clone --recurse-submodules -b Plane-4.5.7 "
        "https://github.com/ArduPilot/ardupilot.git; cd ardupilot; ./waf configure --board sitl; ./waf plane) and "
        "run the tests with --ardupilot PATH or $TAILSITTER_ARDUPLANE=PATH (the checkout or its "
        "build/sitl/bin/arduplane), or put arduplane on PATH",
        _ardupilot_configured, _ardupilot),
    "px4": Component(
        "px4", "the PX4 SITL binary", PX4_ENV,
        "no --px4, no $TAILSITTER_PX4, no ../shared/px4/ beside the checkout",
        "build PX4 v1.16.0 for SITL (git clone --recurse-submodules -b v1.16.0 "
        "https://github.com/PX4/PX4-Autopilot.git; cd PX4-Autopilot; make px4_sitl_default) and run the tests with "
        "--px4 PATH or $TAILSITTER_PX4=PATH (the checkout, its build/px4_sitl_default or its bin/px4)",
        lambda: bool(os.environ.get(PX4_ENV)) or _px4_shared().is_dir(), _px4),
}


def required() -> bool:
    return os.environ.get(REQUIRE_ENV, "") not in ("", "0")


@functools.cache
def _look(key: str) -> tuple[Path | None, str]:
    """(the binary, "") or (None, why not: the reason a test that needs it gives)."""
    c = COMPONENTS[key]
    if not c.configured():
        return None, (f"needs {c.what}, which is not here ({c.looked}): {c.how} (docs/testing.md; "
                      f"{REQUIRE_ENV}=1 makes this a failure)")
    try:
        return c.find(), ""
    except Exception as e:   # noqa: BLE001 -- whatever the search says is the reason
        return None, f"{c.what} given is not usable: {e}"


def require(key: str) -> Path:
    """The build ``key`` ("ardupilot", "px4") a test needs: its binary; else the test is skipped with how
    to provide it, or fails when CI requires the builds ($TAILSITTER_REQUIRE_SITL=1) or when the one the
    user pointed at is not usable."""
    path, why = _look(key)
    if path is not None:
        return path
    if required() or not why.startswith("needs "):
        pytest.fail(why + (f" ({REQUIRE_ENV}=1: required here)" if required() else ""), pytrace=False)
    pytest.skip(why)


_CLAIMS: dict[int, object] = {}


def instance(k: int = 0) -> int:
    """This process's ArduPilot SITL instance number ``k`` (ports 5760 + 10 I, 9002 + 10 I, ...): the
    first time, one that no other process on the machine holds and whose ports are free
    (tailsitter_fmu.sitl.instances: a lock file per instance), held until the process ends.  So tests
    on several pytest-xdist workers, and several checkouts' test runs, never share a port."""
    if k not in _CLAIMS:
        from tailsitter_fmu.sitl.ardupilot import bound_ports
        from tailsitter_fmu.sitl.instances import claim

        held = {c.number for c in _CLAIMS.values()}   # type: ignore[attr-defined]
        _CLAIMS[k] = claim("ardupilot", bound_ports, first=1, last=100, avoid=held)
    return _CLAIMS[k].number   # type: ignore[attr-defined]


def build_loop(out: Path) -> Path:
    cmd = [sys.executable, str(ROOT / "build.py"), "--model", "loop", "--out", str(out), "--quiet"]
    proc = subprocess.run(cmd, capture_output=True, text=True, cwd=ROOT)
    if proc.returncode != 0:
        raise RuntimeError(f"{' '.join(cmd)} failed:\n{proc.stdout}\n{proc.stderr}")
    return out


def servo_packet(frame: int, pwm: list[int] | tuple[int, ...], rate: int = 1200, n: int = 16,
                 magic: int | None = None) -> bytes:
    vals = list(pwm) + [0] * (n - len(pwm))
    return struct.pack(f"<HHI{n}H", magic if magic is not None else (MAGIC16 if n == 16 else MAGIC32), rate, frame,
                       *vals)


class Peer:
    """ArduPilot's end of the JSON link: sends servo packets to the bridge, reads its JSON lines."""

    def __init__(self, port: int) -> None:
        self.addr = ("127.0.0.1", port)
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.bind(("127.0.0.1", 0))
        self.sock.settimeout(5.0)

    def send(self, data: bytes) -> None:
        self.sock.sendto(data, self.addr)

    def reply(self) -> str:
        data, _ = self.sock.recvfrom(65536)
        return data.decode()

    def close(self) -> None:
        self.sock.close()


# --- ArduPilot's parser (SIM_JSON.cpp parse_sensors) ------------------------------------------------
KEYS = (("", "timestamp", "double"), ("imu", "gyro", "vec3"), ("imu", "accel_body", "vec3"),
        ("", "position", "vec3"), ("", "attitude", "vec3"), ("", "quaternion", "quat"), ("", "velocity", "vec3"),
        ("", "airspeed", "float"))
_VEC = re.compile(r"\[\s*([^,\]]+)\s*,\s*([^,\]]+)\s*,\s*([^,\]]+)\s*\]")
_QUAT = re.compile(r"\[\s*([^,\]]+)\s*,\s*([^,\]]+)\s*,\s*([^,\]]+)\s*,\s*([^,\]]+)\s*\]")


def parse_like_ardupilot(json: str) -> dict[str, object]:
    """The fields ArduPilot's parser finds: strstr for the section, then the key, then skip len(key) + 2
    characters (the closing quote and the colon) and read the value with atof / sscanf("[%f, %f, %f]")."""
    out: dict[str, object] = {}
    for section, key, kind in KEYS:
        p = json.find(section)                    # strstr(json, section): 0 for ""
        if p < 0:
            continue
        p += len(section) + 1
        q = json.find(key, p)
        if q < 0:
            continue
        rest = json[q + len(key) + 2:]
        if kind in ("double", "float"):
            m = re.match(r"[-+0-9.eE]+", rest)
            out[key] = float(m.group(0)) if m else None
        elif kind == "vec3":
            m = _VEC.match(rest)
            out[key] = np.array([float(x) for x in m.groups()]) if m else None
        else:
            m = _QUAT.match(rest)
            out[key] = np.array([float(x) for x in m.groups()]) if m else None
    return out


def ap_rotation_matrix(q: np.ndarray) -> np.ndarray:
    """AP_Math Quaternion::rotation_matrix (q1 scalar): the body-to-earth DCM ArduPilot uses."""
    q1, q2, q3, q4 = q
    q3q3, q3q4, q2q2, q2q3, q2q4 = q3 * q3, q3 * q4, q2 * q2, q2 * q3, q2 * q4
    q1q2, q1q3, q1q4, q4q4 = q1 * q2, q1 * q3, q1 * q4, q4 * q4
    return np.array([[1 - 2 * (q3q3 + q4q4), 2 * (q2q3 - q1q4), 2 * (q2q4 + q1q3)],
                     [2 * (q2q3 + q1q4), 1 - 2 * (q2q2 + q4q4), 2 * (q3q4 - q1q2)],
                     [2 * (q2q4 - q1q3), 2 * (q3q4 + q1q2), 1 - 2 * (q2q2 + q3q3)]])


def ap_to_euler(m: np.ndarray) -> tuple[float, float, float]:
    """AP_Math Matrix3::to_euler: (roll, pitch, yaw) of a DCM, as ArduPilot's AHRS reports them."""
    pitch = -math.asin(max(-1.0, min(1.0, m[2, 0])))
    roll = math.atan2(m[2, 1], m[2, 2])
    yaw = math.atan2(m[1, 0], m[0, 0])
    return roll, pitch, yaw


def child_named(pid: int, name: str) -> int:
    """The process ``name`` that process ``pid`` started (Linux /proc), e.g. the arduplane of a
    ``tailsitter-fmu sitl ardupilot``."""
    for stat in Path("/proc").glob("[0-9]*/stat"):
        try:
            text = stat.read_text()
        except OSError:
            continue
        comm, rest = text.split("(", 1)[1].rsplit(")", 1)
        if comm == name and int(rest.split()[1]) == pid:
            return int(stat.parent.name)
    raise AssertionError(f"process {pid} has no child {name!r}")
