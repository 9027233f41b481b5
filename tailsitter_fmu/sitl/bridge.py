"""The compiled lockstep bridge between ArduPilot SITL and the TailSitter FMU (fmu_src/sitl_bridge.c,
in the host library ``tsloop`` that ``fmu.loop_library()`` finds), driven from Python in chunks.

Each :meth:`Bridge.serve` call hands the C loop a chunk of simulated time: it answers every servo
packet in C (PWM to inputs by the mixer, one fmi2DoStep of 1/frame_rate, one JSON reply of the FMU's
sensor outputs) with the GIL released, and returns the rows it recorded, so that Python can talk
MAVLink, write the live view and watch the flight between chunks.
"""

from __future__ import annotations

import ctypes as C
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..simulation import Unpacked
from .core import BRIDGE_INPUTS, MAX_SPIN_US, RECORDED, Arrays, BridgeError, CoreConfig, Served, Wind, core_config, library
from .mixer import Mixer

__all__ = ["Bridge", "BridgeError", "Served", "Wind", "RECORDED", "BRIDGE_INPUTS", "SENSORS", "Status"]

D = C.c_double

# the order of the JSON reply (fmu_src/sitl_bridge.c, format_reply)
SENSORS = ("gyro_x", "gyro_y", "gyro_z", "accel_x", "accel_y", "accel_z", "pos_n", "pos_e", "pos_d",
           "vel_n", "vel_e", "vel_d", "quat_w", "quat_x", "quat_y", "quat_z", "airspeed")


class TssConfig(C.Structure):
    """TssConfig of fmu_src/sitl_bridge.c, field for field."""

    _fields_ = [("core", CoreConfig), ("address", C.c_char_p), ("port", C.c_int), ("spin_us", C.c_int)]


class TssStatus(C.Structure):
    """TssStatus of fmu_src/sitl_bridge.c, field for field."""

    _fields_ = [
        ("t", D), ("frame_rate", D), ("frame_count", C.c_uint32),
        ("packets", C.c_uint64), ("steps", C.c_uint64), ("repeats", C.c_uint64), ("restarts", C.c_uint64),
        ("busy_ns", C.c_uint64), ("fmu_ns", C.c_uint64), ("json_ns", C.c_uint64), ("send_ns", C.c_uint64),
        ("spin_hits", C.c_uint64), ("spin_misses", C.c_uint64), ("spin_ns", C.c_uint64), ("cpu_ns", C.c_uint64),
        ("rec_rows", C.c_size_t), ("pwm", C.c_uint16 * 32), ("n_pwm", C.c_int),
        ("inputs", D * 4), ("peer", C.c_char * 64), ("error", C.c_char * 768),
    ]


def _setup(lib: C.CDLL) -> None:
    lib.tss_open.argtypes = [C.POINTER(TssConfig), C.c_char_p, C.c_size_t]
    lib.tss_open.restype = C.c_void_p
    lib.tss_serve.argtypes = [C.c_void_p, D, D, D, C.POINTER(TssStatus)]
    lib.tss_serve.restype = C.c_int
    lib.tss_close.argtypes = [C.c_void_p]
    lib.tss_close.restype = None


@dataclass
class Status:
    t: float
    frame_rate: float
    frame_count: int
    packets: int
    steps: int
    repeats: int
    restarts: int
    busy_s: float                 # time in the C loop serving packets, of which:
    fmu_s: float                  #   the FMU (set the inputs, step, get the sensors)
    json_s: float                 #   writing the JSON line
    send_s: float                 #   sendto
    spin_hits: int                # packets read while spinning (spin_us > 0)
    spin_misses: int              # waits where the spin ran out and the bridge blocked
    spin_s: float                 # time spent spinning (what the spin costs of a core)
    cpu_s: float                  # the CPU time of the bridge's thread while it served (its own cost)
    pwm: tuple[int, ...]
    inputs: tuple[float, float, float, float]
    peer: str


class Bridge:
    """One bridge: the FMU instantiated with ``start`` values, a UDP socket on ``address:port``.

    ``record_every``: a row of every output and input (:data:`RECORDED`) each that many frames.
    ``spin_us``: wait for each packet by reading without blocking for up to that many microseconds before
    blocking (0: block at once; POSIX only): docs/sitl.md, Speed."""

    def __init__(self, fmu: Unpacked, loop_library: Path, mixer: Mixer, start: Mapping[str, float],
                 wind: Wind, port: int = 9002, address: str = "127.0.0.1", record_every: int = 12,
                 chunk_rows: int = 4096, spin_us: int = 0) -> None:
        self._lib = library(loop_library, "tss_open", _setup)
        self.mixer = mixer
        self._arrays = Arrays()
        self.record_names = RECORDED
        self.rows = np.zeros((chunk_rows, len(RECORDED) + 1))
        cfg = TssConfig()
        cfg.core = core_config(self._arrays, fmu, mixer, start, wind, SENSORS, self.rows, record_every)
        cfg.address, cfg.port = address.encode(), int(port)
        if isinstance(spin_us, bool) or not isinstance(spin_us, int) or not 0 <= spin_us <= MAX_SPIN_US:
            raise BridgeError(f"spin_us = {spin_us!r} must be an integer from 0 to {MAX_SPIN_US} (microseconds)")
        cfg.spin_us = spin_us
        self._cfg = cfg
        err = C.create_string_buffer(768)
        self._h = self._lib.tss_open(C.byref(cfg), err, len(err))
        if not self._h:
            raise BridgeError(err.value.decode(errors="replace"))
        self._st = TssStatus()

    def serve(self, t_until: float, timeout: float, wall: float = 0.0) -> tuple[Served, np.ndarray]:
        """Serve packets until the FMU reaches ``t_until`` s, no packet came for ``timeout`` s, ArduPilot
        restarted, or ``wall`` s of wall time passed (0: no limit).  Returns the outcome and the rows
        recorded meanwhile (a copy: time, then :data:`RECORDED`).  BridgeError on an error."""
        if self._h is None:
            raise BridgeError("the bridge is closed")
        rc = Served(self._lib.tss_serve(self._h, float(t_until), float(timeout), float(wall), C.byref(self._st)))
        rows = self.rows[: self._st.rec_rows].copy()
        if rc is Served.ERROR:
            raise BridgeError(self._st.error.decode(errors="replace"), rows)
        return rc, rows

    @property
    def status(self) -> Status:
        s = self._st
        return Status(s.t, s.frame_rate, s.frame_count, s.packets, s.steps, s.repeats, s.restarts, s.busy_ns * 1e-9,
                      s.fmu_ns * 1e-9, s.json_ns * 1e-9, s.send_ns * 1e-9, s.spin_hits, s.spin_misses,
                      s.spin_ns * 1e-9, s.cpu_ns * 1e-9, tuple(s.pwm[: s.n_pwm]), tuple(s.inputs),
                      s.peer.decode(errors="replace"))

    def close(self) -> None:
        if getattr(self, "_h", None):
            self._lib.tss_close(self._h)
        self._h = None

    def __enter__(self) -> "Bridge":
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def __del__(self) -> None:
        self.close()
