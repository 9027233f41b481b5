"""Fuzzing the controller FMU's FMI 2.0 C API through ctypes, with hypothesis (as
tests/test_fuzz_fmi.py does for the plant): random call sequences with random arguments (illegal
orders, unknown value references, outputs set, NaN/inf/1e308 inputs, bad steps and communication
points, the profile parameter out of range, FMU states got, set, serialized and deserialized from
corrupted blobs, reset, terminate) and instantiations with corrupted data files, checked against a
small reference model of the state machine:

* the statuses are the ones the model predicts (a step after absurd but finite inputs may fail:
  the law refuses to produce a non-finite command, and keeps its state);
* every fmi2Error comes with a log line; a refused data file is named in it;
* outputs read back finite whenever the call succeeds; nothing crashes;
* no single call takes longer than test_fuzz_fmi.SLOWEST_CALL_BOUND (its slowest call is printed).

The test runs this file as a script in a subprocess (a crash would kill pytest); 250 derandomized
examples in CI, ``FUZZ_EXAMPLES=n`` for more; ``python tests/test_fuzz_controller.py --fmu X.fmu``.
"""

from __future__ import annotations

import argparse
import ctypes
import math
import os
import subprocess
import sys
import tempfile
import zipfile
from ctypes import POINTER, byref, c_char, c_char_p, c_double, c_int, c_size_t, c_uint, c_void_p
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
OK, WARNING, ERROR = 0, 1, 3


