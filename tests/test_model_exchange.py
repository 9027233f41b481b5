"""Model Exchange (same binary, same equations) and directional derivatives."""

from __future__ import annotations

import ctypes
import math

import numpy as np
import pytest
from fmpy import simulate_fmu
from fmpy.fmi2 import FMU2Model

from tailsitter_fmu.parameters import default_parameters, hover_omega
from tailsitter_fmu.simulation import Instance, make_callbacks, simulate
from tailsitter_fmu.variables import BY_NAME, DEPENDENCIES, DERIVATIVES, INPUTS, OUTPUTS, STATES

P = default_parameters()
WH = hover_omega(P)
START = dict(pitch0=1.1, u0=6.0, w0=1.0, q0=0.2, roll0=0.1, p0=0.3, r0=-0.2)
U = dict(omega1=-WH * 1.02, omega2=WH * 0.99, delta1=-0.2, delta2=-0.1, wind_n=2.0, wind_e=-1.0, wind_d=0.5)


def test_me_cvode_agrees_with_cs(fmu_path) -> None:
    """FMPy's CVode on the ME interface against the CS interface's DOPRI5, both at rtol 1e-8.

    Both integrate the same equations, so they differ only by their integration errors: with
    relative tolerances of 1e-8 over 3 s of flight, 1e-5 (in m, m/s, rad/s) bounds that comfortably
    while a modelling difference (a sign, a factor) would show at 1e-2 or more.
    """
    names = ["pos_n", "pos_e", "pos_d", "u", "v", "w", "p", "q", "r", "quat_w", "quat_x", "quat_y", "quat_z"]
    sv = {**START, **U}
    me = simulate_fmu(str(fmu_path), fmi_type="ModelExchange", solver="CVode", relative_tolerance=1e-8,
                      stop_time=3.0, output_interval=0.05, start_values=sv, output=names)
    cs = simulate_fmu(str(fmu_path), fmi_type="CoSimulation", relative_tolerance=1e-8, stop_time=3.0,
                      output_interval=0.05, start_values=sv, output=names)
    assert np.max(np.abs(cs["pos_n"])) > 5.0
    for n in names:
        assert np.max(np.abs(me[n] - cs[n])) < 1e-5, n
    qn = np.sqrt(me["quat_w"] ** 2 + me["quat_x"] ** 2 + me["quat_y"] ** 2 + me["quat_z"] ** 2)
    assert np.max(np.abs(qn - 1)) < 1e-7   # the restoring term keeps CVode on the unit sphere


NX = len(STATES)   # the paper's 13 and the 4 actuator lag states (docs/model.md)


def get_x(m) -> np.ndarray:
    buf = (ctypes.c_double * NX)()
    m.getContinuousStates(buf, NX)
    return np.array(buf[:])


def get_dx(m) -> np.ndarray:
    buf = (ctypes.c_double * NX)()
    m.getDerivatives(buf, NX)
    return np.array(buf[:])


def set_x(m, x) -> None:
    m.setContinuousStates((ctypes.c_double * NX)(*x), NX)


def _me_instance(unpacked, log):
    m = FMU2Model(guid=unpacked.guid, unzipDirectory=unpacked.directory, modelIdentifier="TailSitter",
                  instanceName="me")
    m.instantiate(callbacks=make_callbacks(log))
    m.setupExperiment()
    m.enterInitializationMode()
    m.setReal([BY_NAME[k].vr for k in START], list(START.values()))
    m.setReal([BY_NAME[k].vr for k in U], list(U.values()))
    m.exitInitializationMode()
    return m


def test_me_derivatives_are_the_cs_dynamics(unpacked) -> None:
    """fmi2GetDerivatives at the initial state equals the rate of change of the CS state over a tiny step."""
    log: list = []
    m = _me_instance(unpacked, log)
    try:
        m.newDiscreteStates()
        m.enterContinuousTimeMode()
        x = get_x(m)
        dx = get_dx(m)
        assert len(x) == NX
        der_vars = np.array(m.getReal([BY_NAME[d].vr for d in DERIVATIVES]))
        np.testing.assert_array_equal(dx, der_vars)
        with pytest.raises(Exception):
            set_x(m, np.r_[x[:-1], math.nan])
        assert STATES[-1] in log[-1][2] and "not finite" in log[-1][2]
        do_step = m.dll.fmi2DoStep                      # a CS call on an ME instance
        do_step.argtypes = [ctypes.c_void_p, ctypes.c_double, ctypes.c_double, ctypes.c_int]
        assert do_step(m.component, 0.0, 0.1, 1) == 3
        assert "fmi2DoStep: illegal call sequence" in log[-1][2]
    finally:
        m.terminate()
        m.freeInstance()
    h = 1e-6
    inst = Instance(unpacked, params={**START}, tolerance=1e-13)
    try:
        inst.set(**U)
        x0 = inst.get(STATES)
        inst.step(h)
        x1 = inst.get(STATES)
    finally:
        inst.close()
    np.testing.assert_allclose((x1 - x0) / h, dx, rtol=1e-4, atol=1e-4)


