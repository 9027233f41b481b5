"""The FMI 3.0 FMU (dist/TailSitter-fmi3.fmu): the same model, variable table and behaviour as the
2.0 one, in FMI 3.0 terms: validated by FMPy, simulated by FMPy in Co-Simulation and Model Exchange
(equal to the 2.0 FMU to 1e-12), FMU state get/set/serialise, directional and adjoint derivatives,
parameter checks and log lines, sources that rebuild."""

from __future__ import annotations

import ctypes
import math
import shutil
import subprocess
import sys
import zipfile
import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np
import pytest
from fmpy import read_model_description, simulate_fmu
from fmpy.fmi3 import FMU3Model, FMU3Slave
from fmpy.validation import validate_fmu

sys.path.insert(0, str(Path(__file__).parent))
from flight_cases import CASES, STEP, STOP, worst_difference  # noqa: E402

from tailsitter_fmu import variables as V  # noqa: E402

ROOT = Path(__file__).resolve().parent.parent
TIME_VR = V.INTEGER_VR_BASE - 1


def test_fmpy_validates_both_fmus(fmu_path: Path, fmu3_path: Path) -> None:
    assert validate_fmu(str(fmu3_path)) == []
    assert validate_fmu(str(fmu_path)) == []


def test_model_description_is_the_variable_table(fmu3_path: Path) -> None:
    md = read_model_description(str(fmu3_path))
    assert md.fmiVersion == "3.0" and md.instantiationToken
    by_name = {v.name: v for v in md.modelVariables}
    assert set(by_name) == {v.name for v in V.VARIABLES} | {"time"}
    t = by_name["time"]
    assert (t.causality, t.valueReference, t.type) == ("independent", TIME_VR, "Float64")
    for v in V.VARIABLES:
        mv = by_name[v.name]
        assert mv.valueReference == v.vr and mv.causality == v.causality, v.name
        assert mv.type == {"Real": "Float64", "Integer": "Int32"}[v.type], v.name
        assert mv.variability == v.variability, v.name
        if v.type == "Real" and v.unit:
            assert mv.declaredType.unit == v.unit, v.name
            assert (mv.declaredType.displayUnit or "") == v.display_unit, v.name
        if v.causality in ("input", "parameter"):
            assert float(mv.start) == v.start, v.name
        if v.derivative_of:
            assert mv.derivative is by_name[v.derivative_of], v.name
    deps = {u.variable.name: {d.name for d in u.dependencies} for u in md.outputs}
    assert deps == {n: set(V.DEPENDENCIES[n]) for n in V.OUTPUTS}
    der = {u.variable.name: {d.name for d in u.dependencies} for u in md.derivatives}
    assert list(der) == list(V.DERIVATIVES) and der == {n: set(V.DEPENDENCIES[n]) for n in V.DERIVATIVES}
    assert {u.variable.name for u in md.initialUnknowns} == set(V.OUTPUTS) | set(V.DERIVATIVES) | set(V.STATES)
    root = ET.fromstring(zipfile.ZipFile(fmu3_path).read("modelDescription.xml"))
    for tag in ("CoSimulation", "ModelExchange"):   # (read raw: FMPy 0.3.32 reads FMI 2's attribute name)
        cap = root.find(tag).attrib
        for flag in ("canGetAndSetFMUState", "canSerializeFMUState", "providesDirectionalDerivatives",
                     "providesAdjointDerivatives"):
            assert cap[flag] == "true", (tag, flag)
    assert md.coSimulation.canHandleVariableCommunicationStepSize and not md.coSimulation.hasEventMode
    assert md.numberOfContinuousStates == len(V.STATES)
    assert {c.name for c in md.logCategories} == {"logStatusWarning", "logStatusError", "logCalls"}


@pytest.mark.parametrize("case", sorted(CASES))
def test_fmpy_simulates_fmi3_like_fmi2_in_cs_and_me(fmu_path: Path, fmu3_path: Path, case: str) -> None:
    runs = [("CoSimulation", 0), ("CoSimulation", 1), ("ModelExchange", 0)]
    for fmi_type, solver in runs:
        kw = dict(fmi_type=fmi_type, stop_time=STOP, output_interval=STEP, start_values={**CASES[case], "solver": solver})
        if fmi_type == "ModelExchange":
            kw.update(solver="CVode", relative_tolerance=1e-8)
        r2 = simulate_fmu(str(fmu_path), **kw)
        r3 = simulate_fmu(str(fmu3_path), **kw)
        np.testing.assert_array_equal(r2["time"], r3["time"])
        assert worst_difference(r2, r3) <= 1e-12, (case, fmi_type, solver)
        if case == "tumble":
            assert np.ptp(r3["roll"]) > 3.0 and np.ptp(r3["pitch"]) > 1.0, "the manoeuvre must tumble"
        if case == "hover":
            assert np.max(np.abs(r3["pos_d"])) < 1e-9