def run_fuzz(fmu: Path, examples: int, seed: int | None) -> int:
    sys.path.insert(0, str(ROOT))
    sys.path.insert(0, str(ROOT / "tests"))
    from test_fuzz_fmi import SlowestCall   # the timing of every call, as for the plant
    from hypothesis import HealthCheck, given, settings, strategies as st
    from fmpy import read_model_description

    work = Path(tempfile.mkdtemp(prefix="fuzz-ctl-"))
    with zipfile.ZipFile(fmu) as z:
        z.extractall(work / "fmu")
    md = read_model_description(str(work / "fmu" / "modelDescription.xml"))
    lib = ctypes.CDLL(str(work / "fmu" / "binaries" / "linux64" / "TailSitterController.so"))
    sig = {"fmi2Instantiate": (c_void_p, [c_char_p, c_int, c_char_p, c_char_p, c_void_p, c_int, c_int]),
           "fmi2FreeInstance": (None, [c_void_p]),
           "fmi2SetupExperiment": (c_int, [c_void_p, c_int, c_double, c_double, c_int, c_double]),
           "fmi2EnterInitializationMode": (c_int, [c_void_p]), "fmi2ExitInitializationMode": (c_int, [c_void_p]),
           "fmi2Terminate": (c_int, [c_void_p]), "fmi2Reset": (c_int, [c_void_p]),
           "fmi2GetReal": (c_int, [c_void_p, POINTER(c_uint), c_size_t, POINTER(c_double)]),
           "fmi2SetReal": (c_int, [c_void_p, POINTER(c_uint), c_size_t, POINTER(c_double)]),
           "fmi2GetInteger": (c_int, [c_void_p, POINTER(c_uint), c_size_t, POINTER(c_int)]),
           "fmi2SetInteger": (c_int, [c_void_p, POINTER(c_uint), c_size_t, POINTER(c_int)]),
           "fmi2DoStep": (c_int, [c_void_p, c_double, c_double, c_int]),
           "fmi2GetFMUstate": (c_int, [c_void_p, POINTER(c_void_p)]), "fmi2SetFMUstate": (c_int, [c_void_p, c_void_p]),
           "fmi2FreeFMUstate": (c_int, [c_void_p, POINTER(c_void_p)]),
           "fmi2SerializedFMUstateSize": (c_int, [c_void_p, c_void_p, POINTER(c_size_t)]),
           "fmi2SerializeFMUstate": (c_int, [c_void_p, c_void_p, POINTER(c_char), c_size_t]),
           "fmi2DeSerializeFMUstate": (c_int, [c_void_p, POINTER(c_char), c_size_t, POINTER(c_void_p)]),
           "fmi2GetDirectionalDerivative": (c_int, [c_void_p, POINTER(c_uint), c_size_t, POINTER(c_uint), c_size_t,
                                                    POINTER(c_double), POINTER(c_double)])}
    F = {}
    slowest = SlowestCall()
    for name, (res, args) in sig.items():
        f = getattr(lib, name)
        f.restype, f.argtypes = res, args
        F[name[4:]] = slowest.wrap(name, f)
    reals = {v.valueReference: v.causality for v in md.modelVariables if v.type == "Real"}
    inputs = [vr for vr, c in reals.items() if c == "input"]
    outputs = [vr for vr, c in reals.items() if c == "output"]
    profile_vr = next(v.valueReference for v in md.modelVariables if v.name == "profile")
    data = (work / "fmu" / "resources" / "controller.dat").read_bytes()
    from tailsitter_fmu.simulation import make_callbacks

    entries: list[tuple[int, str, str]] = []
    cb = make_callbacks(entries)   # FMPy's proxy formats the "%s" messages

    class Log:   # (status, message bytes) view of the entries
        def __len__(self) -> int:
            return len(entries)

        def __getitem__(self, k):
            return [(st_, m.encode()) for st_, _, m in entries[k]]

    log = Log()
    res_ok = work / "ok"
    res_ok.mkdir()
    (res_ok / "controller.dat").write_bytes(data)
    guid = md.guid.encode()
    values = st.sampled_from([0.0, 1.0, -1.0, 0.5, 12.0, 1e-300, 1e308, -1e308, math.nan, math.inf, -math.inf])
    op = st.one_of(
        st.tuples(st.just("set_real"), st.integers(0, max(reals) + 3), values),
        st.tuples(st.just("set_profile"), st.integers(-3, 7)),
        st.tuples(st.just("enter")), st.tuples(st.just("exit")), st.tuples(st.just("setup")),
        st.tuples(st.just("step"), st.sampled_from([0.01, 0.02, 0.001, 0.0, -0.01, math.nan, 1e6, 1e9, 1e308]),
                  st.booleans()),
        st.tuples(st.just("get")), st.tuples(st.just("state"), st.integers(0, 3)),
        st.tuples(st.just("reset")), st.tuples(st.just("terminate")), st.tuples(st.just("derivative")))
    corrupt = st.one_of(st.just(None), st.tuples(st.just("cut"), st.integers(0, len(data) - 1)),
                        st.tuples(st.just("flip"), st.integers(0, len(data) - 1), st.integers(0, 7)),
                        st.tuples(st.just("junk"), st.binary(max_size=64)))
    counter = {"n": 0}

    def expect(cond: bool, what: str) -> None:
        if not cond:
            raise AssertionError(what)

    def error_logged(before: int) -> None:
        expect(any(s >= ERROR for s, _ in log[before:]), "an fmi2Error without a log line")

    @settings(max_examples=examples, deadline=None, derandomize=seed is None, database=None,
              suppress_health_check=list(HealthCheck))
    @given(st.lists(op, max_size=25), corrupt)
    def check(ops, bad) -> None:
        counter["n"] += 1
        (work / "last_example.txt").write_text(repr((ops, bad)))
        if bad is not None:   # a corrupted data file: the instantiation is refused, naming the file
            d = work / f"bad{counter['n']}"
            d.mkdir()
            blob = (data[:bad[1]] if bad[0] == "cut" else
                    data[:bad[1]] + bytes([data[bad[1]] ^ (1 << bad[2])]) + data[bad[1] + 1:] if bad[0] == "flip"
                    else bad[1])
            (d / "controller.dat").write_bytes(blob)
            n = len(log)
            c = F["Instantiate"](b"c", 1, guid, (d.as_uri() + "/").encode(), byref(cb), 0, 0)
            expect(not c, "a corrupted data file was accepted")
            expect(any(b"controller.dat" in m for _, m in log[n:]), "the refusal does not name the file")
        c = F["Instantiate"](b"c", 1, guid, (res_ok.as_uri() + "/").encode(), byref(cb), 0, 0)
        expect(bool(c), "instantiation with the good data file failed")
        state, t, profile, absurd, states = "inst", 0.0, 1, False, []
        try:
            for o in ops:
                n, rc = len(log), OK
                if o[0] == "set_real":
                    vr, v = o[1], o[2]
                    rc = F["SetReal"](c, (c_uint * 1)(vr), 1, (c_double * 1)(v))
                    ok = state in ("inst", "init", "step") and reals.get(vr) == "input" and math.isfinite(v)
                    expect(rc == (OK if ok else ERROR), f"SetReal({vr}, {v}) in {state}: {rc}")
                    absurd |= ok and abs(v) > 1e100
                elif o[0] == "set_profile":
                    rc = F["SetInteger"](c, (c_uint * 1)(profile_vr), 1, (c_int * 1)(o[1]))
                    ok = state in ("inst", "init")
                    expect(rc == (OK if ok else ERROR), f"SetInteger(profile) in {state}: {rc}")
                    profile = o[1] if ok else profile
                elif o[0] == "setup":
                    rc = F["SetupExperiment"](c, 0, 0.0, 0.0, 0, 0.0)
                    expect(rc == (OK if state == "inst" else ERROR), f"setup in {state}")
                    t = 0.0 if rc == OK else t
                elif o[0] == "enter":
                    rc = F["EnterInitializationMode"](c)
                    expect(rc == (OK if state == "inst" else ERROR), f"enter in {state}")
                    state = "init" if rc == OK else state
                elif o[0] == "exit":
                    rc = F["ExitInitializationMode"](c)
                    ok = state == "init" and 0 <= profile <= 4
                    expect(rc == (OK if ok else ERROR), f"exit in {state} with profile {profile}: {rc}")
                    state = "step" if ok else state
                elif o[0] == "step":
                    h, at_t = o[1], o[2]
                    rc = F["DoStep"](c, t if at_t else t + 0.5, h, 1)
                    if state != "step" or not at_t or not (math.isfinite(h) and h > 0):
                        expect(rc == ERROR, f"DoStep(h = {h}, at t: {at_t}) in {state}: {rc}")
                    else:
                        expect(rc == OK or (absurd and rc == ERROR), f"DoStep(h = {h}): {rc}")
                        t = t + h if rc == OK else t
                elif o[0] == "get":
                    out = (c_double * len(outputs))()
                    rc = F["GetReal"](c, (c_uint * len(outputs))(*outputs), len(outputs), out)
                    if state in ("init", "step", "term"):
                        expect(rc == OK or absurd, f"GetReal in {state}: {rc}")
                    if rc == OK:
                        expect(all(math.isfinite(x) for x in out), "a non-finite output")
                elif o[0] == "state":
                    k = o[1]
                    if k == 0:
                        s = c_void_p()
                        rc = F["GetFMUstate"](c, byref(s))
                        expect(rc == OK, f"GetFMUstate in {state}")
                        states.append((s, (state, t, profile, absurd)))
                    elif k == 1 and states:
                        rc = F["SetFMUstate"](c, states[-1][0])
                        expect(rc == OK, "SetFMUstate of our own state")
                        state, t, profile, absurd = states[-1][1]
                    elif k == 2 and states:
                        size = c_size_t()
                        expect(F["SerializedFMUstateSize"](c, states[-1][0], byref(size)) == OK, "state size")
                        buf = (c_char * size.value)()
                        expect(F["SerializeFMUstate"](c, states[-1][0], buf, size.value) == OK, "serialize")
                        raw = bytearray(buf.raw)
                        raw[len(raw) // 3] ^= 0x20
                        s2 = c_void_p()
                        rc = F["DeSerializeFMUstate"](c, (c_char * len(raw)).from_buffer(raw), len(raw), byref(s2))
                        expect(rc == ERROR, "a corrupted serialized state was accepted")
                    elif k == 3 and states:
                        expect(F["FreeFMUstate"](c, byref(states.pop()[0])) == OK, "FreeFMUstate")
                elif o[0] == "reset":
                    expect(F["Reset"](c) == OK, "reset")
                    state, t, profile, absurd = "inst", 0.0, 1, False
                elif o[0] == "terminate":
                    rc = F["Terminate"](c)
                    expect(rc == (OK if state in ("init", "step") else ERROR), f"terminate in {state}: {rc}")
                    state = "term" if rc == OK else state
                elif o[0] == "derivative":
                    one = (c_uint * 1)(outputs[0])
                    rc = F["GetDirectionalDerivative"](c, one, 1, (c_uint * 1)(inputs[0]), 1, (c_double * 1)(1.0),
                                                       (c_double * 1)())
                    expect(rc == ERROR, "the controller provides no derivatives")
                if rc == ERROR:
                    error_logged(n)
        finally:
            F["FreeInstance"](c)   # frees outstanding states too

    check()
    print(f"{counter['n']} examples, {len(log)} log lines: clean")
    print(f"fuzz: slowest call {slowest.seconds:.6f} s: {slowest.what}")
    return 0


def test_fuzz_the_controller_api(fmu_path: Path) -> None:
    ctl = fmu_path.with_name("TailSitterController.fmu")
    n = os.environ.get("FUZZ_EXAMPLES", "250")
    proc = subprocess.run([sys.executable, __file__, "--fmu", str(ctl), "--examples", n], capture_output=True,
                          text=True, timeout=900, cwd=ROOT)
    assert proc.returncode == 0, proc.stdout[-3000:] + proc.stderr[-5000:]
    assert "clean" in proc.stdout
    sys.path.insert(0, str(Path(__file__).parent))
    from test_fuzz_fmi import assert_slowest_call_within_bound   # the same bound as the plant's calls

    assert_slowest_call_within_bound(proc.stdout)


if __name__ == "__main__":
    ap = argparse.ArgumentParser()
    ap.add_argument("--fmu", type=Path, required=True)
    ap.add_argument("--examples", type=int, default=250)
    ap.add_argument("--seed", type=int, default=None)
    a = ap.parse_args()
    sys.exit(run_fuzz(a.fmu, a.examples, a.seed))
