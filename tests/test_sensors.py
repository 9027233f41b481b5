"""Sensor outputs (deterministic, no noise): the accelerometer (specific force at the IMU), the gyro and
the angular acceleration, against finite differences of the states; and the directional derivatives of
every new output (actuators, sensors, ground) against finite differences, with every feature on.

Specific force at the centre of mass, in body axes: f = dv/dt + w x v - D g (Eq. 99: = F/m, the
non-gravitational force over the mass); at the IMU, r from the CG: f + dw/dt x r + w x (w x r)."""

from __future__ import annotations

import ctypes
import math

import numpy as np
import pytest
from fmpy.fmi2 import FMU2Model

from tailsitter_fmu.parameters import default_parameters, hover_omega, standing_pos_d
from tailsitter_fmu.simulation import make_callbacks, simulate
from tailsitter_fmu.variables import BY_NAME, DEPENDENCIES, DERIVATIVES, INPUTS, OUTPUTS, PAPER_STATES, STATES

P = default_parameters()
WH = hover_omega(P)
TUMBLE = dict(pitch0=1.3, u0=3.0, w0=0.5, q0=0.5, p0=0.4, r0=-0.3, roll0=0.1)
U = dict(omega1=-1.1 * WH, omega2=0.85 * WH, delta1=0.3, delta2=-0.25, wind_n=2.0, wind_e=-1.0, wind_d=0.5)
IMU = np.array([0.05, -0.02, 0.03])
REC = ["u", "v", "w", "p", "q", "r", "quat_w", "quat_x", "quat_y", "quat_z", "accel_x", "accel_y", "accel_z",
       "gyro_x", "gyro_y", "gyro_z", "angacc_x", "angacc_y", "angacc_z"]
H = 1e-3


def fly(unpacked, **params) -> np.ndarray:
    return simulate(unpacked, 1.0, H, params={**TUMBLE, **U, **params}, record=REC, tolerance=1e-13)


def vec(r: np.ndarray, names: str) -> np.ndarray:
    return np.stack([r[n] for n in names.split()], axis=1)


def ddt(x: np.ndarray) -> np.ndarray:
    """The time derivative at the interior samples [2:-2], five-point central differences (O(h^4))."""
    return (-x[4:] + 8 * x[3:-1] - 8 * x[1:-3] + x[:-4]) / (12 * H)


def gravity_body(r: np.ndarray) -> np.ndarray:
    """D g_l: the NED gravity (0, 0, g) in body axes, from the quaternion."""
    w, x, y, z = (r[f"quat_{c}"] for c in "wxyz")
    return P["g"] * np.stack([2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)], axis=1)


@pytest.fixture(scope="module")
def flights(unpacked):
    return fly(unpacked), fly(unpacked, imu_x=IMU[0], imu_y=IMU[1], imu_z=IMU[2])


def test_the_accelerometer_at_the_cg_reads_dv_dt_plus_w_x_v_minus_g(flights) -> None:
    r, _ = flights
    v, w = vec(r, "u v w"), vec(r, "p q r")
    f = ddt(v) + np.cross(w[2:-2], v[2:-2]) - gravity_body(r)[2:-2]
    acc = vec(r, "accel_x accel_y accel_z")[2:-2]
    assert np.max(np.abs(acc)) > 5.0, "a flight with real accelerations"
    err = np.max(np.abs(acc - f)) / np.max(np.abs(acc))
    assert err < 1e-6, err


def test_gyro_and_angular_acceleration(flights) -> None:
    r, _ = flights
    w = vec(r, "p q r")
    assert np.array_equal(vec(r, "gyro_x gyro_y gyro_z"), w)
    aa = vec(r, "angacc_x angacc_y angacc_z")[2:-2]
    err = np.max(np.abs(aa - ddt(w))) / np.max(np.abs(aa))
    assert err < 1e-6, err


def test_the_lever_arm_terms_at_the_imu(flights) -> None:
    r0, r1 = flights
    for n in ("u", "v", "w", "p", "q", "r", "quat_w"):   # the IMU position changes no dynamics
        assert np.array_equal(r0[n], r1[n])
    w = vec(r0, "p q r")
    dwdt = ddt(w)
    w = w[2:-2]
    lever = np.cross(dwdt, IMU) + np.cross(w, np.cross(w, IMU))
    diff = (vec(r1, "accel_x accel_y accel_z") - vec(r0, "accel_x accel_y accel_z"))[2:-2]
    assert np.max(np.abs(lever)) > 0.05
    err = np.max(np.abs(diff - lever)) / np.max(np.abs(lever))
    assert err < 1e-6, err


def test_standing_on_the_ground_the_accelerometer_reads_plus_g_along_the_nose(unpacked) -> None:
    sink = P["mass"] * P["g"] / (4 * P["ground_stiffness"])
    r = simulate(unpacked, 0.5, 0.01, params=dict(ground_contact=1, pos_d0=standing_pos_d(P) + sink), record=REC,
                 tolerance=1e-12)
    acc = vec(r, "accel_x accel_y accel_z")
    np.testing.assert_allclose(acc, np.tile([P["g"], 0.0, 0.0], (r.size, 1)), atol=1e-9)
    assert np.max(np.abs(vec(r, "gyro_x gyro_y gyro_z"))) < 1e-9   # (the equilibrium, to the tolerance)


