"""Linearisation of the FMU about a phi-trim point, through FMI calls only.

Always of the paper's model: the features beyond it (actuator dynamics, ground contact) are switched
off in the instances linearised (``paper_model``), whatever the parameters ask; the controller is
designed on the lag-free model and flies the plant with its lags (docs/control.md).

Two methods, giving the same A and B (a test compares them):

* ``directional`` (default when the FMU provides directional derivatives): the exact Jacobians of
  the state derivatives with respect to the states and inputs, from fmi2GetDirectionalDerivative
  at the trim state (one FMU instance, one call per column), mapped to the error state below.
* ``finite-differences`` (any FMU): the Jacobians are measured: for each state, the FMU is
instantiated at the trim state with that state perturbed by +-eps (through the initial-state
parameters), stepped by a short ``h`` with a tight tolerance, and the perturbed state read back
from its outputs (central differences).  The input columns reuse one instance through
fmi2GetFMUstate/fmi2SetFMUstate.  This gives the one-step transition map of the error state,

    [x(h); u] = M [x(0); u],   M = [[Phi, Gamma], [0, I]] = expm([[A, B], [0, 0]] h),

and ``A, B`` follow exactly (for the linear part) from the matrix logarithm of ``M`` divided by
``h``; no O(h) truncation error as in (Phi - I)/h.

Error state (12), chosen to be free of the ZYX Euler singularity at hover (pitch 90 deg):

    x = [dp_n, dp_e, dp_d,   du, dv, dw,   a_x, a_y, a_z,   p, q, r]

``dp``: position error, NED axes of the trim heading (yaw 0: x = the flight direction);
``du..dw``: body (air-relative) velocity error; ``a``: rotation vector of the attitude error in
body axes, ``q = q_trim (x) exp(a/2)``; ``p, q, r``: body rates.  Inputs (4): omega1, omega2,
delta1, delta2 (FMU units).
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np
import scipy.linalg

from .simulation import Instance, Unpacked
from .variables import INITIAL_STATE_PARAMETERS

STATE_NAMES: tuple[str, ...] = ("dp_n", "dp_e", "dp_d", "du", "dv", "dw", "a_x", "a_y", "a_z", "p", "q", "r")
INPUT_NAMES: tuple[str, ...] = ("omega1", "omega2", "delta1", "delta2")
STATE_OUTPUTS: tuple[str, ...] = ("pos_n", "pos_e", "pos_d", "u", "v", "w", "quat_w", "quat_x", "quat_y",
                                  "quat_z", "p", "q", "r")
NX, NU = len(STATE_NAMES), len(INPUT_NAMES)

# Perturbation sizes (per state / input, FMU units): large enough to dominate the solver error at
# the tight tolerance, small enough that the O(eps^2) error of central differences is negligible.
EPS_X = np.array([1e-3, 1e-3, 1e-3, 1e-4, 1e-4, 1e-4, 1e-5, 1e-5, 1e-5, 1e-4, 1e-4, 1e-4])
EPS_U = np.array([1e-2, 1e-2, 1e-5, 1e-5])
H_DEFAULT = 0.01
TOL_DEFAULT = 1e-12


class LinearizationError(RuntimeError):
    """The FMU could not be put in the requested state (e.g. an Euler round trip failed)."""


# --- quaternions (Hamilton, [w, x, y, z], body -> NED) --------------------------------------------

def quat_mul(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    aw, ax, ay, az = a
    bw, bx, by, bz = b
    return np.array([aw * bw - ax * bx - ay * by - az * bz,
                     aw * bx + ax * bw + ay * bz - az * by,
                     aw * by - ax * bz + ay * bw + az * bx,
                     aw * bz + ax * by - ay * bx + az * bw])


def quat_conj(q: np.ndarray) -> np.ndarray:
    return np.array([q[0], -q[1], -q[2], -q[3]])


def quat_exp(a: np.ndarray) -> np.ndarray:
    """exp(a/2): the unit quaternion of the rotation vector ``a``."""
    n = float(np.linalg.norm(a))
    if n < 1e-300:
        return np.array([1.0, 0.0, 0.0, 0.0])
    return np.concatenate([[math.cos(0.5 * n)], math.sin(0.5 * n) * np.asarray(a) / n])


def quat_log(q: np.ndarray) -> np.ndarray:
    """The rotation vector of the unit quaternion ``q`` (shortest rotation, |a| <= pi)."""
    q = np.asarray(q, dtype=float)
    if q[0] < 0.0:
        q = -q
    s = float(np.linalg.norm(q[1:]))
    if s < 1e-300:
        return np.zeros(3)
    return 2.0 * math.atan2(s, q[0]) * q[1:] / s


def quat_from_euler(roll: float, pitch: float, yaw: float) -> np.ndarray:
    """ZYX Euler angles -> quaternion, exactly as fmu_src/model.c (model_initial_state)."""
    cr, sr = math.cos(0.5 * roll), math.sin(0.5 * roll)
    cp, sp = math.cos(0.5 * pitch), math.sin(0.5 * pitch)
    cy, sy = math.cos(0.5 * yaw), math.sin(0.5 * yaw)
    q = np.array([cr * cp * cy + sr * sp * sy, sr * cp * cy - cr * sp * sy,
                  cr * sp * cy + sr * cp * sy, cr * cp * sy - sr * sp * cy])
    return q / np.linalg.norm(q)


def quat_to_dcm(q: np.ndarray) -> np.ndarray:
    w, x, y, z = q
    return np.array([[w * w + x * x - y * y - z * z, 2 * (x * y - w * z), 2 * (x * z + w * y)],
                     [2 * (x * y + w * z), w * w - x * x + y * y - z * z, 2 * (y * z - w * x)],
                     [2 * (x * z - w * y), 2 * (y * z + w * x), w * w - x * x - y * y + z * z]])


def euler_from_quat(q: np.ndarray) -> tuple[float, float, float]:
    """ZYX Euler angles of ``q``, accurate up to and at pitch = +-90 deg (where yaw is set to 0)."""
    R = quat_to_dcm(np.asarray(q, dtype=float) / np.linalg.norm(q))
    c = math.hypot(R[0, 0], R[1, 0])
    pitch = math.atan2(-R[2, 0], c)
    if c > 1e-12:
        return math.atan2(R[2, 1], R[2, 2]), pitch, math.atan2(R[1, 0], R[0, 0])
    # gimbal lock: only roll - yaw (pitch +90) or roll + yaw (pitch -90) is defined; take yaw = 0
    if pitch > 0:
        return math.atan2(R[0, 1], R[0, 2]), pitch, 0.0
    return math.atan2(-R[0, 1], -R[0, 2]), pitch, 0.0


# --- the operating point ---------------------------------------------------------------------------

@dataclass(frozen=True)
class OperatingPoint:
    """A level-flight trim point at heading 0: pitch ``theta`` (rad), airspeed ``V`` (m/s),
    propeller speed magnitude ``omega`` (rad/s; omega1 = -omega, omega2 = +omega), elevon ``delta``."""

    theta: float
    V: float
    omega: float
    delta: float

    @property
    def quat(self) -> np.ndarray:
        return quat_from_euler(0.0, self.theta, 0.0)

    @property
    def velocity_body(self) -> np.ndarray:
        return np.array([self.V * math.cos(self.theta), 0.0, self.V * math.sin(self.theta)])

    @property
    def inputs(self) -> np.ndarray:
        return np.array([-self.omega, self.omega, self.delta, self.delta])


def error_state(y: np.ndarray, op: OperatingPoint) -> np.ndarray:
    """The 12-vector error state from the STATE_OUTPUTS values ``y`` (linear model coordinates)."""
    q = y[6:10]
    a = quat_log(quat_mul(quat_conj(op.quat), q / np.linalg.norm(q)))
    return np.concatenate([y[0:3], y[3:6] - op.velocity_body, a, y[10:13]])


def initial_parameters(op: OperatingPoint, dx: np.ndarray) -> dict[str, float]:
    """FMU initial-state parameters that put the vehicle at ``op`` plus the error ``dx``."""
    v = op.velocity_body + dx[3:6]
    q = quat_mul(op.quat, quat_exp(dx[6:9]))
    roll, pitch, yaw = euler_from_quat(q)
    return {"pos_n0": dx[0], "pos_e0": dx[1], "pos_d0": dx[2], "u0": v[0], "v0": v[1], "w0": v[2],
            "p0": dx[9], "q0": dx[10], "r0": dx[11], "roll0": roll, "pitch0": pitch, "yaw0": yaw}


@dataclass(frozen=True)
class Linearization:
    """Continuous-time ``x' = A x + B u`` about ``op`` (u: deviation of INPUT_NAMES from the trim)."""

    op: OperatingPoint
    A: np.ndarray
    B: np.ndarray
    h: float
    drift: np.ndarray  # error state after one step of h from the unperturbed trim, divided by h


