"""Fuzzing the exported FMI 2.0 C API of TailSitter.so through ctypes, with hypothesis.

Random call sequences with random arguments (illegal orders, NULL pointers, unknown value
references, NaN/inf/1e308 values, zero/negative/NaN steps, wrong communication points, calls after
terminate, reset, FMU state get/set/free/serialize/deserialize including truncated, corrupted and
random blobs, unknown log categories, Model Exchange calls when the FMU has a <ModelExchange>
element) are checked against a small reference model of the FMI state machine (docs/fmi.md; a
rejected call leaves the state unchanged):

* every return status is the one the reference model predicts (or one of a predicted set where the
  outcome depends on the physics, e.g. an integration with absurd parameters);
* every fmi2Error on a real instance comes with at least one log line (ctypes logger callback);
* inputs and parameters read back bitwise what was last accepted; the FMU's time (last successful
  time) follows the model, a failed step leaves it unchanged;
* outputs (and ME derivatives) are finite whenever the instance is initialised, unless a finite but
  absurd value (|v| > 1e100 in a wind input, an initial state or a vehicle parameter) was accepted;
* a step that needs more internal steps than the budget (STEP_BUDGET of at most max_step or
  fixed_step) is refused, and no single call takes longer than SLOWEST_CALL_BOUND (the slowest call
  is printed and checked);
* nothing crashes.

Calls after fmi2FreeInstance on the same pointer are undefined for any FMU and are never made: "after
free" is modelled by calling with a NULL component (fmi2Error, no crash) and by instantiating a
fresh instance, into which serialized states of the freed one may be deserialized.

A crash would kill pytest, so the test runs this file as a script in a subprocess and asserts exit
status 0; the inner run writes the current example to ``fuzz_last_example.txt`` so that a segfault
can be reproduced.  CI: 300 derandomized examples.  Long mode: ``FUZZ_LONG=1`` (5000 random examples,
``FUZZ_EXAMPLES=n`` and ``FUZZ_SEED=s`` to choose), or directly::

    python tests/test_fuzz_fmi.py --fmu path/to/TailSitter.fmu --examples 20000 --seed 7
"""

from __future__ import annotations

import argparse
import ctypes
import math
import os
import subprocess
import sys
import tempfile
import time
import zipfile
from collections import Counter
from ctypes import POINTER, byref, c_char, c_char_p, c_double, c_int, c_size_t, c_uint, c_void_p
from dataclasses import dataclass, field, replace
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent

OK, WARNING, DISCARD, ERROR = 0, 1, 2, 3
CS, ME = 1, 0  # fmi2Type
NAN, INF = math.nan, math.inf
ABSURD = 1e100

# Parameters model_check requires > 0 / >= 0 (a value outside is a certain fmi2Error at exit).
POSITIVE = {"mass", "rho", "chord", "span", "wing_area", "prop_radius", "kf", "omega_max", "delta_max", "phi",
            "default_tolerance", "max_step", "fixed_step", "tau_omega", "tau_delta", "delta_rate_max",
            "ground_stiffness", "ground_slip_speed"}
NON_NEGATIVE = {"km", "Jpx", "Jpn", "dry_area", "g", "ground_damping", "ground_friction", "fin_height"}
# Parameter values that keep the model valid and the run fast (anything else: exit may fail).
SAFE_VALUES = {"fixed_step": {1e-3, 2e-3, 1e-2}, "max_step": {0.02, 0.005, 0.1}, "default_tolerance": {1e-6, 1e-4}}
SATURATED_INPUTS = {"omega1", "omega2", "delta1", "delta2"}
INITIAL_STATE = {"pos_n0", "pos_e0", "pos_d0", "u0", "v0", "w0", "p0", "q0", "r0", "roll0", "pitch0", "yaw0"}

# Deviations found by this fuzzer and reported to the fmu_src owner (docs/hardening.md): the
# reference model accepts the FMU's current behaviour for these until they are fixed.
KNOWN_DEVIATIONS: set[str] = set()   # all fixed: see the regression tests at the end of this file
WIND_LIMIT = 1000.0                   # fmi2SetReal refuses |wind_*| beyond it (fmu_src/model.h)
WIND = {"wind_n", "wind_e", "wind_d"}
# The internal-step budget of one communication step (fmu_src/solver.h, SOLVER_MAX_STEPS): a step
# that needs more steps of at most max_step (adaptive) or fixed_step (RK4) is refused at once.
STEP_BUDGET = 1_000_000
# No single FMI call may take longer than this, on any input the fuzzer sends (CPU time of the C call,
# so that other work on the machine does not count: the slowest legitimate call here is a 3 s step at
# 1 ms RK4, about 10 ms; a 1e9 s step used to run 1e6 internal steps, 2-9 s, before refusing).
SLOWEST_CALL_BOUND = 0.5  # s


def min_steps(t0: float, t1: float, hmax: float) -> float:
    """The fewest integrator steps of at most hmax over [t0, t1] (fmu_src/solver.c solver_min_steps)."""
    n = (t1 - t0 - 1e-12 * max(1.0, abs(t1))) / hmax
    return max(1.0, math.ceil(n)) if math.isfinite(n) else math.inf


# ---- the C API through ctypes ---------------------------------------------------------------------

class EventInfo(ctypes.Structure):
    _fields_ = [("newDiscreteStatesNeeded", c_int), ("terminateSimulation", c_int),
                ("nominalsOfContinuousStatesChanged", c_int), ("valuesOfContinuousStatesChanged", c_int),
                ("nextEventTimeDefined", c_int), ("nextEventTime", c_double)]


