"""Vehicle parameters: defaults from the variable table, files, overrides, checks, Phi matrices.

The checks here are the same as the FMU's at fmi2ExitInitializationMode (fmu_src/model.c,
``model_check``): a parameter set that one accepts, the other accepts too.
"""

from __future__ import annotations

import json
import math
import tomllib
from collections.abc import Iterable, Mapping
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from .files import read_text
from .variables import BY_NAME, PARAMETERS, VEHICLE_PARAMETERS, defaults

Params = dict[str, float]

# Parameters that must be strictly positive (the FMU rejects zero or negative values).
POSITIVE = ("mass", "rho", "chord", "span", "wing_area", "prop_radius", "kf", "omega_max",
            "delta_max", "phi", "default_tolerance", "max_step", "fixed_step", "tau_omega", "tau_delta",
            "delta_rate_max", "ground_stiffness", "ground_slip_speed")
NON_NEGATIVE = ("km", "Jpx", "Jpn", "dry_area", "g", "ground_damping", "ground_friction", "fin_height")
# Magnitudes beyond which the FMU refuses the set (fmu_src/model.h): name -> (limit, unit).
BOUNDED = {**{k: (1000.0, "m/s") for k in ("u0", "v0", "w0")}, **{k: (1000.0, "rad/s") for k in ("p0", "q0", "r0")},
           **{k: (1e9, "m") for k in ("pos_n0", "pos_e0", "pos_d0", "ground_d")},
           **{k: (10.0, "m") for k in ("imu_x", "imu_y", "imu_z")}}
SWITCHES = ("actuator_dynamics", "ground_contact")  # Integer parameters: 0 = off (the paper's model), 1 = on
MAX_INITIAL_PENETRATION = 0.05  # m: with ground_contact = 1, no contact point may start deeper
WIND_LIMIT = 1000.0  # m/s, |wind_*| beyond it is refused by fmi2SetReal


class ParameterError(ValueError):
    """A parameter set the model cannot accept; the message names the parameter and the value."""


def default_parameters() -> Params:
    """The MAVion defaults, exactly the FMU's start values."""
    return defaults(PARAMETERS)


def _coerce(name: str, value: object) -> float:
    if name not in BY_NAME or BY_NAME[name].causality != "parameter":
        known = ", ".join(VEHICLE_PARAMETERS)
        raise ParameterError(f"unknown parameter {name!r} (vehicle parameters are: {known})")
    if isinstance(value, bool) or not isinstance(value, (int, float, str)):
        raise ParameterError(f"parameter {name!r}: {value!r} is not a number")
    try:
        x = float(value)
    except ValueError:
        raise ParameterError(f"parameter {name!r}: {value!r} is not a number") from None
    if not math.isfinite(x):
        raise ParameterError(f"parameter {name!r} = {x!r} is not finite")
    return x


def with_overrides(base: Mapping[str, float] | None = None, overrides: Mapping[str, object] | None = None) -> Params:
    """A copy of ``base`` (default: the defaults) with ``overrides`` applied and type-checked."""
    out = dict(default_parameters() if base is None else base)
    for k, v in (overrides or {}).items():
        out[k] = _coerce(k, v)
    return out


def parse_assignments(items: Iterable[str]) -> dict[str, float]:
    """Parse ``["mass=0.5", "kf=5e-6"]`` (the CLI's ``--set``) into a dict."""
    out: dict[str, float] = {}
    for item in items:
        if "=" not in item:
            raise ParameterError(f"override {item!r} is not of the form name=value")
        k, v = item.split("=", 1)
        out[k.strip()] = _coerce(k.strip(), v.strip())
    return out


def load_parameter_file(path: str | Path) -> dict[str, float]:
    """Read a flat parameter file: TOML (``mass = 0.5``) or JSON (``{"mass": 0.5}``)."""
    p = Path(path)
    text = read_text(p, "parameter file", ParameterError)
    try:
        data = json.loads(text) if p.suffix.lower() == ".json" else tomllib.loads(text)
    except (ValueError, tomllib.TOMLDecodeError) as e:
        raise ParameterError(f"parameter file {str(p)!r} is malformed: {e}") from None
    if not isinstance(data, dict):
        raise ParameterError(f"parameter file {str(p)!r} must hold a table of name = value")
    if "parameters" in data and isinstance(data["parameters"], dict) and len(data) == 1:
        data = data["parameters"]
    return {k: _coerce(k, v) for k, v in data.items()}


@dataclass(frozen=True)
class PhiModel:
    """The constant Phi of Eq. 20 for the thin-airfoil class, with the geometry it needs."""

    Phi_fv: np.ndarray  # Eq. 65
    Phi_fw: np.ndarray  # Sec. IV.C: transpose of Phi_mv
    Phi_mv: np.ndarray  # Eq. 67-68
    Phi_mw: np.ndarray  # Eq. 60
    B: np.ndarray  # Eq. 11

    @property
    def Phi(self) -> np.ndarray:
        return np.block([[self.Phi_fv, self.Phi_fw], [self.Phi_mv, self.Phi_mw]])


