"""What the two compiled bridges share on the Python side (fmu_src/sitl_core.h): the FMU, its start values,
the mixer, the wind table and the recording, as the C ``CoreConfig``; the library's lookup; the outcome
of a chunk; the error that carries the rows recorded before a fault."""

from __future__ import annotations

import ctypes as C
import enum
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..simulation import Unpacked, resource_uri
from ..variables import BY_NAME, INPUTS, OUTPUTS
from .mixer import Mixer

U = C.c_uint
D = C.c_double

BRIDGE_INPUTS = ("omega1", "omega2", "delta1", "delta2", "wind_n", "wind_e", "wind_d")
# what a flight records: every output and input of the FMU (the columns of a result CSV)
RECORDED = tuple(OUTPUTS) + tuple(INPUTS)
MAX_SPIN_US = 100_000   # a spin longer than 0.1 s per packet is a busy loop, not a wait


class BridgeError(RuntimeError):
    """The bridge stopped: the message says why (a bad packet, an output out of range, an FMU error...);
    ``rows``: what the failed call recorded before the fault (nothing is lost)."""

    def __init__(self, message: str, rows: np.ndarray | None = None) -> None:
        super().__init__(message)
        self.rows = rows if rows is not None else np.zeros((0, len(RECORDED) + 1))


class Served(enum.IntEnum):
    """How a chunk of serving ended (both bridges)."""

    CHUNK_DONE = 0
    TIMEOUT = 1          # no packet (ArduPilot), no connection or no answer (PX4) within the timeout
    RESTARTED = 2        # ArduPilot restarted (its frame count went back)
    WALL = 3             # the wall-time slice of the call ran out
    CLOSED = 4           # PX4 closed its connection
    ERROR = -1


@dataclass(frozen=True)
class Wind:
    """The wind of a flight: rows (wind_n, wind_e, wind_d) at t = k dt, m/s (held after the last)."""

    table: np.ndarray
    dt: float

    @staticmethod
    def calm() -> "Wind":
        return Wind(np.zeros((1, 3)), 1.0)


class CoreConfig(C.Structure):
    """CoreConfig of fmu_src/sitl_core.h, field for field."""

    _fields_ = [
        ("library", C.c_char_p), ("guid", C.c_char_p), ("resources", C.c_char_p),
        ("n_real", C.c_size_t), ("real_vr", C.POINTER(U)), ("real_value", C.POINTER(D)),
        ("n_int", C.c_size_t), ("int_vr", C.POINTER(U)), ("int_value", C.POINTER(C.c_int)),
        ("input_vr", C.POINTER(U)), ("n_out", C.c_size_t), ("out_vr", C.POINTER(U)),
        ("channel", C.c_int * 4), ("zero", D * 4), ("gain", D * 4), ("lo", D * 4), ("hi", D * 4),
        ("accept_lo", D * 4), ("accept_hi", D * 4),
        ("n_wind", C.c_size_t), ("wind_dt", D), ("wind", C.POINTER(D)),
        ("n_rec", C.c_size_t), ("rec_vr", C.POINTER(U)), ("rec", C.POINTER(D)), ("rec_capacity", C.c_size_t),
        ("rec_every", C.c_int),
    ]


class Arrays:
    """C arrays kept alive as long as the bridge that points at them."""

    def __init__(self) -> None:
        self._keep: list[object] = []

    def of(self, ctype, xs: Sequence) -> C.Array:  # type: ignore[no-untyped-def]
        a = (ctype * max(len(xs), 1))(*xs)
        self._keep.append(a)
        return a

    def keep(self, x: object) -> None:
        self._keep.append(x)


def core_config(arrays: Arrays, fmu: Unpacked, mixer: Mixer, start: Mapping[str, float], wind: Wind,
                outputs: Sequence[str], rows: np.ndarray, record_every: int) -> CoreConfig:
    """The C CoreConfig: the FMU instantiated with ``start``, reading ``outputs`` after every step, the
    mixer's four channels, the wind table, a row of :data:`RECORDED` into ``rows`` every ``record_every``
    steps (``rows``: C-contiguous, (capacity, 1 + len(RECORDED)))."""
    from ..flight.masters import binary

    vr = fmu.vr
    reals = {k: float(v) for k, v in start.items() if BY_NAME[k].type == "Real"}
    ints = {k: int(v) for k, v in start.items() if BY_NAME[k].type == "Integer"}
    table = np.ascontiguousarray(wind.table, dtype=float)
    arrays.keep(table)
    c = CoreConfig()
    c.library = str(binary(fmu)).encode()
    c.guid = fmu.guid.encode()
    c.resources = resource_uri(Path(fmu.directory) / "resources").encode()
    c.n_real, c.real_vr, c.real_value = len(reals), arrays.of(U, [vr[k] for k in reals]), arrays.of(D, list(reals.values()))
    c.n_int, c.int_vr, c.int_value = len(ints), arrays.of(U, [vr[k] for k in ints]), arrays.of(C.c_int, list(ints.values()))
    c.input_vr = arrays.of(U, [vr[k] for k in BRIDGE_INPUTS])
    c.n_out, c.out_vr = len(outputs), arrays.of(U, [vr[k] for k in outputs])
    for i, ch in enumerate(mixer.channels):
        c.channel[i] = ch.servo - 1
        c.zero[i], c.gain[i], c.lo[i], c.hi[i] = ch.zero, ch.gain, ch.lo, ch.hi
        c.accept_lo[i], c.accept_hi[i] = ch.accept_lo, ch.accept_hi
    c.n_wind, c.wind_dt = table.shape[0], float(wind.dt)
    c.wind = table.ctypes.data_as(C.POINTER(D))
    c.n_rec, c.rec_vr = len(RECORDED), arrays.of(U, [vr[k] for k in RECORDED])
    c.rec, c.rec_capacity = rows.ctypes.data_as(C.POINTER(D)), rows.shape[0]
    c.rec_every = max(1, int(record_every))
    return c


_LIBS: dict[str, C.CDLL] = {}


def library(path: Path, symbol: str, setup) -> C.CDLL:  # type: ignore[no-untyped-def]
    """The loop library ``path`` with ``symbol``'s functions declared by ``setup(lib)`` once (BridgeError
    when the library predates them)."""
    key = f"{path}:{symbol}"
    if key not in _LIBS:
        lib = C.CDLL(str(path))
        if not hasattr(lib, symbol):
            raise BridgeError(f"{path} has no {symbol}: rebuild it (python build.py --model loop)")
        setup(lib)
        _LIBS[key] = lib
    return _LIBS[key]