VRS, DBL, INT, STR, PTR = POINTER(c_uint), POINTER(c_double), POINTER(c_int), POINTER(c_char_p), POINTER(c_void_p)
BYTES = POINTER(c_char)
SIGNATURES = {
    "fmi2GetTypesPlatform": (c_char_p, []),
    "fmi2GetVersion": (c_char_p, []),
    "fmi2SetDebugLogging": (c_int, [c_void_p, c_int, c_size_t, STR]),
    "fmi2Instantiate": (c_void_p, [c_char_p, c_int, c_char_p, c_char_p, c_void_p, c_int, c_int]),
    "fmi2FreeInstance": (None, [c_void_p]),
    "fmi2SetupExperiment": (c_int, [c_void_p, c_int, c_double, c_double, c_int, c_double]),
    "fmi2EnterInitializationMode": (c_int, [c_void_p]),
    "fmi2ExitInitializationMode": (c_int, [c_void_p]),
    "fmi2Terminate": (c_int, [c_void_p]),
    "fmi2Reset": (c_int, [c_void_p]),
    "fmi2GetReal": (c_int, [c_void_p, VRS, c_size_t, DBL]),
    "fmi2GetInteger": (c_int, [c_void_p, VRS, c_size_t, INT]),
    "fmi2GetBoolean": (c_int, [c_void_p, VRS, c_size_t, INT]),
    "fmi2GetString": (c_int, [c_void_p, VRS, c_size_t, STR]),
    "fmi2SetReal": (c_int, [c_void_p, VRS, c_size_t, DBL]),
    "fmi2SetInteger": (c_int, [c_void_p, VRS, c_size_t, INT]),
    "fmi2SetBoolean": (c_int, [c_void_p, VRS, c_size_t, INT]),
    "fmi2SetString": (c_int, [c_void_p, VRS, c_size_t, STR]),
    "fmi2GetFMUstate": (c_int, [c_void_p, PTR]),
    "fmi2SetFMUstate": (c_int, [c_void_p, c_void_p]),
    "fmi2FreeFMUstate": (c_int, [c_void_p, PTR]),
    "fmi2SerializedFMUstateSize": (c_int, [c_void_p, c_void_p, POINTER(c_size_t)]),
    "fmi2SerializeFMUstate": (c_int, [c_void_p, c_void_p, BYTES, c_size_t]),
    "fmi2DeSerializeFMUstate": (c_int, [c_void_p, BYTES, c_size_t, PTR]),
    "fmi2GetDirectionalDerivative": (c_int, [c_void_p, VRS, c_size_t, VRS, c_size_t, DBL, DBL]),
    "fmi2SetRealInputDerivatives": (c_int, [c_void_p, VRS, c_size_t, INT, DBL]),
    "fmi2GetRealOutputDerivatives": (c_int, [c_void_p, VRS, c_size_t, INT, DBL]),
    "fmi2DoStep": (c_int, [c_void_p, c_double, c_double, c_int]),
    "fmi2CancelStep": (c_int, [c_void_p]),
    "fmi2GetStatus": (c_int, [c_void_p, c_int, INT]),
    "fmi2GetRealStatus": (c_int, [c_void_p, c_int, DBL]),
    "fmi2GetIntegerStatus": (c_int, [c_void_p, c_int, INT]),
    "fmi2GetBooleanStatus": (c_int, [c_void_p, c_int, INT]),
    "fmi2GetStringStatus": (c_int, [c_void_p, c_int, STR]),
}
ME_SIGNATURES = {
    "fmi2EnterEventMode": (c_int, [c_void_p]),
    "fmi2NewDiscreteStates": (c_int, [c_void_p, POINTER(EventInfo)]),
    "fmi2EnterContinuousTimeMode": (c_int, [c_void_p]),
    "fmi2CompletedIntegratorStep": (c_int, [c_void_p, c_int, INT, INT]),
    "fmi2SetTime": (c_int, [c_void_p, c_double]),
    "fmi2SetContinuousStates": (c_int, [c_void_p, DBL, c_size_t]),
    "fmi2GetEventIndicators": (c_int, [c_void_p, DBL, c_size_t]),
    "fmi2GetContinuousStates": (c_int, [c_void_p, DBL, c_size_t]),
    "fmi2GetDerivatives": (c_int, [c_void_p, DBL, c_size_t]),
    "fmi2GetNominalsOfContinuousStates": (c_int, [c_void_p, DBL, c_size_t]),
}


def arr(ctype, values):
    values = list(values)
    return (ctype * max(1, len(values)))(*values)


@dataclass
class Model:
    """What the test knows of the FMU from its modelDescription.xml."""
    so: Path
    guid: str
    has_me: bool
    name: dict[int, str]            # Real vr -> name
    causality: dict[int, str]       # Real vr -> causality
    start: dict[int, float]         # Real vr -> start (inputs, parameters)
    integer_start: dict[int, int]
    states: list[int]               # vr of the continuous states
    derivatives: list[int]          # vr of der(x)
    n_real_max: int

    @property
    def inputs(self):
        return [v for v, c in self.causality.items() if c == "input"]

    @property
    def outputs(self):
        return [v for v, c in self.causality.items() if c == "output"]

    @property
    def parameters(self):
        return [v for v, c in self.causality.items() if c == "parameter"]

    @property
    def locals(self):
        return [v for v, c in self.causality.items() if c == "local"]


def load_model(directory: Path) -> Model:
    from fmpy import read_model_description

    md = read_model_description(str(directory / "modelDescription.xml"))
    reals = [v for v in md.modelVariables if v.type == "Real"]
    ints = [v for v in md.modelVariables if v.type == "Integer"]
    states = [d.variable.derivative.valueReference for d in md.derivatives] if md.derivatives else []
    ders = [d.variable.valueReference for d in md.derivatives] if md.derivatives else []
    return Model(so=directory / "binaries" / "linux64" / f"{md.coSimulation.modelIdentifier}.so", guid=md.guid,
                 has_me=md.modelExchange is not None, name={v.valueReference: v.name for v in reals},
                 causality={v.valueReference: v.causality for v in reals},
                 start={v.valueReference: float(v.start) for v in reals if v.start is not None},
                 integer_start={v.valueReference: int(v.start) for v in ints},
                 states=states, derivatives=ders, n_real_max=max(v.valueReference for v in reals))


class SlowestCall:
    """The longest single FMI call of a run and its arguments: the CPU time of the C function alone (this
    thread's, time.thread_time), which a loaded machine does not stretch as it stretches wall time."""

    def __init__(self) -> None:
        self.seconds, self.what = 0.0, "none"

    def wrap(self, name: str, f):  # type: ignore[no-untyped-def]
        def timed(*args):  # type: ignore[no-untyped-def]
            t0 = time.thread_time()
            try:
                return f(*args)
            finally:
                dt = time.thread_time() - t0
                if dt > self.seconds:
                    shown = ", ".join(repr(a) if isinstance(a, (int, float)) else "." for a in args)
                    self.seconds, self.what = dt, f"{name}({shown})"
        return timed


class Api:
    def __init__(self, model: Model, slowest: SlowestCall | None = None):
        self.lib = ctypes.CDLL(str(model.so))
        self.slowest = slowest or SlowestCall()
        sigs = dict(SIGNATURES)
        if model.has_me:
            sigs.update(ME_SIGNATURES)
        for name, (res, args) in sigs.items():
            f = getattr(self.lib, name)
            f.restype, f.argtypes = res, args
            setattr(self, name[4:], self.slowest.wrap(name, f))


# ---- the reference model ----------------------------------------------------------------------------

GET_STATES = {"init", "step", "event", "cont", "term"}
SET_STATES = {"inst", "init", "step", "event", "cont"}
INITIALIZED = {"step"}
ME_STATES = {"event", "cont"}


@dataclass
class Ref:
    is_me: bool
    state: str = "inst"
    real: dict[int, float] = field(default_factory=dict)
    integer: dict[int, int] = field(default_factory=dict)
    time: float = 0.0
    start_time: float = 0.0
    solver: int = 0  # the solver in use after exit (the parameter at exit)
    absurd_state: bool = False  # an |x| > 1e100 continuous state was set (Model Exchange)

    def copy(self) -> "Ref":
        return replace(self, real=dict(self.real), integer=dict(self.integer))


def fresh_ref(model: Model, is_me: bool) -> Ref:
    return Ref(is_me=is_me, real={v: model.start[v] for v in model.inputs + model.parameters},
               integer=dict(model.integer_start))


