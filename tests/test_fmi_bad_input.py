"""Bad input at the FMI boundary: each gets fmi2Error and a log line naming the problem, none
crashes, and the instance stays usable once the importer corrects the call."""

from __future__ import annotations

import ctypes
import math
from pathlib import Path

import numpy as np
import pytest
from fmpy.fmi2 import FMU2Slave

from tailsitter_fmu.parameters import default_parameters, hover_omega
from tailsitter_fmu.simulation import FMUError, Instance, make_callbacks
from tailsitter_fmu.variables import BY_NAME, OUTPUTS

P = default_parameters()
ERROR = 3


def errors(inst: Instance) -> list[str]:
    return [m for s, _, m in inst.log if s == ERROR]


@pytest.fixture
def inst(unpacked):
    i = Instance(unpacked)
    yield i
    i.close()


def test_nan_and_infinite_inputs_are_rejected_and_the_old_value_kept(inst: Instance) -> None:
    inst.set(omega1=-500.0)
    for bad in (math.nan, math.inf, -math.inf):
        with pytest.raises(FMUError, match="omega1"):
            inst.set(omega1=bad)
        assert "not a finite number" in errors(inst)[-1] and "omega1" in errors(inst)[-1]
        assert inst.get(["omega1"])[0] == -500.0
    # a rejected call changes nothing, even its valid part
    with pytest.raises(FMUError):
        inst.set(omega2=300.0, wind_n=math.nan)
    assert inst.get(["omega2"])[0] == 0.0
    inst.step(0.1)   # still usable
    assert np.isfinite(inst.get(OUTPUTS)).all()


def test_saturated_inputs_warn_once_and_are_limited(inst: Instance) -> None:
    inst.set(omega1=-5000.0, delta2=3.0)
    inst.step(0.01)
    inst.step(0.01)
    warnings = [m for s, _, m in inst.log if s == 1]
    assert sum("omega1" in m for m in warnings) == 1 and sum("delta2" in m for m in warnings) == 1
    assert inst.get(["thrust1"])[0] == pytest.approx(P["kf"] * P["omega_max"] ** 2)


@pytest.mark.parametrize("name,value,fragment", [
    ("mass", -1.0, "mass = -1 must be > 0"),
    ("mass", 0.0, "mass = 0 must be > 0"),
    ("chord", -0.2, "chord"),
    ("wing_area", 0.0, "wing_area"),
    ("prop_radius", -0.1, "prop_radius"),
    ("phi", 0.0, "phi"),
    ("Cd0", -0.5, "Phi is not positive definite"),
    ("ac_offset", -0.3, "Phi is not positive definite"),
    ("phi_mw_q", 0.01, "Phi is not positive definite"),
    ("Jxy", 0.01, "inertia J"),
    ("Jzz", -0.001, "inertia J"),
    ("dry_area", 1.0, "dry_area"),
])
def test_bad_parameters_fail_exit_initialization_and_can_be_fixed(unpacked, name, value, fragment) -> None:
    log: list = []
    cb = make_callbacks(log)
    s = FMU2Slave(guid=unpacked.guid, unzipDirectory=unpacked.directory, modelIdentifier="TailSitter",
                  instanceName="bad")
    s.instantiate(callbacks=cb)
    try:
        s.setupExperiment()
        s.enterInitializationMode()
        s.setReal([BY_NAME[name].vr], [value])
        with pytest.raises(Exception, match="fmi2ExitInitializationMode"):
            s.exitInitializationMode()
        msgs = [m for st, _, m in log if st == ERROR]
        assert msgs and fragment in msgs[-1] and name.split("_")[0] in msgs[-1], msgs
        # the importer fixes the parameter and carries on
        s.setReal([BY_NAME[name].vr], [P[name]])
        s.exitInitializationMode()
        s.doStep(0.0, 0.01)
        assert all(math.isfinite(x) for x in s.getReal([BY_NAME[n].vr for n in OUTPUTS]))
        s.terminate()
    finally:
        s.freeInstance()


def _fmu_verdict(unpacked, params: dict[str, float]) -> str | None:
    """None if the FMU accepts the parameters at initialisation, else its error line."""
    try:
        inst = Instance(unpacked, params=params)
    except FMUError as e:
        return str(e)
    inst.close()
    return None


