"""The FMU as an FMI 2.0 importer sees it: archive, modelDescription, exported symbols, defaults."""

from __future__ import annotations

import shutil
import subprocess
import sys
import zipfile
from pathlib import Path

import numpy as np
import pytest
from fmpy import read_model_description, simulate_fmu
from fmpy.validation import validate_fmu

from tailsitter_fmu import variables as V
from tailsitter_fmu.parameters import default_parameters, hover_omega

CS_AND_COMMON = """fmi2GetTypesPlatform fmi2GetVersion fmi2SetDebugLogging fmi2Instantiate fmi2FreeInstance
fmi2SetupExperiment fmi2EnterInitializationMode fmi2ExitInitializationMode fmi2Terminate fmi2Reset
fmi2GetReal fmi2GetInteger fmi2GetBoolean fmi2GetString fmi2SetReal fmi2SetInteger fmi2SetBoolean
fmi2SetString fmi2GetFMUstate fmi2SetFMUstate fmi2FreeFMUstate fmi2SerializedFMUstateSize
fmi2SerializeFMUstate fmi2DeSerializeFMUstate fmi2GetDirectionalDerivative fmi2SetRealInputDerivatives
fmi2GetRealOutputDerivatives fmi2DoStep fmi2CancelStep fmi2GetStatus fmi2GetRealStatus
fmi2GetIntegerStatus fmi2GetBooleanStatus fmi2GetStringStatus""".split()
MODEL_EXCHANGE = """fmi2EnterEventMode fmi2NewDiscreteStates fmi2EnterContinuousTimeMode fmi2CompletedIntegratorStep
fmi2SetTime fmi2SetContinuousStates fmi2GetDerivatives fmi2GetEventIndicators fmi2GetContinuousStates
fmi2GetNominalsOfContinuousStates""".split()


def test_fmpy_validate_returns_no_message(fmu_path: Path) -> None:
    assert validate_fmu(str(fmu_path)) == []


def test_archive_layout(fmu_path: Path) -> None:
    names = set(zipfile.ZipFile(fmu_path).namelist())
    assert "modelDescription.xml" in names
    assert "binaries/linux64/TailSitter.so" in names
    assert "documentation/index.html" in names
    for src in ("model.c", "model_cs.c", "solver.c", "fmi2.c", "model.h", "model_eqs.h", "solver.h", "variables.h"):
        assert f"sources/{src}" in names


def test_only_fmi_symbols_exported(unpacked) -> None:
    so = Path(unpacked.directory) / "binaries" / "linux64" / "TailSitter.so"
    out = subprocess.run(["nm", "-D", "--defined-only", str(so)], capture_output=True, text=True, check=True).stdout
    syms = {line.split()[-1] for line in out.splitlines() if line.split() and line.split()[1] in "TDBR"}
    assert syms == set(CS_AND_COMMON) | set(MODEL_EXCHANGE)


def test_model_description_matches_variable_table(fmu_path: Path) -> None:
    md = read_model_description(str(fmu_path))
    by_name = {v.name: v for v in md.modelVariables}
    assert set(by_name) == {v.name for v in V.VARIABLES}
    for v in V.VARIABLES:
        mv = by_name[v.name]
        assert mv.valueReference == v.vr
        assert mv.causality == v.causality
        assert mv.type == v.type
        assert mv.description
        if v.type == "Real":
            assert mv.unit == v.unit, v.name
        if v.causality in ("input", "parameter"):
            assert float(mv.start) == pytest.approx(v.start, rel=0, abs=0), v.name
    # The interface names of the product (issue 2).
    for n in "omega1 omega2 delta1 delta2 wind_n wind_e wind_d".split():
        assert by_name[n].causality == "input"
    for n in ("pos_n pos_e pos_d vel_n vel_e vel_d u v w p q r quat_w quat_x quat_y quat_z roll pitch yaw "
              "airspeed alpha beta thrust1 thrust2 F_x F_y F_z M_x M_y M_z").split():
        assert by_name[n].causality == "output"
    for n in "pos_n0 pos_e0 pos_d0 u0 v0 w0 p0 q0 r0 roll0 pitch0 yaw0 mass g rho".split():
        assert by_name[n].causality == "parameter"
    # Angles are displayed in degrees.
    for n in ("roll", "pitch", "yaw", "alpha", "beta", "delta1", "delta2", "roll0", "pitch0", "yaw0"):
        assert by_name[n].displayUnit == "deg", n
    assert md.coSimulation.canGetAndSetFMUstate and md.coSimulation.canSerializeFMUstate
    assert md.coSimulation.canHandleVariableCommunicationStepSize
    assert float(md.defaultExperiment.stopTime) == 10.0
    assert {c.name for c in md.logCategories} >= {"logStatusWarning", "logStatusError", "logCalls"}


