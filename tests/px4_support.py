"""What the PX4 SITL tests share: PX4 instance numbers per process, PX4's side of the simulator_mavlink link
(a TCP client that answers each HIL_SENSOR with one HIL_ACTUATOR_CONTROLS, as PX4 does in lockstep), and
PX4's own conventions rewritten from its source (v1.16.0) so that the bridge's messages are read as PX4
reads them:

* matrix::Dcm of a Quaternion and matrix::Eulerf of a Dcm (src/lib/matrix: Hamilton, body to NED; ZYX);
* the tail sitter's fixed-wing frame of FixedwingAttitudeControl.cpp (lines 217-251 at v1.16.0: "swap the
  roll and yaw axis (1st and 3rd column) ... multiply the new x axis with -1") and its rates of
  FixedwingRateControl.cpp (rates_fw = (-w_z, w_y, w_x));
* the airspeed module's indicated airspeed of a differential pressure (airspeed.cpp calc_IAS_corrected,
  the membrane model PX4's simulated sensor has: IAS = sign(dp) sqrt(2 |dp| / 1.225));
* MapProjection's azimuthal equidistant projection of a latitude and longitude about the origin
  (src/lib/geo: project()).

The peer here is a protocol fake for the frames, the sensors and the fault cases; the flights are flown by
the real PX4 binary (tests/test_sitl_px4_flight.py)."""

from __future__ import annotations

import math
import socket
import time

import numpy as np
from pymavlink.dialects.v20 import common as mav

_CLAIMS: dict[int, object] = {}


def px4_instance(k: int = 0) -> int:
    """This process's PX4 SITL instance number ``k``, claimed machine-wide (sitl/instances.py), held until
    the process ends: from 11 up, where PX4's start script sends its onboard link to 14549 and the bridge's
    link must speak first for PX4 to answer it (sitl/px4.py), so that every PX4 test flies that way."""
    if k not in _CLAIMS:
        from tailsitter_fmu.sitl.instances import claim
        from tailsitter_fmu.sitl.px4 import MAX_INSTANCE, UNUSABLE_INSTANCES, bound_ports

        held = {c.number for c in _CLAIMS.values()} | UNUSABLE_INSTANCES   # type: ignore[attr-defined]
        _CLAIMS[k] = claim("px4", bound_ports, first=11, last=MAX_INSTANCE, avoid=held)
    return _CLAIMS[k].number   # type: ignore[attr-defined]


class FakePx4:
    """PX4's end of the simulator link: connects to the bridge, reads its messages, answers HIL_SENSORs."""

    def __init__(self, port: int, timeout: float = 5.0) -> None:
        deadline = time.monotonic() + timeout
        while True:
            try:
                self.sock = socket.create_connection(("127.0.0.1", port), timeout=timeout)
                break
            except OSError:
                if time.monotonic() > deadline:
                    raise
                time.sleep(0.01)
        self.sock.settimeout(timeout)
        self.mav = mav.MAVLink(None, srcSystem=1, srcComponent=1)
        self.mav.robust_parsing = False
        self.received: list = []

    def read(self, kinds: tuple[str, ...] = ("HIL_SENSOR",)):  # type: ignore[no-untyped-def]
        """The next message of one of ``kinds`` (everything read is kept in ``received``)."""
        while True:
            for m in self.received:
                if m.get_type() in kinds and not getattr(m, "_taken", False):
                    m._taken = True
                    return m
            data = self.sock.recv(65536)
            if not data:
                raise ConnectionError("the bridge closed the connection")
            for m in self.mav.parse_buffer(data) or []:
                if m.get_type() == "BAD_DATA":
                    raise AssertionError(f"the bridge sent a frame pymavlink does not accept: {m}")
                self.received.append(m)

    def answer(self, time_usec: int, controls, mode: int = 129) -> None:  # type: ignore[no-untyped-def]
        c = list(controls) + [0.0] * (16 - len(controls))
        self.sock.sendall(self.mav.hil_actuator_controls_encode(time_usec, c, mode, 1).pack(self.mav))

    def send(self, data: bytes) -> None:
        self.sock.sendall(data)

    def close(self) -> None:
        self.sock.close()


