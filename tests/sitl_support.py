"""What the SITL tests share: ports per pytest-xdist worker, a fresh bridge library, and ArduPilot's side
of the JSON protocol written from its source (libraries/SITL/SIM_JSON.cpp, AP_Math) so that the
bridge's replies are read exactly as ArduPilot reads them.

The peer here is a protocol fake for fault cases and analytic checks of the frames; the flights
themselves are flown by the real ArduPlane binary (tests/test_sitl_flight.py)."""

from __future__ import annotations

import math
import re
import socket
import struct
import subprocess
import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
MAGIC16, MAGIC32 = 18458, 29569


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