# The features beyond the paper, off: the model every linearisation is of (docs/control.md, "The
# controller and the actuator lag").  With the actuator lags on, the body dynamics no longer depend
# directly on the inputs (B = 0: the inputs drive the lag states), and the ground would touch the
# trim state, which linearize puts at the NED origin.
PAPER_MODEL: dict[str, float] = {"actuator_dynamics": 0, "ground_contact": 0}


def paper_model(params: Mapping[str, float]) -> dict[str, float]:
    """``params`` with the actuator dynamics and the ground contact off: the paper's model."""
    return {**params, **PAPER_MODEL}


def _instance(fmu: Unpacked, params: Mapping[str, float], init: Mapping[str, float], tol: float) -> Instance:
    p = paper_model(params)
    for k in INITIAL_STATE_PARAMETERS:
        p.pop(k, None)
    p.update(init)
    return Instance(fmu, params=p, tolerance=tol, name="linearize")


def _measure(inst: Instance, op: OperatingPoint, u: np.ndarray, h: float) -> tuple[np.ndarray, np.ndarray]:
    """(error state at t, error state after one step h) with inputs ``u`` held."""
    inst.set(**dict(zip(INPUT_NAMES, u.tolist())))
    x0 = error_state(inst.get(STATE_OUTPUTS), op)
    inst.step(h)
    x1 = error_state(inst.get(STATE_OUTPUTS), op)
    # the nominal trajectory moves along the flight path: position relative to it
    x1[0:3] -= h * (quat_to_dcm(op.quat) @ op.velocity_body)
    return x0, x1


