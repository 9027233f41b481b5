"""Two co-simulation masters for the closed loop of the TailSitter FMU and its controller FMU, both
FMI 2.0, both the loop of ``flight/runner.py`` (per communication point t_k: read the plant's
observed outputs, step the controller from t_k with them, hand its commands and the wind to the
plant, record, step the plant):

* ``c``: ``fmu_src/cosim_loop.c``, a small C master loaded with ctypes (``tsloop`` library, built by
  ``build.py`` into ``dist/loop/<platform>/``, carried by the wheel): the whole run is one foreign
  call, the rows land in the caller's array;
* ``python``: the same calls from Python through ctypes on FMPy's loaded binaries (zero copies: the
  FMI calls read and write the result array in place): any platform FMPy runs on.

Both need the FMUs extracted (``simulation.Unpacked``) and the controller's data file in a
directory (its resource location).
"""

from __future__ import annotations

import ctypes as C
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..simulation import FMUError, Instance, Unpacked, resource_uri

U = C.c_uint
D = C.c_double


class TslRun(C.Structure):
    """The TslRun struct of fmu_src/cosim_loop.c (field for field)."""

    _fields_ = [
        ("plant_library", C.c_char_p), ("plant_guid", C.c_char_p), ("plant_resources", C.c_char_p),
        ("ctl_library", C.c_char_p), ("ctl_guid", C.c_char_p), ("ctl_resources", C.c_char_p),
        ("n_plant_real", C.c_size_t), ("plant_real_vr", C.POINTER(U)), ("plant_real_value", C.POINTER(D)),
        ("n_plant_int", C.c_size_t), ("plant_int_vr", C.POINTER(U)), ("plant_int_value", C.POINTER(C.c_int)),
        ("n_ctl_int", C.c_size_t), ("ctl_int_vr", C.POINTER(U)), ("ctl_int_value", C.POINTER(C.c_int)),
        ("t0", D), ("h", D), ("n_steps", C.c_size_t),
        ("n_obs", C.c_size_t), ("plant_obs_vr", C.POINTER(U)), ("ctl_obs_vr", C.POINTER(U)),
        ("ctl_act_vr", C.POINTER(U)), ("plant_act_vr", C.POINTER(U)), ("plant_wind_vr", C.POINTER(U)),
        ("wind", C.POINTER(D)), ("fixed", C.POINTER(D)),
        ("n_rec", C.c_size_t), ("plant_rec_vr", C.POINTER(U)), ("rec", C.POINTER(D)), ("rec_stride", C.c_size_t),
        ("n_ctl_rec", C.c_size_t), ("ctl_rec_vr", C.POINTER(U)), ("ctl_rec", C.POINTER(D)),
        ("ctl_rec_stride", C.c_size_t),
        ("error", C.c_char_p), ("error_len", C.c_size_t), ("rows_done", C.c_size_t),
    ]


@dataclass
class Loop:
    """One closed-loop run, independent of the master.

    ``rows`` (n + 1, ncols) float64, C-contiguous: the master writes the plant's ``record`` values of
    row k into columns ``rec_col .. rec_col + len(record)`` and the controller's ``ctl_record``
    values into columns ``ctl_col ..``.  ``controller`` None: the plant flies ``fixed``."""

    plant: Unpacked
    plant_real: dict[str, float]
    plant_int: dict[str, int]
    controller: Unpacked | None
    resources: Path | None          # the directory of the controller's data file
    ctl_int: dict[str, int]
    t0: float
    h: float
    n_steps: int
    observed: Sequence[str]         # plant outputs = controller inputs (same names)
    wind: np.ndarray                # (n + 1, 3)
    record: Sequence[str]
    ctl_record: Sequence[str]
    rows: np.ndarray
    rec_col: int
    ctl_col: int
    fixed: Sequence[float] = (0.0, 0.0, 0.0, 0.0)


ACTUATORS = ("omega1", "omega2", "delta1", "delta2")
WIND = ("wind_n", "wind_e", "wind_d")


def _uints(xs: Sequence[int]):
    return (U * max(len(xs), 1))(*xs)


def binary(u: Unpacked) -> Path:
    """The FMI 2.0 binary of an extracted FMU for this platform (FMPy's platform names)."""
    from fmpy import platform, sharedLibraryExtension

    return Path(u.directory) / "binaries" / platform / f"{u.model_identifier}{sharedLibraryExtension}"