def _slave(fmu3_path: Path, tmp_path: Path, log: list, name: str = "s") -> FMU3Slave:
    d = tmp_path / f"u-{name}"
    if not d.exists():
        with zipfile.ZipFile(fmu3_path) as z:
            z.extractall(d)
    md = read_model_description(str(d / "modelDescription.xml"))
    s = FMU3Slave(guid=md.instantiationToken, unzipDirectory=str(d), modelIdentifier="TailSitter", instanceName=name)

    def logger(env, status, category, message):
        log.append((status, category.decode(), message.decode()))

    s.instantiate(logMessage=logger)
    return s


def _set(s, **values) -> None:
    for k, v in values.items():
        if V.BY_NAME[k].type == "Integer":
            s.setInt32([V.BY_NAME[k].vr], [int(v)])
        else:
            s.setFloat64([V.BY_NAME[k].vr], [float(v)])


OUT_VR = [V.BY_NAME[n].vr for n in V.OUTPUTS]


def test_fmu_state_serialised_continues_bitwise_in_another_instance(fmu3_path: Path, tmp_path: Path) -> None:
    log: list = []
    a, b = _slave(fmu3_path, tmp_path, log, "a"), _slave(fmu3_path, tmp_path, log, "b")
    try:
        for s in (a, b):
            _set(s, **{k: v for k, v in CASES["tumble"].items() if V.BY_NAME[k].causality == "parameter"})
            s.enterInitializationMode()
            s.exitInitializationMode()
        _set(a, **{k: v for k, v in CASES["tumble"].items() if V.BY_NAME[k].causality == "input"})
        t = 0.0
        for h in (0.05, 0.02, 0.1, 0.03):   # variable communication steps
            a.doStep(t, h)
            t += h
        blob = a.serializeFMUState(a.getFMUState())
        ref = []
        for _ in range(10):
            assert a.doStep(t, 0.05)[3] == pytest.approx(t + 0.05, abs=0)
            t += 0.05
            ref.append(a.getFloat64(OUT_VR))
        st = b.deserializeFMUState(blob)
        b.setFMUState(st)
        t = 0.2
        got = []
        for _ in range(10):
            b.doStep(t, 0.05)
            t += 0.05
            got.append(b.getFloat64(OUT_VR))
        assert np.array_equal(np.array(ref), np.array(got))
        bad = bytearray(blob)
        bad[100] ^= 1
        with pytest.raises(Exception):
            b.deserializeFMUState(bytes(bad))
        assert "fmi3DeserializeFMUState: checksum mismatch" in log[-1][2]
    finally:
        for s in (a, b):
            s.terminate()
            s.freeInstance()


def test_directional_and_adjoint_derivatives_are_the_fmi2_jacobian(fmu3_path: Path, unpacked, tmp_path: Path) -> None:
    from fmpy.fmi2 import FMU2Model

    from tailsitter_fmu.simulation import make_callbacks

    start = {k: v for k, v in CASES["tumble"].items()}
    knowns = list(V.STATES) + list(V.INPUTS)
    unknowns = list(V.DERIVATIVES) + [o for o in V.OUTPUTS if o not in V.STATES]
    kv, uv = [V.BY_NAME[k].vr for k in knowns], [V.BY_NAME[u].vr for u in unknowns]
    d = tmp_path / "me3"
    with zipfile.ZipFile(fmu3_path) as z:
        z.extractall(d)
    md = read_model_description(str(d / "modelDescription.xml"))
    m3 = FMU3Model(guid=md.instantiationToken, unzipDirectory=str(d), modelIdentifier="TailSitter", instanceName="m3")
    m3.instantiate()
    _set(m3, **start)
    m3.enterInitializationMode()
    m3.exitInitializationMode()
    m2 = FMU2Model(guid=unpacked.guid, unzipDirectory=unpacked.directory, modelIdentifier="TailSitter",
                   instanceName="m2")
    m2.instantiate(callbacks=make_callbacks([]))
    m2.setupExperiment()
    m2.enterInitializationMode()
    m2.setReal([V.BY_NAME[k].vr for k in start], list(start.values()))
    m2.exitInitializationMode()
    try:
        eye = np.eye(len(kv))
        J3 = np.array([m3.getDirectionalDerivative(uv, kv, list(eye[j])) for j in range(len(kv))]).T
        J2 = np.array([m2.getDirectionalDerivative(uv, kv, list(eye[j])) for j in range(len(kv))]).T
        np.testing.assert_array_equal(J3, J2)
        assert np.count_nonzero(J3) > 100
        rows = np.array([m3.getAdjointDerivative(uv, kv, list(np.eye(len(uv))[i]), len(kv)) for i in range(len(uv))])
        np.testing.assert_allclose(rows, J3, rtol=1e-13, atol=1e-13 * np.max(np.abs(J3)))
        rng = np.random.default_rng(7)
        v, w = rng.normal(size=len(kv)), rng.normal(size=len(uv))
        jv = np.array(m3.getDirectionalDerivative(uv, kv, list(v)))
        jtw = np.array(m3.getAdjointDerivative(uv, kv, list(w), len(kv)))
        assert abs(w @ jv - jtw @ v) <= 1e-11 * np.linalg.norm(w) * np.linalg.norm(J3 @ v)
    finally:
        for m in (m3, m2):
            m.terminate()
            m.freeInstance()