# --- PX4's conventions (src/lib/matrix, FixedwingAttitudeControl, airspeed, geo at v1.16.0) -------------
def px4_dcm(q) -> np.ndarray:  # type: ignore[no-untyped-def]
    """matrix::Dcm(Quaternion): the body-to-NED rotation of a Hamilton quaternion (w, x, y, z)."""
    a, b, c, d = q
    aa, ab, ac, ad, bb, bc, bd, cc, cd, dd = a * a, a * b, a * c, a * d, b * b, b * c, b * d, c * c, c * d, d * d
    return np.array([[aa + bb - cc - dd, 2 * (bc - ad), 2 * (ac + bd)],
                     [2 * (bc + ad), aa - bb + cc - dd, 2 * (cd - ab)],
                     [2 * (bd - ac), 2 * (ab + cd), aa - bb - cc + dd]])


def px4_euler(dcm: np.ndarray) -> tuple[float, float, float]:
    """matrix::Euler(Dcm): (roll, pitch, yaw), ZYX, with its handling near pitch +-90 deg."""
    theta = math.asin(max(-1.0, min(1.0, -dcm[2, 0])))
    if abs(theta - math.pi / 2) < 1e-3:
        return 0.0, theta, math.atan2(dcm[1, 2], dcm[0, 2])
    if abs(theta + math.pi / 2) < 1e-3:
        return 0.0, theta, math.atan2(-dcm[1, 2], -dcm[0, 2])
    return math.atan2(dcm[2, 1], dcm[2, 2]), theta, math.atan2(dcm[1, 0], dcm[0, 0])


def px4_tailsitter_fw(dcm_mc: np.ndarray) -> np.ndarray:
    """FixedwingAttitudeControl's fixed-wing attitude of a tail sitter's (multicopter-frame) attitude."""
    r = dcm_mc.copy()
    r[:, 0], r[:, 2] = -dcm_mc[:, 2], dcm_mc[:, 0]
    return r


def px4_fw_rates(w_mc) -> np.ndarray:  # type: ignore[no-untyped-def]
    """FixedwingRateControl's rates of a tail sitter: (-w_z, w_y, w_x)."""
    return np.array([-w_mc[2], w_mc[1], w_mc[0]])


def px4_ias(dp_hpa: float) -> float:
    """airspeed.cpp: indicated airspeed (m/s) of PX4's simulated differential pressure (hPa; PX4 takes Pa)."""
    dp = dp_hpa * 100.0 - 0.001   # (less SENS_DPRES_OFF, which rcS sets to 0.001 Pa for the simulator)
    return math.copysign(math.sqrt(2.0 * abs(dp) / 1.225), dp)


def px4_project(lat0: float, lon0: float, lat: float, lon: float) -> tuple[float, float]:
    """MapProjection::project: metres north and east of the origin (azimuthal equidistant, radius 6371 km)."""
    R = 6371000.0
    la0, lo0, la, lo = (math.radians(v) for v in (lat0, lon0, lat, lon))
    cos_c = math.sin(la0) * math.sin(la) + math.cos(la0) * math.cos(la) * math.cos(lo - lo0)
    c = math.acos(max(-1.0, min(1.0, cos_c)))
    k = c / math.sin(c) if abs(c) > 0 else 1.0
    north = k * (math.cos(la0) * math.sin(la) - math.sin(la0) * math.cos(la) * math.cos(lo - lo0)) * R
    east = k * math.cos(la) * math.sin(lo - lo0) * R
    return north, east


def px4_longest_equal_run(samples: np.ndarray) -> int:
    """DataValidator::put (sensors/data_validator at v1.16.0): the largest value of its counter of values
    equal (to 1e-6) to the previous sample's, counted axis by axis and reset by any axis that changed;
    PX4 takes the sensor for stale beyond 100."""
    count, worst = 0, 0
    prev = None
    for v in np.asarray(samples, dtype=np.float32):
        if prev is not None:
            for a, b in zip(prev, v):
                count = count + 1 if abs(float(a) - float(b)) < 1e-6 else 0
                worst = max(worst, count)
        prev = v
    return worst