# --- the C master -------------------------------------------------------------------------------------

_LIBS: dict[str, C.CDLL] = {}


def c_library(path: Path) -> C.CDLL:
    key = str(path)
    if key not in _LIBS:
        lib = C.CDLL(key)
        lib.tsl_run.argtypes = [C.POINTER(TslRun)]
        lib.tsl_run.restype = C.c_int
        _LIBS[key] = lib
    return _LIBS[key]


def run_c(loop: Loop, library: Path) -> None:
    """Flies ``loop`` in the C master; FMUError with the master's message on failure."""
    lib = c_library(library)
    p, c = loop.plant, loop.controller
    keep = []   # every ctypes array stays alive until the call returns

    def arr(ctype, xs):
        a = (ctype * max(len(xs), 1))(*xs)
        keep.append(a)
        return a

    r = TslRun()
    r.plant_library = str(binary(p)).encode()
    r.plant_guid = p.guid.encode()
    r.plant_resources = resource_uri(Path(p.directory) / "resources").encode()
    r.n_plant_real = len(loop.plant_real)
    r.plant_real_vr = arr(U, [p.vr[k] for k in loop.plant_real])
    r.plant_real_value = arr(D, [float(v) for v in loop.plant_real.values()])
    r.n_plant_int = len(loop.plant_int)
    r.plant_int_vr = arr(U, [p.vr[k] for k in loop.plant_int])
    r.plant_int_value = arr(C.c_int, [int(v) for v in loop.plant_int.values()])
    if c is not None:
        r.ctl_library = str(binary(c)).encode()
        r.ctl_guid = c.guid.encode()
        r.ctl_resources = resource_uri(loop.resources).encode()
        r.n_ctl_int = len(loop.ctl_int)
        r.ctl_int_vr = arr(U, [c.vr[k] for k in loop.ctl_int])
        r.ctl_int_value = arr(C.c_int, [int(v) for v in loop.ctl_int.values()])
        r.ctl_obs_vr = arr(U, [c.vr[k] for k in loop.observed])
        r.ctl_act_vr = arr(U, [c.vr[k] for k in ACTUATORS])
        r.n_ctl_rec = len(loop.ctl_record)
        r.ctl_rec_vr = arr(U, [c.vr[k] for k in loop.ctl_record])
    r.t0, r.h, r.n_steps = loop.t0, loop.h, loop.n_steps
    r.n_obs = len(loop.observed)
    r.plant_obs_vr = arr(U, [p.vr[k] for k in loop.observed])
    r.plant_act_vr = arr(U, [p.vr[k] for k in ACTUATORS])
    r.plant_wind_vr = arr(U, [p.vr[k] for k in WIND])
    wind = np.ascontiguousarray(loop.wind, dtype=float)
    keep.append(wind)
    r.wind = wind.ctypes.data_as(C.POINTER(D))
    r.fixed = arr(D, list(loop.fixed))
    rows = loop.rows
    assert rows.flags.c_contiguous and rows.dtype == np.float64 and rows.shape[0] == loop.n_steps + 1
    stride = rows.shape[1]
    base = rows.ctypes.data
    r.n_rec = len(loop.record)
    r.plant_rec_vr = arr(U, [p.vr[k] for k in loop.record])
    r.rec = C.cast(base + 8 * loop.rec_col, C.POINTER(D))
    r.rec_stride = stride
    r.ctl_rec = C.cast(base + 8 * loop.ctl_col, C.POINTER(D))
    r.ctl_rec_stride = stride
    err = C.create_string_buffer(1024)
    r.error = C.cast(err, C.c_char_p)
    r.error_len = len(err)
    if lib.tsl_run(C.byref(r)) != 0:
        raise FMUError(err.value.decode(errors="replace"))


# --- the Python master ----------------------------------------------------------------------------------

_FN = C.CFUNCTYPE(C.c_int, C.c_void_p, C.c_void_p, C.c_size_t, C.c_void_p)          # set/get Real
_STEP = C.CFUNCTYPE(C.c_int, C.c_void_p, C.c_double, C.c_double, C.c_int)          # doStep