STATE_DERIVATIVES: tuple[str, ...] = tuple(f"der({n})" for n in STATE_OUTPUTS)


def linearize_directional(fmu: Unpacked, params: Mapping[str, float], op: OperatingPoint) -> Linearization:
    """A and B of the error model from the FMU's directional derivatives (exact, no step size).

    With X the FMU's 13 states (STATE_OUTPUTS order) and x the 12-state error model:
    X = X_trim + T_in x to first order (attitude: q = q_trim (x) (1, a/2)), and
    x' = T_out X' (attitude: a' = 2 vec(q_trim* (x) q')), so A = T_out J_X T_in, B = T_out J_u.
    """
    q0 = op.quat
    T_in = np.zeros((13, NX))
    for k in range(3):
        T_in[k, k] = 1.0            # position (NED, trim heading 0)
        T_in[3 + k, 3 + k] = 1.0    # body velocity
        T_in[10 + k, 9 + k] = 1.0   # rates
        e = np.zeros(3)
        e[k] = 0.5
        T_in[6:10, 6 + k] = quat_mul(q0, np.concatenate([[0.0], e]))
    T_out = np.zeros((NX, 13))
    for k in range(3):
        T_out[k, k] = 1.0
        T_out[3 + k, 3 + k] = 1.0
        T_out[9 + k, 10 + k] = 1.0
    for j in range(4):              # a' = 2 vec(q0* (x) q'), linear in q'
        dq = np.zeros(4)
        dq[j] = 1.0
        T_out[6:9, 6 + j] = 2.0 * quat_mul(quat_conj(q0), dq)[1:]
    inst = _instance(fmu, params, initial_parameters(op, np.zeros(NX)), TOL_DEFAULT)
    try:
        inst.set(**dict(zip(INPUT_NAMES, op.inputs.tolist())))
        unknown = [fmu.vr[n] for n in STATE_DERIVATIVES]
        known_x = [fmu.vr[n] for n in STATE_OUTPUTS]
        known_u = [fmu.vr[n] for n in INPUT_NAMES]
        dd = inst.slave.getDirectionalDerivative
        JX = np.array([dd(unknown, known_x, list(T_in[:, j])) for j in range(NX)]).T   # J_X T_in, by columns
        Ju = np.array([dd(unknown, known_u, list(np.eye(NU)[j])) for j in range(NU)]).T
        drift = T_out @ inst.get(STATE_DERIVATIVES)
    finally:
        inst.close()
    drift[0:3] -= quat_to_dcm(q0) @ op.velocity_body   # the nominal motion along the flight path
    return Linearization(op=op, A=T_out @ JX, B=T_out @ Ju, h=0.0, drift=drift)