def _fd_jacobian(inst_factory, unknowns, knowns, x_vals, eps=1e-6):
    """Central differences through ME: set states/inputs, read outputs/derivatives."""
    cols = []
    for k in knowns:
        vals = []
        for s in (+1, -1):
            m, setter = inst_factory()
            try:
                setter(m, k, s * eps)
                vals.append(np.array(m.getReal([BY_NAME[u].vr for u in unknowns])))
            finally:
                m.terminate()
                m.freeInstance()
        cols.append((vals[0] - vals[1]) / (2 * eps))
    return np.array(cols).T


def test_directional_derivatives_match_finite_differences_and_the_model_structure(unpacked) -> None:
    log: list = []
    m = _me_instance(unpacked, log)
    m.newDiscreteStates()
    m.enterContinuousTimeMode()
    x0 = get_x(m)
    knowns = list(STATES) + list(INPUTS)
    unknowns = list(DERIVATIVES) + [o for o in OUTPUTS if o not in STATES]
    kv = [BY_NAME[k].vr for k in knowns]
    uv = [BY_NAME[u].vr for u in unknowns]
    J = np.array([m.getDirectionalDerivative(uv, kv, list(np.eye(len(kv))[j])) for j in range(len(kv))]).T
    m.terminate()
    m.freeInstance()

    def factory():
        mm = _me_instance(unpacked, [])
        mm.newDiscreteStates()
        mm.enterContinuousTimeMode()

        def setter(inst, k, d):
            if k in STATES:
                x = x0.copy()
                x[STATES.index(k)] += d
                set_x(inst, x)
            else:
                inst.setReal([BY_NAME[k].vr], [U.get(k, 0.0) + d])
        return mm, setter

    Jfd = _fd_jacobian(factory, unknowns, knowns, x0)
    scale = np.maximum(1.0, np.abs(J))
    bad = np.argwhere(np.abs(J - Jfd) > 1e-5 * scale)
    assert bad.size == 0, [(unknowns[i], knowns[j], J[i, j], Jfd[i, j]) for i, j in bad[:10]]
    # every structurally non-zero entry is declared in the ModelStructure
    for i, u in enumerate(unknowns):
        for j, k in enumerate(knowns):
            if abs(J[i, j]) > 1e-12:
                assert k in DEPENDENCIES[u], f"{u} depends on {k} ({J[i, j]:.3g}) but the ModelStructure omits it"
    # a known hand value: d(der(u))/d(omega2) = 2 kf w (1 - (S/2)/(2 Sp) Cd0 - ...) / m at these inputs is > 0
    assert J[unknowns.index("der(u)"), knowns.index("omega2")] > 0


def test_directional_derivative_through_cs_and_bad_arguments(unpacked) -> None:
    inst = Instance(unpacked, params=START)
    try:
        inst.set(**U)
        vr_t = [BY_NAME["thrust1"].vr]
        d = inst.slave.getDirectionalDerivative(vr_t, [BY_NAME["omega1"].vr], [1.0])
        assert d[0] == pytest.approx(2 * P["kf"] * U["omega1"], rel=1e-14)
        # saturated input: zero derivative
        inst.set(omega1=-5000.0)
        assert inst.slave.getDirectionalDerivative(vr_t, [BY_NAME["omega1"].vr], [1.0])[0] == 0.0
        with pytest.raises(Exception):
            inst.slave.getDirectionalDerivative(vr_t, [BY_NAME["mass"].vr], [1.0])
        assert "not a continuous state or an input" in inst.log[-1][2]
        with pytest.raises(Exception):
            inst.slave.getDirectionalDerivative([BY_NAME["omega1"].vr], [BY_NAME["u"].vr], [1.0])
        assert "not an output or a state derivative" in inst.log[-1][2]
        with pytest.raises(Exception):
            inst.slave.getDirectionalDerivative(vr_t, [BY_NAME["omega1"].vr], [math.nan])
        assert "not finite" in inst.log[-1][2]
    finally:
        inst.close()


def test_hover_linearisation_has_the_expected_structure(unpacked) -> None:
    """At hover: gravity couples pitch attitude into the horizontal acceleration, thrust into the
    axial one, and the elevons in the propwash give a pitching moment (Sec. VI.A)."""
    log: list = []
    m = FMU2Model(guid=unpacked.guid, unzipDirectory=unpacked.directory, modelIdentifier="TailSitter",
                  instanceName="lin")
    m.instantiate(callbacks=make_callbacks(log))
    m.setupExperiment()
    m.enterInitializationMode()
    m.setReal([BY_NAME["omega1"].vr, BY_NAME["omega2"].vr], [-WH, WH])
    m.exitInitializationMode()
    try:
        dd = lambda u, k: m.getDirectionalDerivative([BY_NAME[u].vr], [BY_NAME[k].vr], [1.0])[0]  # noqa: E731
        dx = get_dx(m)
        assert np.max(np.abs(dx)) < 1e-12                       # hover is an equilibrium
        assert dd("der(u)", "omega2") > 0 and dd("der(u)", "omega1") < 0   # T = kf w^2, w1 < 0
        assert dd("der(q)", "delta1") < 0 and dd("der(q)", "delta2") < 0   # positive delta: nose down
        assert dd("der(r)", "omega1") < 0   # omega1 more negative = left prop faster: +b3 (yaw) moment
        assert dd("der(p)", "delta1") != 0                        # differential elevon rolls in the propwash
    finally:
        m.terminate()
        m.freeInstance()