def _raw(inst: Instance, name: str, proto):
    return proto(C.cast(getattr(inst.slave.dll, name), C.c_void_p).value)


class ControllerInstance(Instance):
    """An Instance of the controller FMU whose resource location is ``resources`` (its data file)."""

    def __init__(self, fmu: Unpacked, resources: Path, params: dict, name: str = "controller",
                 start_time: float = 0.0):
        super().__init__(fmu, params=params, name=name, start_time=start_time, resources=resources)


def run_python(loop: Loop) -> None:
    """Flies ``loop`` with the FMI calls made from Python (ctypes), writing into ``loop.rows``."""
    p, c = loop.plant, loop.controller
    plant = Instance(p, params={**loop.plant_real, **loop.plant_int}, name="plant")
    ctl = None
    try:
        if c is not None:
            ctl = ControllerInstance(c, loop.resources, dict(loop.ctl_int))
        _loop(loop, plant, ctl)
    finally:
        if ctl is not None:
            ctl.close()
        plant.close()


def _loop(loop: Loop, plant: Instance, ctl: Instance | None) -> None:
    pc = plant.slave.component
    p_get, p_set, p_step = (_raw(plant, "fmi2GetReal", _FN), _raw(plant, "fmi2SetReal", _FN),
                            _raw(plant, "fmi2DoStep", _STEP))
    p, c = loop.plant, loop.controller
    keep = []

    def addr(xs: Sequence[int]) -> int:
        a = _uints(xs)
        keep.append(a)
        return C.addressof(a)

    obs_p, act_p, wind_p, rec_p = (addr([p.vr[k] for k in loop.observed]), addr([p.vr[k] for k in ACTUATORS]),
                                   addr([p.vr[k] for k in WIND]), addr([p.vr[k] for k in loop.record]))
    n_obs, n_rec, n_ctl = len(loop.observed), len(loop.record), len(loop.ctl_record)
    y = np.zeros(max(n_obs, 1))
    u = np.array(loop.fixed, dtype=float)
    y_a, u_a = y.ctypes.data, u.ctypes.data
    wind = np.ascontiguousarray(loop.wind, dtype=float)
    w_a = wind.ctypes.data
    rows = loop.rows
    stride = 8 * rows.shape[1]
    r_a = rows.ctypes.data + 8 * loop.rec_col
    cr_a = rows.ctypes.data + 8 * loop.ctl_col
    if ctl is not None:
        cc = ctl.slave.component
        c_get, c_set, c_step = (_raw(ctl, "fmi2GetReal", _FN), _raw(ctl, "fmi2SetReal", _FN),
                                _raw(ctl, "fmi2DoStep", _STEP))
        obs_c, act_c, crec_c = (addr([c.vr[k] for k in loop.observed]), addr([c.vr[k] for k in ACTUATORS]),
                                addr([c.vr[k] for k in loop.ctl_record]))
    h, t0, n = loop.h, loop.t0, loop.n_steps
    t = t0

    def fail(inst: Instance, what: str) -> None:
        errors = [m for st, _, m in inst.log[-8:] if st >= 2]
        raise FMUError(f"{what} failed at t = {t:.6g} s: {'; '.join(errors[-3:]) or 'no log message'}")

    for k in range(n + 1):
        t = t0 + k * h
        if ctl is not None:
            if p_get(pc, obs_p, n_obs, y_a) > 1:
                fail(plant, "fmi2GetReal of the plant")
            if c_set(cc, obs_c, n_obs, y_a) > 1:
                fail(ctl, "fmi2SetReal of the controller")
            if c_step(cc, t, h, 1) > 1:
                fail(ctl, "fmi2DoStep of the controller")
            if c_get(cc, act_c, 4, u_a) > 1 or (n_ctl and c_get(cc, crec_c, n_ctl, cr_a + k * stride) > 1):
                fail(ctl, "fmi2GetReal of the controller")
        if p_set(pc, act_p, 4, u_a) > 1 or p_set(pc, wind_p, 3, w_a + 24 * k) > 1:
            fail(plant, "fmi2SetReal of the plant")
        if n_rec and p_get(pc, rec_p, n_rec, r_a + k * stride) > 1:
            fail(plant, "fmi2GetReal of the plant")
        if k < n and p_step(pc, t, h, 1) > 1:
            fail(plant, "fmi2DoStep of the plant")