def _phi_j_cases() -> list[dict[str, float]]:
    """Badly scaled, tiny, huge and on-the-boundary values of the parameters in Phi and J: the cases on
    which an eigenvalue of a floating-point Phi is round-off (Cd0 = 1e20 puts Phi's damping block below
    the round-off of its force block)."""
    a, c, b = P["ac_offset"], P["chord"], P["span"]
    need_q = a * a * (P["Cla"] + P["Cd0"]) / (c * c)
    need_r = a * a * P["Cy0"] / (b * b)
    lim = math.sqrt(P["Jxx"]) * math.sqrt(P["Jyy"])
    cases = [dict(Cd0=1e20), dict(Cd0=1e20, ac_offset=0.0), dict(Cla=1e300), dict(Cy0=5e-324),
             dict(phi_mw_q=1e-300), dict(phi_mw_p=1e300, phi_mw_q=1e300, phi_mw_r=1e300),
             dict(phi_mw_q=need_q), dict(phi_mw_q=math.nextafter(need_q, 1.0)),
             dict(phi_mw_r=need_r), dict(phi_mw_r=math.nextafter(need_r, 1.0)),
             dict(Jxy=lim), dict(Jxy=math.nextafter(lim, 0.0)), dict(Jxx=1e300, Jyy=1e300, Jzz=1e300, Jxy=1e299),
             dict(Jxx=1e-300, Jxy=1e-170), dict(Jxz=0.004, Jyz=0.004), dict(Jxx=5e-324)]
    rng = np.random.default_rng(21)
    names = ("Cd0", "Cy0", "Cla", "ac_offset", "phi_mw_p", "phi_mw_q", "phi_mw_r", "Jxx", "Jyy", "Jzz", "Jxy",
             "Jxz", "Jyz")
    for _ in range(120):   # each chosen parameter scaled by 10^U(-30, 30), sign flipped now and then
        pick = rng.choice(names, size=int(rng.integers(1, 4)), replace=False)
        cases.append({str(n): float(P[n] * 10.0 ** rng.uniform(-30, 30) * (-1.0 if rng.random() < 0.1 else 1.0)
                                    if P[n] != 0.0 else rng.normal(0.0, 0.005)) for n in pick})
    return cases


def test_the_fmu_and_parameters_check_agree_on_phi_and_j_however_scaled(unpacked) -> None:
    """vehicle_check (C) and parameters.check (Python) decide Phi > 0 and J > 0 by the same exact
    conditions (Schur pivots of Phi, Sylvester minors of the normalised J): on every case, including the
    badly scaled ones and those one ulp either side of the boundary, they accept and refuse alike, with
    the same message."""
    from tailsitter_fmu.parameters import ParameterError, check

    refused = accepted = 0
    for over in _phi_j_cases():
        try:
            check({**P, **over})
            python = None
        except ParameterError as e:
            python = str(e)
        fmu = _fmu_verdict(unpacked, over)
        assert (python is None) == (fmu is None), (over, python, fmu)
        if python is not None:
            assert python in fmu, (over, python, fmu)
            refused += 1
        else:
            accepted += 1
    assert refused > 40 and accepted > 20, (refused, accepted)


@pytest.mark.parametrize("over,fragment", [
    (dict(Cd0=1e20), "phi_mw_q = 0.25 must exceed ac_offset^2 (Cla + Cd0) / chord^2 = 1e+18"),
    (dict(phi_mw_r=1e-4), "phi_mw_r = 0.0001 must exceed ac_offset^2 Cy0 / span^2 = 0.00025"),
    (dict(Cla=-0.2), "(phi33 = Cla + Cd0): Cla + Cd0 = -0.10000000000000001 must be > 0"),
    (dict(Jxy=0.005), "the 2x2 leading minor of J normalised to a unit diagonal is -0.929"),
])
def test_an_indefinite_phi_or_j_is_refused_naming_the_condition(unpacked, over, fragment) -> None:
    from tailsitter_fmu.parameters import ParameterError, check

    with pytest.raises(ParameterError) as e:
        check({**P, **over})
    assert fragment in str(e.value)
    assert fragment in (_fmu_verdict(unpacked, over) or "")


def test_bad_solver_choice(unpacked) -> None:
    with pytest.raises(FMUError, match="solver = 7"):
        Instance(unpacked, params=dict(solver=7))


