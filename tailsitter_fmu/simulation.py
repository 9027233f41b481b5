"""Running the FMU through FMPy: one instance (``Instance``), a co-simulation loop (``simulate``),
and the project's result files (FMPy's CSV layout, the FMU's variable names).

The FMU is only ever driven through FMI calls, as any importer would.
"""

from __future__ import annotations

import ctypes
import shutil
from collections.abc import Callable, Iterable, Mapping
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from fmpy import calloc, extract, free, read_model_description
from fmpy.fmi1 import FMICallException
from fmpy.fmi2 import (FMU2Slave, fmi2CallbackAllocateMemoryTYPE, fmi2CallbackFreeMemoryTYPE,
                       fmi2CallbackFunctions, fmi2CallbackLoggerTYPE, fmi2CoSimulation, fmi2False)
from fmpy.util import write_csv

from .files import atomic_write
from .parameters import check
from .variables import BY_NAME, INPUTS, OUTPUTS, defaults

LogEntry = tuple[int, str, str]  # (status, category, message)
InputFn = Callable[[float, Mapping[str, float]], Mapping[str, float]]


class FMUError(RuntimeError):
    """An FMI call failed; the message carries the FMU's own log lines."""


def make_callbacks(sink: list[LogEntry]) -> fmi2CallbackFunctions:
    """FMI callbacks whose logger appends (status, category, message) to ``sink``."""

    def logger(env, instance_name, status, category, message):  # noqa: ANN001 - ctypes signature
        sink.append((int(status), (category or b"").decode(errors="replace"),
                     (message or b"").decode(errors="replace")))

    cb = fmi2CallbackFunctions()
    cb.logger = fmi2CallbackLoggerTYPE(logger)
    # the C library's calloc/free as FMPy picks them per platform (msvcrt on Windows, libc elsewhere)
    cb.allocateMemory = fmi2CallbackAllocateMemoryTYPE(calloc)
    cb.freeMemory = fmi2CallbackFreeMemoryTYPE(free)
    try:  # format the variadic arguments natively (FMPy's proxy)
        from fmpy.logging import addLoggerProxy

        addLoggerProxy(ctypes.byref(cb))
    except Exception:  # pragma: no cover - the proxy ships with fmpy on linux64
        pass
    return cb


@dataclass
class Unpacked:
    """An FMU extracted once and reusable by many instances."""

    path: Path
    directory: str
    guid: str
    model_identifier: str
    vr: dict[str, int]
    types: dict[str, str]
    provides_directional_derivative: bool = False

    def close(self) -> None:
        shutil.rmtree(self.directory, ignore_errors=True)


def unpack(fmu_path: str | Path) -> Unpacked:
    md = read_model_description(str(fmu_path))
    directory = extract(str(fmu_path))
    vr = {v.name: v.valueReference for v in md.modelVariables}
    types = {v.name: v.type for v in md.modelVariables}
    dd = bool(md.coSimulation.providesDirectionalDerivative)
    return Unpacked(Path(fmu_path), directory, md.guid, md.coSimulation.modelIdentifier, vr, types, dd)


def resource_uri(directory: str | Path) -> str:
    """fmi2Instantiate's fmuResourceLocation of a directory: a file URI ending in a slash."""
    return Path(directory).resolve().as_uri() + "/"


