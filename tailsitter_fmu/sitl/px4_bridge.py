"""The compiled lockstep bridge between PX4 SITL and the TailSitter FMU (fmu_src/sitl_px4.c, in the host
library ``tsloop``), driven from Python in chunks like the ArduPilot bridge (bridge.py).

PX4's ``simulator_mavlink`` connects to TCP 4560 + instance; each :meth:`Px4Bridge.serve` call lets the C
loop send HIL_SENSOR (and HIL_GPS, HIL_STATE_QUATERNION), wait for PX4's HIL_ACTUATOR_CONTROLS, mix and step
the FMU, frame after frame, with the GIL released, and returns the rows it recorded.  The sensors are
described in fmu_src/sitl_px4.c and docs/sitl-px4.md; :class:`Sensors` holds their rates and noise.
"""

from __future__ import annotations

import ctypes as C
import math
import time
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..simulation import Unpacked
from .core import RECORDED, Arrays, BridgeError, CoreConfig, Served, Wind, core_config, library
from .mixer import Mixer
from .sensors import Sensors

D = C.c_double
U64 = C.c_uint64
# the outputs the C bridge reads after every step (sitl_px4.c: TSP_N_SENSORS, in this order)
SENSORS = ("gyro_x", "gyro_y", "gyro_z", "accel_x", "accel_y", "accel_z", "pos_n", "pos_e", "pos_d",
           "vel_n", "vel_e", "vel_d", "quat_w", "quat_x", "quat_y", "quat_z")
N_CONTROLS = 16
_RESULT = {0: Served.CHUNK_DONE, 1: Served.TIMEOUT, 2: Served.CLOSED, 3: Served.WALL, -1: Served.ERROR}


@dataclass(frozen=True)
class Home:
    lat: float = 43.565   # deg (Toulouse, ISAE-SUPAERO: the MAVion's home)
    lon: float = 1.475    # deg
    alt: float = 150.0    # m above mean sea level
    heading: float = 0.0  # deg


class TspConfig(C.Structure):
    """TspConfig of fmu_src/sitl_px4.c, field for field."""

    _fields_ = [
        ("core", CoreConfig), ("address", C.c_char_p), ("port", C.c_int),
        ("dt", D), ("gps_every", C.c_int), ("state_every", C.c_int), ("pace_s", D),
        ("home_lat", D), ("home_lon", D), ("home_alt", D), ("mag_ned", D * 3), ("rho", D),
        ("gps_epoch_us", U64),
        ("accel_sd", D), ("gyro_sd", D), ("mag_sd", D), ("baro_sd", D), ("dpres_sd", D),
        ("gps_sd_h", D), ("gps_sd_v", D), ("gps_vel_sd", D),
        ("gps_bias_sd_h", D), ("gps_bias_sd_v", D), ("gps_bias_tau", D), ("eph", D), ("epv", D),
        ("seed", U64), ("sysid", C.c_int), ("compid", C.c_int), ("spin_us", C.c_int), ("null_model", C.c_int),
    ]


class TspStatus(C.Structure):
    """TspStatus of fmu_src/sitl_px4.c, field for field."""

    _fields_ = [
        ("t", D), ("frames", U64), ("answers", U64), ("steps", U64), ("gps_sent", U64), ("state_sent", U64),
        ("busy_ns", U64), ("fmu_ns", U64), ("encode_ns", U64), ("send_ns", U64), ("wait_ns", U64),
        ("spin_hits", U64), ("spin_misses", U64), ("spin_ns", U64), ("cpu_ns", U64),
        ("rec_rows", C.c_size_t), ("controls", D * N_CONTROLS), ("mode", C.c_int),
        ("connected", C.c_int), ("locked", C.c_int), ("last_answer_us", U64), ("waiting_us", U64),
        ("inputs", D * 4), ("bad_crc", U64), ("skipped_bytes", U64), ("unknown", U64), ("others", U64),
        ("peer", C.c_char * 64), ("error", C.c_char * 768),
    ]


def _setup(lib: C.CDLL) -> None:
    lib.tsp_open.argtypes = [C.POINTER(TspConfig), C.c_char_p, C.c_size_t]
    lib.tsp_open.restype = C.c_void_p
    lib.tsp_serve.argtypes = [C.c_void_p, D, D, D, C.POINTER(TspStatus)]
    lib.tsp_serve.restype = C.c_int
    lib.tsp_close.argtypes = [C.c_void_p]
    lib.tsp_close.restype = None


@dataclass
class Px4Status:
    t: float
    packets: int                  # PX4's answers (HIL_ACTUATOR_CONTROLS): the frames it served
    frames: int                   # HIL_SENSOR sent
    steps: int
    gps: int
    busy_s: float                 # time in the C loop serving frames, of which:
    fmu_s: float                  #   the FMU (set the inputs, step, get the sensors)
    encode_s: float               #   the sensor messages
    send_s: float                 #   send
    wait_s: float                 # time waiting for PX4's answers
    spin_hits: int
    spin_misses: int
    spin_s: float
    cpu_s: float                  # the CPU time of the bridge's thread while it served (its own cost)
    controls: tuple[float, ...]
    armed: bool
    connected: bool
    locked: bool                  # PX4 answered a first time: lockstep
    waiting_time: float           # s: the simulated time of the HIL_SENSOR last sent
    inputs: tuple[float, float, float, float]
    garbage: int                  # bytes that were not a message the bridge reads, frames with a bad checksum
    peer: str