def linearize(fmu: Unpacked, params: Mapping[str, float], op: OperatingPoint, h: float = H_DEFAULT,
              tol: float = TOL_DEFAULT, eps_x: np.ndarray = EPS_X, eps_u: np.ndarray = EPS_U,
              method: str = "auto") -> Linearization:
    """A and B of the error model about ``op`` (see the module doc).

    ``method``: "directional", "finite-differences", or "auto" (directional derivatives when the
    FMU provides them and no finite-difference setting was asked for).
    """
    if method not in ("auto", "directional", "finite-differences"):
        raise ValueError(f"method {method!r}: use 'auto', 'directional' or 'finite-differences'")
    fd_asked = h != H_DEFAULT or eps_x is not EPS_X or eps_u is not EPS_U
    if method == "directional" or (method == "auto" and fmu.provides_directional_derivative and not fd_asked):
        if not fmu.provides_directional_derivative:
            raise LinearizationError("this FMU does not provide directional derivatives")
        return linearize_directional(fmu, params, op)
    return linearize_fd(fmu, params, op, h, tol, eps_x, eps_u)


def linearize_fd(fmu: Unpacked, params: Mapping[str, float], op: OperatingPoint, h: float = H_DEFAULT,
                 tol: float = TOL_DEFAULT, eps_x: np.ndarray = EPS_X, eps_u: np.ndarray = EPS_U) -> Linearization:
    """A and B of the error model about ``op``, measured by finite differences through the FMU."""
    u0 = op.inputs
    D0 = np.zeros((NX, NX))
    Dh = np.zeros((NX, NX))
    for j in range(NX):
        cols = []
        for s in (1.0, -1.0):
            dx = np.zeros(NX)
            dx[j] = s * eps_x[j]
            inst = _instance(fmu, params, initial_parameters(op, dx), tol)
            try:
                cols.append(_measure(inst, op, u0, h))
            finally:
                inst.close()
        D0[:, j] = cols[0][0] - cols[1][0]
        Dh[:, j] = cols[0][1] - cols[1][1]
    err = np.abs(D0 - np.diag(2 * eps_x)).max(axis=0) / (2 * eps_x)
    if err.max() > 1e-6:
        j = int(np.argmax(err))
        raise LinearizationError(f"state {STATE_NAMES[j]}: the FMU's initial state differs from the requested "
                                 f"perturbation by {err[j]:.2g} (relative)")
    Phi = Dh @ np.linalg.inv(D0)

    inst = _instance(fmu, params, initial_parameters(op, np.zeros(NX)), tol)
    try:
        state = inst.get_state()
        _, x_nom = _measure(inst, op, u0, h)
        Gamma = np.zeros((NX, NU))
        for j in range(NU):
            res = []
            for s in (1.0, -1.0):
                inst.set_state(state)
                du = np.zeros(NU)
                du[j] = s * eps_u[j]
                res.append(_measure(inst, op, u0 + du, h)[1])
            Gamma[:, j] = (res[0] - res[1]) / (2 * eps_u[j])
        inst.free_state(state)
    finally:
        inst.close()

    M = np.zeros((NX + NU, NX + NU))
    M[:NX, :NX] = Phi
    M[:NX, NX:] = Gamma
    M[NX:, NX:] = np.eye(NU)
    L = scipy.linalg.logm(M)
    if np.iscomplexobj(L):
        if np.abs(L.imag).max() > 1e-8 * max(1.0, np.abs(L.real).max()):
            raise LinearizationError("matrix logarithm of the step map is not real: reduce h")
        L = L.real
    L = L / h
    return Linearization(op=op, A=L[:NX, :NX], B=L[:NX, NX:], h=h, drift=x_nom / h)


__all__ = ["PAPER_MODEL", "paper_model", "STATE_NAMES", "INPUT_NAMES", "STATE_OUTPUTS", "NX", "NU", "OperatingPoint", "Linearization",
           "LinearizationError", "linearize", "linearize_directional", "linearize_fd", "error_state", "initial_parameters", "quat_mul", "quat_conj",
           "quat_exp", "quat_log", "quat_from_euler", "quat_to_dcm", "euler_from_quat"]