def test_illegal_call_sequences_are_rejected_with_a_log_line(unpacked) -> None:
    log: list = []
    s = FMU2Slave(guid=unpacked.guid, unzipDirectory=unpacked.directory, modelIdentifier="TailSitter",
                  instanceName="order")
    s.instantiate(callbacks=make_callbacks(log))
    try:
        with pytest.raises(Exception):
            s.doStep(0.0, 0.1)                       # before initialisation
        assert "fmi2DoStep: illegal call sequence" in log[-1][2]
        with pytest.raises(Exception):
            s.exitInitializationMode()               # before enter
        assert "illegal call sequence" in log[-1][2]
        s.setupExperiment()
        s.enterInitializationMode()
        with pytest.raises(Exception):
            s.setupExperiment()                      # too late
        assert "fmi2SetupExperiment: illegal call sequence" in log[-1][2]
        s.exitInitializationMode()
        with pytest.raises(Exception):
            s.setReal([BY_NAME["mass"].vr], [1.0])   # fixed parameter after initialisation
        assert "mass is a fixed parameter" in log[-1][2]
        with pytest.raises(Exception):
            s.setReal([BY_NAME["pitch"].vr], [1.0])  # an output
        assert "pitch is an output" in log[-1][2]
        with pytest.raises(Exception):
            s.getReal([9999])
        assert "unknown value reference 9999" in log[-1][2]
        with pytest.raises(Exception):
            s.setInteger([BY_NAME["solver"].vr], [1])
        assert "solver is a fixed parameter" in log[-1][2]
        s.doStep(0.0, 0.1)                            # still fine
        s.terminate()
        with pytest.raises(Exception):
            s.doStep(0.1, 0.1)                        # after terminate
        assert "state 'terminated'" in log[-1][2]
        s.reset()                                     # reset brings it back to instantiated
        s.setupExperiment()
        s.enterInitializationMode()
        s.exitInitializationMode()
        s.doStep(0.0, 0.1)
    finally:
        s.freeInstance()


@pytest.mark.parametrize("h", [0.0, -0.1, math.nan, math.inf])
def test_bad_step_sizes(inst: Instance, h: float) -> None:
    with pytest.raises(FMUError, match="communicationStepSize"):
        inst._call(inst.slave.doStep, 0.0, h)
    inst.step(0.1)   # still usable
    assert inst.get(["pos_d"])[0] > 0


def test_communication_point_must_match_the_fmu_time(inst: Instance) -> None:
    inst.step(0.1)
    with pytest.raises(FMUError, match="does not match the FMU time"):
        inst._call(inst.slave.doStep, 0.5, 0.1)


def test_unknown_debug_category_and_known_ones(inst: Instance) -> None:
    with pytest.raises(FMUError, match="unknown log category 'noSuchCategory'"):
        inst._call(inst.slave.setDebugLogging, True, ["noSuchCategory"])
    inst.slave.setDebugLogging(True, ["logCalls"])
    n = len(inst.log)
    inst.step(0.01)
    assert any(m == "fmi2DoStep" for _, c, m in inst.log[n:])


class _Lib:
    """Raw ctypes access to the binary for the cases FMPy would not let through."""

    def __init__(self, unpacked) -> None:
        so = Path(unpacked.directory) / "binaries" / "linux64" / "TailSitter.so"
        self.lib = ctypes.CDLL(str(so))
        self.lib.fmi2Instantiate.restype = ctypes.c_void_p
        self.lib.fmi2Instantiate.argtypes = [ctypes.c_char_p, ctypes.c_int, ctypes.c_char_p, ctypes.c_char_p,
                                             ctypes.c_void_p, ctypes.c_int, ctypes.c_int]
        for fn in ("fmi2SetupExperiment",):
            getattr(self.lib, fn).argtypes = [ctypes.c_void_p, ctypes.c_int, ctypes.c_double, ctypes.c_double,
                                              ctypes.c_int, ctypes.c_double]
        for fn in ("fmi2EnterInitializationMode", "fmi2ExitInitializationMode", "fmi2Terminate", "fmi2Reset"):
            getattr(self.lib, fn).argtypes = [ctypes.c_void_p]
        self.lib.fmi2FreeInstance.argtypes = [ctypes.c_void_p]
        self.lib.fmi2FreeInstance.restype = None
        self.lib.fmi2DoStep.argtypes = [ctypes.c_void_p, ctypes.c_double, ctypes.c_double, ctypes.c_int]
        self.lib.fmi2GetReal.argtypes = [ctypes.c_void_p, ctypes.c_void_p, ctypes.c_size_t, ctypes.c_void_p]
        self.lib.fmi2SetReal.argtypes = [ctypes.c_void_p, ctypes.c_void_p, ctypes.c_size_t, ctypes.c_void_p]
        self.guid = unpacked.guid.encode()