@dataclass
class Instance:
    """One co-simulation instance, initialised with ``params`` (names of the variable table)."""

    fmu: Unpacked
    params: Mapping[str, float] = field(default_factory=dict)
    tolerance: float | None = None
    start_time: float = 0.0
    name: str = "tailsitter"
    log: list[LogEntry] = field(default_factory=list)
    resources: Path | None = None  # the resource directory fmi2Instantiate names (None: the FMU's own)

    def __post_init__(self) -> None:
        self._callbacks = make_callbacks(self.log)
        self.slave = FMU2Slave(guid=self.fmu.guid, unzipDirectory=self.fmu.directory,
                               modelIdentifier=self.fmu.model_identifier, instanceName=self.name)
        resources = Path(self.fmu.directory) / "resources" if self.resources is None else Path(self.resources)
        self.slave.callbacks = self._callbacks
        self.slave.component = self.slave.fmi2Instantiate(self.name.encode(), fmi2CoSimulation, self.fmu.guid.encode(),
                                                          resource_uri(resources).encode(),
                                                          ctypes.byref(self._callbacks), fmi2False, fmi2False)
        if not self.slave.component:
            lines = "; ".join(m for _, _, m in self.log) or "no log message"
            self.slave.freeLibrary()
            self.slave = None
            raise FMUError(f"fmi2Instantiate of {self.fmu.path.name} failed: {lines}")
        self.time = self.start_time
        try:
            self._call(self.slave.setupExperiment, tolerance=self.tolerance, startTime=self.start_time)
            self._call(self.slave.enterInitializationMode)
            self.set(**self.params)
            self._call(self.slave.exitInitializationMode)
        except BaseException:
            self.close()
            raise

    def _call(self, fn: Callable, *args, **kwargs):
        n = len(self.log)
        try:
            return fn(*args, **kwargs)
        except FMICallException as e:
            lines = "; ".join(m for _, _, m in self.log[n:]) or "no log message"
            raise FMUError(f"{e}: {lines}") from None

    def set(self, **values: float) -> None:
        reals = {k: v for k, v in values.items() if self.fmu.types.get(k) == "Real"}
        ints = {k: v for k, v in values.items() if self.fmu.types.get(k) == "Integer"}
        unknown = [k for k in values if k not in self.fmu.vr]
        if unknown:
            raise KeyError(f"unknown FMU variable(s): {', '.join(unknown)}")
        if reals:
            self._call(self.slave.setReal, [self.fmu.vr[k] for k in reals], [float(v) for v in reals.values()])
        if ints:
            self._call(self.slave.setInteger, [self.fmu.vr[k] for k in ints], [int(v) for v in ints.values()])

    def get(self, names: Iterable[str]) -> np.ndarray:
        names = list(names)
        return np.array(self._call(self.slave.getReal, [self.fmu.vr[n] for n in names]), dtype=float)

    def get_dict(self, names: Iterable[str]) -> dict[str, float]:
        names = list(names)
        return dict(zip(names, self.get(names).tolist()))

    def step(self, h: float) -> None:
        self._call(self.slave.doStep, self.time, h)
        self.time += h

    def get_state(self):
        return self.slave.getFMUstate(), self.time

    def set_state(self, state) -> None:
        self.slave.setFMUstate(state[0])
        self.time = state[1]

    def free_state(self, state) -> None:
        self.slave.freeFMUstate(state[0])

    def close(self) -> None:
        slave = getattr(self, "slave", None)
        if slave is None:
            return
        try:
            slave.terminate()
        except Exception:
            pass
        slave.freeInstance()
        self.slave = None


class FastIO:
    """The controller loop's fast path: set inputs, fmi2DoStep, get outputs with arrays allocated once.

    Writes ``u`` (in the order of ``inputs``), call ``exchange(h)``, read ``y`` (in the order of
    ``outputs``).  The same FMI calls as ``Instance.set/step/get`` without FMPy's per-call wrapping
    and allocation (about 4 x less Python time per step; bench/README.md).
    """

    def __init__(self, inst: Instance, inputs: Iterable[str], outputs: Iterable[str]) -> None:
        import ctypes as C

        self.inst = inst
        self.inputs = tuple(inputs)
        self.outputs = tuple(outputs)
        bad = [n for n in self.inputs if BY_NAME.get(n) is None or BY_NAME[n].causality != "input"]
        if bad:
            raise KeyError(f"not FMU inputs: {', '.join(bad)}")
        f = inst.slave._functions
        self._set, self._step, self._get = f["fmi2SetReal"], f["fmi2DoStep"], f["fmi2GetReal"]
        self._c = inst.slave.component
        self._in_vr = (C.c_uint * len(self.inputs))(*[inst.fmu.vr[n] for n in self.inputs])
        self._out_vr = (C.c_uint * len(self.outputs))(*[inst.fmu.vr[n] for n in self.outputs])
        self.u = np.zeros(len(self.inputs))
        self.y = np.zeros(len(self.outputs))
        self._u_p = self.u.ctypes.data_as(C.POINTER(C.c_double))
        self._y_p = self.y.ctypes.data_as(C.POINTER(C.c_double))
        self._nu, self._ny = len(self.inputs), len(self.outputs)

    def _fail(self, fn: str) -> None:
        errors = [m for st, _, m in self.inst.log[-8:] if st >= 2]   # the FMU logs why, right away
        raise FMUError(f"{fn} failed: {'; '.join(errors[-3:]) or 'no log message'}")

    def read(self) -> np.ndarray:
        if self._get(self._c, self._out_vr, self._ny, self._y_p) > 1:
            self._fail("fmi2GetReal")
        return self.y

    def exchange(self, h: float) -> np.ndarray:
        """Set ``u``, step ``h`` from the instance's time, read and return ``y``."""
        c = self._c
        if self._set(c, self._in_vr, self._nu, self._u_p) > 1:
            self._fail("fmi2SetReal")
        inst = self.inst
        t = inst.time
        if self._step(c, t, h, 1) > 1:
            self._fail("fmi2DoStep")
        inst.time = t + h
        if self._get(c, self._out_vr, self._ny, self._y_p) > 1:
            self._fail("fmi2GetReal")
        return self.y


RECORD_DEFAULT: tuple[str, ...] = OUTPUTS + INPUTS