def test_model_structure_dependencies(fmu_path: Path) -> None:
    md = read_model_description(str(fmu_path))
    deps = {u.variable.name: {d.name for d in u.dependencies} for u in md.outputs}
    assert set(deps) == set(V.OUTPUTS)
    assert deps["pos_n"] == {"pos_n"} and deps["quat_w"] == {"quat_w"}
    assert deps["thrust1"] == {"omega1", "lag_omega1"}   # the input, or its lag state (actuator_dynamics)
    assert deps["F_x"] >= set(V.INPUTS)
    der = {u.variable.name: {d.name for d in u.dependencies} for u in md.derivatives}
    assert list(der) == list(V.DERIVATIVES)
    assert {md.modelVariables[i].name for i in range(len(md.modelVariables))
            if md.modelVariables[i].derivative is not None} == set(V.DERIVATIVES)
    for v in md.modelVariables:
        if v.derivative is not None:
            assert v.name == f"der({v.derivative.name})"
    assert {u.variable.name for u in md.initialUnknowns} == set(V.OUTPUTS) | set(V.DERIVATIVES) | set(V.STATES)
    assert md.modelExchange is not None and md.modelExchange.providesDirectionalDerivative


def test_python_defaults_are_the_fmu_start_values(fmu_path: Path) -> None:
    md = read_model_description(str(fmu_path))
    starts = {v.name: float(v.start) for v in md.modelVariables if v.causality == "parameter"}
    assert starts == default_parameters()


def test_simulate_with_inputs_in_fmpy(fmu_path: Path) -> None:
    """Co-Simulation with an input table: hover, then a symmetric elevon step pitches the nose down."""
    wh = hover_omega(default_parameters())
    sig = np.array([(0.0, -wh, wh, 0.0, 0.0), (1.0, -wh, wh, 0.0, 0.0), (1.0, -wh, wh, 0.05, 0.05),
                    (2.0, -wh, wh, 0.05, 0.05)],
                   dtype=[("time", float), ("omega1", float), ("omega2", float), ("delta1", float), ("delta2", float)])
    res = simulate_fmu(str(fmu_path), stop_time=2.0, output_interval=0.01, input=sig,
                       output=["pitch", "q", "pos_d", "thrust1"])
    t = res["time"]
    before = t <= 1.0 - 1e-9
    assert np.all(np.abs(res["q"][before]) < 1e-9), "hover at the hover speed must hold still"
    assert res["q"][-1] < -0.5, "positive delta (trailing edge down) must give a nose-down pitch rate"
    assert res["pitch"][-1] < np.pi / 2 - 0.1
    assert res["thrust1"][0] == pytest.approx(default_parameters()["kf"] * wh**2, rel=1e-12)


def test_sources_rebuild_with_fmpy_compile(fmu_path: Path, tmp_path: Path) -> None:
    """sources/ is complete: `fmpy compile` rebuilds the binary, and the result runs."""
    if shutil.which("cmake") is None and not Path(sys.prefix, "bin", "cmake").exists():
        pytest.fail("cmake is required by `fmpy compile` (pip install cmake)")
    copy = tmp_path / "TailSitter.fmu"
    shutil.copy(fmu_path, copy)
    with zipfile.ZipFile(copy) as z:  # drop the shipped binary so that the test proves the rebuild
        items = [(i, z.read(i.filename)) for i in z.infolist() if not i.filename.startswith("binaries/")]
    with zipfile.ZipFile(copy, "w", zipfile.ZIP_DEFLATED) as z:
        for info, data in items:
            z.writestr(info, data)
    proc = subprocess.run([sys.executable, "-m", "fmpy", "compile", str(copy)], capture_output=True, text=True)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    assert "binaries/linux64/TailSitter.so" in zipfile.ZipFile(copy).namelist()
    res = simulate_fmu(str(copy), stop_time=0.5, output_interval=0.1, output=["pos_d"])
    assert np.isfinite(res["pos_d"]).all() and res["pos_d"][-1] > 0.5 * 0.5 * 9.81 * 0.25 * 0.9