def absurd(model: Model, ref: Ref) -> bool:
    """A finite value accepted by the FMU with which non-finite outputs are not a defect of the test."""
    if ref.absurd_state:
        return True
    for v, x in ref.real.items():
        name = model.name[v]
        if name in SATURATED_INPUTS:
            continue
        if abs(x) > ABSURD:
            return True
    return False


def exit_expectation(model: Model, ref: Ref) -> set[int]:
    named = {model.name[v]: x for v, x in ref.real.items()}
    if any(not (named[n] > 0) for n in POSITIVE) or any(not (named[n] >= 0) for n in NON_NEGATIVE):
        return {ERROR}
    if any(x not in (0, 1) for x in ref.integer.values()):
        return {ERROR}
    if ref.integer.get(1002, 0) == 1:   # ground_contact: refused if the initial state is below the ground
        return {OK, ERROR}
    if named["dry_area"] > named["wing_area"]:
        return {ERROR}
    for v in model.parameters:
        n = model.name[v]
        x = ref.real[v]
        if x == model.start[v] or (n in SAFE_VALUES and x in SAFE_VALUES[n]):
            continue
        if n in INITIAL_STATE and abs(x) <= 1e3:
            continue
        return {OK, ERROR}
    return {OK}


# ---- the runner ----------------------------------------------------------------------------------------

class Violation(AssertionError):
    pass