def test_null_callbacks_null_resources_and_no_stop_time_are_tolerated(unpacked) -> None:
    L = _Lib(unpacked)
    lib = L.lib
    for resources in (None, b"", b"file:///nonexistent/resources", b"C:\\weird\\path", b"relative/res"):
        c = lib.fmi2Instantiate(b"raw", 1, L.guid, resources, None, 0, 0)
        assert c, "fmi2Instantiate with NULL callbacks must work"
        assert lib.fmi2SetupExperiment(c, 0, 0.0, 0.0, 0, 0.0) == 0   # no tolerance, no stop time
        assert lib.fmi2EnterInitializationMode(c) == 0
        assert lib.fmi2ExitInitializationMode(c) == 0
        assert lib.fmi2DoStep(c, 0.0, 0.5, 1) == 0
        # NULL arguments are errors (nothing to log to), never crashes
        assert lib.fmi2GetReal(c, None, 3, None) == ERROR
        assert lib.fmi2SetReal(c, None, 2, None) == ERROR
        assert lib.fmi2DoStep(c, 0.5, -1.0, 1) == ERROR
        vr = (ctypes.c_uint * 1)(BY_NAME["pos_d"].vr)
        val = (ctypes.c_double * 1)()
        assert lib.fmi2GetReal(c, vr, 1, val) == 0 and val[0] > 1.0   # fell ~1.2 m in 0.5 s
        assert lib.fmi2Terminate(c) == 0
        lib.fmi2FreeInstance(c)
    # NULL component everywhere
    assert lib.fmi2DoStep(None, 0.0, 0.1, 1) == ERROR
    assert lib.fmi2Terminate(None) == ERROR
    lib.fmi2FreeInstance(None)


def test_wrong_guid_and_wrong_interface_are_refused(unpacked) -> None:
    L = _Lib(unpacked)
    assert not L.lib.fmi2Instantiate(b"x", 1, b"{00000000-0000-0000-0000-000000000000}", None, None, 0, 0)
    assert not L.lib.fmi2Instantiate(b"x", 1, None, None, None, 0, 0)
    assert not L.lib.fmi2Instantiate(b"x", 7, L.guid, None, None, 0, 0)  # neither ME (0) nor CS (1)
    assert not L.lib.fmi2Instantiate(None, 1, L.guid, None, None, 0, 0)


def test_fmu_state_round_trip_continues_bitwise_identically(unpacked) -> None:
    wh = hover_omega(P)
    a = Instance(unpacked, params=dict(pitch0=1.0, u0=5.0))
    b = Instance(unpacked, params=dict(pitch0=0.2))
    try:
        a.set(omega1=-wh, omega2=wh * 1.02, delta1=-0.2, delta2=0.1)
        for _ in range(7):
            a.step(0.05)
        st = a.slave.getFMUstate()
        blob = a.slave.serializeFMUstate(st)
        ref = []
        for _ in range(10):
            a.step(0.05)
            ref.append(a.get(OUTPUTS))
        # restore in another instance, through the serialized bytes
        st_b = b.slave.deSerializeFMUstate(blob)
        b.slave.setFMUstate(st_b)
        b.time = 0.35
        got = []
        for _ in range(10):
            b.step(0.05)
            got.append(b.get(OUTPUTS))
        assert np.array_equal(np.array(ref), np.array(got))
        # corrupted and truncated states are rejected, not read
        bad = bytearray(blob)
        bad[100] ^= 0x01
        with pytest.raises(Exception):
            b.slave.deSerializeFMUstate(bytes(bad))
        assert "checksum" in b.log[-1][2]
        with pytest.raises(Exception):
            b.slave.deSerializeFMUstate(bytes(blob[:-9]))
        assert "truncated" in b.log[-1][2]
        a.slave.freeFMUstate(st)
        b.slave.freeFMUstate(st_b)
    finally:
        a.close()
        b.close()