class Px4Bridge:
    """One bridge: the FMU instantiated with ``start`` values, listening on TCP ``address:port`` for PX4.

    ``record_every``: a row of every output and input (:data:`RECORDED`) each that many frames.
    ``mag_ned``: the geomagnetic field at the home (gauss; geomagnetic.field)."""

    def __init__(self, fmu: Unpacked, loop_library: Path, mixer: Mixer, start: Mapping[str, float], wind: Wind,
                 mag_ned: tuple[float, float, float], port: int = 4560, address: str = "127.0.0.1",
                 home: Home = Home(), sensors: Sensors = Sensors(), record_every: int = 2, chunk_rows: int = 4096,
                 sysid: int = 1, compid: int = 200, spin_us: int = 0, pace: float | None = None,
                 epoch: float | None = None, null_model: bool = False) -> None:
        self._lib = library(loop_library, "tsp_open", _setup)
        self.mixer = mixer
        self.sensors = sensors
        self._arrays = Arrays()
        self.rows = np.zeros((chunk_rows, len(RECORDED) + 1))
        self.dt = 1.0 / sensors.rate
        cfg = TspConfig()
        cfg.core = core_config(self._arrays, fmu, mixer, start, wind, SENSORS, self.rows, record_every)
        cfg.address, cfg.port = address.encode(), int(port)
        cfg.dt = self.dt
        cfg.gps_every = max(1, int(round(sensors.rate / sensors.gps_rate)))
        cfg.state_every = int(round(sensors.rate / sensors.state_rate)) if sensors.state_rate > 0 else 0
        cfg.pace_s = self.dt if pace is None else float(pace)
        cfg.home_lat, cfg.home_lon, cfg.home_alt = home.lat, home.lon, home.alt
        for i in range(3):
            cfg.mag_ned[i] = float(mag_ned[i])
        cfg.rho = float(start.get("rho", 1.225))
        cfg.gps_epoch_us = int((time.time() if epoch is None else epoch) * 1e6)
        s = sensors
        on = 1.0 if s.noise else 0.0
        cfg.accel_sd, cfg.gyro_sd, cfg.mag_sd = on * s.accel, on * s.gyro, on * s.mag
        cfg.baro_sd, cfg.dpres_sd = on * s.baro, on * s.dpres
        cfg.gps_sd_h, cfg.gps_sd_v, cfg.gps_vel_sd = on * s.gps_h, on * s.gps_v, on * s.gps_vel
        cfg.gps_bias_sd_h, cfg.gps_bias_sd_v, cfg.gps_bias_tau = on * s.gps_bias_h, on * s.gps_bias_v, s.gps_bias_tau
        cfg.eph, cfg.epv = s.eph, s.epv
        cfg.seed = int(s.seed) & (2 ** 64 - 1)
        cfg.sysid, cfg.compid, cfg.spin_us = int(sysid), int(compid), int(spin_us)
        cfg.null_model = int(bool(null_model))   # (benchmarks: no FMU step, the vehicle standing still)
        self._cfg = cfg
        err = C.create_string_buffer(768)
        self._h = self._lib.tsp_open(C.byref(cfg), err, len(err))
        if not self._h:
            raise BridgeError(err.value.decode(errors="replace"))
        self._st = TspStatus()

    def serve(self, t_until: float, timeout: float, wall: float = 0.0) -> tuple[Served, np.ndarray]:
        """Serve PX4 until the FMU reaches ``t_until`` s, PX4 did not connect or answer for ``timeout`` s
        (Served.TIMEOUT), closed the connection (Served.CLOSED), or ``wall`` s of wall time passed (0: no
        limit).  Returns the outcome and the rows recorded meanwhile (a copy: time, then :data:`RECORDED`).
        BridgeError on an error."""
        if self._h is None:
            raise BridgeError("the bridge is closed")
        rc = _RESULT[self._lib.tsp_serve(self._h, float(t_until), float(timeout), float(wall), C.byref(self._st))]
        rows = self.rows[: self._st.rec_rows].copy()
        if rc is Served.ERROR:
            raise BridgeError(self._st.error.decode(errors="replace"), rows)
        return rc, rows

    @property
    def status(self) -> Px4Status:
        s = self._st
        return Px4Status(s.t, s.answers, s.frames, s.steps, s.gps_sent, s.busy_ns * 1e-9, s.fmu_ns * 1e-9,
                         s.encode_ns * 1e-9, s.send_ns * 1e-9, s.wait_ns * 1e-9, s.spin_hits, s.spin_misses,
                         s.spin_ns * 1e-9, s.cpu_ns * 1e-9, tuple(s.controls), bool(s.mode & 128), bool(s.connected), bool(s.locked),
                         s.waiting_us * 1e-6 - self.dt if s.waiting_us else math.nan, tuple(s.inputs),
                         s.skipped_bytes + s.bad_crc + s.unknown, s.peer.decode(errors="replace"))

    def timeout_reason(self, timeout: float) -> str:
        """Why a serve() ended with Served.TIMEOUT: PX4 never connected, or did not answer a HIL_SENSOR."""
        s = self.status
        if not s.connected:
            return f"PX4 did not connect to the bridge within {timeout:g} s"
        what = (f"PX4 did not answer the HIL_SENSOR of t = {s.waiting_time:.3f} s within {timeout:g} s "
                f"({s.packets} answers to {s.frames} frames")
        if s.garbage:
            what += f"; {s.garbage} bytes it sent were not MAVLink messages the bridge reads"
        return what + ")"

    def close(self) -> None:
        if getattr(self, "_h", None):
            self._lib.tsp_close(self._h)
        self._h = None

    def __enter__(self) -> "Px4Bridge":
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def __del__(self) -> None:
        self.close()