def simulate(fmu: str | Path | Unpacked, stop_time: float, step: float = 0.01,
             params: Mapping[str, float] | None = None, inputs: InputFn | Mapping[str, float] | None = None,
             record: Iterable[str] = RECORD_DEFAULT, tolerance: float | None = None,
             progress: bool = False) -> np.ndarray:
    """Co-simulate from t = 0 to ``stop_time`` at communication step ``step``.

    ``inputs`` is either constant values or ``inputs(t, outputs) -> values`` called before each step
    with the outputs at ``t`` (a controller outside the FMU).  Returns a structured array with a
    ``time`` column and the ``record`` columns, at every communication point (including t = 0).
    """
    if not (np.isfinite(stop_time) and stop_time > 0):
        raise ValueError(f"stop_time = {stop_time!r} must be a finite number > 0")
    if not (np.isfinite(step) and step > 0):
        raise ValueError(f"step = {step!r} must be a finite number > 0")
    merged = dict(defaults())
    merged.update(params or {})
    check(merged)
    owns = not isinstance(fmu, Unpacked)
    unpacked = unpack(fmu) if owns else fmu
    record = list(record)
    n = int(round(stop_time / step))
    if abs(n * step - stop_time) > 1e-9 * max(1.0, stop_time):
        raise ValueError(f"stop_time = {stop_time} is not a whole number of steps of {step}")
    unknown = [r for r in record if r not in BY_NAME or BY_NAME[r].causality not in ("input", "output", "local")]
    if unknown:
        raise KeyError(f"cannot record {', '.join(unknown)}: not FMU inputs, outputs or derivatives")
    if inputs is not None and not callable(inputs):
        bad = [k for k in inputs if k not in INPUTS]
        if bad:
            raise KeyError(f"not FMU inputs: {', '.join(bad)}")
    inst = Instance(unpacked, params=dict(params or {}), tolerance=tolerance)
    try:
        observed = [r for r in record if BY_NAME[r].causality != "input"]
        io = FastIO(inst, INPUTS, observed)
        u = io.u
        if inputs is not None and not callable(inputs):
            inst.set(**inputs)
        u[:] = inst.get(INPUTS)
        y = io.read()
        in_idx = {name: i for i, name in enumerate(INPUTS)}
        # columns of the result: time, then record; filled row by row from y (outputs) and u (inputs)
        data = np.empty((n + 1, 1 + len(record)))
        data[:, 0] = np.arange(n + 1) * step
        out_cols = np.array([1 + j for j, r in enumerate(record) if r not in in_idx], dtype=int)
        in_cols = np.array([1 + j for j, r in enumerate(record) if r in in_idx], dtype=int)
        in_src = np.array([in_idx[r] for r in record if r in in_idx], dtype=int)
        bar = _progress(n) if progress else None
        for k in range(n + 1):
            if callable(inputs):
                values = inputs(k * step, dict(zip(observed, y.tolist())))
                for name, value in (values or {}).items():
                    u[in_idx[name]] = value
            data[k, out_cols] = y
            data[k, in_cols] = u[in_src]   # the inputs applied over the step that starts at t
            if k < n:
                y = io.exchange(step)
            if bar is not None:
                bar.update(1)
        if bar is not None:
            bar.close()
    finally:
        inst.close()
        if owns:
            unpacked.close()
    out = np.empty(n + 1, dtype=[("time", float)] + [(r, float) for r in record])
    for j, name in enumerate(out.dtype.names):
        out[name] = data[:, j]
    return out


def _progress(total: int):
    try:
        from tqdm import tqdm
    except ImportError:
        return None
    return tqdm(total=total, unit="step", leave=False)


def write_result(result: np.ndarray, path: str | Path) -> None:
    """Write a result in FMPy's CSV layout, atomically: the text of FMPy's ``write_csv``, character for
    character (a quoted header, each value as ``str`` of its numpy scalar, the shortest text that reads back
    exactly), written column-wise: some 30 x faster than ``write_csv``'s element-by-element loop (5 s for a
    SITL flight's 14,000 rows of 68 columns)."""
    if any(result.dtype[n].shape for n in result.dtype.names):   # array-valued columns: FMPy's own writer
        atomic_write(path, lambda tmp: write_csv(str(tmp), result))
        return

    def text(column: np.ndarray) -> list[str]:
        if column.dtype == np.float64:   # repr of a Python float is str of its numpy scalar, and faster
            return [repr(x) for x in column.tolist()]
        return [str(x) for x in column]

    def write(tmp: Path) -> None:
        names = result.dtype.names
        columns = [text(result[n]) for n in names]
        with open(tmp, "w") as f:
            f.write(",".join(f'"{n}"' for n in names) + "\n")
            f.writelines(",".join(row) + "\n" for row in zip(*columns))

    atomic_write(path, write)


def read_result(path: str | Path) -> np.ndarray:
    """Read a result CSV written by ``write_result`` (or FMPy)."""
    from fmpy.util import read_csv

    return read_csv(str(path))