def skew(v: np.ndarray) -> np.ndarray:
    """[v x] of Eq. 3."""
    return np.array([[0.0, -v[2], v[1]], [v[2], 0.0, -v[0]], [-v[1], v[0], 0.0]])


def phi_model(p: Mapping[str, float]) -> PhiModel:
    """Build Phi from the parameters exactly as fmu_src/model.c does."""
    B = np.diag([p["span"], p["chord"], p["span"]])
    Phi_fv = np.diag([p["Cd0"], p["Cy0"], p["Cla"] + p["Cd0"]])  # Eq. 65 (with Eq. 62)
    r = np.array([p["ac_offset"], 0.0, 0.0])
    Phi_mv = np.linalg.inv(B) @ skew(r) @ Phi_fv  # Eq. 67 (Eq. 68 for r along b1)
    Phi_mw = np.diag([p["phi_mw_p"], p["phi_mw_q"], p["phi_mw_r"]])  # Eq. 60
    return PhiModel(Phi_fv, Phi_mv.T.copy(), Phi_mv, Phi_mw, B)


def check(p: Mapping[str, float]) -> None:
    """Raise ParameterError for a parameter set the FMU would reject (same rules as model_check)."""
    for k in PARAMETERS:
        if k not in p:
            raise ParameterError(f"parameter {k!r} is missing")
        if not math.isfinite(p[k]):
            raise ParameterError(f"parameter {k!r} = {p[k]!r} is not finite")
    for k in POSITIVE:
        if not p[k] > 0.0:
            raise ParameterError(f"parameter {k!r} = {p[k]:.17g} must be > 0")
    for k in NON_NEGATIVE:
        if not p[k] >= 0.0:
            raise ParameterError(f"parameter {k!r} = {p[k]:.17g} must be >= 0")
    for k, (lim, unit) in BOUNDED.items():
        if not abs(p[k]) <= lim:
            raise ParameterError(f"parameter {k!r} = {p[k]:.17g} is beyond +-{lim:g} {unit}, outside the model's range")
    if not p["dry_area"] <= p["wing_area"]:
        raise ParameterError(f"parameter 'dry_area' = {p['dry_area']:.17g} exceeds wing_area = {p['wing_area']:.17g}")
    if int(p["solver"]) not in (0, 1) or p["solver"] != int(p["solver"]):
        raise ParameterError(f"parameter 'solver' = {p['solver']!r} must be 0 (adaptive) or 1 (RK4)")
    for k in SWITCHES:
        if p[k] not in (0, 1):
            raise ParameterError(f"parameter {k!r} = {p[k]!r} must be 0 (off) or 1 (on)")
    if p["ground_contact"] == 1:
        depth = initial_penetration(p)
        j = int(np.argmax(depth))
        if depth[j] > MAX_INITIAL_PENETRATION:
            raise ParameterError(f"ground_contact = 1: contact point {j + 1} ({'wing tip' if j < 2 else 'tail fin'}) "
                                 f"starts {depth[j]:.4g} m below the ground (ground_d = {p['ground_d']:g}, pos_d0 = "
                                 f"{p['pos_d0']:g}; at most {MAX_INITIAL_PENETRATION:g} m): start the vehicle on or "
                                 "above the ground")
    bad = inertia_pivots(p)
    if bad is not None:
        raise ParameterError(bad)
    bad = phi_pivots(p)
    if bad is not None:
        raise ParameterError(bad)


def inertia_pivots(p: Mapping[str, float]) -> str | None:
    """Why J is not symmetric positive definite, or None: Sylvester's criterion on J normalised to a unit
    diagonal, the same expressions in the same order as vehicle_check (fmu_src/vehicle.c), so that the
    two agree to the bit on any input, however badly scaled."""
    for k in ("Jxx", "Jyy", "Jzz"):
        if not p[k] > 0.0:
            return f"inertia J is not positive definite: {k} = {p[k]:.17g} must be > 0"
    sx, sy, sz = math.sqrt(p["Jxx"]), math.sqrt(p["Jyy"]), math.sqrt(p["Jzz"])
    rxy, rxz, ryz = p["Jxy"] / (sx * sy), p["Jxz"] / (sx * sz), p["Jyz"] / (sy * sz)
    minor2 = 1.0 - rxy * rxy
    minor3 = ((1.0 - rxy * rxy) - rxz * rxz) - ryz * ryz + 2.0 * rxy * rxz * ryz
    if minor2 > 0.0 and minor3 > 0.0:
        return None
    which, value = ("3x3", minor3) if minor2 > 0.0 else ("2x2", minor2)
    values = " ".join(f"{k}={p[k]:g}" for k in ("Jxx", "Jyy", "Jzz", "Jxy", "Jxz", "Jyz"))
    return (f"inertia J ({values}) is not positive definite: the {which} leading minor of J normalised to a "
            f"unit diagonal is {value:.6g}")