def test_parameter_checks_log_lines_and_bad_calls(fmu3_path: Path, tmp_path: Path) -> None:
    log: list = []
    s = _slave(fmu3_path, tmp_path, log)
    try:
        fn = s.dll.fmi3DoStep
        fn.argtypes = [ctypes.c_void_p, ctypes.c_double, ctypes.c_double, ctypes.c_bool] + [ctypes.c_void_p] * 4
        assert fn(s.component, 0.0, 0.1, True, None, None, None, None) == 3
        assert "fmi3DoStep: illegal call sequence: not allowed in state 'instantiated'" in log[-1][2]
        _set(s, mass=-1.0)
        s.enterInitializationMode()
        with pytest.raises(Exception):
            s.exitInitializationMode()
        assert "fmi3ExitInitializationMode: parameter mass = -1 must be > 0" in log[-1][2]
        _set(s, mass=0.438)
        s.exitInitializationMode()                       # fixed and retried: fine
        with pytest.raises(Exception):
            _set(s, omega1=math.nan)
        assert "fmi3SetFloat64: omega1 = nan rejected: not a finite number" in log[-1][2]
        with pytest.raises(Exception):
            _set(s, mass=1.0)
        assert "only be set before fmi3ExitInitializationMode" in log[-1][2]
        with pytest.raises(Exception):
            s.setFloat64([TIME_VR], [1.0])
        assert "time is the independent variable" in log[-1][2]
        get = s.dll.fmi3GetFloat64
        vals = (ctypes.c_double * 2)()
        vrs = (ctypes.c_uint32 * 2)(V.BY_NAME["pos_d"].vr, TIME_VR)
        assert get(s.component, vrs, 2, vals, 1) == 3 and "nValues = 1" in log[-1][2]
        s.doStep(0.0, 0.25)
        assert s.getFloat64([TIME_VR])[0] == 0.25
        assert s.getFloat64([V.BY_NAME["pos_d"].vr])[0] > 0.25      # falling without thrust
        with pytest.raises(Exception):
            s.getFloat64([123456])
        assert "fmi3GetFloat64: unknown value reference 123456" in log[-1][2]
        with pytest.raises(Exception):
            s.getBoolean([1])
        assert "no Boolean variables" in log[-1][2]
    finally:
        s.terminate()
        s.freeInstance()
    log.clear()
    bad = FMU3Slave(guid="{wrong}", unzipDirectory=str(tmp_path / "u-s"), modelIdentifier="TailSitter")
    with pytest.raises(Exception):
        bad.instantiate(logMessage=lambda e, st, c, m: log.append(m.decode()))
    assert "instantiationToken '{wrong}' does not match" in log[-1]
    md = read_model_description(str(fmu3_path))
    ev = FMU3Slave(guid=md.instantiationToken, unzipDirectory=str(tmp_path / "u-s"), modelIdentifier="TailSitter")
    with pytest.raises(Exception):
        ev.instantiate(eventModeUsed=True, logMessage=lambda e, st, c, m: log.append(m.decode()))
    assert "hasEventMode" in log[-1]


def test_fmi3_sources_rebuild_with_fmpy_compile(fmu3_path: Path, tmp_path: Path) -> None:
    """sources/ with buildDescription.xml is complete: `fmpy compile` rebuilds the binary, and it runs."""
    if shutil.which("cmake") is None and not Path(sys.prefix, "bin", "cmake").exists():
        pytest.fail("cmake is required by `fmpy compile` (pip install cmake)")
    copy = tmp_path / "TailSitter-fmi3.fmu"
    with zipfile.ZipFile(fmu3_path) as z:
        items = [(i, z.read(i.filename)) for i in z.infolist() if not i.filename.startswith("binaries/")]
    with zipfile.ZipFile(copy, "w", zipfile.ZIP_DEFLATED) as z:
        for info, data in items:
            z.writestr(info, data)
    proc = subprocess.run([sys.executable, "-m", "fmpy", "compile", str(copy)], capture_output=True, text=True)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    assert "binaries/x86_64-linux/TailSitter.so" in zipfile.ZipFile(copy).namelist()
    a = simulate_fmu(str(copy), stop_time=1.0, output_interval=0.1, start_values=CASES["tumble"])
    b = simulate_fmu(str(fmu3_path), stop_time=1.0, output_interval=0.1, start_values=CASES["tumble"])
    assert worst_difference(a, b) < 1e-12