# --- directional derivatives of the new outputs, every feature on ------------------------------------

FEATURES = dict(actuator_dynamics=1, ground_contact=1, imu_x=IMU[0], imu_y=IMU[1], imu_z=IMU[2],
                pos_d0=standing_pos_d(P))
INPUT_VALUES = dict(omega1=-710.0, omega2=730.0, delta1=0.0, delta2=0.1, wind_n=1.0, wind_e=-0.5, wind_d=0.2)
# standing slightly tilted and pressed 3 mm in, sliding and rotating, actuators moving (not rate-limited)
X_CONTACT = {"pos_n": 0.0, "pos_e": 0.0, "pos_d": standing_pos_d(P) + 0.003, "u": 0.1, "v": 0.05, "w": 0.2,
             "p": 0.1, "q": -0.2, "r": 0.3, "lag_omega1": -700.0, "lag_omega2": 720.0, "lag_delta1": -0.1,
             "lag_delta2": 0.05}
NEW = [n for n in OUTPUTS if BY_NAME[n].group.endswith("_output")]


def _model(unpacked, x: np.ndarray, inputs: dict) -> FMU2Model:
    m = FMU2Model(guid=unpacked.guid, unzipDirectory=unpacked.directory, modelIdentifier="TailSitter",
                  instanceName="dd")
    m.instantiate(callbacks=make_callbacks([]))
    m.setupExperiment()
    m.enterInitializationMode()
    reals = {k: v for k, v in FEATURES.items() if BY_NAME[k].type == "Real"}
    m.setReal([BY_NAME[k].vr for k in reals], list(reals.values()))
    m.setInteger([BY_NAME[k].vr for k in ("actuator_dynamics", "ground_contact")], [1, 1])
    m.exitInitializationMode()
    m.newDiscreteStates()
    m.enterContinuousTimeMode()
    m.setContinuousStates((ctypes.c_double * len(STATES))(*x), len(STATES))
    m.setReal([BY_NAME[k].vr for k in inputs], list(inputs.values()))
    return m


def _x0() -> np.ndarray:
    th = math.radians(85.0)   # pitch 85 deg, yaw 20 deg: two contact points deeper than the others
    cy, sy, cp, sp = math.cos(0.5 * math.radians(20)), math.sin(0.5 * math.radians(20)), math.cos(th / 2), math.sin(th / 2)
    q = {"quat_w": cp * cy, "quat_x": -sp * sy, "quat_y": sp * cy, "quat_z": cp * sy}
    return np.array([{**X_CONTACT, **q}[s] for s in STATES])


def test_directional_derivatives_of_the_new_outputs_match_finite_differences(unpacked) -> None:
    x0 = _x0()
    knowns = list(STATES) + list(INPUTS)
    unknowns = NEW + list(DERIVATIVES)
    m = _model(unpacked, x0, INPUT_VALUES)
    try:
        assert m.getReal([BY_NAME["ground_force"].vr])[0] > 1.0, "the state must be in contact"
        kv, uv = [BY_NAME[k].vr for k in knowns], [BY_NAME[u].vr for u in unknowns]
        J = np.array([m.getDirectionalDerivative(uv, kv, list(np.eye(len(kv))[j])) for j in range(len(kv))]).T
    finally:
        m.terminate()
        m.freeInstance()

    def value(k: str, d: float) -> np.ndarray:
        x, u = x0.copy(), dict(INPUT_VALUES)
        if k in STATES:
            x[STATES.index(k)] += d
        else:
            u[k] += d
        mm = _model(unpacked, x, u)
        try:
            return np.array(mm.getReal(uv))
        finally:
            mm.terminate()
            mm.freeInstance()

    eps = {k: 1e-6 * max(1.0, abs(INPUT_VALUES.get(k, 0.0))) for k in knowns}
    Jfd = np.array([(value(k, eps[k]) - value(k, -eps[k])) / (2 * eps[k]) for k in knowns]).T
    scale = np.maximum(1.0, np.abs(J))
    bad = np.argwhere(np.abs(J - Jfd) > 2e-5 * scale)
    assert bad.size == 0, [(unknowns[i], knowns[j], J[i, j], Jfd[i, j]) for i, j in bad[:10]]
    for i, u in enumerate(unknowns):   # every non-zero entry is declared in the ModelStructure
        for j, k in enumerate(knowns):
            if abs(J[i, j]) > 1e-12:
                assert k in DEPENDENCIES[u], f"{u} depends on {k} ({J[i, j]:.3g}) but the ModelStructure omits it"
    # the ground enters: the accelerometer and der(w) depend on the height, the lags on their commands
    assert abs(J[unknowns.index("accel_x"), knowns.index("pos_d")]) > 1.0
    assert J[unknowns.index("der(lag_delta1)"), knowns.index("delta1")] == pytest.approx(1.0 / P["tau_delta"])
    assert J[unknowns.index("der(u)"), knowns.index("omega2")] == 0.0   # with lags the input acts through them
    assert all(s in PAPER_STATES or s.startswith("lag_") for s in STATES)