class Harness:
    """One example: a current instance (or None), its reference, FMU states, serialized blobs."""

    def __init__(self, model: Model, api: Api, stats: Counter):
        from tailsitter_fmu.simulation import make_callbacks

        self.model, self.api, self.stats = model, api, stats
        self.log: list[tuple[int, str, str]] = []
        self.callbacks = make_callbacks(self.log)
        self.comp: int | None = None
        self.ref: Ref | None = None
        self.states: list[tuple[c_void_p, Ref]] = []   # live FMU states of the current instance
        self.blobs: list[tuple[bytes, Ref]] = []       # serialized states (survive the instance)
        self.foreign = ctypes.create_string_buffer(4096)  # zeroed memory: not an instance of this FMU
        self.trace: list[str] = []

    # -- helpers
    def comp_arg(self):
        return self.comp  # None -> NULL

    def call(self, fname: str, expected: set[int], *args):
        f = getattr(self.api, fname[4:])
        n = len(self.log)
        status = f(*args)
        self.stats[f"{fname}:{status}"] += 1
        if status not in expected:
            raise Violation(f"{fname} returned {status}, the reference model expects {sorted(expected)} "
                            f"(state {self.ref.state if self.ref else 'no instance'}); log: {self.log[n:]}")
        if status == ERROR and self.comp is not None and len(self.log) == n:
            raise Violation(f"{fname} returned fmi2Error without a log line")
        return status

    def allowed(self, states: set[str]) -> bool:
        return self.ref is not None and self.ref.state in states

    def gate(self, states: set[str]) -> set[int] | None:
        """{ERROR} if the call is rejected for the state or a NULL component, else None."""
        return None if self.allowed(states) else {ERROR}

    # -- invariants after every action
    def check_invariants(self) -> None:
        if self.comp is None:
            return
        m, ref = self.model, self.ref
        if ref.state in GET_STATES:
            known = [v for v in m.inputs + m.parameters]
            vals = (c_double * len(known))()
            self.call("fmi2GetReal", {OK}, self.comp, arr(c_uint, known), len(known), vals)
            for v, x in zip(known, vals):
                if not (x == ref.real[v] or (math.isnan(x) and math.isnan(ref.real[v]))):
                    raise Violation(f"{m.name[v]} reads {x!r}, last accepted value {ref.real[v]!r}")
            outs = m.outputs
            vals = (c_double * len(outs))()
            # in initialization mode the parameters are not checked yet: invalid ones may give
            # non-finite outputs, which fmi2GetReal refuses with fmi2Error (never a silent NaN)
            valid = ref.state not in ("inst", "init") or exit_expectation(m, ref) == {OK}
            sane = not absurd(m, ref) and valid
            s = self.call("fmi2GetReal", {OK} if sane else {OK, ERROR}, self.comp, arr(c_uint, outs), len(outs), vals)
            if s == OK:
                bad = [m.name[v] for v, x in zip(outs, vals) if not math.isfinite(x)]
                if bad:
                    raise Violation(f"non-finite outputs {bad} returned with fmi2OK in state {ref.state}")
            iv = (c_int * 1)()
            self.call("fmi2GetInteger", {OK}, self.comp, arr(c_uint, [1000]), 1, iv)
            if iv[0] != ref.integer[1000]:
                raise Violation(f"solver reads {iv[0]}, last accepted {ref.integer[1000]}")
        if ref.state in INITIALIZED | {"term"}:
            t = c_double()
            self.call("fmi2GetRealStatus", {OK}, self.comp, 2, byref(t))  # fmi2LastSuccessfulTime
            if t.value != ref.time:
                raise Violation(f"last successful time {t.value!r}, the model has {ref.time!r}")

    # -- actions
    def do(self, action: tuple) -> None:
        self.trace.append(repr(action))
        self.stats[f"state={self.ref.state if self.ref else 'none'}"] += 1
        getattr(self, "a_" + action[0])(*action[1:])
        self.check_invariants()

    def a_instantiate(self, kind: str) -> None:
        if self.comp is not None:
            self.a_free()
        name, typ, guid = b"fuzz", CS, self.model.guid.encode()
        if kind == "me":
            typ = ME
        elif kind == "bad_guid":
            guid = b"{00000000-0000-0000-0000-000000000000}"
        elif kind == "empty_name":
            name = b""
        elif kind == "type7":
            typ = 7
        n = len(self.log)
        comp = self.api.Instantiate(name, typ, guid, b"file:///tmp", ctypes.cast(byref(self.callbacks), c_void_p),
                                    0, 0)
        self.stats[f"fmi2Instantiate:{kind}:{'ok' if comp else 'null'}"] += 1
        should_work = kind == "cs" or (kind == "me" and self.model.has_me)
        if bool(comp) != should_work:
            raise Violation(f"fmi2Instantiate({kind}) returned {comp!r}")
        if not comp:
            if len(self.log) == n:
                raise Violation(f"fmi2Instantiate({kind}) returned NULL without a log line")
            return
        self.comp, self.ref = comp, fresh_ref(self.model, kind == "me")

    def a_free(self) -> None:
        if self.comp is None:
            self.api.FreeInstance(None)
            return
        for st, _ in self.states:
            self.call("fmi2FreeFMUstate", {OK}, self.comp, byref(st))
        self.states.clear()
        self.api.FreeInstance(self.comp)
        self.comp, self.ref = None, None

    def a_foreign(self, fname: str) -> None:
        """A pointer that is not an instance of this FMU: fmi2Error, no crash."""
        p = ctypes.cast(self.foreign, c_void_p)
        if fname == "DoStep":
            s = self.api.DoStep(p, 0.0, 0.01, 1)
        elif fname == "GetReal":
            v = (c_double * 1)()
            s = self.api.GetReal(p, arr(c_uint, [0]), 1, v)
        else:
            s = getattr(self.api, fname)(p)
        if s != ERROR:
            raise Violation(f"fmi2{fname} on a foreign pointer returned {s}")

    def a_setup(self, tol_defined: bool, tol: float, start: float) -> None:
        exp = self.gate({"inst"})
        if exp is None:
            bad = not math.isfinite(start) or (tol_defined and not (math.isfinite(tol) and 0 < tol < 1))
            exp = {ERROR} if bad else {OK}
        s = self.call("fmi2SetupExperiment", exp, self.comp_arg(), int(tol_defined), tol, start, 0, 0.0)
        if s == OK:
            self.ref.time = self.ref.start_time = start

    def a_enter(self) -> None:
        s = self.call("fmi2EnterInitializationMode", self.gate({"inst"}) or {OK}, self.comp_arg())
        if s == OK:
            self.ref.state = "init"

    def a_exit(self) -> None:
        exp = self.gate({"init"}) or exit_expectation(self.model, self.ref)
        s = self.call("fmi2ExitInitializationMode", exp, self.comp_arg())
        if s == OK:
            self.ref.state = "event" if self.ref.is_me else "step"
            self.ref.time = self.ref.start_time
            self.ref.solver = self.ref.integer[1000]

    def a_terminate(self) -> None:
        s = self.call("fmi2Terminate", self.gate({"init", "step", "event", "cont"}) or {OK}, self.comp_arg())
        if s == OK:
            self.ref.state = "term"

    def a_reset(self) -> None:
        s = self.call("fmi2Reset", self.gate({"inst", "init", "step", "event", "cont", "term"}) or {OK},
                      self.comp_arg())
        if s == OK:
            self.ref = fresh_ref(self.model, self.ref.is_me)

    def a_logging(self, on: bool, cats: tuple | None) -> None:
        exp = self.gate({"inst", "init", "step", "event", "cont", "term"})
        if cats is None:
            n, ptr = 3, None
            exp = exp or {ERROR}
        else:
            n, ptr = len(cats), arr(c_char_p, [None if c is None else c.encode() for c in cats])
            known = {"logStatusWarning", "logStatusError", "logCalls"}
            exp = exp or ({OK} if all(c in known for c in cats) else {ERROR})
        self.call("fmi2SetDebugLogging", exp, self.comp_arg(), int(on), n, ptr)

    def set_real_expectation(self, vrs, values, null_vr: bool, null_value: bool) -> set[int]:
        exp = self.gate(SET_STATES)
        if exp:
            return exp
        if vrs and (null_vr or null_value):
            return {ERROR}
        for v, x in zip(vrs, values):
            c = self.model.causality.get(v)
            if c is None or c in ("output", "local"):
                return {ERROR}
            if c == "parameter" and self.ref.state not in ("inst", "init"):
                return {ERROR}
            if not math.isfinite(x):
                return {ERROR}
            if self.model.name[v] in WIND and not abs(x) <= WIND_LIMIT:
                return {ERROR}
        return {OK}

    def a_set_real(self, vrs: tuple, values: tuple, null_vr: bool, null_value: bool) -> None:
        exp = self.set_real_expectation(vrs, values, null_vr, null_value)
        s = self.call("fmi2SetReal", exp, self.comp_arg(), None if null_vr else arr(c_uint, vrs), len(vrs),
                      None if null_value else arr(c_double, values))
        if s == OK:
            for v, x in zip(vrs, values):
                self.ref.real[v] = x

    def a_set_integer(self, vrs: tuple, values: tuple, null_vr: bool) -> None:
        exp = self.gate(SET_STATES)
        if exp is None:
            if vrs and null_vr:
                exp = {ERROR}
            elif any(v not in self.model.integer_start for v in vrs):   # (solver and the two switches)
                exp = {ERROR}
            elif vrs and self.ref.state not in ("inst", "init"):
                exp = {ERROR}
            else:
                exp = {OK}
        s = self.call("fmi2SetInteger", exp, self.comp_arg(), None if null_vr else arr(c_uint, vrs), len(vrs),
                      arr(c_int, values))
        if s == OK:
            for v, x in zip(vrs, values):
                self.ref.integer[v] = x

    def a_get(self, kind: str, vrs: tuple, null_vr: bool, null_value: bool) -> None:
        exp = self.gate(GET_STATES)
        if exp is None:
            if vrs and (null_vr or null_value):
                exp = {ERROR}
            elif kind == "Real":
                exp = {ERROR} if any(v not in self.model.causality for v in vrs) else {OK}
                computed = any(self.model.causality.get(v) in ("output", "local") for v in vrs)
                valid = self.ref.state not in ("inst", "init") or exit_expectation(self.model, self.ref) == {OK}
                if exp == {OK} and computed and (absurd(self.model, self.ref) or not valid):
                    exp = {OK, ERROR}   # non-finite outputs are refused, never returned
            elif kind == "Integer":
                exp = {ERROR} if any(v != 1000 for v in vrs) else {OK}
            else:
                exp = {ERROR} if vrs else {OK}
        ctype = {"Real": c_double, "Integer": c_int, "Boolean": c_int, "String": c_char_p}[kind]
        buf = None if null_value else (ctype * max(1, len(vrs)))()
        self.call(f"fmi2Get{kind}", exp, self.comp_arg(), None if null_vr else arr(c_uint, vrs), len(vrs), buf)

    def a_set_other(self, kind: str, vrs: tuple) -> None:
        exp = self.gate(SET_STATES) or ({ERROR} if vrs else {OK})
        ctype = c_int if kind == "Boolean" else c_char_p
        self.call(f"fmi2Set{kind}", exp, self.comp_arg(), arr(c_uint, vrs), len(vrs), (ctype * max(1, len(vrs)))())

    def a_step(self, t_offset: float, h: float, mode: str) -> None:
        ref = self.ref
        t0 = (ref.time if ref else 0.0) + t_offset
        if mode == "nan_t":
            t0 = NAN
        exp = self.gate({"step"})
        maybe_fails = False
        if exp is None:
            if not (math.isfinite(h) and h > 0):
                exp = {ERROR}
            elif not math.isfinite(t0) or abs(t0 - ref.time) > 1e-9 * max(1.0, abs(ref.time)):
                exp = {ERROR}
            else:
                named = {self.model.name[v]: x for v, x in ref.real.items()}
                hmax = named["fixed_step"] if ref.solver == 1 else named["max_step"]
                too_many = min_steps(t0, t0 + h, hmax) > STEP_BUDGET   # refused at once, before any work
                tiny = ref.solver == 0 and h < 1e-13 * max(1.0, abs(t0))
                maybe_fails = absurd(self.model, ref) or exit_expectation(self.model, ref) != {OK}
                exp = {ERROR} if too_many else ({OK, ERROR} if (maybe_fails or tiny) else {OK})
        if exp == {OK} and ref.solver == 0 and "dopri5_end_sliver" in KNOWN_DEVIATIONS:
            exp = {OK, ERROR}
            n = len(self.log)
            s = self.call("fmi2DoStep", exp, self.comp_arg(), t0, h, 1)
            if s == ERROR and not any("step size underflow" in msg for _, _, msg in self.log[n:]):
                raise Violation(f"fmi2DoStep failed: {self.log[n:]}")
        else:
            s = self.call("fmi2DoStep", exp, self.comp_arg(), t0, h, 1)
        if s == OK:
            ref.time = t0 + h

    def a_status(self, which: str, kind: int, null: bool) -> None:
        exp = self.gate(INITIALIZED | {"term"})
        if which == "Real":
            exp = exp or ({ERROR} if null or kind != 2 else {OK})  # 2: fmi2LastSuccessfulTime
            self.call("fmi2GetRealStatus", exp, self.comp_arg(), kind, None if null else byref(c_double()))
        elif which == "Boolean":
            exp = exp or ({ERROR} if null else ({OK} if kind == 3 else {DISCARD}))  # 3: fmi2Terminated
            self.call("fmi2GetBooleanStatus", exp, self.comp_arg(), kind, None if null else byref(c_int()))
        elif which == "Status":
            self.call("fmi2GetStatus", exp or {DISCARD}, self.comp_arg(), kind, byref(c_int()))
        elif which == "Integer":
            self.call("fmi2GetIntegerStatus", exp or {DISCARD}, self.comp_arg(), kind, byref(c_int()))
        else:
            self.call("fmi2GetStringStatus", exp or {DISCARD}, self.comp_arg(), kind, byref(c_char_p()))

    def a_unsupported(self, fname: str) -> None:
        v = arr(c_uint, [0])
        if fname == "CancelStep":
            self.call("fmi2CancelStep", {ERROR}, self.comp_arg())
        else:
            self.call(f"fmi2{fname}", {ERROR}, self.comp_arg(), v, 1, arr(c_int, [1]), arr(c_double, [0.0]))

    def a_directional(self, unknowns: tuple, knowns: tuple, dv: tuple, null: bool) -> None:
        m = self.model
        exp = self.gate({"init", "step", "event", "cont", "term"})
        if exp is None:
            good_unknowns = set(m.outputs) | set(m.locals)
            good_knowns = set(m.states) | set(m.inputs)
            if (null and (unknowns or knowns)) or not all(math.isfinite(x) for x in dv[:len(knowns)]):
                exp = {ERROR}
            elif any(u not in good_unknowns for u in unknowns) or any(k not in good_knowns for k in knowns):
                exp = {ERROR}
            else:
                exp = {OK}
        out = (c_double * max(1, len(unknowns)))()
        s = self.call("fmi2GetDirectionalDerivative", exp, self.comp_arg(), None if null else arr(c_uint, unknowns),
                      len(unknowns), None if null else arr(c_uint, knowns), len(knowns),
                      None if null else arr(c_double, dv[:len(knowns)] or [0.0]), None if null else out)
        if s == OK and not absurd(m, self.ref) and self.ref.state != "inst":
            if not all(math.isfinite(out[i]) for i in range(len(unknowns))):
                raise Violation(f"non-finite directional derivative {list(out)}")

    # -- FMU states
    def a_get_state(self, reuse: bool, null: bool) -> None:
        exp = self.gate({"inst", "init", "step", "event", "cont", "term"})
        if null:
            self.call("fmi2GetFMUstate", exp or {ERROR}, self.comp_arg(), None)
            return
        if reuse and self.states:
            st, _ = self.states.pop()
        else:
            st = c_void_p()
        s = self.call("fmi2GetFMUstate", exp or {OK}, self.comp_arg(), byref(st))
        if s == OK:
            self.states.append((st, self.ref.copy()))
        elif st.value:
            self.states.append((st, self.states[-1][1] if self.states else self.ref.copy()))

    def a_set_state(self, index: int, null: bool) -> None:
        exp = self.gate({"inst", "init", "step", "event", "cont", "term"})
        if null or not self.states:
            self.call("fmi2SetFMUstate", exp or {ERROR}, self.comp_arg(), None)
            return
        st, snap = self.states[index % len(self.states)]
        if exp is None and snap.is_me != self.ref.is_me:
            exp = {ERROR}  # a CS state into an ME instance or the reverse
        s = self.call("fmi2SetFMUstate", exp or {OK}, self.comp_arg(), st)
        if s == OK:
            self.ref = snap.copy()

    def a_free_state(self, index: int, null: bool) -> None:
        exp = self.gate({"inst", "init", "step", "event", "cont", "term"})
        if null:
            self.call("fmi2FreeFMUstate", exp or {ERROR}, self.comp_arg(), None)
            return
        if not self.states:
            self.call("fmi2FreeFMUstate", exp or {OK}, self.comp_arg(), byref(c_void_p()))
            return
        i = index % len(self.states)
        st, _ = self.states[i]
        s = self.call("fmi2FreeFMUstate", exp or {OK}, self.comp_arg(), byref(st))
        if s == OK:
            if st.value:
                raise Violation("fmi2FreeFMUstate did not set the pointer to NULL")
            self.states.pop(i)

    def a_serialize(self, index: int, shrink: int) -> None:
        exp = self.gate({"inst", "init", "step", "event", "cont", "term"})
        if not self.states:
            size = c_size_t()
            self.call("fmi2SerializedFMUstateSize", exp or {ERROR}, self.comp_arg(), None, byref(size))
            return
        st, snap = self.states[index % len(self.states)]
        size = c_size_t()
        s = self.call("fmi2SerializedFMUstateSize", exp or {OK}, self.comp_arg(), st, byref(size))
        if s != OK:
            return
        n = max(0, size.value - shrink)
        buf = ctypes.create_string_buffer(max(1, n))
        s = self.call("fmi2SerializeFMUstate", {ERROR} if shrink > 0 else {OK}, self.comp_arg(), st, buf, n)
        if s == OK:
            self.blobs.append((buf.raw[:n], snap.copy()))

    def a_deserialize(self, index: int, mutation: str, arg: int, data: bytes) -> None:
        exp = self.gate({"inst", "init", "step", "event", "cont", "term"})
        if self.blobs:
            blob, snap = self.blobs[index % len(self.blobs)]
        else:
            blob, snap = data, None
        if mutation == "truncate":
            blob = blob[:arg % max(1, len(blob))]
        elif mutation == "extend":
            blob = blob + data[:1 + arg % 16] if data else blob + b"\0"
        elif mutation == "flip" and blob:
            i = arg % len(blob)
            blob = blob[:i] + bytes([blob[i] ^ (1 + arg % 255)]) + blob[i + 1:]
        elif mutation == "random":
            blob = (data * (1 + len(blob) // max(1, len(data))))[:len(blob)] if data else bytes(len(blob))
        valid = snap is not None and mutation == "none"
        into_existing = bool(self.states) and arg % 2 == 0
        st = self.states[-1][0] if into_existing else c_void_p()
        s = self.call("fmi2DeSerializeFMUstate", exp or ({OK} if valid else {ERROR}), self.comp_arg(),
                      ctypes.cast(ctypes.c_char_p(blob), BYTES), len(blob), byref(st))
        if s == OK:
            if into_existing:
                self.states[-1] = (st, snap.copy())
            else:
                self.states.append((st, snap.copy()))

    # -- Model Exchange
    def me_gate(self, states: set[str]) -> set[int] | None:
        exp = self.gate(states)
        if exp is None and not self.ref.is_me:
            return {ERROR}
        return exp

    def a_me(self, fname: str, arg: float, n_off: int, null: bool) -> None:
        m, ref = self.model, self.ref
        nx = len(m.states) + n_off
        if fname == "SetTime":
            exp = self.me_gate({"inst", "init", "event", "cont"}) or ({OK} if math.isfinite(arg) else {ERROR})
            s = self.call("fmi2SetTime", exp, self.comp_arg(), arg)
            if s == OK:
                ref.time = arg
        elif fname in ("EnterEventMode", "EnterContinuousTimeMode"):
            states = {"event", "cont"} if fname == "EnterEventMode" else {"event"}
            s = self.call(f"fmi2{fname}", self.me_gate(states) or {OK}, self.comp_arg())
            if s == OK:
                ref.state = "event" if fname == "EnterEventMode" else "cont"
        elif fname == "NewDiscreteStates":
            exp = self.me_gate({"event"}) or ({ERROR} if null else {OK})
            self.call("fmi2NewDiscreteStates", exp, self.comp_arg(), None if null else byref(EventInfo()))
        elif fname == "CompletedIntegratorStep":
            exp = self.me_gate({"cont"}) or ({ERROR} if null else {OK})
            a, b = c_int(), c_int()
            self.call("fmi2CompletedIntegratorStep", exp, self.comp_arg(), 1, None if null else byref(a),
                      None if null else byref(b))
        elif fname == "GetEventIndicators":
            ni = max(0, n_off)
            exp = self.me_gate({"init", "event", "cont", "term"})
            if exp == {ERROR} and self.ref is not None and not self.ref.is_me and self.ref.state in ("init", "term") \
                    and "event_indicators_on_cs" in KNOWN_DEVIATIONS:
                exp = {OK} if ni == 0 else {ERROR}
            exp = exp or ({OK} if ni == 0 else {ERROR})
            buf = None if null else (c_double * 4)()
            self.call("fmi2GetEventIndicators", exp, self.comp_arg(), buf, ni)
        else:  # the continuous-state arrays
            states = {"GetContinuousStates": {"init", "event", "cont", "term"},
                      "GetDerivatives": {"init", "event", "cont", "term"},
                      "GetNominalsOfContinuousStates": {"inst", "init", "step", "event", "cont", "term"},
                      "SetContinuousStates": {"event", "cont"}}[fname]
            exp = self.me_gate(states)
            buf = (c_double * max(1, nx + 2))()
            if fname == "SetContinuousStates" and exp is None:
                cur = (c_double * len(m.states))()
                self.call("fmi2GetContinuousStates", {OK}, self.comp, cur, len(m.states))
                for i in range(len(m.states)):
                    buf[i] = cur[i] + (arg if i < 6 else 0.0)  # moves position/velocity only
            if exp is None:
                exp = {ERROR} if (null and nx) or n_off != 0 else {OK}
                if fname == "SetContinuousStates" and not all(math.isfinite(buf[i]) for i in range(len(m.states))):
                    exp = {ERROR}
            s = self.call(f"fmi2{fname}", exp, self.comp_arg(), None if null else buf, max(0, nx))
            if s == OK and fname == "SetContinuousStates":
                ref.absurd_state = ref.absurd_state or any(abs(buf[i]) > ABSURD for i in range(len(m.states)))
            if s == OK and fname == "GetDerivatives" and not absurd(m, ref):
                if not all(math.isfinite(buf[i]) for i in range(nx)):
                    raise Violation(f"non-finite derivatives {list(buf)[:nx]}")

    def teardown(self) -> None:
        if self.comp is not None:
            self.a_free()


# ---- strategies ----------------------------------------------------------------------------------------

def strategies(model: Model):
    from hypothesis import strategies as st

    special = st.sampled_from([0.0, -0.0, NAN, INF, -INF, 1e308, -1e308, 5e-324, 1e-300, 1e200])
    value = st.one_of(st.floats(-1e3, 1e3, allow_nan=False), special)
    inputs, params = model.inputs, model.parameters
    pnames = {v: model.name[v] for v in params}

    def param_value(v):
        n = pnames[v]
        base = model.start[v]
        choices = [base, -1.0, 0.0, NAN, 1e308]
        if n in SAFE_VALUES:
            choices += sorted(SAFE_VALUES[n]) + [1e-9]
        elif n in INITIAL_STATE:
            return st.one_of(st.floats(-3.0, 3.0), st.sampled_from([0.0, 1e3, 1e200]))
        else:
            choices += [base * 0.5, base * 2.0, base * 10.0]
        return st.sampled_from(choices)

    any_vr = st.one_of(st.sampled_from(sorted(model.causality)), st.sampled_from([model.n_real_max + 1, 999, 2**32 - 1]))
    set_inputs = st.lists(st.tuples(st.sampled_from(inputs), value), min_size=1, max_size=7)
    set_params = st.sampled_from(params).flatmap(lambda v: st.tuples(st.just(v), param_value(v))).map(lambda t: [t])
    set_mixed = st.lists(st.tuples(any_vr, value), min_size=0, max_size=4)
    set_real = st.one_of(set_inputs, set_inputs, set_params, set_params, set_mixed).map(
        lambda pairs: ("set_real", tuple(v for v, _ in pairs), tuple(x for _, x in pairs), False, False))
    null_set = st.tuples(set_inputs, st.sampled_from(["vr", "value"])).map(
        lambda t: ("set_real", tuple(v for v, _ in t[0]), tuple(x for _, x in t[0]), t[1] == "vr", t[1] == "value"))
    h = st.one_of(st.sampled_from([0.01, 0.05, 0.1, 0.001]), st.floats(1e-4, 1.0),
                  st.sampled_from([0.0, -0.01, NAN, INF, -INF, 1e308, 1e9, 1e6, 1e-300, 3.0]))
    step = st.tuples(st.just("step"), st.sampled_from([0.0] * 8 + [1e-12, 0.5, -0.01, 1e-6]), h,
                     st.sampled_from(["ok"] * 9 + ["nan_t"]))
    cats = st.one_of(st.none(), st.lists(st.sampled_from(["logStatusWarning", "logStatusError", "logCalls",
                                                           "noSuchCategory", None, ""]), max_size=3).map(tuple))
    common = [  # (weight, strategy)
        (1, st.tuples(st.just("instantiate"), st.sampled_from(["cs"] * 6 + ["me"] * 3 + ["bad_guid", "empty_name",
                                                                                        "type7"]))),
        (1, st.just(("free",))),
        (1, st.tuples(st.just("foreign"), st.sampled_from(["DoStep", "GetReal", "Terminate", "Reset", "CancelStep"]))),
        (2, st.tuples(st.just("setup"), st.booleans(), st.sampled_from([1e-6, 1e-4, 0.0, -1.0, 2.0, NAN, 1e-9]),
                      st.sampled_from([0.0, 0.0, 1.5, -10.0, 1e300, NAN, INF]))),
        (3, st.just(("enter",))), (4, st.just(("exit",))),
        (1, st.just(("terminate",))), (1, st.just(("reset",))),
        (1, st.tuples(st.just("logging"), st.booleans(), cats)),
        (6, set_real), (1, null_set),
        (1, st.tuples(st.just("set_integer"), st.lists(st.sampled_from([1000, 1000, 1001, 1002, 1003, 0]), max_size=2).map(tuple),
                      st.lists(st.sampled_from([0, 1, 1, 7, -1]), min_size=2, max_size=2).map(tuple), st.booleans())),
        (2, st.tuples(st.just("get"), st.sampled_from(["Real", "Real", "Integer", "Boolean", "String"]),
                      st.lists(any_vr, max_size=4).map(tuple), st.booleans(), st.booleans()).map(
            lambda t: (t[0], t[1], t[2], t[3] and t[4], t[4] and not t[3]))),
        (1, st.tuples(st.just("set_other"), st.sampled_from(["Boolean", "String"]),
                      st.lists(any_vr, max_size=2).map(tuple))),
        (10, step),
        (2, st.tuples(st.just("status"), st.sampled_from(["Real", "Boolean", "Status", "Integer", "String"]),
                      st.sampled_from([0, 1, 2, 3, 4, 99]), st.booleans())),
        (1, st.tuples(st.just("unsupported"), st.sampled_from(["SetRealInputDerivatives", "GetRealOutputDerivatives",
                                                                "CancelStep"]))),
        (2, st.tuples(st.just("directional"), st.lists(any_vr, max_size=3).map(tuple),
                      st.lists(any_vr, max_size=3).map(tuple), st.lists(value, min_size=3, max_size=3).map(tuple),
                      st.booleans())),
        (2, st.tuples(st.just("get_state"), st.booleans(), st.sampled_from([False] * 5 + [True]))),
        (2, st.tuples(st.just("set_state"), st.integers(0, 7), st.sampled_from([False] * 5 + [True]))),
        (1, st.tuples(st.just("free_state"), st.integers(0, 7), st.sampled_from([False] * 5 + [True]))),
        (2, st.tuples(st.just("serialize"), st.integers(0, 7), st.sampled_from([0] * 5 + [1, 8, 10**6]))),
        (2, st.tuples(st.just("deserialize"), st.integers(0, 7),
                      st.sampled_from(["none", "none", "truncate", "extend", "flip", "flip", "random"]),
                      st.integers(0, 10**6), st.binary(max_size=64))),
    ]
    actions = [strat for w, strat in common for _ in range(w)]  # sampled uniformly: weight = repetitions
    if model.has_me:
        me_fn = st.sampled_from(["SetTime", "EnterEventMode", "EnterContinuousTimeMode", "NewDiscreteStates",
                                 "CompletedIntegratorStep", "GetEventIndicators", "GetContinuousStates",
                                 "GetDerivatives", "GetNominalsOfContinuousStates", "SetContinuousStates"])
        me = st.tuples(st.just("me"), me_fn, st.one_of(st.floats(-2.0, 2.0), special),
                       st.sampled_from([0] * 6 + [-1, 1, 5]), st.sampled_from([False] * 5 + [True]))
        actions += [me] * 6
    # sequences start with an instantiation most of the time, then anything
    start = st.sampled_from([[("instantiate", "cs")]] * 4 + [[("instantiate", "me")]] * 2 + [[]])
    good_prefix = st.sampled_from([[]] + [[("setup", False, 0.0, 0.0), ("enter",), ("exit",)]] * 3)
    return st.tuples(start, good_prefix, st.lists(st.sampled_from(actions).flatmap(lambda a: a), min_size=5, max_size=60)).map(
        lambda t: t[0] + t[1] + t[2])


# ---- the inner run (a subprocess of the test) ---------------------------------------------------------------

def inner(args: argparse.Namespace) -> int:
    import faulthandler

    from hypothesis import HealthCheck, Phase, given, seed, settings

    faulthandler.enable()
    work = Path(tempfile.mkdtemp(prefix="fuzz-fmi-"))
    if args.fmu:
        with zipfile.ZipFile(args.fmu) as z:
            z.extractall(work)
        directory = work
    else:
        directory = Path(args.dir)
    model = load_model(directory)
    slowest = SlowestCall()
    api = Api(model, slowest)
    stats: Counter = Counter()
    last = Path(args.last_example) if args.last_example else work / "fuzz_last_example.txt"
    examples = [0]

    @settings(max_examples=args.examples, deadline=None, derandomize=args.seed is None, database=None,
              suppress_health_check=list(HealthCheck), phases=[Phase.generate, Phase.shrink] if args.shrink
              else [Phase.generate], print_blob=True)
    @given(strategies(model))
    def run(actions):
        examples[0] += 1
        last.write_text("\n".join(repr(a) for a in actions) + "\n")
        h = Harness(model, api, stats)
        try:
            for a in actions:
                h.do(a)
        finally:
            h.teardown()

    if args.seed is not None:
        run = seed(args.seed)(run)
    try:
        run()
    finally:
        calls = sum(v for k, v in stats.items() if k.count(":") == 1)
        print(f"fuzz: {examples[0]} examples, {calls} checked FMI calls, ME {'on' if model.has_me else 'off'}, "
              f"seed {args.seed if args.seed is not None else 'derandomized'}")
        by_status = Counter()
        for k, v in stats.items():
            if k.count(":") == 1:
                by_status[{"0": "OK", "1": "Warning", "2": "Discard", "3": "Error"}.get(k.split(":")[1], "?")] += v
        print("fuzz: statuses", dict(by_status))
        print("fuzz: functions", len({k.split(":")[0] for k in stats if ":" in k}))
        print("fuzz: actions by state", {k[6:]: v for k, v in stats.items() if k.startswith("state=")})
        print(f"fuzz: slowest call {slowest.seconds:.6f} s: {slowest.what}")
    return 0


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description="fuzz the TailSitter FMI API")
    ap.add_argument("--fmu", help="an .fmu file (extracted to a temp dir)")
    ap.add_argument("--dir", help="an extracted FMU directory")
    ap.add_argument("--examples", type=int, default=150)
    ap.add_argument("--seed", type=int, default=None, help="random seed (default: derandomized)")
    ap.add_argument("--shrink", action="store_true", help="shrink a failing example (slower)")
    ap.add_argument("--last-example", help="file receiving the example being run (for crashes)")
    args = ap.parse_args(argv)
    sys.path.insert(0, str(ROOT))
    return inner(args)


if __name__ == "__main__":
    sys.exit(main())


# ---- the pytest side -----------------------------------------------------------------------------------------

def test_fuzz_fmi_api_in_a_subprocess(unpacked, tmp_path) -> None:
    long_mode = os.environ.get("FUZZ_LONG") == "1"
    n = int(os.environ.get("FUZZ_EXAMPLES", "5000" if long_mode else "300"))
    seed_env = os.environ.get("FUZZ_SEED")
    cmd = [sys.executable, str(Path(__file__).resolve()), "--dir", unpacked.directory, "--examples", str(n),
           "--last-example", str(tmp_path / "last_example.txt"), "--shrink"]
    if long_mode or seed_env:
        cmd += ["--seed", seed_env or str(int.from_bytes(os.urandom(4), "little"))]
    proc = subprocess.run(cmd, capture_output=True, text=True, cwd=ROOT, timeout=3600 if long_mode else 600)
    print(proc.stdout[-3000:])
    if proc.returncode != 0:
        last = tmp_path / "last_example.txt"
        example = last.read_text() if last.exists() else "(none)"
        raise AssertionError(f"fuzz run {' '.join(map(str, cmd))} exited {proc.returncode} "
                             f"({'crash: signal ' + str(-proc.returncode) if proc.returncode < 0 else 'violation'})\n"
                             f"last example:\n{example}\nstdout:\n{proc.stdout[-4000:]}\nstderr:\n{proc.stderr[-8000:]}")
    assert "examples" in proc.stdout
    assert_slowest_call_within_bound(proc.stdout)


def assert_slowest_call_within_bound(stdout: str) -> None:
    import re

    m = re.search(r"slowest call ([0-9.]+) s: (.*)", stdout)
    assert m, "the fuzz run did not report its slowest call"
    assert float(m.group(1)) < SLOWEST_CALL_BOUND, (f"an FMI call took {float(m.group(1)):.3f} s (bound "
                                                     f"{SLOWEST_CALL_BOUND} s): {m.group(2)}")


# ---- regression tests of the deviations the fuzzer found (fixed in fmu_src) -------------------------

def _instance(unpacked, **params):
    from tailsitter_fmu.simulation import Instance

    return Instance(unpacked, params=params)


def test_adaptive_solver_leaves_no_end_of_interval_sliver(unpacked) -> None:
    """Was: an unclipped step ended 1.07e-13 s before t = 11 and the sliver failed the underflow guard."""
    inst = _instance(unpacked)
    try:
        inst.step(1.0)
        inst.step(5.0)
        inst.step(5.0)
        assert inst.slave.getRealStatus(2) == 11.0   # fmi2LastSuccessfulTime
    finally:
        inst.close()


def test_event_indicators_refused_on_a_cs_instance(unpacked) -> None:
    from fmpy.fmi2 import FMU2Slave

    from tailsitter_fmu.simulation import make_callbacks

    log: list = []
    s = FMU2Slave(guid=unpacked.guid, unzipDirectory=unpacked.directory, modelIdentifier="TailSitter",
                  instanceName="cs")
    s.instantiate(callbacks=make_callbacks(log))
    s.setupExperiment()
    s.enterInitializationMode()
    f = getattr(s.dll, "fmi2GetEventIndicators")
    f.argtypes, f.restype = [c_void_p, DBL, c_size_t], c_int
    try:
        assert f(s.component, None, 0) == ERROR
        assert "only for Model Exchange instances" in log[-1][2]
    finally:
        s.freeInstance()


def test_absurd_wind_is_refused_and_non_finite_outputs_are_never_returned(unpacked) -> None:
    import numpy as np

    from tailsitter_fmu.simulation import FMUError
    from tailsitter_fmu.variables import OUTPUTS

    inst = _instance(unpacked)
    try:
        with pytest.raises(FMUError, match="wind_n = 1e[+]200 rejected: beyond"):
            inst.set(wind_n=1e200)
        inst.set(wind_n=999.0)   # within the limit: accepted, outputs finite
        assert np.isfinite(inst.get(OUTPUTS)).all()
    finally:
        inst.close()
    with pytest.raises(FMUError, match="u0 = 1e[+]?308 is beyond"):
        _instance(unpacked, u0=1e308)
    # a vehicle parameter that passes every check but makes the outputs overflow: refused on read
    inst = _instance(unpacked, wing_area=1e300, rho=1e300)
    try:
        inst.set(wind_n=10.0)
        with pytest.raises(FMUError, match="is not finite"):
            inst.get(["F_x"])
    finally:
        inst.close()


@pytest.mark.parametrize("fmi", [2, 3])
@pytest.mark.parametrize("solver, hmax_name, hmax", [(0, "max_step", 0.02), (1, "fixed_step", 1e-3)])
def test_a_step_beyond_the_internal_step_budget_is_refused_at_once(fmi: int, solver: int, hmax_name: str,
                                                                   hmax: float, fmu_path, fmu3_path,
                                                                   tmp_path) -> None:
    """Was: fmi2DoStep(t, 1e9) ran the adaptive solver's 1e6 internal steps (2-9 s) before refusing.
    A step that needs more than STEP_BUDGET steps of at most max_step / fixed_step is refused at once,
    in FMI 2.0 and 3.0, with the same "too many internal steps" message (naming the budget); the
    instance keeps its time and state and steps on."""
    from fmpy import extract, read_model_description
    from fmpy.fmi2 import FMU2Slave
    from fmpy.fmi3 import FMU3Slave

    path = fmu_path if fmi == 2 else fmu3_path
    md = read_model_description(str(path))
    vr = {v.name: v.valueReference for v in md.modelVariables}
    log: list[str] = []
    if fmi == 2:
        from tailsitter_fmu.simulation import make_callbacks

        raw: list = []
        s = FMU2Slave(guid=md.guid, unzipDirectory=extract(str(path), str(tmp_path / "u")),
                      modelIdentifier="TailSitter", instanceName="big")
        s.instantiate(callbacks=make_callbacks(raw))
        s.setupExperiment(startTime=0.0)
        s.enterInitializationMode()
        s.setInteger([vr["solver"]], [solver])
        s.exitInitializationMode()
        messages = lambda: [m for _, _, m in raw]  # noqa: E731
        get_pos = lambda: s.getReal([vr["pos_d"], vr["pitch"]])  # noqa: E731
    else:
        s = FMU3Slave(guid=md.instantiationToken, unzipDirectory=extract(str(path), str(tmp_path / "u")),
                      modelIdentifier="TailSitter", instanceName="big")
        s.instantiate(logMessage=lambda env, status, cat, msg: log.append(msg.decode()))
        s.enterInitializationMode(startTime=0.0)
        s.setInt32([vr["solver"]], [solver])
        s.exitInitializationMode()
        messages = lambda: log  # noqa: E731
        get_pos = lambda: s.getFloat64([vr["pos_d"], vr["pitch"]])  # noqa: E731
    try:
        s.doStep(0.0, 0.01)
        before = list(get_pos())
        for h in (1e9, 1e308, STEP_BUDGET * hmax * 1.01):
            t0 = time.thread_time()   # CPU time: the machine's other work does not count
            with pytest.raises(Exception, match="status 3"):
                s.doStep(0.01, h)
            took = time.thread_time() - t0
            assert took < SLOWEST_CALL_BOUND, f"doStep(0.01, {h:g}) took {took:.3f} s before refusing"
            msg = messages()[-1]
            assert "too many internal steps" in msg and f"{hmax_name} = {hmax:g} s" in msg, msg
            assert f"budget of {STEP_BUDGET}" in msg, msg
            assert list(get_pos()) == before   # the state is left at the start of the step
        s.doStep(0.01, 0.01)   # and the instance steps on from there
        assert all(math.isfinite(x) for x in get_pos())
    finally:
        s.terminate()
        s.freeInstance()