def phi_pivots(p: Mapping[str, float]) -> str | None:
    """Why Phi is not symmetric positive definite (Theorem III.1), or None.

    For the thin-airfoil Phi of phi_model, Phi > 0 if and only if Phi_fv > 0 and the Schur complement
    Phi_mw - Phi_mv Phi_fv^-1 Phi_mv^T > 0, and that complement is diagonal: diag(phi_mw_p, phi_mw_q -
    ac^2 (Cla + Cd0) / c^2, phi_mw_r - ac^2 Cy0 / b^2) (docs/identification.md).  Six exact scalar
    conditions, evaluated as vehicle_check (fmu_src/vehicle.c) does, in the same order."""
    ac2 = p["ac_offset"] * p["ac_offset"]
    phi33 = p["Cla"] + p["Cd0"]
    need_q = ac2 * phi33 / (p["chord"] * p["chord"])
    need_r = ac2 * p["Cy0"] / (p["span"] * p["span"])
    if not p["Cd0"] > 0.0:
        why, detail = "phi11 = Cd0", f"Cd0 = {p['Cd0']:.17g} must be > 0"
    elif not p["Cy0"] > 0.0:
        why, detail = "phi22 = Cy0", f"Cy0 = {p['Cy0']:.17g} must be > 0"
    elif not phi33 > 0.0:
        why, detail = "phi33 = Cla + Cd0", f"Cla + Cd0 = {phi33:.17g} must be > 0 (Cla = {p['Cla']:g}, Cd0 = {p['Cd0']:g})"
    elif not p["phi_mw_p"] > 0.0:
        why, detail = "the roll damping", f"phi_mw_p = {p['phi_mw_p']:.17g} must be > 0"
    elif not p["phi_mw_q"] > need_q:
        why = "the pitch pivot of its Schur complement"
        detail = (f"phi_mw_q = {p['phi_mw_q']:.6g} must exceed ac_offset^2 (Cla + Cd0) / chord^2 = {need_q:.6g} "
                  f"(ac_offset = {p['ac_offset']:g}, chord = {p['chord']:g})")
    elif not p["phi_mw_r"] > need_r:
        why = "the yaw pivot of its Schur complement"
        detail = (f"phi_mw_r = {p['phi_mw_r']:.6g} must exceed ac_offset^2 Cy0 / span^2 = {need_r:.6g} "
                  f"(ac_offset = {p['ac_offset']:g}, span = {p['span']:g})")
    else:
        return None
    return f"Phi is not positive definite as Theorem III.1 requires ({why}): {detail}"


def hover_omega(p: Mapping[str, float]) -> float:
    """Propeller speed of the hover equilibrium (pitch 90 deg, delta = 0, no wind).

    Thrust minus the propwash drag of Eq. 79 on the wet wing balances the weight:
    2 T - 2 (S_wet/2)/(2 Sp) Cd0 T = m g.
    """
    Sp = math.pi * p["prop_radius"] ** 2
    s_wet = p["wing_area"] - p["dry_area"]
    T = p["mass"] * p["g"] / (2.0 - s_wet * p["Cd0"] / (2.0 * Sp))
    return math.sqrt(T / p["kf"])


def contact_points(p: Mapping[str, float]) -> np.ndarray:
    """The ground contact points (4, 3), body axes from the CG, as fmu_src/model.c places them: the
    trailing edge at ac_offset - 3/4 chord along b1 (aerodynamic centre at the quarter chord); the wing
    tips at +-span/2 along b2, the tail fins at +-fin_height along b3."""
    x_te = p["ac_offset"] - 0.75 * p["chord"]
    b, f = 0.5 * p["span"], p["fin_height"]
    return np.array([[x_te, -b, 0.0], [x_te, b, 0.0], [x_te, 0.0, -f], [x_te, 0.0, f]])


def initial_penetration(p: Mapping[str, float]) -> np.ndarray:
    """How far each contact point starts below the ground plane (m; < 0: above), from the initial-state
    parameters (ZYX Euler angles to the quaternion exactly as the FMU does)."""
    cr, sr = math.cos(0.5 * p["roll0"]), math.sin(0.5 * p["roll0"])
    cp, sp = math.cos(0.5 * p["pitch0"]), math.sin(0.5 * p["pitch0"])
    cy, sy = math.cos(0.5 * p["yaw0"]), math.sin(0.5 * p["yaw0"])
    q = (cr * cp * cy + sr * sp * sy, sr * cp * cy - cr * sp * sy, cr * sp * cy + sr * cp * sy,
         cr * cp * sy - sr * sp * cy)
    n = math.sqrt(q[0] * q[0] + q[1] * q[1] + q[2] * q[2] + q[3] * q[3])
    w, a, b, c = (x / n for x in q)
    r20, r21, r22 = 2.0 * (a * c - w * b), 2.0 * (b * c + w * a), 1.0 - 2.0 * (a * a + b * b)
    # summed in the C code's order, so that both checks agree to the last bit at the limit
    return np.array([p["pos_d0"] + r20 * x + r21 * y + r22 * z - p["ground_d"] for x, y, z in contact_points(p)])


def standing_pos_d(p: Mapping[str, float]) -> float:
    """pos_d of the CG of the vehicle standing on its tail (pitch 90 deg) with its contact points exactly on
    the ground plane (add the static sinkage to stand in equilibrium)."""
    return p["ground_d"] - 0.75 * p["chord"] + p["ac_offset"]
